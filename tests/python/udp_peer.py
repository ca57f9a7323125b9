"""A python-can peer for rollplant's udp_multicast transport (driven by
tests/transport_udp_python.rs).

Opens python-can's own `udp_multicast` Bus, prints READY, waits for GO on stdin, then at the same
time sends --count frames with ID --send-id at --rate Hz (data: the sequence number as u16 LE,
then 6 bytes of pattern) and receives what rollplant sends with ID --expect-id. Then it sends the
odd ones out the plant must not take as frames: an error frame, an extended-ID frame, a remote
frame and a frame with an ID outside the plant's filter. Prints one JSON line with what it saw.

With --mode fd it instead sends the extended-ID and CAN FD frames of FD_FRAMES (python-can's
bus has fd=True by default), then an end marker, and reports every frame it received from
rollplant (all but its own, told apart by ID) until rollplant's end marker: one JSON line with
"sent" and "received", each frame as {id, extended, fd, brs, esi, dlc, data (hex)}.
"""

import argparse
import json
import sys
import threading
import time

import can


def payload(seq: int) -> bytes:
    return seq.to_bytes(2, "little") + bytes((seq * 7 + k) & 0xFF for k in range(6))


# What python-can sends in --mode fd: (arbitration_id, is_extended_id, is_fd, bitrate_switch, data).
FD_FRAMES = [
    (0x18DAF110, True, False, False, bytes(range(1, 9))),
    (0x123, False, True, True, bytes((i * 7 + 3) & 0xFF for i in range(64))),
    (0x1FFFFFFF, True, True, False, bytes(range(0xF0, 0xFC))),
    (0x00000123, True, True, True, bytes((255 - i) for i in range(64))),
]
PY_END = (0x7FE, False, False, False, b"\xff")
# IDs of python's own frames, which come back to it (python-can does not filter its echoes).
PY_IDS = {(f[0], f[1]) for f in FD_FRAMES + [PY_END]}
# rollplant's end marker.
RP_END = (0x7FD, False)


def as_json(msg: can.Message) -> dict:
    return {
        "id": msg.arbitration_id,
        "extended": msg.is_extended_id,
        "fd": msg.is_fd,
        "brs": msg.bitrate_switch,
        "esi": msg.error_state_indicator,
        "dlc": msg.dlc,
        "data": bytes(msg.data).hex().upper(),
        "error": msg.is_error_frame,
        "remote": msg.is_remote_frame,
    }


def fd_mode(bus: can.BusABC) -> int:
    received = []
    done = threading.Event()

    def receive():
        deadline = time.monotonic() + 30
        while time.monotonic() < deadline:
            msg = bus.recv(timeout=0.05)
            if msg is None or (msg.arbitration_id, msg.is_extended_id) in PY_IDS:
                continue
            if (msg.arbitration_id, msg.is_extended_id) == RP_END:
                done.set()
                return
            received.append(as_json(msg))

    rx = threading.Thread(target=receive)
    rx.start()
    print("READY", flush=True)
    if sys.stdin.readline().strip() != "GO":
        return 2
    sent = []
    for arb, ext, fd, brs, data in FD_FRAMES + [PY_END]:
        msg = can.Message(
            arbitration_id=arb,
            is_extended_id=ext,
            is_fd=fd,
            bitrate_switch=brs,
            data=data,
            check=True,
        )
        bus.send(msg)
        sent.append(as_json(msg))
        time.sleep(0.001)
    rx.join()
    bus.shutdown()
    print(
        json.dumps(
            {
                "python_can": can.__version__,
                "sent": sent[:-1],
                "received": received,
                "end_marker": done.is_set(),
            }
        ),
        flush=True,
    )
    return 0


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--channel", required=True)
    ap.add_argument("--mode", choices=["stream", "fd"], default="stream")
    ap.add_argument("--count", type=int, default=0)
    ap.add_argument("--rate", type=float, default=1000.0)
    ap.add_argument("--send-id", type=lambda s: int(s, 0), default=0x100)
    ap.add_argument("--expect-id", type=lambda s: int(s, 0), default=0x200)
    ap.add_argument("--expect-count", type=int, default=0)
    ap.add_argument("--linger", type=float, default=2.0)
    args = ap.parse_args()

    bus = can.Bus(interface="udp_multicast", channel=args.channel)
    if args.mode == "fd":
        return fd_mode(bus)
    got = []
    bad = []
    done_sending = threading.Event()

    def receive():
        last = time.monotonic()
        while True:
            msg = bus.recv(timeout=0.05)
            now = time.monotonic()
            if msg is None:
                if len(got) >= args.expect_count or (
                    done_sending.is_set() and now - last > args.linger
                ):
                    return
                continue
            last = now
            if msg.arbitration_id != args.expect_id:
                continue  # our own frames come back to us (python-can does not filter them)
            seq = int.from_bytes(msg.data[:2], "little")
            ok = (
                not msg.is_extended_id
                and not msg.is_error_frame
                and not msg.is_remote_frame
                and not msg.is_fd
                and msg.dlc == 8
                and bytes(msg.data) == payload(seq)
            )
            (got if ok else bad).append(seq)

    rx = threading.Thread(target=receive)
    rx.start()
    print("READY", flush=True)
    if sys.stdin.readline().strip() != "GO":
        return 2

    period = 1.0 / args.rate
    start = time.perf_counter()
    for seq in range(args.count):
        deadline = start + seq * period
        delay = deadline - time.perf_counter()
        if delay > 0:
            time.sleep(delay)
        bus.send(
            can.Message(arbitration_id=args.send_id, data=payload(seq), is_extended_id=False)
        )
    send_duration = time.perf_counter() - start
    bus.send(
        can.Message(
            arbitration_id=0x020 | 0x040,  # CAN_ERR_ACK | CAN_ERR_BUSOFF
            is_error_frame=True,
            data=bytes(8),
            is_extended_id=False,
        )
    )
    bus.send(can.Message(arbitration_id=args.send_id, data=b"\x01", is_extended_id=True))
    bus.send(
        can.Message(
            arbitration_id=args.send_id, is_remote_frame=True, dlc=8, is_extended_id=False
        )
    )
    bus.send(can.Message(arbitration_id=0x7FE, data=b"\x02", is_extended_id=False))
    bus.send(  # end marker: tells rollplant all odd ones were sent
        can.Message(arbitration_id=args.send_id, data=b"\xff", is_extended_id=False)
    )
    done_sending.set()
    rx.join()
    bus.shutdown()
    in_order = all(a < b for a, b in zip(got, got[1:]))
    print(
        json.dumps(
            {
                "python_can": can.__version__,
                "sent": args.count,
                "send_duration_s": round(send_duration, 3),
                "received": len(got),
                "distinct": len(set(got)),
                "bad": len(bad),
                "in_order": in_order,
            }
        ),
        flush=True,
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
