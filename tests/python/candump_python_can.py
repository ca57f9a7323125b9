"""python-can's and cantools' view of candump log files, for rollplant's log tests.

Usage: candump_python_can.py read FILE           -> JSON list of frames read by can.CanutilsLogReader
       candump_python_can.py write FILE < JSON   -> writes the frames with can.CanutilsLogWriter
       candump_python_can.py cantools FILE       -> JSON list of frames read by cantools.logreader

A frame is {"timestamp_us": int, "channel": str, "id": int, "extended": bool, "fd": bool,
"brs": bool, "data": "HEX"}; on writing, "extended", "fd" and "brs" default to false. cantools'
reader has no CAN FD flags (it reads the data of `ID##<flags>DATA` lines and drops the flags), so
its frames carry only "timestamp_us", "channel", "id", "extended", "remote" and "data".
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
                "fd": msg.is_fd,
                "brs": msg.bitrate_switch,
                "esi": msg.error_state_indicator,
                "remote": msg.is_remote_frame,
                "error": msg.is_error_frame,
                "dlc": msg.dlc,
                "data": bytes(msg.data).hex().upper(),
            }
        )
    return frames


def read_cantools(path):
    import datetime

    import cantools.logreader

    frames = []
    with open(path) as f:
        for _line, frame in cantools.logreader.Parser(f, tz=datetime.timezone.utc).iterlines():
            frames.append(
                {
                    "timestamp_us": round(frame.timestamp.timestamp() * 1e6),
                    "channel": frame.channel,
                    "id": frame.frame_id,
                    "extended": frame.is_extended_frame,
                    "remote": frame.is_remote_frame,
                    "data": frame.data.hex().upper(),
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
                    is_extended_id=f.get("extended", False),
                    is_fd=f.get("fd", False),
                    bitrate_switch=f.get("brs", False),
                    data=bytes.fromhex(f["data"]),
                    is_rx=False,
                    check=True,
                )
            )


def main():
    mode, path = sys.argv[1], sys.argv[2]
    if mode == "read":
        json.dump(read(path), sys.stdout)
    elif mode == "cantools":
        json.dump(read_cantools(path), sys.stdout)
    elif mode == "write":
        write(path, json.load(sys.stdin))
        json.dump({"written": path}, sys.stdout)
    else:
        raise SystemExit(f"unknown mode {mode!r}")


if __name__ == "__main__":
    main()
