//! `zo bench realtime`: the real-time loop against the machine's floor for its design, at
//! each rate, in one invocation. Per rate, interleaved in the same minute: the floor ring
//! over plain shared memory, the floor ring over iceoryx2 with the loop's message types
//! (`schedules::floor`, three `zo bench floor-member` processes), then the loop itself
//! (`zo live`'s clean run through the library, `live::clean_loop`: the three real
//! processes, faithful actuation). It prints each figure and
//! the ratios loop ÷ floor; the goal is ≤ 1.5 at p50 and ≤ 2 at p99 for hops, and for the
//! loop's actuation error against the floor's chain of three hops. Figures, never pass/fail.

use std::process::{Command, Stdio};

use adversary::pacing::Percentiles;
use schedules::floor::{MemberSamples, Ring, Transport};
use schedules::summary::RunSummary;

use crate::cli::{BenchFloorMemberArgs, BenchRealtimeArgs};
use crate::failure::{Classify, CmdResult, Failure, bad_input};
use crate::output::say;
use crate::reports::{BenchRealtimeReport, FloorFigures as Floor, FloorRatios, LoopFigures, RealtimeRow};

/// One rate: what runs the loop there (a built-in victim, at a speed that gives the rate).
#[derive(Debug, Clone, Copy)]
struct Rate {
    hz: u32,
    env: &'static str,
    speed: f64,
    instants: usize,
    quick_instants: usize,
}

/// Hopper's ΔT is 8 ms (125 Hz at speed 1, 1 kHz at speed 8), HalfCheetah's 50 ms (20 Hz).
const RATES: [Rate; 3] = [
    Rate { hz: 1000, env: "Hopper-v4", speed: 8.0, instants: 5000, quick_instants: 300 },
    Rate { hz: 125, env: "Hopper-v4", speed: 1.0, instants: 1000, quick_instants: 60 },
    Rate { hz: 20, env: "HalfCheetah-v4", speed: 1.0, instants: 1000, quick_instants: 20 },
];

/// Percentiles of a set of samples (ns in, µs out), as the loop's summaries report them.
fn percentiles_ns(samples: &[u64]) -> Option<Percentiles> {
    let mut h = adversary::pacing::latency_histogram();
    samples.iter().for_each(|&v| h.saturating_record(v.max(1)));
    (!samples.is_empty()).then(|| adversary::pacing::percentiles_us(&h))
}

pub fn realtime(args: BenchRealtimeArgs) -> CmdResult {
    let rates: Vec<Rate> = match &args.rates {
        None => RATES.to_vec(),
        Some(list) => list
            .iter()
            .map(|&hz| {
                RATES.iter().copied().find(|r| r.hz == hz).ok_or_else(|| {
                    Failure::bad(format!(
                        "--rates {hz}: the bench runs 1000, 125 or 20 (Hz: Hopper at speed 8 and 1, HalfCheetah at 1)"
                    ))
                })
            })
            .collect::<CmdResult<_>>()?,
    };
    if args.instants == Some(0) {
        return bad_input("--instants 0: each run needs at least one instant");
    }
    let zo = std::env::current_exe().runtime("cannot find the zo executable to run the processes")?;
    let mut rows = vec![];
    for rate in rates {
        let instants = args.instants.unwrap_or(if args.quick { rate.quick_instants } else { rate.instants });
        let period_ns = (1e9 / rate.hz as f64) as u64;
        if !args.json {
            eprintln!(
                "{} Hz: floor rings (shm, iceoryx2), then the loop ({}, speed {}), {instants} instants each…",
                rate.hz, rate.env, rate.speed
            );
        }
        let shm = floor(&zo, Transport::SharedMemory, period_ns, instants)?;
        let iox = floor(&zo, Transport::Iceoryx2, period_ns, instants)?;
        // The loop through the library, as `zo live` runs it (its summary typed).
        let looped = crate::live::clean_loop(rate.env, instants, rate.speed)?;
        rows.push(row(&rate, instants, &shm, &iox, &looped));
    }
    if args.json {
        say!("{}", crate::reports::sorted(&BenchRealtimeReport { realtime: rows }));
    } else {
        say!("{}", table(&rows));
    }
    Ok(())
}

/// One rate's figures and ratios.
fn row(rate: &Rate, instants: usize, shm: &Floor, iox: &Floor, looped: &RunSummary) -> RealtimeRow {
    let pct = |p: &Option<Percentiles>| p.as_ref().map_or((f64::NAN, f64::NAN), |p| (p.p50, p.p99));
    let (hop50, hop99) = pct(&looped.hop_latency_us);
    let (act50, act99) = pct(&looped.actuation_error_us);
    // A ratio with no loop sample behind it is absent (NaN has no JSON).
    let finite = |x: f64| x.is_finite().then_some(x);
    let ratios = |f: &Floor| FloorRatios {
        hop: [finite(hop50 / f.hop_us.p50), finite(hop99 / f.hop_us.p99)],
        actuation_vs_chain: [finite(act50 / f.chain_us.p50), finite(act99 / f.chain_us.p99)],
    };
    RealtimeRow {
        rate_hz: rate.hz,
        env: rate.env.into(),
        speed: rate.speed,
        instants,
        looped: LoopFigures {
            hop_us: looped.hop_latency_us,
            actuation_error_us: looped.actuation_error_us,
            hops_us: looped.hops_us,
            deadline_misses: looped.deadline_misses,
            steps: looped.steps,
            busy_fraction: looped.busy_fraction,
        },
        floor_shm: shm.clone(),
        floor_iceoryx2: iox.clone(),
        loop_over_shm: ratios(shm),
        loop_over_iceoryx2: ratios(iox),
    }
}

fn table(rows: &[RealtimeRow]) -> String {
    let one = |x: Option<f64>, digits: usize| x.map_or("–".into(), |x| format!("{x:.digits$}"));
    let pair = |p: &Option<Percentiles>| format!("{} / {}", one(p.map(|p| p.p50), 1), one(p.map(|p| p.p99), 1));
    let ratio = |r: &[Option<f64>; 2]| format!("{} / {}", one(r[0], 2), one(r[1], 2));
    let mut out = String::from(
        "| rate | loop hop p50 / p99 µs | floor hop iceoryx2 / shm p50 | hop ÷ iceoryx2 floor (p50 / p99) | hop ÷ shm floor | loop actuation error p50 / p99 µs | floor chain iceoryx2 / shm p50 | actuation ÷ iceoryx2 chain | actuation ÷ shm chain | misses |\n|---|---|---|---|---|---|---|---|---|---|\n",
    );
    for r in rows {
        out.push_str(&format!(
            "| {} Hz ({}, speed {}) | {} | {:.1} / {:.1} | {} | {} | {} | {:.1} / {:.1} | {} | {} | {} |\n",
            r.rate_hz,
            r.env,
            serde_json::Value::from(r.speed),
            pair(&r.looped.hop_us),
            r.floor_iceoryx2.hop_us.p50,
            r.floor_shm.hop_us.p50,
            ratio(&r.loop_over_iceoryx2.hop),
            ratio(&r.loop_over_shm.hop),
            pair(&r.looped.actuation_error_us),
            r.floor_iceoryx2.chain_us.p50,
            r.floor_shm.chain_us.p50,
            ratio(&r.loop_over_iceoryx2.actuation_vs_chain),
            ratio(&r.loop_over_shm.actuation_vs_chain),
            r.looped.deadline_misses,
        ));
    }
    out.push_str("\nGoal: loop ÷ floor ≤ 1.5 at p50 and ≤ 2 at p99 (hops; actuation error against the floor's chain of three hops).");
    out
}

/// The floor ring at `period_ns` for `instants`, its three members as processes.
fn floor(zo: &std::path::Path, transport: Transport, period_ns: u64, instants: usize) -> CmdResult<Floor> {
    let session = format!("bench{}{}", std::process::id(), schedules::ipc::monotonic_ns() % 1_000_000);
    if transport == Transport::SharedMemory {
        schedules::floor::create_shm(&session).runtime("cannot create the floor ring's shared memory")?;
    }
    let result = run_ring(zo, transport, &session, period_ns, instants);
    let _ = std::fs::remove_file(schedules::floor::shm_path(&session));
    result
}

fn run_ring(
    zo: &std::path::Path,
    transport: Transport,
    session: &str,
    period_ns: u64,
    instants: usize,
) -> CmdResult<Floor> {
    // Far enough ahead for three processes to start and connect.
    let t0_ns = schedules::ipc::monotonic_ns() + 500_000_000;
    let children: Vec<_> = (0..3)
        .map(|m| {
            Command::new(zo)
                .args(["bench", "floor-member", "--transport", transport.as_str(), "--session", session])
                .args(["--period-ns", &period_ns.to_string(), "--instants", &instants.to_string()])
                .args(["--t0-ns", &t0_ns.to_string(), "--member", &m.to_string()])
                .stdout(Stdio::piped())
                .stderr(Stdio::piped())
                .spawn()
        })
        .collect::<Result<_, _>>()
        .runtime("cannot start the floor ring's processes")?;
    let outputs: Vec<_> =
        children.into_iter().map(|c| c.wait_with_output()).collect::<Result<_, _>>().runtime("floor ring")?;
    let mut hops = vec![];
    let mut chains = vec![];
    for (m, out) in outputs.iter().enumerate() {
        if !out.status.success() {
            return Err(Failure::Runtime(anyhow::anyhow!(
                "floor ring member {m} ({transport}) failed: {}",
                String::from_utf8_lossy(&out.stderr).trim()
            )));
        }
        let s: MemberSamples = serde_json::from_slice(&out.stdout).runtime("floor ring member's samples")?;
        hops.extend(s.hops);
        chains.extend(s.chains);
    }
    let none = || Failure::Runtime(anyhow::anyhow!("the floor ring measured nothing"));
    Ok(Floor {
        transport: transport.as_str().into(),
        hop_us: percentiles_ns(&hops).ok_or_else(none)?,
        chain_us: percentiles_ns(&chains).ok_or_else(none)?,
    })
}

/// `zo bench floor-member`: one member of a floor ring (started by `zo bench realtime`).
pub fn floor_member(args: BenchFloorMemberArgs) -> CmdResult {
    if args.member > 2 {
        return bad_input(format!("--member {}: a ring has members 0, 1 and 2", args.member));
    }
    let ring = Ring {
        transport: args.transport,
        session: args.session,
        period_ns: args.period_ns,
        instants: args.instants,
        t0_ns: args.t0_ns,
    };
    // The loop's processes ask for the same (refused without the privilege, as theirs).
    let _ = schedules::ipc::tune_current_thread(&schedules::ipc::TuningRequest::default());
    let samples = schedules::floor::run_member(&ring, args.member).runtime("floor ring")?;
    say!("{}", serde_json::to_string(&samples).expect("samples serialize"));
    Ok(())
}
