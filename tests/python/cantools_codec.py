"""cantools' view of a DBC, for rollplant's codec agreement tests.

Usage: cantools_codec.py DBC MODE < request.json > reply.json

MODE describe:  no input; replies with every message and signal as cantools parsed them.
MODE roundtrip: input [{"name": str, "values": {signal: physical}, "data": "hex"}], where
                "data" is rollplant's encoding of "values". Replies, per case, with cantools'
                own encoding of "values" ("data", hex, the message's length) and cantools'
                decoding of rollplant's bytes ("decoded": {signal: physical}).
                Encodes with strict=False (the values are any the raw bits hold, inside or
                outside [min|max]) and padding=False (unused bits 0, as rollplant writes them);
                decodes with decode_choices=False and allow_truncated=False.

The DBC is loaded with strict=True (UTF-8 if it is valid UTF-8, else Latin-1, as rollplant reads
it) and any warning is an error.
"""

import json
import sys
import warnings

warnings.simplefilter("error")

import cantools  # noqa: E402  (after the warnings filter on purpose)


def as_number(value):
    # Ints stay exact (Python ints are unbounded); floats as they are.
    return value if isinstance(value, int) else float(value)


def describe(db):
    messages = []
    for m in db.messages:
        signals = []
        for s in m.signals:
            signals.append(
                {
                    "name": s.name,
                    "start": s.start,
                    "length": s.length,
                    "little_endian": s.byte_order == "little_endian",
                    "signed": s.is_signed,
                    "is_float": s.is_float,
                    "scale": float(s.scale),
                    "offset": float(s.offset),
                    "min": None if s.minimum is None else float(s.minimum),
                    "max": None if s.maximum is None else float(s.maximum),
                    "unit": s.unit or "",
                    "is_multiplexer": s.is_multiplexer,
                    "multiplexer_signal": s.multiplexer_signal,
                    "multiplexer_ids": s.multiplexer_ids,
                    "raw_initial": None if s.raw_initial is None else as_number(s.raw_initial),
                    "choices": None
                    if s.choices is None
                    else {str(int(k)): str(v) for k, v in s.choices.items()},
                }
            )
        messages.append(
            {
                "name": m.name,
                "id": m.frame_id,
                "extended": m.is_extended_frame,
                "fd": m.is_fd,
                "length": m.length,
                "cycle_time_ms": m.cycle_time,
                "send_type": m.send_type,
                "signals": signals,
            }
        )
    return {"cantools_version": cantools.__version__, "messages": messages}


def roundtrip(db, cases):
    replies = []
    for c in cases:
        m = db.get_message_by_name(c["name"])
        values = {k: v for k, v in c["values"].items()}
        encoded = m.encode(values, scaling=True, padding=False, strict=False)
        data = bytes.fromhex(c["data"])[: m.length]
        decoded = m.decode(data, decode_choices=False, scaling=True, allow_truncated=False)
        replies.append(
            {
                "data": encoded.hex().upper(),
                "decoded": {k: as_number(v) for k, v in decoded.items()},
            }
        )
    return replies


def main():
    dbc_path, mode = sys.argv[1], sys.argv[2]
    # As rollplant reads it: UTF-8 when the file is valid UTF-8, else Latin-1.
    try:
        open(dbc_path, encoding="utf-8").read()
        encoding = "utf-8"
    except UnicodeDecodeError:
        encoding = "latin-1"
    db = cantools.database.load_file(dbc_path, strict=True, encoding=encoding)
    if mode == "describe":
        reply = describe(db)
    elif mode == "roundtrip":
        reply = roundtrip(db, json.load(sys.stdin))
    else:
        raise SystemExit(f"unknown mode {mode!r}")
    json.dump(reply, sys.stdout)


if __name__ == "__main__":
    main()
