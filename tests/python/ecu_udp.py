#!/usr/bin/env python3
"""A python-can ECU for rollplant, written only from dbc/rollplant.dbc and its comments (driven by
tests/python_ecu_udp.rs): it drives a running `rollplant run --interface udp_multicast` through a
steering rule and checks the roll angles it decodes against the offline run.

The ECU, over python-can's own `udp_multicast` bus, with cantools encoding and decoding:
1. waits for the plant's ROLL_STATE and continues the STEER_CMD counter from its SteerCounterEcho;
2. PLANT_CTRL Reset (speed, bar) every 100 ms, STEER_CMD at the rule's first angle every 1 ms,
   until PLANT_STATUS reports Idle;
3. PLANT_CTRL Run, then STEER_CMD along the rule every 1 ms (Counter +1, CRC-8/SAE-J1850 in
   byte 7), PLANT_CTRL Run every 100 ms, until the run's duration is covered; then Pause.

The run's samples are the ROLL_STATE frames from the first one whose SteerCounterEcho names the
run's first STEER_CMD (or a later one), one per plant tick (1 ms); the echo also names, for every
sample, which command the plant had applied. Two checks:

- Exact: `rollplant simulate` of the steering the plant applied (each sample's echoed command,
  at the 0.001 deg the plant decoded) must give the decoded RollAngle at every sample (the state
  after that tick's step: simulate's sample one step later) within half
  its 0.005 deg step (plus the 1e-5 deg of the CSV's rounding), and LateralAccel within half its
  0.001 m/s2 step. Python's timing does not enter here: whatever it sent, the plant's outputs must
  be the model's for those inputs.
- Against the offline run of the rule itself: the max |roll| within half a RollAngle step plus
  the spread of the steering lag (sample tick minus the rule tick of the applied command; at
  least one tick) times the largest change of the offline roll in one tick. A uniform lag only
  shifts the run in time and leaves its maximum alone; an uneven one (Python's sleep jitter, a
  stall) changes it by at most that much.

Python's own pauses of more than 14 ms between two STEER_CMD are counted: each may explain one
status window with CounterJump (the plant judges by arrival time, and a pause of more than 15
periods with a counter that steps by one looks like a wrapped counter); each pause longer than
the STEER_CMD timeout (`--steer-timeout-s`, the profile's) may explain CommandTimeout in the
status windows it overlaps; any other fault fails.

The manoeuvre is played once. From a tick in which the plant read 16 or more commands at once
(its loop stalled for 15 ms or more; in the test's user namespace it runs without SCHED_FIFO),
the 4-bit echo cannot say which of them it applied: the exact check stops before it, and the
report says where (`exact_check_until_s`). It stops too at the first sample that applied the
command sent before a pause longer than the timeout: the plant then steers by its fallback, which
the echo does not name. `exact_check_stopped_by` says which.

Prints one JSON object with the figures; exits 1 (with the reason on stderr) if a check fails.
"""

import argparse
import csv
import json
import math
import os
import subprocess
import sys
import time

import can
import cantools

from rule import load_rule  # tests/python/rule.py, beside this script


def crc8_sae_j1850(data: bytes) -> int:
    crc = 0xFF
    for b in data:
        crc ^= b
        for _ in range(8):
            crc = ((crc << 1) ^ 0x1D) & 0xFF if crc & 0x80 else (crc << 1) & 0xFF
    return crc ^ 0xFF




class Ecu:
    def __init__(self, bus, db):
        self.bus, self.db = bus, db
        self.ids = {m.name: m.frame_id for m in db.messages}
        self.plant_ids = {self.ids[n]: n for n in
                          ("ROLL_STATE", "WHEEL_LOADS", "MOTION", "POSITION", "BAR_STATE", "PLANT_STATUS")}
        self.events = []  # in loop order: ("tx", seq, counter, rule_tick, deg) / ("roll", ...) / ("status", ...)
        self.counter = 15
        self.seq = 0
        self.bad = 0
        self.tx_times = []  # time.monotonic() of each STEER_CMD sent, by sequence number

    def send(self, name, signals):
        data = bytearray(self.db.encode_message(name, signals, scaling=True, strict=True))
        if name == "STEER_CMD":
            data[7] = crc8_sae_j1850(bytes(data[:7]))
        self.bus.send(can.Message(arbitration_id=self.ids[name], data=bytes(data), is_extended_id=False))
        return bytes(data)

    def steer(self, deg, rule_tick):
        self.counter = (self.counter + 1) % 16
        data = self.send("STEER_CMD", {"RoadWheelAngle": deg, "Counter": self.counter, "Checksum": 0})
        # The value the plant decodes, as cantools reads it back from the bytes.
        applied = self.db.decode_message("STEER_CMD", data)["RoadWheelAngle"]
        self.events.append(("tx", self.seq, self.counter, rule_tick, applied))
        self.tx_times.append(time.monotonic())
        self.seq += 1
        return self.seq - 1

    def ctrl(self, run, speed_kmh, bar):
        self.send("PLANT_CTRL", {"RunCommand": run, "BarMode": bar, "SpeedSetpoint": speed_kmh})

    def drain(self):
        """Reads everything waiting; returns the names of the plant messages seen."""
        seen = set()
        while True:
            msg = self.bus.recv(timeout=0)
            if msg is None:
                return seen
            name = self.plant_ids.get(msg.arbitration_id)
            if name is None or msg.is_extended_id or msg.is_error_frame:
                continue  # our own frames come back to us: python-can does not filter them
            try:
                v = self.db.decode_message(msg.arbitration_id, msg.data, decode_choices=False)
            except Exception:
                self.bad += 1
                continue
            if name == "ROLL_STATE":
                if crc8_sae_j1850(bytes(msg.data[:7])) != msg.data[7]:
                    self.bad += 1
                    continue
                self.events.append(("roll", v["Counter"], v["SteerCounterEcho"], v["RollAngle"],
                                    v["LateralAccel"]))
            elif name == "PLANT_STATUS":
                self.events.append(("status", v["Mode"], v["CommandTimeout"], v["BadChecksum"],
                                    v["CounterJump"], v["CounterFrozen"], v["Flood"]))
            seen.add(name)


def samples_of(events, run_seq, last_index):
    """The run's samples from the event log: (index, roll_deg, ay, applied_deg, rule_tick,
    applied_seq), the
    ROLL_STATE frames lost, and the index of the first sample whose echo was ambiguous (None)."""
    pending, applied, out, lost, ambiguous = [], None, [], 0, None
    index, next_counter = None, None
    for e in events:
        if e[0] == "tx":
            pending.append(e)
        elif e[0] == "roll":
            _, counter, echo, roll, ay = e
            hits = [k for k in range(len(pending)) if pending[k][2] == echo]
            if hits:
                applied = pending[hits[-1]]
                del pending[: hits[-1] + 1]
            if applied is None or applied[1] < run_seq:
                continue
            if index is None:
                index = 0
            else:
                gap = (counter - next_counter) % 16
                lost += gap
                index += 1 + gap
            next_counter = (counter + 1) % 16
            if index > last_index:
                break
            if len(hits) > 1 and ambiguous is None:
                ambiguous = index
            out.append((index, roll, ay, applied[4], applied[3], applied[1]))
    return out, lost, ambiguous


def simulate(rollplant, rule, speed, duration, csv_path):
    subprocess.run([rollplant, "simulate", "--maneuver", rule, "--speed-kmh", str(speed),
                    "--bar", "passive", "--duration", str(duration), "--csv", csv_path],
                   check=True, stdout=subprocess.DEVNULL)
    with open(csv_path) as f:
        return [(float(r["time_s"]), float(r["roll_deg"]), float(r["lateral_accel_mps2"]))
                for r in csv.DictReader(f)]


def run_once(ecu, angle_at, speed_kmh, last_index, period):
    """Resets the plant, then plays the rule until 300 ms past its end, on a 1 ms loop with
    absolute deadlines. Returns the run's first STEER_CMD sequence number (None if the plant
    never reported Idle) and the count of ticks Python was more than a period late."""
    start = time.perf_counter()
    tick, phase, run_tick, run_seq, reset_at = 0, "reset", None, None, None
    late = 0
    while True:
        deadline = start + tick * period
        delay = deadline - time.perf_counter()
        if delay > 0:
            time.sleep(delay)
        elif delay < -period:
            late += 1
        ecu.drain()
        if phase == "reset":
            # Only a status received after our first Reset counts (a bus is FIFO per sender).
            if reset_at is not None and any(
                    e[0] == "status" and e[1] == 0 for e in ecu.events[reset_at:]):
                phase, run_tick = "run", tick
                ecu.ctrl(1, speed_kmh, 1)
                run_seq = ecu.steer(angle_at(0.0), 0)
            else:
                if tick % 100 == 0:
                    ecu.ctrl(2, speed_kmh, 1)
                    if reset_at is None:
                        reset_at = len(ecu.events)
                ecu.steer(angle_at(0.0), 0)
                if tick > 3000:
                    print("the plant did not report Idle within 3 s of PLANT_CTRL Reset",
                          file=sys.stderr)
                    return None, late
        else:
            rule_tick = tick - run_tick
            if rule_tick % 100 == 0:
                ecu.ctrl(1, speed_kmh, 1)
            ecu.steer(angle_at(rule_tick * period), rule_tick)
            # 300 ms past the end: the plant has long published the last sample's ROLL_STATE.
            if rule_tick >= last_index + 300:
                return run_seq, late
        # Wall-clock ticks: a late Python tick skips rule time, as the plant runs on meanwhile.
        tick = max(tick + 1, int((time.perf_counter() - start) / period))


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--channel", required=True)
    ap.add_argument("--dbc", required=True)
    ap.add_argument("--rule", required=True, help="the rule's CSV file")
    ap.add_argument("--rule-name", required=True, help="its name for `rollplant simulate`")
    ap.add_argument("--speed-kmh", type=float, required=True)
    ap.add_argument("--duration", type=float, required=True)
    ap.add_argument("--rollplant", required=True, help="the rollplant binary, for the offline runs")
    ap.add_argument("--out", required=True, help="folder for the CSV files")
    ap.add_argument("--steer-timeout-s", type=float, required=True,
                    help="the plant's STEER_CMD timeout (its bus profile's timeout_s)")
    args = ap.parse_args()

    db = cantools.database.load_file(args.dbc)
    angle_at = load_rule(args.rule)
    bus = can.Bus(interface="udp_multicast", channel=args.channel)
    ecu = Ecu(bus, db)
    period = 0.001
    last_index = round(args.duration / period)
    fail = []

    # 1. The plant is there once its ROLL_STATE arrives.
    t_end = time.monotonic() + 10
    echo = None
    while echo is None and time.monotonic() < t_end:
        ecu.drain()
        echo = next((e[2] for e in reversed(ecu.events) if e[0] == "roll"), None)
        time.sleep(0.001)
    if echo is None:
        print("no ROLL_STATE from the plant within 10 s", file=sys.stderr)
        return 1
    ecu.counter = echo

    # 2. Reset until the plant reports Idle; 3. run, once. From a tick in which the plant read
    # 16 or more commands at once (a stall of its loop, which in the test's user namespace runs
    # without SCHED_FIFO), the 4-bit echo cannot say which of them it applied: the exact check
    # covers the samples before it, and says where it stopped (the Rust side holds that to a
    # stall the plant's loop measured).
    first_event = len(ecu.events)
    run_seq, late = run_once(ecu, angle_at, args.speed_kmh, last_index, period)
    if run_seq is None:
        return 1
    events = ecu.events[first_event:]
    samples, lost, ambiguous = samples_of(events, run_seq, last_index)
    if ambiguous is not None:
        print(f"NOTE: the plant read 16+ STEER_CMD in one tick at {ambiguous * period:.3f} s (a "
              f"stall of its loop): the exact check stops there", file=sys.stderr)
    ecu.ctrl(0, args.speed_kmh, 1)
    bus.shutdown()

    if not samples or samples[-1][0] < last_index:
        fail.append(f"the run did not reach {args.duration} s ({len(samples)} samples)")
    run_at = next(k for k, e in enumerate(events) if e[0] == "tx" and e[1] == run_seq)
    statuses = [e for e in events[run_at:] if e[0] == "status"]
    faults = {name: sum(s[k] for s in statuses) for k, name in
              ((2, "CommandTimeout"), (3, "BadChecksum"), (4, "CounterJump"), (5, "CounterFrozen"),
               (6, "Flood"))}
    # Python is no real-time sender: after a late tick it sends on with the next counter. The
    # plant judges by arrival time, and a pause of more than 15 periods with a counter that steps
    # by one is a CounterJump (its 4-bit counter may have wrapped): each such pause of ours may
    # explain one window with CounterJump; any other fault, or more jumps, fails.
    times = ecu.tx_times[run_seq:]
    pauses = sum(1 for a, b in zip(times, times[1:]) if b - a > 0.014)
    # A pause longer than the STEER_CMD timeout is a CommandTimeout at the plant, in every
    # 100 ms status window it overlaps: ceil(p / 100 ms) + 1 at most.
    timeouts = [(run_seq + k, b - a) for k, (a, b) in enumerate(zip(times, times[1:]))
                if b - a > args.steer_timeout_s]
    timeout_windows = sum(math.ceil(p / 0.1) + 1 for _, p in timeouts)
    unexplained = dict(faults, CounterJump=max(0, faults["CounterJump"] - pauses),
                       CommandTimeout=max(0, faults["CommandTimeout"] - timeout_windows))
    if any(unexplained.values()):
        fail.append(f"the plant raised faults during the run: {faults} "
                    f"(Python paused for more than 14 ms {pauses} times, longer than the "
                    f"STEER_CMD timeout {len(timeouts)} times)")
    # After a pause longer than the timeout the plant steers by its fallback, not by the
    # echoed command: the exact check stops at the first sample that applied the command
    # sent before such a pause.
    stopped_by = None if ambiguous is None else "the plant read 16+ STEER_CMD in one tick"
    if timeouts:
        seq, p = timeouts[0]
        first = next((s[0] for s in samples if s[5] >= seq), None)
        if first is not None and (ambiguous is None or first < ambiguous):
            ambiguous = first
            stopped_by = (f"Python paused {p * 1e3:.1f} ms, longer than the STEER_CMD timeout, "
                          f"after its command {seq}")
            print(f"NOTE: {stopped_by}: the exact check stops at {first * period:.3f} s",
                  file=sys.stderr)

    # Exact check: the model driven by the steering the plant applied.
    os.makedirs(args.out, exist_ok=True)
    applied_rule = os.path.join(args.out, "applied-steering.csv")
    with open(applied_rule, "w") as f:
        f.write("# label: the steering the plant applied, per tick, from the ROLL_STATE echo\n")
        f.write("time_s,road_wheel_angle_deg\n")
        by_index = {s[0]: s for s in samples}
        prev = samples[0][3]
        for k in range(last_index + 1):
            prev = by_index[k][3] if k in by_index else prev
            f.write(f"{k * period:.3f},{prev!r}\n")
    # Sample k is the frame of the run's k-th tick: the state after its step, simulate's sample
    # k + 1 (one step more than the run, so that the last sample has its counterpart).
    exact = simulate(args.rollplant, applied_rule, args.speed_kmh, args.duration + period,
                     os.path.join(args.out, "offline-applied.csv"))
    exact_samples = [s for s in samples if ambiguous is None or s[0] < ambiguous]
    worst_roll = max(abs(roll - exact[k + 1][1]) for k, roll, *_ in exact_samples)
    worst_ay = max(abs(ay - exact[k + 1][2]) for k, _, ay, *_ in exact_samples)
    misses = [k for k, roll, ay, *_ in exact_samples
              if abs(roll - exact[k + 1][1]) > 0.0025 + 1e-5 or abs(ay - exact[k + 1][2]) > 0.0005 + 1e-5]
    if worst_roll > 0.0025 + 1e-5:
        fail.append(f"RollAngle differs from the model with the applied steering by {worst_roll} deg")
    if worst_ay > 0.0005 + 1e-5:
        fail.append(f"LateralAccel differs from the model with the applied steering by {worst_ay} m/s2")

    # Against the offline run of the rule itself.
    nominal = simulate(args.rollplant, args.rule_name, args.speed_kmh, args.duration,
                       os.path.join(args.out, "offline-nominal.csv"))
    lags = [k - rule_tick for k, _, _, _, rule_tick, _ in samples]
    spread = max(1, max(lags) - min(lags))
    roll_tick = max(abs(nominal[k + 1][1] - nominal[k][1]) for k in range(len(nominal) - 1))
    max_bench = max(abs(s[1]) for s in samples)
    max_offline = max(abs(r[1]) for r in nominal)
    tolerance = 0.0025 + spread * roll_tick
    if abs(max_bench - max_offline) > tolerance:
        fail.append(f"max roll {max_bench} deg vs offline {max_offline} deg: beyond {tolerance} deg")

    print(json.dumps({
        "samples": len(samples),
        "expected_samples": last_index + 1,
        "lost_roll_frames": lost,
        "bad_frames": ecu.bad,
        "steer_cmd_sent": ecu.seq,
        "python_late_ticks": late,
        "python_pauses_over_14ms": pauses,
        "python_pauses_over_14ms_all": sum(
            1 for a, b in zip(ecu.tx_times, ecu.tx_times[1:]) if b - a > 0.014),
        "exact_check_until_s": None if ambiguous is None else ambiguous * period,
        "exact_check_stopped_by": stopped_by,
        "python_pauses_over_timeout_ms": [round(p * 1e3, 1) for _, p in timeouts],
        "worst_roll_vs_applied_deg": worst_roll,
        "first_exact_miss_s": misses[0] * period if misses else None,
        "python_pause_ends_s": [round((t - ecu.tx_times[run_seq]), 3) for t, p in
                                zip(ecu.tx_times[run_seq + 1:], (b - a for a, b in zip(times, times[1:])))
                                if p > 0.014],
        "worst_lateral_accel_vs_applied_mps2": worst_ay,
        "steer_lag_ticks": [min(lags), max(lags)],
        "max_roll_deg": max_bench,
        "max_roll_offline_deg": max_offline,
        "max_roll_tolerance_deg": tolerance,
        "faults": faults,
        "failures": fail,
    }))
    for f in fail:
        print(f"FAIL: {f}", file=sys.stderr)
    if fail:
        # What a failed run saw, for its diagnosis: every sample beside the model's.
        path = os.path.join(args.out, f"failed-{os.getpid()}.csv")
        with open(path, "w") as f:
            f.write("index,roll_deg,model_roll_deg,ay_mps2,model_ay_mps2,applied_deg,rule_tick,seq\n")
            for k, roll, ay, deg, rule_tick, seq in samples:
                f.write(f"{k},{roll},{exact[k + 1][1]},{ay},{exact[k + 1][2]},{deg},{rule_tick},{seq}\n")
        print(f"the samples are in {path}", file=sys.stderr)
    return 1 if fail else 0


if __name__ == "__main__":
    sys.exit(main())
