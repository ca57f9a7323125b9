#!/usr/bin/env python3
"""Checks the candump log that the kernel-CAN tests captured in the VM (candump -L on vcan0, the
plant's frames) with the real `cantools decode`: every line must decode as a DBC message."""
import subprocess
import sys

dbc, log = sys.argv[1], sys.argv[2]
lines = open(log).read().splitlines()
assert lines, f"{log} is empty"
out = subprocess.run([sys.executable, "-m", "cantools", "decode", "--single-line", dbc],
                     input="\n".join(lines) + "\n", capture_output=True, text=True, check=True).stdout
decoded = [l for l in out.splitlines() if l.strip()]
names = set()
for line in decoded:
    _, _, message = line.partition(" :: ")
    name = message.split("(")[0]
    assert name and "Unknown frame id" not in message, f"cantools could not decode: {line}"
    names.add(name)
assert len(decoded) == len(lines), f"{len(lines)} frames in, {len(decoded)} decoded"
print(f"cantools decode: {len(decoded)} frames from vcan0 decoded ({', '.join(sorted(names))})")
