//! `zo timing`: how precisely this machine realizes scheduled instants.

use std::time::Duration;

use adversary::pacing::{TuningRequest, timing_study};
use serde_json::json;

use crate::cli::TimingArgs;
use crate::failure::{Classify, CmdResult, bad_input};
use crate::optimize::check_writable;
use crate::output::say;

pub fn run(args: TimingArgs) -> CmdResult {
    if !(args.period_us.is_finite() && args.period_us >= 10.0) {
        return bad_input(format!("--period-us {}: must be at least 10", args.period_us));
    }
    if args.periods == 0 {
        return bad_input("--periods 0: nothing to measure");
    }
    if !(args.spin_us.is_finite() && args.spin_us >= 0.0 && args.spin_us < args.period_us) {
        return bad_input(format!("--spin-us {}: must be in [0, --period-us)", args.spin_us));
    }
    if let Some(plot) = &args.plot {
        let ext = plot.extension().and_then(|e| e.to_str()).map(str::to_ascii_lowercase);
        if !matches!(ext.as_deref(), Some("svg" | "png")) {
            return bad_input(format!("--plot {}: the extension picks the format, .svg or .png", plot.display()));
        }
        check_writable("--plot", plot)?;
    }
    let request = TuningRequest {
        spin: Duration::from_secs_f64(args.spin_us * 1e-6),
        timer_slack_ns: Some(1),
        cpu: args.cpu,
        fifo_priority: (!args.no_fifo).then_some(50),
    };
    let bar = crate::progress::Progress::new(args.periods, "[{bar:24}] {pos}/{len} periods", !args.json);
    let study = timing_study(Duration::from_secs_f64(args.period_us * 1e-6), args.periods, &request, |k| {
        if k % 10_000 == 0 {
            bar.set(k, String::new());
        }
    });
    bar.finish();
    if let Some(plot) = &args.plot {
        let l = &study.lateness_us;
        let chart = crate::chart::Chart::Histogram {
            title: format!("Wake lateness, {} periods of {} µs", study.periods, study.period_us),
            x_label: "lateness after the deadline (µs)".into(),
            buckets: study.buckets.clone(),
            markers: vec![("p50".into(), l.p50), ("p99".into(), l.p99), ("p99.9".into(), l.p999)],
        };
        chart.write_file(plot).runtime(format!("cannot write {}", plot.display()))?;
    }
    if args.json {
        say!("{}", json!({ "timing": study, "plot": args.plot }));
    } else {
        let l = &study.lateness_us;
        say!("{} periods of {} µs in {:.1} s", study.periods, study.period_us, study.wall_s);
        say!(
            "  lateness µs: p50 {:.2}, p99 {:.2}, p99.9 {:.2}, max {:.1}; misses {}",
            l.p50,
            l.p99,
            l.p999,
            l.max,
            study.misses
        );
        let t = &study.tuning;
        say!(
            "  tuning: spin {} µs, timer slack {}, cpu {}, SCHED_FIFO {}",
            t.spin_us,
            t.timer_slack_ns.map_or("default".into(), |n| format!("{n} ns")),
            t.cpu.map_or("any".into(), |c| c.to_string()),
            t.fifo_priority.map_or("no".into(), |p| format!("priority {p}"))
        );
        for r in &t.refused {
            say!("  refused: {r}");
        }
    }
    Ok(())
}
