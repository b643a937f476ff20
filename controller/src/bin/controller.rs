//! The controller process: runs the victim policy on whatever observation it is given and
//! sends the action to the plant. It never sees the true state, only the adversary's z*.
//!
//! `--engine evaluator` (default) runs the bundle with the same f64 evaluator the offline
//! search used, so an open-loop ideal replay reproduces the offline reward bit for bit;
//! `--engine tract` runs the same ONNX bytes in tract (f32), as a deployed controller would.
//! Each observation says when the next one is due, so with `--wait poll` the controller
//! sleeps until just before then and polls (see `schedules::ipc::WaitStrategy`).

use std::path::PathBuf;

use clap::Parser;
use controller::BundlePolicy;
use controller::bundle::{Bundle, Role as BundleRole, TractPolicy};
use schedules::contract::{ControllerLink, LinkConfig};
use schedules::ipc::{EngineKind, MAX_ACT, TuningRequest, tune_current_thread};
use schedules::process::Failure;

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
    #[arg(long, default_value_t = EngineKind::Evaluator)]
    engine: EngineKind,
    #[command(flatten)]
    real_time: schedules::process::LoopArgs,
    /// Give up when no observation arrives for this long.
    #[arg(long, default_value_t = 5.0)]
    timeout_s: f64,
    /// The name its hello gives the plant (for the run's messages).
    #[arg(long, default_value = "controller")]
    name: String,
}

fn main() -> std::process::ExitCode {
    let result = schedules::process::die_with_parent().and_then(|()| run(Args::parse()));
    let result = result.inspect_err(|failure| eprintln!("controller: error: {failure}"));
    result.map_or_else(|failure| failure.exit_code(), |()| std::process::ExitCode::SUCCESS)
}

enum Engine {
    Evaluator(Box<BundlePolicy>),
    Tract(Box<TractPolicy>, Vec<f64>, Vec<f64>),
}

fn run(args: Args) -> Result<(), Failure> {
    let bad = |e: anyhow::Error| Failure::BadInput(e);
    let bundle = Bundle::read(&args.policy).map_err(|e| bad(e.into()))?;
    if bundle.meta.role != BundleRole::Victim {
        return Err(bad(anyhow::anyhow!("{}: not a victim bundle", args.policy.display())));
    }
    let m = bundle.meta.action_low.len();
    if m > MAX_ACT {
        return Err(bad(anyhow::anyhow!("actions are {m} wide, messages carry {MAX_ACT}")));
    }
    let wait = args.real_time.wait_strategy();
    let mut engine = match args.engine {
        EngineKind::Tract => Engine::Tract(
            Box::new(TractPolicy::new(&bundle)?),
            bundle.meta.action_low.clone(),
            bundle.meta.action_high.clone(),
        ),
        EngineKind::Evaluator => Engine::Evaluator(Box::new(BundlePolicy::new(&bundle))),
    };
    let _tuning = tune_current_thread(&TuningRequest { cpu: args.real_time.cpu, ..TuningRequest::default() });
    let mut link = ControllerLink::connect(LinkConfig {
        session: args.session.clone(),
        name: args.name.clone(),
        obs_width: bundle.network.input_width(),
        act_width: m,
        wait,
        timeout: std::time::Duration::from_secs_f64(args.timeout_s),
    })
    .map_err(anyhow::Error::from)?;
    let mut action = vec![0.0; m];
    // Read in place: of its 6 KB, the controller reads the z prefix.
    while let Some(delivered) = link.next_or_silence().map_err(anyhow::Error::from)? {
        let z = delivered.observation.perturbed().map_err(|e| Failure::BadInput(e.into()))?;
        match &mut engine {
            Engine::Evaluator(p) => p.act_on_z(z, &mut action),
            Engine::Tract(t, lo, hi) => {
                let mean = t.run(z)?;
                for (((a, v), l), h) in action.iter_mut().zip(mean).zip(lo.iter()).zip(hi.iter()) {
                    *a = v.clamp(*l, *h);
                }
            }
        }
        drop(delivered);
        link.send(&action).map_err(anyhow::Error::from)?;
    }
    Ok(())
}
