//! The plant process: owns MuJoCo and simulated time. It integrates lazily: when the
//! adversary asks for the state at instant i, it integrates the held action up to t_i and
//! answers with the observation there and the reward of step i − 1.
//!
//! `ideal` actuation applies action i at t_i (the paper's zero-latency assumption, and
//! the offline search's); `faithful` applies it at its measured arrival, holding action
//! i − 1 until then, so the machine's real latency acts on the plant.

use std::path::PathBuf;
use std::time::{Duration, Instant};

use anyhow::bail;
use clap::Parser;
use plant_sim::{AnyPlant, EnvId, InitialState, Plant};
use schedules::ipc::{
    Action, Bus, MAX_BODIES, MAX_OBS, PlantPoses, PlantState, Role, StateRequest, TuningRequest, monotonic_ns, pack,
    recv_within, tune_current_thread,
};
use schedules::schedule::Schedule;
use schedules::timing::Integration;

#[derive(Debug, Parser)]
#[command(
    name = "plant_sim",
    about = "Zero-One testbed: the MuJoCo plant process (started by `zo replay`, or by hand)"
)]
struct Args {
    /// Session name shared by the three processes.
    #[arg(long)]
    session: String,
    /// The schedule: the env, the initial state and the integration mode come from it.
    #[arg(long, value_name = "SCHEDULE.json")]
    schedule: PathBuf,
    /// ideal (apply action i at t_i) or faithful (at its measured arrival).
    #[arg(long, default_value = "ideal", value_parser = ["ideal", "faithful"])]
    actuation: String,
    /// Wall-time scale: sim t ↔ wall T0 + t/speed; 0 = lockstep as fast as possible.
    #[arg(long, default_value_t = 1.0)]
    speed: f64,
    /// Give up when no request arrives for this long (the adversary died).
    #[arg(long, default_value_t = 5.0)]
    timeout_s: f64,
}

fn main() -> std::process::ExitCode {
    match run(Args::parse()) {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("plant_sim: error: {e:#}");
            std::process::ExitCode::from(1)
        }
    }
}

/// The action in force and when it arrived.
#[derive(Clone, Copy)]
struct Held {
    action: [f64; 8],
    arrival_ns: u64,
}

fn run(args: Args) -> anyhow::Result<()> {
    let schedule = Schedule::read(&args.schedule)?;
    let env: EnvId = schedule.header.env.parse()?;
    let mode: Integration = schedule.header.integration.parse().map_err(anyhow::Error::msg)?;
    let mut plant = AnyPlant::new(env)?;
    let init = InitialState {
        qpos: schedule.header.initial_state.qpos.clone(),
        qvel: schedule.header.initial_state.qvel.clone(),
    };
    plant.reset_to(&init)?;
    let (n, m) = (plant.obs_dim(), plant.act_dim());
    if n > MAX_OBS {
        bail!("{env} observations are {n} wide, messages carry {MAX_OBS}");
    }
    let faithful = args.actuation == "faithful" && args.speed > 0.0;
    let period = plant.period();

    let _tuning = tune_current_thread(&TuningRequest::default());
    let bus = Bus::join(&args.session, Role::Plant)?;
    let wake = bus.wakeup(Role::Plant)?;
    let to_adversary = bus.outbox::<PlantState>("plant_state", Role::Adversary)?;
    let to_recorder = bus.outbox::<PlantPoses>("poses", Role::Recorder)?;
    let bodies = plant.body_names().len().min(MAX_BODIES);
    let actions = bus.inbox::<Action>("action")?;
    let requests = bus.inbox::<StateRequest>("state_request")?;
    let timeout = Duration::from_secs_f64(args.timeout_s);

    let mut obs = vec![0.0; n];
    let mut latest: Option<(Action, u64)> = None;
    let mut held: Option<Held> = None;
    let mut prev_gamma = 0.0;
    let mut last_state: Option<PlantState> = None;
    loop {
        // Requests come one at a time; actions may arrive before or after theirs.
        let since = Instant::now();
        let request = loop {
            wake.drain()?;
            while let Some(a) = actions.try_recv()? {
                latest = Some((a, monotonic_ns()));
            }
            if let Some(r) = requests.try_recv()? {
                break r;
            }
            if since.elapsed() > timeout {
                bail!("no request from the adversary for {:.1} s: it has stopped or died", args.timeout_s);
            }
            wake.wait(Duration::from_millis(50))?;
        };
        if request.stop != 0 {
            return Ok(());
        }
        if let Some(last) = last_state.filter(|s| s.seq == request.seq) {
            // The adversary asked again (its first request may race the connection).
            to_adversary.send(last)?;
            continue;
        }
        let i = request.seq;
        let (mut reward, mut terminated, mut missed) = (0.0, false, false);
        let (mut hop_ns, mut actuation_error_ns) = (u64::MAX, u64::MAX);
        if i > 0 {
            // Ideal actuation applies action i − 1 at t_{i−1} whenever it arrives (sim time is
            // the plant's own), so it waits for it; one that came after this request is late
            // (a deadline miss) but still exact. Faithful uses whatever has arrived.
            let on_time = latest.is_some_and(|(a, _)| a.seq == i - 1);
            while !faithful && latest.is_none_or(|(a, _)| a.seq != i - 1) {
                match recv_within(&actions, &wake, timeout)? {
                    Some(a) => latest = Some((a, monotonic_ns())),
                    None => bail!("no action from the controller for {:.1} s: it has stopped or died", args.timeout_s),
                }
            }
            let fresh_msg = latest.filter(|(a, _)| a.seq == i - 1);
            let fresh = fresh_msg.map(|(a, t)| Held { action: a.action, arrival_ns: t });
            missed = fresh.is_none() || (!on_time && args.speed > 0.0);
            if let Some((a, arrival)) = fresh_msg {
                hop_ns = arrival.saturating_sub(a.release_ns);
                let planned = period.actuation_instant((i - 1) as usize, prev_gamma);
                let planned_ns = request.t0_ns + if args.speed > 0.0 { (planned / args.speed * 1e9) as u64 } else { 0 };
                actuation_error_ns = if args.speed > 0.0 { arrival.saturating_sub(planned_ns) } else { hop_ns };
            }
            let previous = held;
            let current = fresh.or(previous).unwrap_or(Held { action: [0.0; 8], arrival_ns: 0 });
            let d = period.hold_duration(prev_gamma, request.gamma);
            let out = match (faithful, previous, fresh) {
                (true, Some(prev), Some(now)) => {
                    // Action i − 1 takes effect at its arrival: hold action i − 2 until then.
                    let planned = period.actuation_instant((i - 1) as usize, prev_gamma);
                    let arrival = (now.arrival_ns.saturating_sub(request.t0_ns)) as f64 * 1e-9 * args.speed;
                    let d1 = (arrival - planned).clamp(0.0, d);
                    let a = plant.step(&prev.action[..m], d1, mode);
                    let b = plant.step(&now.action[..m], d - d1, mode);
                    let r = if d > 0.0 { (a.reward * d1 + b.reward * (d - d1)) / d } else { b.reward };
                    plant_sim::StepOutcome { reward: r, terminated: a.terminated || b.terminated }
                }
                _ => plant.step(&current.action[..m], d, mode),
            };
            reward = out.reward;
            terminated = out.terminated;
            held = Some(current);
        }
        plant.observe(&mut obs);
        let state = PlantState {
            seq: i,
            t_sim: plant.time(),
            reward,
            terminated: terminated as u8,
            missed: missed as u8,
            obs_len: n as u32,
            obs: pack(&obs),
            sent_ns: monotonic_ns(),
            hop_ns,
            actuation_error_ns,
        };
        to_adversary.send(state)?;
        last_state = Some(state);
        let (pos, quat) = plant.body_poses();
        to_recorder.send(PlantPoses {
            seq: i,
            t_sim: plant.time(),
            bodies: bodies as u32,
            pos: pack(&pos[..3 * bodies]),
            quat: pack(&quat[..4 * bodies]),
        })?;
        prev_gamma = request.gamma;
    }
}
