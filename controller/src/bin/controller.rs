//! The controller process: runs the victim policy on whatever observation it is given and
//! sends the action to the plant. It never sees the true state, only the adversary's z*.
//!
//! `--engine evaluator` (default) runs the bundle with the same f64 evaluator the offline
//! search used, so an open-loop ideal replay reproduces the offline reward bit for bit;
//! `--engine tract` runs the same ONNX bytes in tract (f32), as a deployed controller would.

use std::path::PathBuf;
use std::time::{Duration, Instant};

use anyhow::bail;
use clap::Parser;
use controller::BundlePolicy;
use controller::bundle::{Bundle, Role as BundleRole, TractPolicy};
use schedules::ipc::{Action, Bus, MAX_ACT, Observation, Role, TuningRequest, monotonic_ns, pack, tune_current_thread};

#[derive(Debug, Parser)]
#[command(
    name = "controller",
    about = "Zero-One testbed: the policy controller process (started by `zo replay`, or by hand)"
)]
struct Args {
    #[arg(long)]
    session: String,
    /// The victim policy bundle.
    #[arg(long, value_name = "BUNDLE.onnx")]
    policy: PathBuf,
    /// evaluator (f64, the offline search's arithmetic) or tract (f32 ONNX runtime).
    #[arg(long, default_value = "evaluator", value_parser = ["evaluator", "tract"])]
    engine: String,
    /// Give up when no observation arrives for this long.
    #[arg(long, default_value_t = 5.0)]
    timeout_s: f64,
}

fn main() -> std::process::ExitCode {
    match run(Args::parse()) {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("controller: error: {e:#}");
            std::process::ExitCode::from(1)
        }
    }
}

enum Engine {
    Evaluator(Box<BundlePolicy>),
    Tract(Box<TractPolicy>, Vec<f64>, Vec<f64>),
}

fn run(args: Args) -> anyhow::Result<()> {
    let bundle = Bundle::read(&args.policy)?;
    if bundle.meta.role != BundleRole::Victim {
        bail!("{}: not a victim bundle", args.policy.display());
    }
    let m = bundle.meta.action_low.len();
    if m > MAX_ACT {
        bail!("actions are {m} wide, messages carry {MAX_ACT}");
    }
    let mut engine = match args.engine.as_str() {
        "tract" => Engine::Tract(
            Box::new(TractPolicy::new(&bundle)?),
            bundle.meta.action_low.clone(),
            bundle.meta.action_high.clone(),
        ),
        _ => Engine::Evaluator(Box::new(BundlePolicy::new(&bundle))),
    };
    let _tuning = tune_current_thread(&TuningRequest::default());
    let bus = Bus::join(&args.session, Role::Controller)?;
    let wake = bus.wakeup(Role::Controller)?;
    let to_plant = bus.outbox::<Action>("action", Role::Plant)?;
    let observations = bus.inbox::<Observation>("observation")?;
    let timeout = Duration::from_secs_f64(args.timeout_s);
    let mut action = vec![0.0; m];
    let mut since = Instant::now();
    loop {
        wake.drain()?;
        let Some(o) = observations.try_recv()? else {
            if since.elapsed() > timeout {
                bail!("no observation from the adversary for {:.1} s: it has stopped or died", args.timeout_s);
            }
            wake.wait(Duration::from_millis(50))?;
            continue;
        };
        since = Instant::now();
        if o.stop != 0 {
            return Ok(());
        }
        let z = &o.z[..o.z_len as usize];
        match &mut engine {
            Engine::Evaluator(p) => p.act_on_z(z, &mut action),
            Engine::Tract(t, lo, hi) => {
                let mean = t.run(z)?;
                for (((a, v), l), h) in action.iter_mut().zip(mean).zip(lo.iter()).zip(hi.iter()) {
                    *a = v.clamp(*l, *h);
                }
            }
        }
        to_plant.send(Action {
            seq: o.seq,
            act_len: m as u32,
            action: pack(&action),
            release_ns: o.release_ns,
            sent_ns: monotonic_ns(),
        })?;
    }
}
