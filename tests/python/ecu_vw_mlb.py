#!/usr/bin/env python3
"""A python-can ECU written from dbc/opendbc/vw_mlb.dbc alone (and the stand-in the bus profile
documents for the roll angle), driven by tests/python_ecu_vw_mlb.rs. It plays a steering rule
into a running `rollplant run --bus hil-config/bus/vw-mlb.toml --interface udp_multicast`:

- every 10 ms LWI_01: the steering-wheel angle (rule road-wheel angle times --ratio) as
  magnitude LWI_Lenkradwinkel and sign LWI_VZ_Lenkradwinkel (1 = negative), COUNTER + 1, encoded
  with cantools; the checksum byte LWI_01_CHK written by the autosar-e2e package's AUTOSAR E2E
  Profile 2 (CRC-8H2F with DataID 0x86 for every counter value, opendbc's table), so that
  rollplant's E2E code is checked by an independent implementation;
- it decodes ESP_02 (lateral acceleration in g, yaw rate as magnitude and sign) and ESP_04
  (the roll stand-in: ESP_m_Raddrehz - 32.64 deg) with cantools.

Time 0 is the first LWI_01. Prints one JSON object: the frames sent and received, the decoded
maxima of |roll| and |lateral acceleration| (m/s^2) and their times.
"""

import argparse
import json
import time

import can
import cantools
import e2e

from rule import load_rule  # tests/python/rule.py, beside this script

G = 9.80665
LWI_DATA_IDS = bytes([0x86] * 16)




def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--channel", required=True)
    ap.add_argument("--dbc", required=True)
    ap.add_argument("--rule", required=True)
    ap.add_argument("--duration", type=float, required=True)
    ap.add_argument("--ratio", type=float, default=16.0)
    ap.add_argument("--period", type=float, default=0.01)
    a = ap.parse_args()

    db = cantools.database.load_file(a.dbc, strict=True)
    lwi = db.get_message_by_name("LWI_01")
    esp02 = db.get_message_by_name("ESP_02")
    esp04 = db.get_message_by_name("ESP_04")
    rule = load_rule(a.rule)
    bus = can.Bus(interface="udp_multicast", channel=a.channel, receive_own_messages=False)

    # Wait for the plant.
    deadline = time.monotonic() + 10
    while time.monotonic() < deadline:
        m = bus.recv(0.1)
        if m is not None and m.arbitration_id == esp02.frame_id:
            break
    else:
        raise SystemExit("no ESP_02 from the plant within 10 s")

    sent, counter = 0, 0
    roll, lat = [], []
    gaps, last_sent = [], None  # send gaps longer than two periods, s (Python's own stalls)
    start = time.monotonic()
    next_send = start
    while True:
        now = time.monotonic()
        t = now - start
        if now >= next_send:
            if t > a.duration:
                break
            sw = rule(next_send - start) * a.ratio
            values = {s.name: 0 for s in lwi.signals}
            values.update(
                LWI_Lenkradwinkel=abs(sw),
                LWI_VZ_Lenkradwinkel=1 if sw < 0 else 0,
                COUNTER=counter,
            )
            data = bytearray(lwi.encode(values, scaling=True, strict=True))
            e2e.p02.e2e_p02_protect(data, LWI_DATA_IDS, increment_counter=False)
            bus.send(can.Message(arbitration_id=lwi.frame_id, data=bytes(data), is_extended_id=False))
            sent += 1
            sent_at = time.monotonic()
            if last_sent is not None and sent_at - last_sent > 2 * a.period:
                gaps.append(sent_at - last_sent)
            last_sent = sent_at
            counter = (counter + 1) % 16
            # Late: skip the missed periods (as an ECU's scheduler does), never send a burst.
            next_send = max(next_send + a.period, sent_at - (sent_at - start) % a.period + a.period)
        msg = bus.recv(max(0.0, min(0.002, next_send - time.monotonic())))
        while msg is not None:
            if msg.arbitration_id == esp02.frame_id:
                d = esp02.decode(msg.data, decode_choices=False)
                lat.append((t, d["ESP_Querbeschleunigung"] * G))
            elif msg.arbitration_id == esp04.frame_id:
                d = esp04.decode(msg.data, decode_choices=False)
                roll.append((t, d["ESP_m_Raddrehz"] - 32.64))
            msg = bus.recv(0)
    bus.shutdown()

    def peak(series):
        t, v = max(series, key=lambda p: abs(p[1]))
        return {"time_s": t, "value": v}

    print(json.dumps({
        "sent": sent,
        "send_gaps_ms": [round(g * 1e3, 3) for g in gaps],
        "esp02": len(lat),
        "esp04": len(roll),
        "max_roll_deg": peak(roll),
        "max_lateral_accel_mps2": peak(lat),
    }))


if __name__ == "__main__":
    main()
