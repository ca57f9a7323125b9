"""A Foxglove WebSocket protocol v1 viewer written from the public specification
(github.com/foxglove/ws-protocol, docs/spec.md), with the `websockets` package: not the
Foxglove SDK, and not the server's WebSocket library.

Usage: foxglove_client.py URL TIMEOUT_S TOPIC=SUBSCRIPTION_ID...

Prints `ready` on stderr once loaded, then connects (retrying until TIMEOUT_S while the server is not up yet), offering the subprotocol
`foxglove.websocket.v1`, reads `serverInfo` and `advertise`, subscribes to the named topics with
the given subscription ids and collects every binary `messageData` (opcode 0x01: u32 LE
subscription id, u64 LE timestamp, payload) until the server closes the connection or
TIMEOUT_S passes. Prints one JSON object: the negotiated subprotocol, the serverInfo, the
advertised channels, every other JSON message, and the messages as
[subscription id, timestamp, payload decoded as JSON].
"""

import json
import struct
import sys
import time

from websockets.exceptions import ConnectionClosed
from websockets.sync.client import connect

SUBPROTOCOL = "foxglove.websocket.v1"


def main():
    url, timeout = sys.argv[1], float(sys.argv[2])
    wanted = dict(a.split("=") for a in sys.argv[3:])
    deadline = time.monotonic() + timeout
    # Imports done: the caller may start the server now.
    print("ready", file=sys.stderr, flush=True)
    ws = None
    while ws is None:
        try:
            ws = connect(url, subprotocols=[SUBPROTOCOL], open_timeout=2, max_size=None)
        except OSError:
            if time.monotonic() > deadline:
                raise
            time.sleep(0.01)
    out = {"subprotocol": ws.subprotocol, "others": [], "messages": []}
    with ws:
        info = json.loads(ws.recv(timeout=5))
        out["serverInfo"] = info
        advertise = json.loads(ws.recv(timeout=5))
        out["advertise"] = advertise
        by_topic = {c["topic"]: c for c in advertise["channels"]}
        subs = [
            {"id": int(sid), "channelId": by_topic[topic]["id"]}
            for topic, sid in wanted.items()
        ]
        ws.send(json.dumps({"op": "subscribe", "subscriptions": subs}))
        try:
            while time.monotonic() < deadline:
                m = ws.recv(timeout=max(deadline - time.monotonic(), 0.01))
                if isinstance(m, str):
                    out["others"].append(json.loads(m))
                    continue
                op = m[0]
                if op != 0x01:
                    out["others"].append({"binary_opcode": op})
                    continue
                sid, ts = struct.unpack_from("<IQ", m, 1)
                out["messages"].append([sid, ts, json.loads(m[13:])])
        except (ConnectionClosed, TimeoutError):
            pass
    json.dump(out, sys.stdout)


if __name__ == "__main__":
    main()
