"""python-can's view of candump log files, for rollplant's log tests.

Usage: candump_python_can.py read FILE           -> JSON list of frames read by can.CanutilsLogReader
       candump_python_can.py write FILE < JSON   -> writes the frames with can.CanutilsLogWriter

A frame is {"timestamp_us": int, "channel": str, "id": int, "extended": bool, "data": "HEX"}.
"""

import json
import sys
import warnings

warnings.simplefilter("error")

import can  # noqa: E402


def read(path):
    frames = []
    for msg in can.CanutilsLogReader(path):
        frames.append(
            {
                # Integer microseconds, so that float formatting cannot blur the comparison.
                "timestamp_us": round(msg.timestamp * 1e6),
                "channel": msg.channel,
                "id": msg.arbitration_id,
                "extended": msg.is_extended_id,
                "data": bytes(msg.data).hex().upper(),
            }
        )
    return frames


def write(path, frames):
    with can.CanutilsLogWriter(path, channel="vcan0") as writer:
        for f in frames:
            writer.on_message_received(
                can.Message(
                    timestamp=f["timestamp_us"] / 1e6,
                    channel=f["channel"],
                    arbitration_id=f["id"],
                    is_extended_id=False,
                    data=bytes.fromhex(f["data"]),
                    is_rx=False,
                )
            )


def main():
    mode, path = sys.argv[1], sys.argv[2]
    if mode == "read":
        json.dump(read(path), sys.stdout)
    elif mode == "write":
        write(path, json.load(sys.stdin))
        json.dump({"written": path}, sys.stdout)
    else:
        raise SystemExit(f"unknown mode {mode!r}")


if __name__ == "__main__":
    main()
