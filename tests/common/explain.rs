//! What a stall measured in a run explains, for the real-time tests: they assert that every
//! rejection, lost frame and unanswered command of a run is one of its own loops' stalls
//! explains, not that no stall happened (the machines are shared, and CI keeps a core busy).

use rollplant::commands::bench::BenchReport;
use rollplant::rt::Stalls;

/// The loop's stalls of a `rollplant run --json` summary (or any JSON with `LoopTiming`'s
/// `stalls`), read with rollplant's own type.
pub fn stalls_of(summary: &serde_json::Value) -> Stalls {
    serde_json::from_value(summary["stalls"].clone())
        .unwrap_or_else(|e| panic!("no loop stalls in the summary ({e}): {summary}"))
}

/// The send gaps of `message` among an ECU's `send_gaps` (none if it sent no such message).
pub fn send_gaps_of(send_gaps: &[(String, Stalls)], message: &str) -> Stalls {
    send_gaps
        .iter()
        .find(|(m, _)| m == message)
        .map(|(_, g)| g.clone())
        .unwrap_or_default()
}

/// CounterJumps the senders' stalls explain: a gap of more than 15 periods of a 4-bit counter
/// is one by design (the counter may have wrapped), less 1 ms for where in its tick a send
/// falls: STEER_CMD goes out every 1 ms (stalls over 14 ms), ABAR_CMD every 5 ms (over 74 ms).
pub fn counter_jumps_explained(steer_sender: &Stalls, abar_sender: &Stalls) -> u64 {
    steer_sender.longer_than(0.014) + abar_sender.longer_than(0.074)
}

/// Every frame the plant rejected is one that a pause of the ECU's sends, measured in the same
/// run, explains, and nothing else is rejected. A gap of more than 15 periods of a message with
/// a continuous 4-bit counter is a CounterJump by design (the counter may have wrapped):
/// STEER_CMD goes out every tick, ABAR_CMD every 5 ms, so a gap of its sends longer than 14 ms
/// may cost STEER_CMD one, one longer than 74 ms ABAR_CMD one (1 ms for where in its tick a send
/// falls). Every timeout is such a pause too, of the message's timeout. No Flood (a stalled ECU skips its missed releases, it never bursts), no bad checksum, no
/// frozen counter, nothing out of range: those would be the bench's bugs.
///
/// And the ROLL_STATE frames the ECU lost, and the steering commands left unanswered: the
/// ECU's receive queue (1024 frames on the virtual bus, a 1 MiB socket buffer on udp_multicast)
/// holds 256 ms of the plant's at most 4 frames per tick, and the round-trip meter waits for 64
/// commands: only an ECU stall of 256 ms may lose a ROLL_STATE, only a plant stall of 60 ms (or
/// a lost ROLL_STATE) leave a command unanswered.
pub fn assert_bench_consequences_explained(report: &BenchReport) {
    let rejected = |kind: &str| {
        report
            .plant
            .rejected
            .iter()
            .filter(|(k, _)| kind.is_empty() || *k == kind)
            .map(|(_, n)| n)
            .sum::<u64>()
    };
    let stalls = &report.ecu.ecu_loop.stalls;
    let sent = |message: &str| send_gaps_of(&report.ecu.send_gaps, message);
    let (steer, abar) = (sent("STEER_CMD"), sent("ABAR_CMD"));
    let explained = counter_jumps_explained(&steer, &abar);
    let jumps = rejected("counter jump");
    println!(
        "plant rejections {:?}, timeouts {:?}; ECU send gaps over 2 periods: STEER_CMD {} \
         (longest {:.1} ms), ABAR_CMD {} (longest {:.1} ms), {} explain a CounterJump",
        report.plant.rejected,
        report.plant.timeouts,
        steer.count,
        steer.longest_ms(),
        abar.count,
        abar.longest_ms(),
        explained
    );
    assert!(
        jumps <= explained,
        "{jumps} CounterJumps, but the ECU's sends paused long enough for only {explained}: \
         STEER_CMD {:?}, ABAR_CMD {:?}",
        steer.longest,
        abar.longest
    );
    assert_eq!(
        rejected(""),
        jumps,
        "rejections no ECU stall explains: {:?}",
        report.plant.rejected
    );
    // A timeout (none before a command's first frame) only after the ECU paused that message
    // for its timeout (STEER_CMD 50 ms, ABAR_CMD 250 ms; 1 ms less for where in its tick the
    // send fell).
    for (message, n) in &report.plant.timeouts {
        let explained = match message.as_str() {
            "STEER_CMD" => steer.longer_than(0.049),
            "ABAR_CMD" => abar.longer_than(0.249),
            _ => 0,
        };
        assert!(
            *n <= explained,
            "{n} timeouts of {message}, but its sends paused for its timeout {explained} times"
        );
    }
    let plant_stalls = &report.plant.timing.stalls;
    if stalls.longest_ms() < 256.0 {
        assert_eq!(
            report.ecu.lost_roll_frames, 0,
            "ROLL_STATE lost, yet the ECU loop never stalled for 256 ms"
        );
        if plant_stalls.longest_ms() < 60.0 {
            assert_eq!(
                report.ecu.latency_counts.unanswered, 0,
                "commands unanswered, yet the plant's loop never stalled for 60 ms: {:?}",
                report.ecu.latency_counts
            );
        }
    }
}
