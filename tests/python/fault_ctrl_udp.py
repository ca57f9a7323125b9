#!/usr/bin/env python3
"""A test script injects a fault into a running `rollplant run --interface udp_multicast` the way a
user's would (driven by tests/fault_ctrl_udp.rs): python-can's `udp_multicast` bus, FAULT_CTRL
encoded by cantools from dbc/rollplant.dbc by signal and value names, the output quantity's
number read from `rollplant bus quantities`.

1. Waits for PLANT_STATUS and reads its TickCounter (the plant runs from its start, so model
   time is the tick count times 1 ms).
2. Sends FAULT_CTRL What (slot 2, Kind Bias, Target roll_angle_deg, Value +2 deg) and When (Start
   300 ms after that tick, Duration 0.5 s).
3. Records ROLL_STATE's RollAngle and PLANT_HEALTH's InjectedFault for 1.5 s.
4. Sends one FAULT_CTRL with Kind 99 (no fault): the plant must count it as invalid. Waits for
   two more PLANT_STATUS, so that the plant has read it before the test stops the plant.

Prints one JSON object: the ROLL_STATE frames read before, in and after the fault's window (by
the plant's own TickCounter, interpolated from PLANT_STATUS), how many in the window read more
than 1.5 deg (the plant drives straight, so its own roll stays near 0), and whether any
PLANT_HEALTH frame had InjectedFault. The Rust test judges them.
"""

import argparse
import json
import subprocess
import time

import can
import cantools


def main():
    p = argparse.ArgumentParser()
    p.add_argument("--channel", required=True)
    p.add_argument("--dbc", required=True)
    p.add_argument("--rollplant", required=True)
    a = p.parse_args()

    db = cantools.database.load_file(a.dbc)
    quantities = subprocess.run([a.rollplant, "bus", "quantities"], capture_output=True, text=True, check=True)
    roll = next(int(line.split()[0]) for line in quantities.stdout.splitlines() if " roll_angle_deg " in line)

    bus = can.Bus(interface="udp_multicast", channel=a.channel, receive_own_messages=False)
    status = db.get_message_by_name("PLANT_STATUS")
    health = db.get_message_by_name("PLANT_HEALTH")
    roll_state = db.get_message_by_name("ROLL_STATE")
    ctrl = db.get_message_by_name("FAULT_CTRL")

    deadline = time.monotonic() + 10
    tick0 = None
    while tick0 is None and time.monotonic() < deadline:
        m = bus.recv(0.1)
        if m is not None and m.arbitration_id == status.frame_id:
            tick0 = status.decode(m.data)["TickCounter"]
    if tick0 is None:
        raise SystemExit("no PLANT_STATUS from the plant in 10 s")
    start_ms = tick0 + 300
    what = ctrl.encode({"Slot": 2, "Page": "What", "Kind": "Bias", "Target": roll, "Value": 2.0})
    when = ctrl.encode({"Slot": 2, "Page": "When", "Start": start_ms / 1000, "Duration": 0.5})
    for data in (what, when):
        bus.send(can.Message(arbitration_id=ctrl.frame_id, data=data, is_extended_id=False))

    # The plant's tick of each ROLL_STATE: the last PLANT_STATUS tick plus the ROLL_STATE frames
    # since (one per tick).
    last_tick, since = tick0, 0
    rolls = []
    injected = False
    end = time.monotonic() + 1.5
    while time.monotonic() < end:
        m = bus.recv(0.05)
        if m is None:
            continue
        if m.arbitration_id == status.frame_id:
            last_tick, since = status.decode(m.data)["TickCounter"], 0
        elif m.arbitration_id == health.frame_id:
            injected |= bool(health.decode(m.data)["InjectedFault"])
        elif m.arbitration_id == roll_state.frame_id:
            since += 1
            rolls.append((last_tick + since, roll_state.decode(m.data)["RollAngle"]))
    # A frame no tester should send (Kind 99): the plant counts it as invalid and warns.
    bus.send(can.Message(arbitration_id=ctrl.frame_id, data=bytes([0, 99, 0, 0, 0, 0, 0, 0]), is_extended_id=False))
    # The plant has read it once it published a PLANT_STATUS from a tick after the send: the
    # second one from now (the first may have been on its way). The test stops the plant then.
    statuses, deadline = 0, time.monotonic() + 10
    while statuses < 2 and time.monotonic() < deadline:
        m = bus.recv(0.1)
        statuses += m is not None and m.arbitration_id == status.frame_id
    if statuses < 2:
        raise SystemExit("no PLANT_STATUS from the plant within 10 s of the last FAULT_CTRL")
    bus.shutdown()
    window = [r for t, r in rolls if start_ms + 5 <= t < start_ms + 495]
    outside = [r for t, r in rolls if t < start_ms - 5 or t >= start_ms + 505]
    print(json.dumps({
        "tick0": tick0,
        "start_ms": start_ms,
        "frames": len(rolls),
        "in_window": len(window),
        "in_window_biased": sum(1 for r in window if r > 1.5),
        "outside": len(outside),
        "outside_biased": sum(1 for r in outside if r > 1.5),
        "max_outside_deg": max((abs(r) for r in outside), default=None),
        "injected_fault_seen": injected,
    }))


if __name__ == "__main__":
    main()
