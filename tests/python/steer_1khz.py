#!/usr/bin/env python3
"""A plain 1 kHz python-can ECU for the plant's arrival-time tests (tests/arrival_udp.rs).

Sends STEER_CMD (cantools from dbc/rollplant.dbc, Counter +1 mod 16, CRC-8/SAE-J1850 in byte 7)
every 1 ms on python-can's `udp_multicast` bus for `--duration` seconds, on absolute deadlines
(time.monotonic_ns, CLOCK_MONOTONIC, the plant's clock too). With `--junk-rate N` a thread blasts
N malformed datagrams per second onto the same group from a plain UDP socket, in bursts of
`--junk-burst` datagrams (a burst of more than 64 in well under a millisecond is what once
stopped the plant's reading); `--junk-only` does only that, as a process of its own.

Python is not a real-time sender: the script measures its own send gaps and reports them, so
the test can tell the plant's verdicts from the ECU's own pauses. Prints one JSON object:
sent, junk_sent, max_gap_ms, the gaps longer than 14 ms / 16 ms / 50 ms (each as a count and
the first few [at_s, gap_ms]), and the send time of the first and last frame (monotonic s).
"""

import argparse
import json
import socket
import sys
import threading
import time

import can
import cantools


def crc8_sae_j1850(data: bytes) -> int:
    crc = 0xFF
    for b in data:
        crc ^= b
        for _ in range(8):
            crc = ((crc << 1) ^ 0x1D) & 0xFF if crc & 0x80 else (crc << 1) & 0xFF
    return crc ^ 0xFF


def junk(group, port, rate, burst, stop, counter):
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.setsockopt(socket.IPPROTO_IP, socket.IP_MULTICAST_TTL, 1)
    s.setsockopt(socket.IPPROTO_IP, socket.IP_MULTICAST_LOOP, 1)
    # Not msgpack at all, msgpack of the wrong shape, and a truncated python-can message.
    payloads = [b"\xc1" * 40, b"\x93\x01\x02\x03", b"\x85\xa9timestamp", b"junk" * 30]
    period = burst / rate
    next_t = time.monotonic()
    k = 0
    while not stop.is_set():
        for _ in range(burst):
            try:
                s.sendto(payloads[k % len(payloads)], (group, port))
                counter[0] += 1
            except OSError:
                counter[1] += 1
            k += 1
        next_t += period
        d = next_t - time.monotonic()
        if d > 0:
            time.sleep(d)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--channel", required=True)
    ap.add_argument("--port", type=int, default=43113)
    ap.add_argument("--dbc", required=True)
    ap.add_argument("--duration", type=float, default=2.0)
    ap.add_argument("--junk-rate", type=float, default=0.0)
    ap.add_argument("--junk-burst", type=int, default=200)
    ap.add_argument("--junk-only", action="store_true",
                    help="only blast junk for --duration s (a process of its own, so that the "
                         "ECU's sends do not wait for it on the GIL)")
    a = ap.parse_args()
    if a.junk_only:
        stop = threading.Event()
        count = [0, 0]
        timer = threading.Timer(a.duration, stop.set)
        timer.start()
        junk(a.channel, a.port, a.junk_rate, a.junk_burst, stop, count)
        print(json.dumps({"junk_sent": count[0], "junk_send_errors": count[1]}))
        return 0

    db = cantools.database.load_file(a.dbc)
    msg = db.get_message_by_name("STEER_CMD")
    bus = can.Bus(interface="udp_multicast", channel=a.channel, port=a.port,
                  receive_own_messages=False)
    stop = threading.Event()
    junk_count = [0, 0]
    t = None
    if a.junk_rate > 0:
        t = threading.Thread(target=junk, args=(a.channel, a.port, a.junk_rate, a.junk_burst,
                                                stop, junk_count), daemon=True)
        t.start()

    period = 1_000_000
    n = int(round(a.duration * 1000))
    counter = 15
    sends = []
    start = time.monotonic_ns() + 5 * period
    for i in range(n):
        deadline = start + i * period
        d = deadline - time.monotonic_ns()
        if d > 0:
            time.sleep(d / 1e9)
        counter = (counter + 1) % 16
        deg = 2.0 * ((i // 500) % 2)  # a 1 Hz square wave, 0 / 2 deg
        data = bytearray(msg.encode({"RoadWheelAngle": deg, "Counter": counter, "Checksum": 0}))
        data[7] = crc8_sae_j1850(bytes(data[:7]))
        bus.send(can.Message(arbitration_id=msg.frame_id, data=bytes(data), is_extended_id=False))
        sends.append(time.monotonic_ns())
    stop.set()
    if t is not None:
        t.join(timeout=2)
    bus.shutdown()

    gaps = [(sends[i - 1], (sends[i] - sends[i - 1]) / 1e6) for i in range(1, len(sends))]

    def over(ms):
        g = [(round(at / 1e9, 6), round(gap, 3)) for at, gap in gaps if gap > ms]
        return {"count": len(g), "first": g[:10]}

    print(json.dumps({
        "sent": len(sends),
        "junk_sent": junk_count[0],
        "junk_send_errors": junk_count[1],
        "max_gap_ms": round(max(g for _, g in gaps), 3) if gaps else 0.0,
        "gaps_over_14ms": over(14.0),
        "gaps_over_16ms": over(16.0),
        "gaps_over_50ms": over(50.0),
        "first_send_s": sends[0] / 1e9 if sends else None,
        "last_send_s": sends[-1] / 1e9 if sends else None,
    }))
    return 0


if __name__ == "__main__":
    sys.exit(main())
