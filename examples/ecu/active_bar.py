#!/usr/bin/env python3
"""An active stabilizer bar ECU in python-can and cantools: a model for writing your own ECU under
test for `rollplant test`.

It reads ROLL_STATE from the plant, and while PLANT_STATUS reports the plant Running (a reset
puts it Idle: the PID restarts from rest), runs a PID on the roll angle (derivative from the measured
roll rate), and sends ABAR_CMD every 5 ms with its alive counter and CRC-8/SAE-J1850 checksum, as
the DBC's comments specify. It respects the timeout rules: a ROLL_STATE with a wrong checksum is
ignored, and when ROLL_STATE has been silent for 20 ms it commands zero torque (the bar acts
passively) and restarts the PID from rest once ROLL_STATE is back.

The bus comes from the environment `rollplant test --ecu-cmd` sets (ROLLPLANT_INTERFACE,
ROLLPLANT_CHANNEL, ROLLPLANT_DBC), or from the options:

    rollplant test hil-config/tests/active-bar.toml --interface udp_multicast \\
        --channel 239.74.163.2 --ecu-cmd "python3 examples/ecu/active_bar.py"

Gains, limit and front/rear split are read from hil-config/ecu.toml (the built-in PID's).
Stops on SIGTERM or Ctrl-C and prints what it did, and each of its own send gaps longer than
14 ms with when it ended (CLOCK_MONOTONIC, the clock `rollplant test --json` gives each case's
start and end on): Python is no real-time sender, and a gap of more than 15 ABAR_CMD periods
with a continuous counter is a CounterJump at the plant, one of 250 ms a CommandTimeout. Those
are this ECU's, not the plant's, and the gaps say when they happened.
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
    sys.exit(f"active_bar.py: {e}: it needs python-can, msgpack and cantools; scripts/python-env.sh "
             "makes .venv with them: run it with .venv/bin/python")

REPO = Path(__file__).resolve().parents[2]
PERIOD_S = 0.005          # ABAR_CMD's GenMsgCycleTime
ROLL_TIMEOUT_S = 0.020    # fail-safe: zero torque after this long without ROLL_STATE
GAP_REPORTED_S = 0.014    # send gaps longer than this are listed at the end


def crc8_sae_j1850(data: bytes) -> int:
    """CRC-8/SAE-J1850: poly 0x1D, init 0xFF, xorout 0xFF, not reflected (the DBC's comment)."""
    crc = 0xFF
    for b in data:
        crc ^= b
        for _ in range(8):
            crc = ((crc << 1) ^ 0x1D) & 0xFF if crc & 0x80 else (crc << 1) & 0xFF
    return crc ^ 0xFF


class Pid:
    """The same law as rollplant's built-in PID (src/bench/controller.rs), in degrees."""

    def __init__(self, cfg):
        self.kp = cfg["pid"]["kp_nm_per_deg"]
        self.ki = cfg["pid"]["ki_nm_per_deg_s"]
        self.kd = cfg["pid"]["kd_nm_s_per_deg"]
        self.limit = cfg["limits"]["torque_nm"]
        self.front = cfg["split"]["front_share"]
        self.integral = 0.0

    def update(self, roll_deg, rate_dps, dt):
        total_limit = self.limit / max(self.front, 1.0 - self.front)
        integral = self.integral + roll_deg * dt
        wanted = -(self.kp * roll_deg + self.ki * integral + self.kd * rate_dps)
        total = max(-total_limit, min(total_limit, wanted))
        if total == wanted:  # conditional integration: no wind-up while saturated
            self.integral = integral
        return total * self.front, total * (1.0 - self.front)


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--interface", default=os.environ.get("ROLLPLANT_INTERFACE", "udp_multicast"))
    p.add_argument("--channel", default=os.environ.get("ROLLPLANT_CHANNEL") or None)
    p.add_argument("--dbc", default=os.environ.get("ROLLPLANT_DBC", str(REPO / "dbc/rollplant.dbc")))
    p.add_argument("--ecu-config", default=str(REPO / "hil-config/ecu.toml"))
    args = p.parse_args()

    db = cantools.database.load_file(args.dbc)
    roll_msg = db.get_message_by_name("ROLL_STATE")
    status_msg = db.get_message_by_name("PLANT_STATUS")
    abar = db.get_message_by_name("ABAR_CMD")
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

    roll = (0.0, 0.0)
    running = False           # PLANT_STATUS Mode is Running
    last_roll = None          # monotonic time of the last good ROLL_STATE
    fail_safe = True
    counter = 15
    sent = rolls = bad = fail_safes = 0
    last_send = None
    gaps = []                 # (CLOCK_MONOTONIC at the send that ended it, gap s), over 14 ms
    next_t = time.monotonic()
    print(f"active_bar.py: {args.interface} {args.channel}, DBC {args.dbc}", flush=True)
    while not stop:
        # Everything that arrived since the last period.
        while (msg := bus.recv(timeout=0)) is not None:
            if msg.is_error_frame:
                continue
            if msg.arbitration_id == status_msg.frame_id:
                mode = status_msg.decode(msg.data, decode_choices=False)["Mode"]
                if mode != 1 and running:
                    pid = Pid(cfg)  # the run ended or the plant was reset: start from rest
                running = mode == 1
                continue
            if msg.arbitration_id != roll_msg.frame_id:
                continue  # python-can's udp_multicast echoes our own frames too
            if len(msg.data) != 8 or crc8_sae_j1850(bytes(msg.data[:7])) != msg.data[7]:
                bad += 1
                continue
            v = roll_msg.decode(msg.data, decode_choices=False)
            roll = (v["RollAngle"], v["RollRate"])
            last_roll = time.monotonic()
            rolls += 1
        now = time.monotonic()
        stale = last_roll is None or now - last_roll > ROLL_TIMEOUT_S
        if stale and not fail_safe:
            fail_safes += 1
            pid = Pid(cfg)
        fail_safe = stale
        front, rear = (0.0, 0.0) if stale or not running else pid.update(roll[0], roll[1], PERIOD_S)
        counter = (counter + 1) % 16
        data = bytearray(abar.encode({"BarTorqueFront": front, "BarTorqueRear": rear,
                                      "Counter": counter, "Checksum": 0}, strict=True))
        data[7] = crc8_sae_j1850(bytes(data[:7]))
        bus.send(can.Message(arbitration_id=abar.frame_id, data=bytes(data), is_extended_id=False))
        sent += 1
        sent_at = time.monotonic()
        if last_send is not None and sent_at - last_send > GAP_REPORTED_S and len(gaps) < 10_000:
            gaps.append((sent_at, sent_at - last_send))
        last_send = sent_at
        next_t += PERIOD_S
        delay = next_t - time.monotonic()
        if delay > 0:
            time.sleep(delay)
        else:
            next_t = time.monotonic()  # late: skip to now rather than burst
    for at, gap in gaps:
        print(f"active_bar.py: send gap {gap * 1e3:.1f} ms ending at CLOCK_MONOTONIC {at:.6} s")
    print(f"active_bar.py: {rolls} ROLL_STATE read ({bad} bad), {sent} ABAR_CMD sent, "
          f"fail-safe {fail_safes} times, {len(gaps)} send gaps over 14 ms", flush=True)
    bus.shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
