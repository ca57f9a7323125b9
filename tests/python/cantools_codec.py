"""cantools' view of a DBC, for rollplant's agreement tests.

Usage: cantools_codec.py DBC MODE < request.json > reply.json

MODE describe: no input; replies with every message and signal as cantools parsed them.
MODE decode:   input [{"id": int, "data": "hex"}]; replies [{"name", "signals", "crc_ok"}].
MODE encode:   input [{"name": str, "signals": {name: value}}]; replies [{"data", "signals"}].
               Encodes with strict=False (values beyond [min|max] but inside the raw range are
               allowed, as a faulty ECU would send them); for a protected message (one with a
               Checksum signal) byte 7 is then set to the CRC-8/SAE-J1850 of bytes 0-6, computed
               here independently of rollplant.

The DBC is loaded with strict=True and any warning is an error.
"""

import json
import sys
import warnings

warnings.simplefilter("error")

import cantools  # noqa: E402  (after the warnings filter on purpose)


def crc8_sae_j1850(data: bytes) -> int:
    crc = 0xFF
    for byte in data:
        crc ^= byte
        for _ in range(8):
            crc = ((crc << 1) ^ 0x1D) & 0xFF if crc & 0x80 else (crc << 1) & 0xFF
    return crc ^ 0xFF


def protected(message) -> bool:
    return any(s.name == "Checksum" for s in message.signals)


def as_number(value):
    # NamedSignalValue never appears with decode_choices=False; ints stay ints, floats floats.
    return float(value)


def describe(db):
    return {
        "cantools_version": cantools.__version__,
        "messages": [
            {
                "name": m.name,
                "id": m.frame_id,
                "extended": m.is_extended_frame,
                "dlc": m.length,
                "cycle_time_ms": m.cycle_time,
                "signals": [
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
                        "unit": s.unit,
                        "choices": None
                        if s.choices is None
                        else {str(int(k)): str(v) for k, v in s.choices.items()},
                    }
                    for s in m.signals
                ],
            }
            for m in db.messages
        ],
    }


def decode(db, requests):
    replies = []
    for r in requests:
        data = bytes.fromhex(r["data"])
        m = db.get_message_by_frame_id(r["id"])
        values = m.decode(data, decode_choices=False, scaling=True, allow_truncated=False)
        crc_ok = None
        if protected(m):
            crc_ok = len(data) == 8 and data[7] == crc8_sae_j1850(data[:7])
        replies.append(
            {
                "name": m.name,
                "signals": {k: as_number(v) for k, v in values.items()},
                "crc_ok": crc_ok,
            }
        )
    return replies


def encode(db, requests):
    replies = []
    for r in requests:
        m = db.get_message_by_name(r["name"])
        values = dict(r["signals"])
        if protected(m):
            values.setdefault("Checksum", 0)
        data = bytearray(m.encode(values, scaling=True, padding=False, strict=False))
        if protected(m):
            data[7] = crc8_sae_j1850(bytes(data[:7]))
        decoded = m.decode(bytes(data), decode_choices=False, scaling=True)
        replies.append(
            {
                "data": data.hex().upper(),
                "signals": {k: as_number(v) for k, v in decoded.items()},
            }
        )
    return replies


def main():
    dbc_path, mode = sys.argv[1], sys.argv[2]
    db = cantools.database.load_file(dbc_path, strict=True)
    if mode == "describe":
        reply = describe(db)
    elif mode == "decode":
        reply = decode(db, json.load(sys.stdin))
    elif mode == "encode":
        reply = encode(db, json.load(sys.stdin))
    else:
        raise SystemExit(f"unknown mode {mode!r}")
    json.dump(reply, sys.stdout)


if __name__ == "__main__":
    main()
