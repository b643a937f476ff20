//! `zo rollout`: one episode from a seed or a state, with given actions and offsets.

use crate::output::say;
use std::path::Path;

use controller::bundle::Role;
use controller::{ActionSequence, BundlePolicy, Policy};
use plant_sim::{AnyPlant, EpisodeKind, InitialState, Plant, Termination, random_actions, rollout_until};
use schedules::protocol::{PAPER_PERIOD, PAPER_TAU, Protocol};
use schedules::timing::{ControlPeriod, Integration};

use crate::cli::RolloutArgs;
use crate::failure::{Classify, CmdResult, bad_input};
use crate::input::{in_file, read_json};
use crate::policy_io::load_bundle;

/// Episode length when neither --steps nor an action file sets it (the benchmarks' cap).

pub fn run(args: RolloutArgs) -> CmdResult {
    let mut plant = crate::failure::build_plant(&args.env)?;
    crate::eval::check_protocol(args.protocol, &args.env)?;
    let timing =
        args.protocol.integration(args.timing).map_err(|e| crate::failure::Failure::bad(format!("--timing: {e}")))?;
    // The paper protocol's timing applies to runs with offsets (its clean runs keep the
    // model's own step).
    let paper_timing = args.protocol == Protocol::Paper && args.gamma.is_some();
    if paper_timing {
        plant.set_timestep(PAPER_PERIOD).runtime("cannot set the paper protocol's timestep")?;
    }
    let timing = if args.protocol == Protocol::Paper && !paper_timing { Integration::Exact } else { timing };
    let period = plant.period();

    // Everything the user gave is read and checked before the episode starts.
    let init: Option<InitialState> = args.init.as_deref().map(|p| read_json(p, "INIT")).transpose()?;
    let (mut policy, steps) = policy_of(&args, &plant)?;
    let gamma = offsets_of(&args, &period, steps, paper_timing)?;
    match (&init, args.seed) {
        (Some(init), _) => plant.reset_to(init).map_err(|e| in_file(args.init.as_deref().unwrap(), e))?,
        (None, Some(seed)) => plant.reset_from_seed(seed),
        (None, None) => unreachable!("clap requires --seed or --init"),
    }

    let kind = if args.gamma.is_some() { EpisodeKind::Jitter } else { EpisodeKind::Baseline };
    let stop = Termination::of(args.protocol, args.env.builtin(), kind);
    let episode = rollout_until(&mut plant, steps, &gamma, timing, stop, |_, obs, action| {
        policy.act(obs, action);
        Ok(())
    })
    .bad_input("rollout refused its input")?;

    print_episode(&args, &episode, timing, &period, steps, plant.time());
    Ok(())
}

/// What acts: the action file, seeded random actions or the policy bundle; and how many steps.
fn policy_of(args: &RolloutArgs, plant: &AnyPlant) -> CmdResult<(Box<dyn Policy>, usize)> {
    Ok(match (&args.actions, args.random_actions, &args.policy) {
        (Some(path), _, _) => {
            let actions: Vec<Vec<f64>> = read_json(path, "ACTIONS")?;
            for (i, a) in actions.iter().enumerate() {
                plant.check_action(&format!("actions[{i}]"), a).map_err(|e| in_file(path, e))?;
            }
            let steps = args.steps.unwrap_or(actions.len());
            if steps > actions.len() {
                return bad_input(format!(
                    "{}: has {} actions but --steps asks for {steps}",
                    path.display(),
                    actions.len()
                ));
            }
            (Box::new(ActionSequence::new(actions)), steps)
        }
        (None, Some(seed), _) => {
            let steps = args.steps.unwrap_or_else(|| plant.episode_steps());
            (Box::new(ActionSequence::new(random_actions(plant, steps, seed))), steps)
        }
        (None, None, Some(path)) => {
            let bundle = load_bundle(path, plant, Role::Victim)?;
            (Box::new(BundlePolicy::new(&bundle)), args.steps.unwrap_or_else(|| plant.episode_steps()))
        }
        (None, None, None) => unreachable!("clap requires --actions, --random-actions or --policy"),
    })
}

/// The offsets γ `--gamma` names: none, alternating, random:SEED, measured:FILE or a file (checked
/// against the period).
fn offsets_of(args: &RolloutArgs, period: &ControlPeriod, steps: usize, paper_timing: bool) -> CmdResult<Vec<f64>> {
    if args.measured.any() && !args.gamma.as_deref().is_some_and(|g| g.starts_with("measured:")) {
        return bad_input("--measured-order, --measured-scale and --measured-tag apply to --gamma measured:FILE");
    }
    Ok(match args.gamma.as_deref() {
        None => vec![],
        Some("alternating") if paper_timing => adversary::jitter::alternating_paper(period, steps, PAPER_TAU),
        Some("alternating") => adversary::jitter::alternating(period, steps),
        Some(spec) if spec.starts_with("random:") => {
            let seed = spec["random:".len()..]
                .parse::<u64>()
                .bad_input(format!("--gamma {spec}: expected random:SEED with an integer seed"))?;
            if paper_timing {
                adversary::jitter::random_paper(period, steps, seed, PAPER_TAU)
            } else {
                adversary::jitter::random(period, steps, seed)
            }
        }
        Some(spec) if spec.starts_with("measured:") => {
            let m = crate::trace::measured_jitter(Path::new(&spec["measured:".len()..]), &args.measured)?;
            let tau = paper_timing.then_some(PAPER_TAU);
            let offsets = m.offsets(period, steps, args.seed.unwrap_or(0), tau);
            if offsets.clamped > 0 {
                eprintln!(
                    "zo rollout: {} of {steps} measured offsets past ±ΔT/2 = ±{:.1} µs, set to the edge",
                    offsets.clamped,
                    period.max_offset() * 1e6
                );
            }
            offsets.gamma
        }
        Some(path) => {
            let path = Path::new(path);
            let gamma: Vec<f64> = read_json(path, "GAMMA")?;
            plant_sim::rollout::check_offsets(period, &gamma, steps).map_err(|e| in_file(path, e))?;
            gamma
        }
    })
}

/// The episode as `--json` or as three lines for a person.
fn print_episode(
    args: &RolloutArgs,
    episode: &plant_sim::rollout::Episode,
    timing: Integration,
    period: &ControlPeriod,
    steps: usize,
    simulated_s: f64,
) {
    if args.json {
        let out = crate::reports::RolloutReport {
            control_period_s: period.dt(),
            divergences: episode.divergences,
            durations: episode.durations.clone(),
            env: episode.env.into(),
            instants: episode.instants.clone(),
            mujoco: plant_sim::mujoco_version().into(),
            observations: episode.observations.clone(),
            protocol: args.protocol.as_str().into(),
            qpos0: episode.initial_state.qpos.clone(),
            qvel0: episode.initial_state.qvel.clone(),
            rewards: episode.rewards.clone(),
            seed: args.seed,
            steps: episode.steps,
            terminated: episode.terminated,
            timing: timing.to_string(),
            total_reward: episode.total_reward,
        };
        say!("{}", serde_json::to_string(&out).expect("a report serializes"));
    } else {
        let start = match (&args.init, args.seed) {
            (Some(p), _) => format!("state from {}", p.display()),
            (None, Some(s)) => format!("reset seed {s}"),
            _ => unreachable!(),
        };
        let offsets = args.gamma.as_deref().unwrap_or("none (γ ≡ 0)");
        let protocol = if args.protocol == Protocol::Paper { ", the paper's protocol" } else { "" };
        say!("{} — {start}, offsets {offsets}, {timing} timing, ΔT = {} s{protocol}", episode.env, period.dt());
        say!(
            "  {} of {steps} steps{}, {:.3} s simulated",
            episode.steps,
            if episode.terminated { " (terminated: unhealthy)" } else { "" },
            simulated_s
        );
        say!(
            "  total reward {:.3}   mean per step {:.4}",
            episode.total_reward,
            episode.total_reward / episode.steps.max(1) as f64
        );
        if episode.divergences > 0 {
            say!("  warning: MuJoCo reported {} unstable states (it resets them)", episode.divergences);
        }
    }
}
