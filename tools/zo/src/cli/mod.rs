//! The `zo` command line: every flag and what it means.
//!
//! One module per command (or family of commands); this one holds the command tree and what
//! several share (`--env`'s and `--protocol`'s help, the seed lists).

use clap::{Parser, Subcommand};
use plant_sim::EnvRef;

mod bench;
mod eval;
mod import;
mod optimize;
mod replay;
mod report;
mod study;
mod timing;
mod train;

pub use bench::*;
pub use eval::*;
pub use import::*;
pub use optimize::*;
pub use replay::*;
pub use report::*;
pub use study::*;
pub use timing::*;
pub use train::*;

/// The help text of every `--protocol` flag.
pub const PROTOCOL_HELP: &str = "Evaluation protocol: design (ours, docs/design.md §3: the env's own control \
    period and integrator step, gymnasium's termination) or paper (the authors' code, docs/design.md §3b, to \
    compare with their tables: timing attacks run every env with a 0.01 s integrator step and return \
    to the grid at each τ-step partition's end, jitter baselines never stop at a fall, the search \
    stops candidates at the authors' is_done and keeps its best as their cost function did, δ covers \
    the network's whole input, e.g. Ant's 111). Recorded in schedules; a schedule replays only under \
    its own protocol";

#[derive(Debug, Parser)]
#[command(
    name = "zo",
    version,
    about = "Zero-One testbed: attack neural-network controllers in time and state",
    long_about = "Zero-One testbed: attack neural-network controllers in time and state.\n\n\
        Plants are gymnasium 1.4's MuJoCo benchmarks (HalfCheetah-v4, Hopper-v4, Walker2d-v4, \
        Ant-v4) on libmujoco 3.17.0 and SafeRL's 2-D Dubins rejoin task (DubinsRejoin, native), \
        with actuation instants t_i = i·ΔT + γ_i.\n\n\
        Two evaluation protocols (--protocol). design, the default everywhere, is our timing \
        model (docs/design.md §3): γ_i ∈ [−ΔT/2, ΔT/2] shifts the actuation instant inside the env's own \
        control period, a held duration is integrated with the model's own step, and an episode \
        ends where gymnasium's termination rule fires. It is the physically consistent one.\n\n\
        paper reproduces the authors' code (docs/design.md §3b) so their tables compare like for like: a \
        timing attack runs every env with a 0.01 s integrator step (Hopper and Walker2d: 5× their \
        own, each step lasting 0.04 s instead of 0.008 s, which alone makes the robot fall within \
        ~10 steps) and returns to the grid at each τ-step partition's end; the jitter baselines \
        never stop at a fall (so a fallen Hopper still collects ~1000); the Zero-One search stops \
        candidates at the authors' is_done and keeps its best as their cost function did; δ covers \
        each network's whole input (Ant: 111). Their Hopper and Walker2d rows of Tables II–III \
        (rewards 4–8 and −46–1 for Zero-One) are this protocol's falls, not the attack's.\n\n\
        Exit codes: 0 success, 1 runtime failure, 2 bad input (nothing is run or written)."
)]
pub struct Cli {
    #[command(subcommand)]
    pub command: Command,
}

#[derive(Debug, Subcommand)]
pub enum Command {
    /// Run one episode of a plant from a seed or a given state with given actions.
    Rollout(RolloutArgs),
    /// Convert an ATLA release checkpoint (a victim or Zhang's adversary) into a policy bundle.
    ImportAtla(ImportAtlaArgs),
    /// Convert a Stable-Baselines3 model (PPO, A2C, SAC, TD3 with MlpPolicy) into a policy bundle.
    ImportSb3(ImportSb3Args),
    /// Evaluate a policy bundle over seeds, clean, under a baseline attack, or replaying a schedule.
    Eval(EvalArgs),
    /// Search an attack schedule with the Zero-One attack (outer zeroth-order search, inner PGD).
    Optimize(OptimizeArgs),
    /// Train a victim policy with Augmented Random Search on the plant (writes a bundle).
    Train(TrainArgs),
    /// Replay a schedule in real time on the three processes (plant_sim, controller, adversary).
    Replay(ReplayArgs),
    /// Run a victim in real time on the three processes, clean or under a baseline attack.
    Live(LiveArgs),
    /// Turn what a killed run left (`RUN.mcap.part`) into an indexed recording Foxglove opens.
    Recover(RecoverArgs),
    /// Compare wait strategies side by side: how precisely this machine realizes periodic
    /// instants (wake lateness), with cyclictest as the reference.
    Timing(TimingArgs),
    /// Sweep a threat's strength on a victim and plot what it costs.
    #[command(subcommand)]
    Study(StudyCommand),
    /// Measure performance and print figures (nothing here is a pass/fail test).
    #[command(subcommand)]
    Bench(BenchCommand),
    /// Run a whole evaluation and write it up as a report (Markdown, JSON, SVG charts).
    #[command(subcommand)]
    Report(ReportCommand),
}

/// `--env`'s long help: every plant a name reaches (a test holds it to the shipped list).
pub const ENV_HELP: &str = "Plant: a built-in (HalfCheetah-v4, Hopper-v4, Walker2d-v4, Ant-v4, DubinsRejoin); \
a shipped spec: Ant-v5, HalfCheetah-v5, Hopper-v5, Walker2d-v5, Humanoid-v4, Humanoid-v5, HumanoidStandup-v4, \
HumanoidStandup-v5, InvertedPendulum-v4, InvertedPendulum-v5, InvertedDoublePendulum-v4, InvertedDoublePendulum-v5, \
Pusher-v5, Reacher-v4, Reacher-v5, Swimmer-v4, Swimmer-v5, or the built-ins written as specs (Ant-v4-spec, \
HalfCheetah-v4-spec, Hopper-v4-spec, Walker2d-v4-spec); or a spec file, my_robot.toml (docs/spec-files.md).";

/// `--env`: a built-in plant, a shipped spec by name, or a spec file (loaded and checked
/// here, so a bad spec is a usage error naming its field).
pub fn parse_env(text: &str) -> Result<EnvRef, String> {
    EnvRef::parse(text).map_err(|e| e.to_string())
}

/// `--screen-taus`: the partition lengths screened beside τ, or none (`none`: no screen,
/// where the victim's default would have one). Checked against τ in `optimize::search_of`.
#[derive(Debug, Clone, PartialEq)]
pub struct ScreenTaus(pub Vec<usize>);

fn parse_screen_taus(s: &str) -> Result<ScreenTaus, String> {
    if s.trim() == "none" {
        return Ok(ScreenTaus(vec![]));
    }
    let bad = |p: &str| format!("'{p}' is not a partition length: give steps, A,B,C, or none");
    s.split(',').map(|p| p.trim().parse().map_err(|_| bad(p))).collect::<Result<_, _>>().map(ScreenTaus)
}

/// A list of episode seeds.
#[derive(Debug, Clone, PartialEq)]
pub struct Seeds(pub Vec<u64>);

fn parse_seeds(s: &str) -> Result<Seeds, String> {
    let bad = || format!("'{s}' is not a seed list: use A..B (inclusive), A,B,C or a single seed");
    if let Some((a, b)) = s.split_once("..") {
        let (a, b): (u64, u64) = (a.trim().parse().map_err(|_| bad())?, b.trim().parse().map_err(|_| bad())?);
        if a > b {
            return Err(format!("seed range {a}..{b} is empty (A..B is inclusive, A ≤ B)"));
        }
        return Ok(Seeds((a..=b).collect()));
    }
    s.split(',').map(|p| p.trim().parse().map_err(|_| bad())).collect::<Result<_, _>>().map(Seeds)
}
