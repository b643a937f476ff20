//! What an empty poll of an iceoryx2 subscriber costs here (`cargo run --release -p schedules
//! --example poll_cost --features ipc`): the polling wait's floor.
use schedules::ipc::{Actions, Bus, Participant, monotonic_ns};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let session = format!("pollcost-{}", std::process::id());
    let bus = Bus::join(&session, Participant::Controller)?;
    let _out = bus.outbox::<Actions>(Participant::Plant)?;
    let inbox = bus.inbox::<Actions>()?;
    for _ in 0..3 {
        let n = 100_000;
        let t = monotonic_ns();
        for _ in 0..n {
            assert!(inbox.try_recv()?.is_none());
        }
        let per = (monotonic_ns() - t) as f64 / n as f64;
        let t = monotonic_ns();
        for _ in 0..n {
            // SAFETY: no preconditions.
            unsafe { libc::sched_yield() };
        }
        let y = (monotonic_ns() - t) as f64 / n as f64;
        println!("empty try_recv: {per:.0} ns; sched_yield alone: {y:.0} ns");
    }
    Ok(())
}
