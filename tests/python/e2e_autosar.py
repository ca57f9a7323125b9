"""The autosar-e2e package's AUTOSAR E2E Profile 1 and 2 checksums, for rollplant's E2E test.

Input [{"profile": "p1"|"p2", "data": "hex", "data_id": int, "data_ids": "hex"}] on stdin, the
checksum in byte 0 and the counter in the low nibble of byte 1 (the profiles' default layout);
replies with the checksum byte the package writes, per case.
"""

import json
import sys

import e2e

replies = []
for c in json.load(sys.stdin):
    data = bytearray(bytes.fromhex(c["data"]))
    if c["profile"] == "p1":
        e2e.p01.e2e_p01_protect(data, c["data_id"], increment_counter=False)
    else:
        e2e.p02.e2e_p02_protect(data, bytes.fromhex(c["data_ids"]), increment_counter=False)
    replies.append(data[0])
json.dump(replies, sys.stdout)
