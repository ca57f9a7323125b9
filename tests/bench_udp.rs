//! `rollplant bench` over udp_multicast (python-can's wire format through the kernel's UDP
//! stack), in its own network namespace (see common/netns.rs): the run completes, every frame
//! decodes, every steering round trip is accounted for; the latency is printed, not asserted
//! (timing is the machine's).

mod common;

use common::netns;
use rollplant::commands::bench::{BenchArgs, run_bench};
use std::sync::Arc;
use std::sync::atomic::AtomicBool;

#[test]
fn bench_over_udp_multicast() {
    if !netns::enter("bench_over_udp_multicast") {
        return;
    }
    let args = common::args_of::<BenchArgs>([
        "bench",
        "--interface",
        "udp_multicast",
        "--channel",
        "239.74.163.2",
        "--duration",
        "3",
    ]);
    let r = run_bench(&args, Arc::new(AtomicBool::new(false)), |s| {
        eprintln!("{s}")
    })
    .unwrap();
    println!("{}", r.text());
    assert!(r.ecu.complete);
    assert_eq!(r.ecu.bad_frames, 0);
    let n = &r.ecu.latency_counts;
    assert_eq!(
        n.echoed + n.overtaken + n.unanswered + n.pending,
        r.ecu.frames_sent[0].1
    );
    // In the test's user namespace the loops run without SCHED_FIFO: every rejection, lost
    // ROLL_STATE and unanswered command must be explained by a stall the loops measured.
    common::explain::assert_bench_consequences_explained(&r);
    let l = &r.ecu.latency_us;
    println!(
        "round trip over udp_multicast: p50 {:.1} us, p99 {:.1} us, max {:.1} us (target p99 <= 1200 us)",
        l.p50, l.p99, l.max
    );
}
