//! The adversary process: the compromised scheduler and sensor path. It paces the loop on
//! CLOCK_MONOTONIC (instant i at T0 + t_i/speed, t_i = i·ΔT + γ_i), asks the plant for the
//! state there, adds δ_i to the victim's normalized observation, and releases the
//! controller. It ends the run and prints one JSON summary on stdout.
//!
//! open-loop replays the schedule's δ_i as recorded; closed-loop runs PGD online toward the
//! schedule's a*_i on the state actually observed; `--learned` runs Zhang et al.'s learned
//! adversary online on that state.

use std::path::PathBuf;
use std::time::{Duration, Instant};

use adversary::pacing::{Pacer, Percentiles, TuningRequest, latency_histogram, tune_current_thread};
use adversary::pgd::{Pgd, PgdScratch};
use anyhow::bail;
use clap::Parser;
use controller::bundle::Bundle;
use controller::{BundlePolicy, LearnedAdversary};
use schedules::ipc::{Bus, Observation, PlantState, Role, StateRequest, monotonic_ns, pack};
use schedules::rng::{Rng, Stream};
use schedules::schedule::Schedule;
use schedules::timing::ControlPeriod;
use serde_json::json;

#[derive(Debug, Parser)]
#[command(name = "adversary", about = "Zero-One testbed: the adversary (scheduler + sensor path) process")]
struct Args {
    #[arg(long)]
    session: String,
    #[arg(long, value_name = "SCHEDULE.json")]
    schedule: PathBuf,
    /// The victim bundle the schedule was made for (its normalizer defines z; its sha256 is checked).
    #[arg(long, value_name = "BUNDLE.onnx")]
    policy: PathBuf,
    /// open-loop (replay δ_i) or closed-loop (PGD toward a*_i online).
    #[arg(long, default_value = "open-loop", value_parser = ["open-loop", "closed-loop"])]
    mode: String,
    /// Wall-time scale; 0 = lockstep as fast as possible.
    #[arg(long, default_value_t = 1.0)]
    speed: f64,
    /// Another listener (zo replay's MCAP recorder) also reads the plant's and the
    /// controller's inputs: wait for both before starting.
    #[arg(long)]
    recorder: bool,
    /// Derive δ_i online with this learned adversary (Zhang et al.: z* = z + ε·tanh(m(z)) on
    /// the state observed) instead of replaying the schedule's δ; the schedule gives ε and γ.
    #[arg(long, value_name = "ADVERSARY.onnx")]
    learned: Option<PathBuf>,
    /// How long to wait for the other processes to appear, and for each answer.
    #[arg(long, default_value_t = 5.0)]
    timeout_s: f64,
}

fn main() -> std::process::ExitCode {
    match run(Args::parse()) {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("adversary: error: {e:#}");
            std::process::ExitCode::from(1)
        }
    }
}

fn run(args: Args) -> anyhow::Result<()> {
    let schedule = Schedule::read(&args.schedule)?;
    let bundle = Bundle::read(&args.policy)?;
    let h = &schedule.header;
    let period = ControlPeriod::new(h.timestep, h.frame_skip)?;
    schedule.check_target(&h.env, &bundle.sha256, &period)?;
    let closed_loop = args.mode == "closed-loop";
    if closed_loop && schedule.steps.target.is_empty() {
        bail!("closed-loop needs the schedule's targets a* (a Zero-One observation schedule)");
    }
    let mut learned = match &args.learned {
        Some(path) => {
            let adv = Bundle::read(path)?;
            if adv.meta.role != controller::bundle::Role::Adversary {
                bail!("{}: is not an adversary bundle", path.display());
            }
            adv.check_env(&h.env, h.obs_dim, 0)?;
            if !h.threat.perturbs_observation() {
                bail!("--learned needs a schedule with an observation budget (threat obs)");
            }
            Some(LearnedAdversary::new(&adv))
        }
        None => None,
    };
    let mut victim = BundlePolicy::new(&bundle);
    let pgd = match h.search.pgd.as_ref() {
        Some(p) => Some(Pgd {
            mode: p.mode.parse().map_err(anyhow::Error::msg)?,
            iterations: p.iterations,
            step: p.step,
            start: p.start.parse().map_err(anyhow::Error::msg)?,
        }),
        None => None,
    };
    let (low, high) = (bundle.meta.action_low.clone(), bundle.meta.action_high.clone());
    let mut scratch = PgdScratch::new(h.obs_dim, h.act_dim);
    let mut pgd_rng = Rng::new(h.seed, Stream::PgdStart);

    let bus = Bus::join(&args.session, Role::Adversary)?;
    let wake = bus.wakeup(Role::Adversary)?;
    let states = bus.inbox::<PlantState>("plant_state")?;
    let to_controller = bus.outbox::<Observation>("observation", Role::Controller)?;
    let to_plant = bus.outbox::<StateRequest>("state_request", Role::Plant)?;
    let timeout = Duration::from_secs_f64(args.timeout_s);
    let since = Instant::now();
    let readers = 1 + args.recorder as usize;
    while to_plant.readers() < readers || to_controller.readers() < readers {
        if since.elapsed() > timeout {
            bail!("the plant or the controller did not connect within {:.1} s", args.timeout_s);
        }
        std::thread::sleep(Duration::from_millis(2));
    }
    let tuning = tune_current_thread(&TuningRequest::default());
    let spin = Duration::from_micros(100);
    // T0 a few ms ahead, so instant 0 is not late by the set-up.
    let pacer = Pacer::new(Duration::from_millis(5), spin);
    let t0 = pacer.deadline_ns(1);

    let n = schedule.summary.steps;
    let (mut total, mut steps, mut terminated, mut misses) = (0.0, 0usize, false, 0u64);
    let (mut lateness, mut hop, mut actuation) = (latency_histogram(), latency_histogram(), latency_histogram());
    let mut z = vec![0.0; h.obs_dim];
    let mut delta = vec![0.0; h.obs_dim];
    let mut target = vec![0.0; h.act_dim];
    let mut zs = vec![0.0; h.obs_dim];
    let mut shadow = vec![0.0; h.act_dim];
    for i in 0..=n {
        let gamma = schedule.steps.gamma[i];
        let planned_ns = if args.speed > 0.0 {
            t0 + (period.actuation_instant(i, gamma) / args.speed * 1e9) as u64
        } else {
            monotonic_ns()
        };
        let late = pacer.wait_until(planned_ns);
        lateness.saturating_record(late.max(1));
        to_plant.send(StateRequest { seq: i as u64, gamma, t0_ns: t0, planned_ns, lateness_ns: late, stop: 0 })?;
        let mut resent = monotonic_ns();
        let state = loop {
            wake.drain()?;
            if let Some(s) = states.try_recv()? {
                break s;
            }
            // A request sent while a subscriber was still connecting can be lost: ask again
            // (the plant answers a repeated request with the state it already reported).
            if monotonic_ns() - resent > 200_000_000 {
                to_plant.send(StateRequest {
                    seq: i as u64,
                    gamma,
                    t0_ns: t0,
                    planned_ns,
                    lateness_ns: late,
                    stop: 0,
                })?;
                resent = monotonic_ns();
            }
            if monotonic_ns() - planned_ns > timeout.as_nanos() as u64 {
                bail!("no state from the plant for {:.1} s: it has stopped or died", args.timeout_s);
            }
            wake.wait(Duration::from_millis(50))?;
        };
        if state.seq != i as u64 {
            bail!("protocol error: asked for instant {i}, the plant answered {}", state.seq);
        }
        if i > 0 {
            total += state.reward;
            steps += 1;
            misses += state.missed as u64;
            if state.hop_ns != u64::MAX {
                hop.saturating_record(state.hop_ns.max(1));
                actuation.saturating_record(state.actuation_error_ns.max(1));
            }
            if state.terminated != 0 {
                terminated = true;
                break;
            }
        }
        if i == n {
            break;
        }
        let obs = &state.obs[..state.obs_len as usize];
        victim.normalize(obs, &mut z);
        match (&mut learned, closed_loop, &pgd) {
            (Some(adv), _, _) => {
                zs.copy_from_slice(&z);
                adv.perturb(h.eps, &mut zs);
                for ((d, s), zi) in delta.iter_mut().zip(&zs).zip(&z) {
                    *d = s - zi;
                }
            }
            (None, true, Some(pgd)) => {
                for (((t, a), l), hh) in target.iter_mut().zip(&schedule.steps.target[i]).zip(&low).zip(&high) {
                    *t = (hh + l) / 2.0 + (hh - l) / 2.0 * a;
                }
                pgd.perturb(
                    victim.evaluator_at_current_state(),
                    &z,
                    &target,
                    h.eps,
                    &mut pgd_rng,
                    &mut delta,
                    &mut scratch,
                );
                add(&z, &delta, &mut zs);
            }
            _ => {
                match schedule.steps.delta.get(i) {
                    Some(d) => delta.copy_from_slice(d),
                    None => delta.iter_mut().for_each(|d| *d = 0.0),
                }
                add(&z, &delta, &mut zs);
            }
        }
        // The victim copy here only tracks recurrent state for closed-loop PGD.
        victim.act_on_z(&zs, &mut shadow);
        to_controller.send(Observation {
            seq: i as u64,
            stop: 0,
            z_len: h.obs_dim as u32,
            z: pack(&zs),
            delta: pack(&delta),
            release_ns: monotonic_ns(),
        })?;
    }
    to_plant.send(StateRequest { seq: u64::MAX, gamma: 0.0, t0_ns: t0, planned_ns: 0, lateness_ns: 0, stop: 1 })?;
    let none = [0.0; schedules::ipc::MAX_OBS];
    to_controller.send(Observation { seq: u64::MAX, stop: 1, z_len: 0, z: none, delta: none, release_ns: 0 })?;
    let offline = schedule.summary.total_reward;
    let mode = if learned.is_some() { "learned" } else { args.mode.as_str() };
    let out = json!({
        "env": h.env, "mode": mode, "speed": args.speed,
        "total_reward": total, "offline_reward": offline,
        "bit_identical": total.to_bits() == offline.to_bits(),
        "steps": steps, "terminated": terminated, "deadline_misses": misses,
        "wake_lateness_us": Percentiles::of_ns(&lateness),
        "hop_latency_us": (hop.len() > 0).then(|| Percentiles::of_ns(&hop)),
        "actuation_error_us": (actuation.len() > 0).then(|| Percentiles::of_ns(&actuation)),
        "tuning": tuning,
    });
    println!("{out}");
    Ok(())
}

/// z* = z + δ, the one way every replayed δ is applied (as the offline search did).
fn add(z: &[f64], delta: &[f64], out: &mut [f64]) {
    for ((s, zi), di) in out.iter_mut().zip(z).zip(delta) {
        *s = zi + di;
    }
}
