//! The loop path does not allocate: a counting global allocator watches the loop thread while the
//! runner, the statistics and the log hand-off work through thousands of ticks.

mod common;

use std::sync::Arc;
use std::sync::atomic::AtomicBool;
use std::time::Duration;

use common::alloc_count::allocations;
use rollplant::rt::{
    CpuPin, Flow, LogSink, LoopConfig, ManualClock, MonotonicClock, RtOptions, TickInfo,
    lockstep_runner, spawn_logger, spawn_loop,
};

#[global_allocator]
static GLOBAL: common::alloc_count::Counting = common::alloc_count::Counting;

/// A handler that notes the loop thread's allocation count at its first and last tick, and varies
/// lateness so that overruns, skips and clamped histogram values are all exercised.
fn watching_handler(
    last: u64,
    clock: Option<ManualClock>,
) -> impl FnMut(&TickInfo, &mut LogSink<TickInfo>) -> Flow + Send {
    let mut first_count = 0;
    move |t: &TickInfo, log: &mut LogSink<TickInfo>| {
        if t.index == 0 {
            first_count = allocations();
        }
        if let Some(clock) = &clock {
            clock.delay_next_wake((t.index % 7) * 400_000 + (t.index % 500) * 40_000_000);
        }
        log.send(*t);
        if t.index + 1 >= last {
            assert_eq!(
                allocations(),
                first_count,
                "the loop thread allocated during ticks"
            );
            return Flow::Stop;
        }
        Flow::Continue
    }
}

#[test]
fn lockstep_ticks_do_not_allocate() {
    let (mut sink, logger) = spawn_logger(64, Duration::from_millis(1), |_: TickInfo| {}).unwrap();
    let config = LoopConfig::default();
    let mut runner = lockstep_runner(&config).unwrap();
    let mut handler = watching_handler(5_000, Some(runner.clock().clone()));
    runner.run(&mut handler, &mut sink, &AtomicBool::new(false));
    assert_eq!(runner.stats().ticks, 5_000);
    assert!(
        runner.stats().overruns > 0 && sink.dropped() > 0,
        "the odd paths ran"
    );
    drop(sink);
    logger.join().unwrap();
}

#[test]
fn real_clock_ticks_do_not_allocate() {
    let (sink, logger) = spawn_logger(4_096, Duration::from_millis(10), |_: TickInfo| {}).unwrap();
    let options = RtOptions {
        fifo_priority: None,
        cpu: CpuPin::None,
        ..RtOptions::default()
    };
    let (_, handle) = spawn_loop(
        options,
        MonotonicClock::with_spin_margin(20_000),
        LoopConfig::default(),
        watching_handler(200, None),
        sink,
        Arc::new(AtomicBool::new(false)),
    )
    .unwrap();
    let outcome = handle.join().unwrap().unwrap();
    assert_eq!(outcome.stats.ticks, 200);
    logger.join().unwrap();
}
