#!/usr/bin/env python3
"""Checks the bus captures of tests/kernel_can.rs::plant_on_vcan0_against_rollplant_ecu_then_canplayer
(candump -L on the VM's vcan0) with the real `cantools decode`, on the host after the VM run.

Usage: check_vm_bench.py DBC DIR   (DIR: target/kernel-can, where the VM test wrote)

- bench-vcan0.log, `rollplant run` against `rollplant ecu` (paper-fig5, 75 km/h, passive bar):
  every line decodes; both sides' messages are there (STEER_CMD, PLANT_CTRL and the plant's six);
  PLANT_CTRL went Reset, Run, Pause in that order; STEER_CMD followed the rule (0 to its 3.81 deg
  hold, every Counter one more than the last); the plant's roll answered (|RollAngle| above 1 deg)
  and every ROLL_STATE's SteerCounterEcho names a STEER_CMD counter sent before it (or 15, the
  echo before the first).
- canplayer-vcan0.log, `canplayer` replaying the ECU's recorded commands (steering.log) into a
  fresh `rollplant run`: every line decodes; the STEER_CMD frames on the bus are exactly the
  recorded ones, in order; the plant's roll answered.
"""
import re
import subprocess
import sys

dbc, folder = sys.argv[1], sys.argv[2]
SIGNAL = re.compile(r"(\w+): (-?[\w.]+)")


def decode(path):
    lines = [l for l in open(path).read().splitlines() if l.strip()]
    assert lines, f"{path} is empty"
    out = subprocess.run([sys.executable, "-m", "cantools", "decode", "--single-line",
                          "--no-decode-choices", dbc],
                         input="\n".join(lines) + "\n", capture_output=True, text=True,
                         check=True).stdout.splitlines()
    assert len(out) == len(lines), f"{path}: {len(lines)} frames in, {len(out)} decoded"
    frames = []
    for line in out:
        raw, _, message = line.partition(" :: ")
        name = message.split("(")[0]
        assert name and "Unknown frame id" not in message, f"cantools could not decode: {line}"
        values = {k: float(v) for k, v in SIGNAL.findall(message.split("(", 1)[1])}
        frames.append((raw.split()[2], name, values))
    return frames


def of(frames, name):
    return [v for _, n, v in frames if n == name]


bench = decode(f"{folder}/bench-vcan0.log")
names = {n for _, n, _ in bench}
want = {"STEER_CMD", "PLANT_CTRL", "ROLL_STATE", "WHEEL_LOADS", "MOTION", "POSITION", "BAR_STATE",
        "PLANT_STATUS"}
assert want <= names, f"missing on the bus: {want - names}"

runs = [int(v["RunCommand"]) for v in of(bench, "PLANT_CTRL")]
changes = [r for k, r in enumerate(runs) if k == 0 or r != runs[k - 1]]
assert changes == [2, 1, 0], f"PLANT_CTRL RunCommand went {changes}, expected Reset, Run, Pause"

steer = of(bench, "STEER_CMD")
angles = [v["RoadWheelAngle"] for v in steer]
assert min(angles) >= 0.0 and abs(max(angles) - 3.81) < 1e-9, (min(angles), max(angles))
counters = [int(v["Counter"]) for v in steer]
assert all((b - a) % 16 == 1 for a, b in zip(counters, counters[1:])), "STEER_CMD counter broke"

rolls = of(bench, "ROLL_STATE")
max_roll = max(abs(v["RollAngle"]) for v in rolls)
assert max_roll > 1.0, f"the roll never answered: {max_roll} deg"
sent = {15}  # the echo before any STEER_CMD (the DBC's comment)
for _, n, v in bench:
    if n == "STEER_CMD":
        sent.add(int(v["Counter"]))
    elif n == "ROLL_STATE":
        assert int(v["SteerCounterEcho"]) in sent, f"echo {v['SteerCounterEcho']} was never sent"

played = decode(f"{folder}/canplayer-vcan0.log")
recorded = [l.split()[2] for l in open(f"{folder}/steering.log").read().splitlines()
            if " 100#" in l]
on_bus = [raw for raw, n, _ in played if n == "STEER_CMD"]
assert on_bus == recorded, f"canplayer put {len(on_bus)} STEER_CMD on the bus, the log has {len(recorded)}"
played_roll = max(abs(v["RollAngle"]) for v in of(played, "ROLL_STATE"))
assert played_roll > 1.0, f"the replayed steering did not turn the car: {played_roll} deg"

print(f"cantools decode: {len(bench)} frames of rollplant run vs rollplant ecu on vcan0 "
      f"({len(steer)} STEER_CMD up to {max(angles)} deg, max |roll| {max_roll} deg); "
      f"{len(played)} frames of canplayer vs rollplant run ({len(on_bus)} STEER_CMD as recorded, "
      f"max |roll| {played_roll} deg)")
