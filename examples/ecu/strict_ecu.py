#!/usr/bin/env python3
"""A strict, production-like active-bar ECU in python-can and cantools: it controls only while the
car around it is there.

A production ECU does not start working because its one input arrives: it listens for the rest
of the car, each message present, fresh and valid, and while any is not it stays in a degraded
mode with the actuator locked. This one listens to every restbus message of its bus profile (on
hil-config/bus/vw-mlb-abar.toml: the gateway's Klemmen_Status_01, the engine's Motor_03, the
gearbox's Getriebe_03, the brake system's ESP_05, the airbag's Airbag_01) and to the plant's
message that carries the roll angle (ESP_04 there). A message is

- present once two valid frames came, the second's counter one step on from the first's;
- fresh while its last valid frame is at most 5 of its cycle times old, and at least 100 ms
  (the DBC's GenMsgCycleTime, else the profile's period_s: vw_mlb.dbc has no cycle times);
- valid frame by frame: its length as the DBC says, its counter stepping by one (modulo 16), its
  checksum right where the profile protects it (AUTOSAR E2E Profile 2, CRC-8H2F with the
  profile's DataIDs; a message with `profile = "none"` has its counter checked only), and the
  gateway's terminal 15 on (Klemmen_Status_01.ZAS_Kl_15).

A frame that fails a check is dropped and its message is invalid until two valid frames show
its counter stepping again. While any message is missing, stale or invalid the ECU is degraded:
it sends no bar command (SCU_01), so the actuator's own fallback (the plant's: zero torque after
its timeout) holds the bar passive, and its status (SCU_02.SCU_Warnungen) reads 1, "ADS
Stoerung". With every message good it runs the PID of hil-config/ecu.toml on the roll angle
(rate by difference) and sends SCU_01 every 10 ms with its counter, and SCU_02 reads 0. It
prints each change of mode with the messages that caused it, and at the end every message's
frames and rejections, each gap of its own loop over 14 ms (on CLOCK_MONOTONIC, for a test to
match against a late mode change) and, if it never left degraded mode, which messages it still
lacked.

The bus comes from the environment `rollplant test --ecu-cmd` sets (ROLLPLANT_INTERFACE,
ROLLPLANT_CHANNEL) or the options; the profile (--profile, or ROLLPLANT_BUS) gives the DBC, the
periods, the protection and the stand-in signals:

    rollplant test hil-config/tests/strict-ecu.toml --bus hil-config/bus/vw-mlb-abar.toml \\
        --interface udp_multicast --channel 239.74.163.2 \\
        --ecu-cmd ".venv/bin/python examples/ecu/strict_ecu.py --profile hil-config/bus/vw-mlb-abar.toml"
"""

import argparse
import os
import signal
import sys
import time
import tomllib
from pathlib import Path

try:
    import can
    import cantools
except ModuleNotFoundError as e:
    sys.exit(f"strict_ecu.py: {e}: it needs python-can, msgpack and cantools; scripts/python-env.sh "
             "makes .venv with them: run it with .venv/bin/python")

REPO = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(Path(__file__).resolve().parent))
from active_bar import Pid  # noqa: E402  (the same PID law)

TIMEOUT_PERIODS = 5       # a message is stale after 5 of its cycle times without a valid frame,
MIN_TIMEOUT_S = 0.1       # and never sooner than 100 ms
COMMAND_PERIOD_S = 0.010  # SCU_01 (the bar command)
STATUS_PERIOD_S = 0.020   # SCU_02 (the status)
GAP_REPORTED_S = 0.014    # loop gaps longer than this (a period and 4 ms) are listed at the end


def crc8_h2f_table():
    table = []
    for b in range(256):
        crc = b
        for _ in range(8):
            crc = ((crc << 1) ^ 0x2F) & 0xFF if crc & 0x80 else (crc << 1) & 0xFF
        table.append(crc)
    return table


CRC8_H2F = crc8_h2f_table()


def autosar_p2(data: bytes, checksum_byte: int, data_id: int) -> int:
    """AUTOSAR E2E Profile 2: CRC-8H2F (init 0xFF, xorout 0xFF) over every byte but the
    checksum, then the DataID of the counter value."""
    crc = 0xFF
    for i, b in enumerate(data):
        if i != checksum_byte:
            crc = CRC8_H2F[crc ^ b]
    crc = CRC8_H2F[crc ^ data_id]
    return crc ^ 0xFF


class Watched:
    """One message the ECU listens to, and what it knows of it."""

    def __init__(self, msg, period_s, e2e):
        self.msg = msg
        self.period_s = period_s
        self.timeout_s = max(TIMEOUT_PERIODS * period_s, MIN_TIMEOUT_S)
        self.counter = None
        self.checksum = None
        self.data_ids = None
        if e2e:
            self.counter = msg.get_signal_by_name(e2e["counter"])
            if e2e.get("profile") == "autosar_p2":
                self.checksum = msg.get_signal_by_name(e2e["checksum"])
                self.data_ids = e2e["data_ids"]
        self.last_counter = None   # the last valid frame's counter
        self.last_good = None      # monotonic time of the last valid frame
        self.proven = False        # two valid frames in a row with the counter stepping
        self.frames = 0
        self.rejected = {}

    def reject(self, why):
        self.rejected[why] = self.rejected.get(why, 0) + 1
        self.proven = False
        self.last_counter = None
        return why

    def take(self, data, now):
        """Judges a frame; returns why it was rejected, or None."""
        self.frames += 1
        if len(data) != self.msg.length:
            return self.reject("length")
        if self.checksum is not None:
            c = int(self.msg.decode(bytes(data), decode_choices=False,
                                    scaling=False)[self.counter.name])
            byte = self.checksum.start // 8
            if data[byte] != autosar_p2(bytes(data), byte, self.data_ids[c % 16]):
                return self.reject("checksum")
        values = self.msg.decode(bytes(data), decode_choices=False)
        if self.last_good is not None and now - self.last_good > self.timeout_s:
            # After a timeout a frame only synchronises: the next must step on from it.
            self.last_counter = None
            self.proven = False
        if self.counter is not None:
            c = int(values[self.counter.name])
            if self.last_counter is not None and c != (self.last_counter + 1) % 16:
                self.reject("counter")
                self.last_counter = c  # the next frame may step on from this one
                return "counter"
            self.proven = self.last_counter is not None
            self.last_counter = c
        else:
            self.proven = True
        if self.msg.name == "Klemmen_Status_01" and values.get("ZAS_Kl_15") != 1:
            return self.reject("terminal 15 off")
        self.last_good = now
        self.values = values
        return None

    def problem(self, now):
        """Why this message is not good now, or None."""
        if self.last_good is None:
            return "missing" if not self.rejected else "invalid"
        if now - self.last_good > self.timeout_s:
            return f"stale (no valid frame for {1e3 * (now - self.last_good):.0f} ms)"
        if not self.proven:
            return "invalid (counter not yet stepping)"
        return None


def load_profile(path):
    with open(path, "rb") as f:
        prof = tomllib.load(f)
    dbc = (Path(path).parent / prof["dbc"]).resolve()
    return prof, cantools.database.load_file(str(dbc), strict=False)


def period_of(prof, msg):
    """GenMsgCycleTime, else the profile's period_s."""
    if msg.cycle_time:
        return msg.cycle_time / 1e3
    for table in (prof.get("restbus", {}).get("message", {}), prof.get("messages", {})):
        p = table.get(msg.name, {}).get("period_s")
        if p:
            return p
    sys.exit(f"strict_ecu.py: no cycle time for {msg.name} (neither GenMsgCycleTime nor period_s)")


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--interface", default=os.environ.get("ROLLPLANT_INTERFACE", "udp_multicast"))
    p.add_argument("--channel", default=os.environ.get("ROLLPLANT_CHANNEL") or None)
    p.add_argument("--profile", default=os.environ.get(
        "ROLLPLANT_BUS", str(REPO / "hil-config/bus/vw-mlb-abar.toml")))
    p.add_argument("--listen", action="append", default=None,
                   help="a message to listen to (default: the profile's restbus messages and "
                        "the message of the plant's roll angle)")
    p.add_argument("--ecu-config", default=str(REPO / "hil-config/ecu.toml"))
    args = p.parse_args()

    prof, db = load_profile(args.profile)
    roll_map = prof["outputs"]["roll_angle_deg"]
    roll_msg_name, roll_sig = roll_map["signal"].split(".")
    roll_offset = roll_map.get("offset", 0.0)
    roll_factor = roll_map.get("factor", 1.0)
    # The restbus this ECU expects: its profile's, whether or not the plant sends it.
    expected = list(args.listen or prof.get("restbus", {}).get("messages", [])
                    or ["Klemmen_Status_01", "Motor_03", "Getriebe_03", "ESP_05", "Airbag_01"])
    if roll_msg_name not in expected:
        expected.append(roll_msg_name)
    e2e = prof.get("e2e", {})
    watched = {}
    for name in expected:
        m = db.get_message_by_name(name)
        watched[m.frame_id] = Watched(m, period_of(prof, m), e2e.get(name))

    front_map = prof["inputs"]["bar_torque_front_nm"]
    rear_map = prof["inputs"]["bar_torque_rear_nm"]
    cmd_msg = db.get_message_by_name(front_map["signal"].split(".")[0])
    cmd_counter = e2e.get(cmd_msg.name, {}).get("counter")
    status_msg = db.get_message_by_name("SCU_02")

    with open(args.ecu_config, "rb") as f:
        cfg = tomllib.load(f)
    pid = Pid(cfg)
    bus = can.Bus(interface=args.interface, channel=args.channel)

    stop = False

    def on_signal(*_):
        nonlocal stop
        stop = True

    signal.signal(signal.SIGTERM, on_signal)
    signal.signal(signal.SIGINT, on_signal)

    def encode_torque(values, m, torque):
        name = m["signal"].split(".")[1]
        values[name] = min(abs(torque) / m["factor"], cmd_msg.get_signal_by_name(name).maximum)
        values[m["sign"]] = 1 if torque < 0 else 0

    start = time.monotonic()
    degraded = True
    reasons = None
    transitions = []           # (s since start, "active" | "degraded", why)
    roll, last_roll, rate = 0.0, None, 0.0
    counter = 0
    commands = statuses = 0
    next_cmd = next_status = start
    # The loop's own stalls (the time between two passes), for a test to tell a late mode change
    # that a stall of this process explains from one that none does.
    gaps, last_pass = [], start
    print(f"strict_ecu.py: {args.interface} {args.channel}, profile {args.profile}; listening to "
          + ", ".join(f"{w.msg.name} ({1e3 * w.timeout_s:.0f} ms)" for w in watched.values()),
          flush=True)
    while not stop:
        now = time.monotonic()
        if now - last_pass > GAP_REPORTED_S:
            gaps.append((now - last_pass, now))
        last_pass = now
        while (msg := bus.recv(timeout=0)) is not None:
            w = watched.get(msg.arbitration_id)
            if w is None or msg.is_error_frame:
                continue
            now = time.monotonic()
            why = w.take(msg.data, now)
            if why is None and w.msg.name == roll_msg_name:
                r = (w.values[roll_sig] - roll_offset) / roll_factor
                if last_roll is not None and now > last_roll[1]:
                    rate = (r - last_roll[0]) / (now - last_roll[1])
                last_roll = (r, now)
                roll = r
        now = time.monotonic()
        problems = [f"{w.msg.name} {p}" for w in watched.values() if (p := w.problem(now))]
        if problems and not degraded:
            degraded = True
            transitions.append((now - start, "degraded", problems))
            print(f"strict_ecu.py: {now - start:.3f} s degraded: " + "; ".join(problems),
                  flush=True)
        elif not problems and degraded:
            degraded = False
            pid = Pid(cfg)
            transitions.append((now - start, "active", []))
            print(f"strict_ecu.py: {now - start:.3f} s active: every message present, fresh and "
                  "valid", flush=True)
        reasons = problems
        if now >= next_status:
            values = {s.name: 0 for s in status_msg.signals}
            values["SCU_Warnungen"] = 1 if degraded else 0
            values["SCU_Warnlampe"] = 1 if degraded else 0
            bus.send(can.Message(arbitration_id=status_msg.frame_id,
                                 data=status_msg.encode(values, strict=False),
                                 is_extended_id=False))
            statuses += 1
            next_status += STATUS_PERIOD_S
        if now >= next_cmd:
            if not degraded:
                front, rear = pid.update(roll, rate, COMMAND_PERIOD_S)
                values = {s.name: 0 for s in cmd_msg.signals}
                encode_torque(values, front_map, front)
                encode_torque(values, rear_map, rear)
                if cmd_counter:
                    values[cmd_counter] = counter
                    counter = (counter + 1) % 16
                bus.send(can.Message(arbitration_id=cmd_msg.frame_id,
                                     data=cmd_msg.encode(values, strict=False),
                                     is_extended_id=False))
                commands += 1
            next_cmd += COMMAND_PERIOD_S
        time.sleep(max(0.0, min(next_cmd, next_status) - time.monotonic()))
    bus.shutdown()
    for w in watched.values():
        rejected = ", ".join(f"{k} {n}" for k, n in sorted(w.rejected.items())) or "none rejected"
        print(f"strict_ecu.py: {w.msg.name}: {w.frames} frames, {rejected}")
    print(f"strict_ecu.py: {commands} {cmd_msg.name} sent, {statuses} {status_msg.name} sent, "
          f"{sum(1 for t in transitions if t[1] == 'active')} times active, "
          f"{sum(1 for t in transitions if t[1] == 'degraded')} times degraded again")
    for gap, at in gaps:
        print(f"strict_ecu.py: loop gap {gap * 1e3:.1f} ms ending at CLOCK_MONOTONIC {at:.6f} s")
    print(f"strict_ecu.py: {len(gaps)} loop gaps over {GAP_REPORTED_S * 1e3:.0f} ms")
    if not any(t[1] == "active" for t in transitions):
        print("strict_ecu.py: never left degraded mode: " + "; ".join(reasons or ["?"]))
    return 0


if __name__ == "__main__":
    sys.exit(main())
