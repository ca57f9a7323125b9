"""A python-can peer for rollplant's udp_multicast transport (driven by tests/udp_python.rs).

Opens python-can's own `udp_multicast` Bus, prints READY, waits for GO on stdin, then at the same
time sends --count frames with ID --send-id at --rate Hz (data: the sequence number as u16 LE,
then 6 bytes of pattern) and receives what rollplant sends with ID --expect-id. Then it sends the
odd ones out the plant must not take as frames: an error frame, an extended-ID frame, a remote
frame and a frame with an ID outside the plant's filter. Prints one JSON line with what it saw.
"""

import argparse
import json
import sys
import threading
import time

import can


def payload(seq: int) -> bytes:
    return seq.to_bytes(2, "little") + bytes((seq * 7 + k) & 0xFF for k in range(6))


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--channel", required=True)
    ap.add_argument("--count", type=int, required=True)
    ap.add_argument("--rate", type=float, required=True)
    ap.add_argument("--send-id", type=lambda s: int(s, 0), required=True)
    ap.add_argument("--expect-id", type=lambda s: int(s, 0), required=True)
    ap.add_argument("--expect-count", type=int, required=True)
    ap.add_argument("--linger", type=float, default=2.0)
    args = ap.parse_args()

    bus = can.Bus(interface="udp_multicast", channel=args.channel)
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
