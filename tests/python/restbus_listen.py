"""A python-can listener for a rollplant restbus: opens python-can's own `udp_multicast` Bus on
the group, prints LISTENING, records every frame for the given seconds, then judges each
expected message with cantools against the DBC and prints one JSON object.

Usage: restbus_listen.py DBC GROUP SECONDS EXPECTED.json

EXPECTED.json: [{"name": ..., "id": ..., "period_s": ..., "live": {SIGNAL: VALUE}}, ...] (the
cyclic restbus messages, with the physical value each signal that carries a plant quantity
should have). For each: the frames seen, the median gap between them (python-can's receive
times), every other signal cantools decodes (raw) that differs from its GenSigStartValue
(cantools' `raw_initial`, 0 without one), each live signal further from its value than two of
its steps, and decode errors. Frames of IDs not expected are counted by ID.
"""

import json
import statistics
import sys
import time

import can
import cantools


def main() -> int:
    dbc, group, seconds, expected_path = sys.argv[1], sys.argv[2], float(sys.argv[3]), sys.argv[4]
    expected = json.load(open(expected_path))
    db = cantools.database.load_file(dbc, strict=False)
    bus = can.Bus(interface="udp_multicast", channel=group, fd=True)
    print("LISTENING", flush=True)
    seen = {}
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        m = bus.recv(0.1)
        if m is not None:
            seen.setdefault(m.arbitration_id, []).append((m.timestamp, bytes(m.data), m.is_fd))
    bus.shutdown()
    out = {"messages": {}, "other_ids": {}}
    wanted = {e["id"] for e in expected}
    for mid, frames in seen.items():
        if mid not in wanted:
            out["other_ids"][hex(mid)] = len(frames)
    for e in expected:
        frames = seen.get(e["id"], [])
        r = {"frames": len(frames), "median_period_s": None, "differ": [], "errors": []}
        times = [t for t, _, _ in frames]
        if len(times) > 1:
            r["median_period_s"] = statistics.median(b - a for a, b in zip(times, times[1:]))
            r["span_s"] = times[-1] - times[0]
        msg = db.get_message_by_frame_id(e["id"])
        r["fd"] = all(fd for _, _, fd in frames) if frames else None
        for _, data, _ in frames[-3:]:
            try:
                raw = msg.decode(data, decode_choices=False, scaling=False)
            except Exception as x:  # cantools raises several kinds
                r["errors"].append(str(x))
                continue
            physical = msg.decode(data, decode_choices=False, scaling=True)
            for name, want in e.get("live", {}).items():
                step = msg.get_signal_by_name(name).scale
                if abs(physical[name] - want) > 2 * abs(step):
                    r["differ"].append(f"{name}: {physical[name]} (the plant's {want})")
            for s in msg.signals:
                if s.name not in raw or s.name in e.get("live", {}):
                    continue  # a multiplexed signal of another page, or a live one
                want = s.raw_initial if s.raw_initial is not None else 0
                if raw[s.name] != want:
                    r["differ"].append(f"{s.name}: {raw[s.name]} (start value {want})")
        out["messages"][e["name"]] = r
    out["other_frames"] = sum(out["other_ids"].values())
    print(json.dumps(out), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
