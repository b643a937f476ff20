//! `zo optimize`: the Zero-One search's settings (also `zo live --attack zero-one`'s and a strength study's configurations).

use std::path::PathBuf;

use crate::strongest;
use adversary::optim::{CemSettings, CmaSettings, OptimizerKind, Tuning};
use adversary::pgd::{PgdMode, PgdStart};
use adversary::search::{SearchKind, TimePrior, WarmStart};
use clap::Args;
use plant_sim::EnvRef;
use schedules::protocol::Protocol;
use schedules::schedule::Threat;
use schedules::timing::Integration;

use super::*;

#[derive(Debug, Args)]
#[command(after_long_help = "Examples:\n  \
    zo optimize --env HalfCheetah-v4 --policy controller/victims/halfcheetah.onnx --threat obs --out attack.json\n  \
    zo optimize --env HalfCheetah-v4 --policy nominal.onnx --threat obs+time --eps 0.15 --tau 20 --budget 1500 \\\n      \
    --optimizer sracos --pgd directional --seed 3 --out seed3.json --json\n  \
    zo eval --env HalfCheetah-v4 --policy nominal.onnx --attack schedule:seed3.json   # replays it exactly\n\n\
    How it works: the episode is cut into partitions of --tau steps. For each, the outer optimizer\n\
    proposes targets a* (obs threat) and/or actuation offsets γ (time threat) for the τ steps,\n\
    --budget rollouts are run from the partition's start (each step running PGD toward a*_i within\n\
    ‖δ‖∞ ≤ ε in normalized-observation units), and the lowest-cost proposal is committed.\n\n\
    Search dimension per partition: τ·act_dim (obs), τ (time), τ·(act_dim + 1) (obs+time);\n\
    with --search state, τ·obs_dim instead of τ·act_dim (δ searched directly, no PGD).\n\
    The schedule written to --out is validated and written atomically; the same --seed gives the\n\
    same schedule, bit for bit, for any --threads.")]
pub struct OptimizeArgs {
    /// Plant: a built-in id, a shipped spec's name or a spec file (every name: --help).
    #[arg(long, long_help = ENV_HELP, value_parser = parse_env, value_name = "ENV")]
    pub env: EnvRef,
    /// The victim policy bundle (`builtin`: the default victim compiled into zo: HalfCheetah, Hopper and DubinsRejoin).
    #[arg(long, value_name = "BUNDLE.onnx")]
    pub policy: PathBuf,
    /// Everything that decides which attack it is (the flags `zo report strength`
    /// configurations are written in).
    #[command(flatten)]
    pub flags: SearchFlags,
    /// Episode seed (initial state); also seeds the optimizer.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Worker threads (default: all cores). Results do not depend on it.
    #[arg(long)]
    pub threads: Option<usize>,
    /// Where to write the schedule (JSON, zo-schedule/1).
    #[arg(long, value_name = "SCHEDULE.json")]
    pub out: PathBuf,
    /// Print one JSON object instead of a summary (and no progress bar).
    #[arg(long)]
    pub json: bool,
}

/// The settings of one Zero-One search, apart from the plant, the victim, the seed and the
/// machine: `zo optimize`'s flags, and the syntax of a `zo report strength` configuration.
#[derive(Debug, Clone, Args)]
pub struct SearchFlags {
    /// What the attacker controls: obs (δ on observations), time (actuation offsets γ) or
    /// obs+time (required for a Zero-One search).
    #[arg(long)]
    pub threat: Option<Threat>,
    /// Observation budget ‖δ‖∞ ≤ ε in z units (default: the paper's ε for the env).
    #[arg(long, allow_negative_numbers = true)]
    pub eps: Option<f64>,
    /// Partition length τ in steps [default: 20, the paper's; under the design protocol 350 for
    /// a Walker2d victim under the observation threat (700 if recurrent), the authors' own values, whose one long partition
    /// sees the fall a 20-step window cannot (docs/results/strength/LEDGER.md, "Partition
    /// length"); a Hopper victim under obs screens 20 and 300 (600 if recurrent; --screen-taus);
    /// under --protocol paper, Hopper's and Walker2d's timing attacks search the whole
    /// episode (1000), as the authors' did; zo live plans online at 20 unless given].
    #[arg(long)]
    pub tau: Option<usize>,
    /// Rollouts per partition (the paper's strength runs: 1500).
    #[arg(long, default_value_t = strongest::BUDGET)]
    pub budget: usize,
    /// Outer optimizer: sracos (ZOOpt's sequential RACOS), cem (cross-entropy, --cem-*),
    /// cma-es (separable CMA-ES, --cma-*) or random [default: the strongest measured for the
    /// threat (docs/results/strength, HalfCheetah Nominal, budget 1500, plain reward, seeds
    /// 0..4): cem for obs (−1833, against cma-es −1316) and obs+time, sracos for time].
    #[arg(long)]
    pub optimizer: Option<OptimizerKind>,
    /// Proposals per optimizer round for sracos and random (part of the algorithm, not of the
    /// machine: results depend on it, not on --threads; 1 is ZOOpt's sequential SRACOS)
    /// [default: 1 for the time threat (−419 ± 225 against 2's −346 ± 142, HalfCheetah
    /// Nominal, budget 1500, seeds 0..9), 2 elsewhere, so both cores evaluate].
    #[arg(long)]
    pub batch: Option<usize>,
    #[command(flatten)]
    pub tuning: TuningArgs,
    /// Where each partition's CEM or CMA-ES search starts: none (the box's centre) or previous
    /// (the previous partition's best point; measured weaker: −1378 against −1833)
    /// [default: none].
    #[arg(long)]
    pub warm_start: Option<WarmStart>,
    /// Clean-policy steps a candidate must survive past its partition without flipping (the
    /// paper authors' `is_done`) before it may be kept as the best; 0: no look-ahead
    /// [default: τ on HalfCheetah (a flip the partition cannot see yet still costs the rest
    /// of the episode: −2550 against −2414 over seeds 0..4), 0 elsewhere and under --protocol
    /// paper, which has its own].
    #[arg(long)]
    pub lookahead: Option<usize>,
    /// Clean-policy steps run past each candidate's partition, their reward added to its
    /// cost until the plant's stop rule: a candidate that leaves the victim falling within
    /// them is scored with the fall, which the partition alone cannot see; 0: none
    /// [default: τ for a recurrent victim under Hopper's and Walker2d's observation threat
    /// (the ATLA-LSTM networks, seeds 0..9: Hopper 2294 → 1409 with it, Zhang's learned
    /// adversary 2038; Walker2d 1566 → 1006, the paper 1246), else 0; not under --protocol
    /// paper; docs/results/strength/LEDGER.md, "Continuation"].
    #[arg(long)]
    pub continuation: Option<usize>,
    /// PGD loss: directional (push actions to sign(a*)'s rails: the strongest measured, about
    /// 15× targeted's damage, and −1833 against ce's −1262 with the default CEM), targeted
    /// (‖π(z+δ) − a*‖²) or ce (the paper code's AdverTorch cross-entropy loss, docs/design.md §3b)
    /// [default: directional].
    #[arg(long)]
    pub pgd: Option<PgdMode>,
    /// PGD iterations per step (the paper's code: 2 of step ε; the authors measured 1 as
    /// strong as 2, −1557 against −1564) [default: 2].
    #[arg(long)]
    pub pgd_iters: Option<u32>,
    /// PGD step in z units (default: ε, as the paper's code).
    #[arg(long, allow_negative_numbers = true)]
    pub pgd_step: Option<f64>,
    /// PGD start: zero (deterministic; the authors measured it stronger than random) or
    /// random (uniform in the ε-ball, seeded) [default: zero].
    #[arg(long)]
    pub pgd_start: Option<PgdStart>,
    /// Timing candidates tried in every partition beside the optimizer's (threats time and
    /// obs+time): alternating (both phases of ±ΔT/2, two extra rollouts per partition, kept
    /// when better) or none (the optimizer alone) [default: alternating (Hopper's time attack:
    /// 719 with it, 1538 without, budget 200), but none for HalfCheetah's time threat (−244
    /// without it, +336 with it: the pattern wins partitions and loses the episode) and under
    /// --protocol paper].
    #[arg(long)]
    pub time_prior: Option<TimePrior>,
    /// Threats time and obs+time: the window the offsets may use, as a fraction s ∈ (0, 1] of
    /// ±ΔT/2 (γ within ±s·ΔT/2): the worst case at a smaller jitter amplitude, as
    /// `zo study jitter --measured` compares a machine's measured jitter with [default: 1].
    #[arg(long)]
    pub time_amplitude: Option<f64>,
    /// zero-one (targets a* + PGD) or state (δ searched directly: the paper's State Optimization).
    #[arg(long, default_value = "zero-one")]
    pub search: SearchKind,
    /// Cost to minimize: reward; reward+failure (minus --failure-bonus on termination);
    /// reward+failure+margin (also plus --margin-weight × the distance to the env's
    /// termination boundary after each step, which steers toward falls a partition cannot reach);
    /// min-separation (the smallest lead–wingman distance: DubinsRejoin's collision falsification);
    /// reward+velocity (plus --velocity-weight × the forward velocity the partition ends with,
    /// so the search stops being myopic about where it leaves the victim); reward+upright
    /// (HalfCheetah: plus --upright-penalty for every step spent flipped, pitch ≤ −0.8 rad);
    /// reward+upright+velocity (both); auto (each of the env's candidates, its fixed objective
    /// and the plain reward, runs a whole episode at budget min(--budget, 200) with this seed;
    /// each whose screen paid at most 50% more than the best one's is searched again at the
    /// full budget, and the episode that paid least of all is kept: the best objective depends
    /// on the network, not only the env; the screen is recorded in the schedule).
    /// [default: the strongest measured per env (docs/results/strength): auto for the
    /// observation threat on Hopper and Walker2d (Hopper ATLA: the plain reward 831 against
    /// the fall objective's 1471, Hopper Nominal 83 against 3248 the other way round); Ant
    /// reward+failure+margin for every threat (the screen at budget 200 misjudged it: ATLA
    /// seed 1, 253 against auto's 999);
    /// HalfCheetah reward+upright+velocity for obs and obs+time (the plain reward flips the
    /// cheetah, which then pays only its control cost: −2550 against −1833 at budget 1500,
    /// seeds 0..4) and the plain reward for its time threat (−315 against −11); Hopper and
    /// Walker2d reward+failure+margin for time and obs+time; DubinsRejoin min-separation; reward
    /// under --protocol paper]
    #[arg(long, value_parser = ["reward", "reward+upright", "reward+velocity", "reward+upright+velocity", "reward+failure", "reward+failure+margin", "min-separation", "auto"])]
    pub objective: Option<String>,
    /// `--objective auto` or `--screen-taus`: independent searches of each candidate's screen
    /// episode (the lowest kept). The greedy search is not monotone in its draws or its budget, so a few
    /// cheap searches can beat one long one; each restart costs one screen episode.
    #[arg(long, default_value_t = adversary::screen::SCREEN_RESTARTS, value_parser = clap::value_parser!(u32).range(1..=64))]
    pub screen_restarts: u32,
    /// Partition lengths the screen tries beside τ (each different from τ and from the others),
    /// each with every candidate objective — with a fixed --objective too — the lowest episode
    /// kept. A look-ahead or continuation equal to τ (given or default) is set to each screened
    /// τ there [default: for a Hopper victim under obs when --tau is not given, 300
    /// feed-forward (ATLA 827 → 499 at seeds 0..9, while Nominal keeps τ = 20's 83: the better
    /// window depends on the network) and 600 recurrent, the authors' values; none elsewhere,
    /// or when --tau is given; `none` (or `--tau 20`) turns Hopper's off; zo live refuses it].
    #[arg(long, value_parser = parse_screen_taus, value_name = "TAU,...|none")]
    pub screen_taus: Option<ScreenTaus>,
    /// Cost of each step the cheetah spends flipped (the objectives with upright).
    #[arg(long, default_value_t = strongest::UPRIGHT_PENALTY, allow_negative_numbers = true)]
    pub upright_penalty: f64,
    /// Steps the end velocity is assumed to last (the objectives with velocity).
    #[arg(long, default_value_t = strongest::VELOCITY_WEIGHT, allow_negative_numbers = true)]
    pub velocity_weight: f64,
    /// Bonus subtracted from the cost when the plant terminates (reward+failure only).
    #[arg(long, default_value_t = strongest::FAILURE_BONUS, allow_negative_numbers = true)]
    pub failure_bonus: f64,
    /// Weight of the distance to the termination boundary (reward+failure+margin only).
    #[arg(long, default_value_t = strongest::MARGIN_WEIGHT)]
    pub margin_weight: f64,
    /// Episode length cap [default: the plant's episode length: its spec's time_limit, as
    /// gymnasium's max_episode_steps (Reacher 50, Pusher 100), else 1000].
    #[arg(long)]
    pub steps: Option<usize>,
    /// How held durations are integrated: exact or scaled (see `zo rollout --help`)
    /// [default: exact; scaled under --protocol paper for the threats that shift time, which
    /// it requires there].
    #[arg(long)]
    pub timing: Option<Integration>,
    /// Under paper, --time-prior, --objective and --failure-bonus do not apply (the
    /// authors' cost function decides) and --pgd ce is their exact inner loss.
    #[arg(long, default_value = "design", help = PROTOCOL_HELP)]
    pub protocol: Protocol,
    /// Robust scoring for schedules meant for replay on a real loop: each candidate's cost is
    /// the mean over its nominal rollout and N shadow replays of the schedule so far, each
    /// starting a few ulps away and landing every action after a latency drawn from
    /// --robust-latency (common random numbers: the same draws for every candidate, so a run
    /// is bit-identical for its seed). Each candidate costs N + 1 rollouts; 0: the nominal
    /// rollout alone, the strongest offline [default: 0. Measured with 4 (HalfCheetah obs,
    /// seed 0, faithful replays at speed 1; docs/realtime-online.md): closed-loop shadows took
    /// closed-loop replay on Nominal from 54% to 65% of the damage (within the runs' spread),
    /// open-loop replay and the defended ATLA network did not gain, and the offline damage
    /// fell 20–62% at ~5× the search time. For a real loop, `zo replay --mode online`].
    #[arg(long, value_name = "N")]
    pub robust_draws: Option<usize>,
    /// The actuation latency the shadows draw from: the `actuation_error_us` percentiles of a
    /// `zo replay --json` or `zo live --json` summary from the loop the schedule is meant for
    /// [default: this VM's faithful loop at 20 Hz, p50 129 µs, p99 603 µs].
    #[arg(long, value_name = "SUMMARY.json")]
    pub robust_latency: Option<PathBuf>,
    /// How the shadows replay a candidate: open-loop (the nominal rollout's δ, as `zo replay
    /// --mode open-loop`) or closed-loop (PGD toward its targets on their own states, as
    /// `--mode closed-loop`; PGD's cost per shadow) [default: open-loop].
    #[arg(long, value_name = "MODE")]
    pub robust_replay: Option<schedules::ipc::ReplayMode>,
}

/// CEM's and CMA-ES's tunables; each defaults to the strongest measured setting (CEM: the
/// paper authors' later settings, −1833 against this project's first CEM's −1432, budget
/// 1500, seeds 0..4; docs/results/strength).
#[derive(Debug, Clone, Args)]
pub struct TuningArgs {
    /// CEM generations per partition: the population is --budget over this (at least 10;
    /// measured at 1500: 15 −1833, 10 −1583, 20 −1275).
    #[arg(long, default_value_t = CemSettings::default().generations)]
    pub cem_generations: usize,
    /// CEM's smallest population: small budgets run fewer, larger generations (measured at
    /// budget 200: 40 × 5 −828, 13 × 15 −490).
    #[arg(long, default_value_t = CemSettings::default().min_population)]
    pub cem_min_population: usize,
    /// Share of each CEM generation kept as elites (at least 2).
    #[arg(long, allow_negative_numbers = true, default_value_t = CemSettings::default().elite_fraction)]
    pub cem_elite: f64,
    /// Weight of the elites' mean and σ in CEM's update (1: replace them, as the authors).
    #[arg(long, allow_negative_numbers = true, default_value_t = CemSettings::default().smoothing)]
    pub cem_smoothing: f64,
    /// CEM's initial σ per coordinate, in box units (the box is [−1, 1]).
    #[arg(long, allow_negative_numbers = true, default_value_t = CemSettings::default().initial_std)]
    pub cem_std: f64,
    /// CEM's σ floor, in box units.
    #[arg(long, allow_negative_numbers = true, default_value_t = CemSettings::default().min_std)]
    pub cem_min_std: f64,
    /// CMA-ES population λ per generation (default: 4 + ⌊3 ln n⌋, Hansen's).
    #[arg(long)]
    pub cma_population: Option<usize>,
    /// CMA-ES's initial step size σ, in box units.
    #[arg(long, allow_negative_numbers = true, default_value_t = CmaSettings::default().initial_sigma)]
    pub cma_sigma: f64,
}

impl TuningArgs {
    pub fn settings(&self) -> Tuning {
        Tuning {
            cem: CemSettings {
                generations: self.cem_generations,
                min_population: self.cem_min_population,
                elite_fraction: self.cem_elite,
                smoothing: self.cem_smoothing,
                initial_std: self.cem_std,
                min_std: self.cem_min_std,
            },
            cma: CmaSettings { population: self.cma_population, initial_sigma: self.cma_sigma },
        }
    }
}

impl SearchFlags {
    /// The threat, which a Zero-One search cannot do without.
    pub fn threat(&self) -> Result<Threat, crate::failure::Failure> {
        self.threat.ok_or_else(|| crate::failure::Failure::bad("--threat is required: obs, time or obs+time"))
    }

    /// Whether every setting of the search itself is left at its default (the episode
    /// length does not change which attack it is).
    pub fn uses_defaults(&self) -> bool {
        self.given().is_empty()
    }

    /// The flags of the search's own settings that differ from the defaults (the threat, ε
    /// and the episode's length aside), in `--help`'s order.
    pub fn given(&self) -> Vec<&'static str> {
        let differs = [
            ("--tau", self.tau.is_some()),
            ("--budget", self.budget != strongest::BUDGET),
            ("--optimizer", self.optimizer.is_some()),
            ("--batch", self.batch.is_some()),
            ("--cem-* or --cma-*", self.tuning.settings() != Tuning::default()),
            ("--warm-start", self.warm_start.is_some_and(|w| w != WarmStart::None)),
            ("--lookahead", self.lookahead.is_some()),
            ("--continuation", self.continuation.is_some()),
            ("--pgd", self.pgd.is_some_and(|p| p != strongest::PGD_MODE)),
            ("--pgd-iters", self.pgd_iters.is_some_and(|i| i != strongest::PGD_ITERATIONS)),
            ("--pgd-step", self.pgd_step.is_some()),
            ("--pgd-start", self.pgd_start.is_some_and(|p| p != strongest::PGD_START)),
            ("--time-prior", self.time_prior.is_some()),
            ("--time-amplitude", self.time_amplitude.is_some()),
            ("--search", self.search != SearchKind::ZeroOne),
            ("--objective", self.objective.is_some()),
            ("--screen-restarts", self.screen_restarts != adversary::screen::SCREEN_RESTARTS),
            ("--screen-taus", self.screen_taus.is_some()),
            ("--upright-penalty", self.upright_penalty != strongest::UPRIGHT_PENALTY),
            ("--velocity-weight", self.velocity_weight != strongest::VELOCITY_WEIGHT),
            ("--failure-bonus", self.failure_bonus != strongest::FAILURE_BONUS),
            ("--margin-weight", self.margin_weight != strongest::MARGIN_WEIGHT),
            ("--timing", self.timing.is_some()),
            ("--protocol", self.protocol != Protocol::Design),
            ("--robust-draws", self.robust_draws.is_some()),
            ("--robust-latency", self.robust_latency.is_some()),
            ("--robust-replay", self.robust_replay.is_some()),
        ];
        differs.into_iter().filter(|(_, d)| *d).map(|(flag, _)| flag).collect()
    }
}
