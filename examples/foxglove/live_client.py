#!/usr/bin/env python3
"""A Foxglove WebSocket client for `mrm run ... --view`: joins the live view, subscribes to
topics, and checks what it received against the run's MCAP export.

    pip install websockets mcap
    python3 examples/foxglove/live_client.py ws://127.0.0.1:8765 --topics /tf,/joint/joint2 \\
        --out received.json [--idle] [--timeout 60]
    python3 examples/foxglove/live_client.py --check received.json RUN_DIR/ticks.mcap

The first form connects (retrying until the server is up, at most --timeout s), speaks the
SDK's subprotocol `foxglove.sdk.v1` (or `--subprotocol foxglove.websocket.v1`, the name
Lichtblick offers), subscribes to each topic as it is advertised, and records
every message (topic, log time, payload) until the server closes; `--idle` subscribes to every
topic and then never reads (a client that falls behind). The second form checks that every
recorded message equals, byte for byte, the message of the export on the same topic at the same
log time, and prints `ok: N messages ...`.
"""

import argparse
import asyncio
import base64
import json
import struct
import sys
import time


async def listen(url, topics, idle, timeout, subprotocol):
    import websockets

    deadline = time.monotonic() + timeout
    while True:
        try:
            ws = await websockets.connect(url, subprotocols=[subprotocol], max_queue=4, max_size=None)
            break
        except OSError:
            if time.monotonic() > deadline:
                raise SystemExit(f"{url}: no server within {timeout} s")
            await asyncio.sleep(0.05)
    received, subscriptions, next_id = [], {}, 1
    async with ws:
        try:
            while True:
                frame = await asyncio.wait_for(ws.recv(), timeout=max(1.0, deadline - time.monotonic()))
                if isinstance(frame, str):
                    msg = json.loads(frame)
                    if msg.get("op") == "advertise":
                        subs = []
                        for ch in msg["channels"]:
                            if idle or ch["topic"] in topics:
                                subscriptions[next_id] = ch["topic"]
                                subs.append({"id": next_id, "channelId": ch["id"]})
                                next_id += 1
                        if subs:
                            await ws.send(json.dumps({"op": "subscribe", "subscriptions": subs}))
                            if idle:
                                # Never read again: the server must drop, not wait.
                                await asyncio.sleep(timeout)
                                return received
                    continue
                if frame[0] == 0x01:
                    sub, log_time = struct.unpack_from("<IQ", frame, 1)
                    received.append({"topic": subscriptions[sub], "log_time": log_time,
                                     "payload": base64.b64encode(frame[13:]).decode()})
        except (asyncio.TimeoutError, websockets.ConnectionClosed):
            pass
    return received


def check(received_path, mcap_path):
    from mcap.reader import make_reader

    received = json.load(open(received_path))
    wanted = {(m["topic"], m["log_time"]) for m in received}
    exported = {}
    with open(mcap_path, "rb") as f:
        for _, channel, message in make_reader(f).iter_messages():
            key = (channel.topic, message.log_time)
            if key in wanted:
                exported[key] = bytes(message.data)
    by_topic = {}
    for m in received:
        key = (m["topic"], m["log_time"])
        if key not in exported:
            raise SystemExit(f"{m['topic']} at {m['log_time']} ns: not in the export")
        if base64.b64decode(m["payload"]) != exported[key]:
            raise SystemExit(f"{m['topic']} at {m['log_time']} ns: differs from the export")
        by_topic[m["topic"]] = by_topic.get(m["topic"], 0) + 1
    counts = ", ".join(f"{t} {n}" for t, n in sorted(by_topic.items()))
    print(f"ok: {len(received)} messages equal the export's ({counts})")


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("url", nargs="?")
    ap.add_argument("--topics", default="/tf")
    ap.add_argument("--out")
    ap.add_argument("--idle", action="store_true")
    ap.add_argument("--timeout", type=float, default=60.0)
    ap.add_argument("--subprotocol", default="foxglove.sdk.v1",
                    help="the name to offer: foxglove.sdk.v1 (the SDK's), foxglove.websocket.v1 (Lichtblick's)")
    ap.add_argument("--check", nargs=2, metavar=("RECEIVED", "MCAP"))
    args = ap.parse_args()
    if args.check:
        check(*args.check)
        return 0
    received = asyncio.run(listen(args.url, set(args.topics.split(",")), args.idle, args.timeout, args.subprotocol))
    if args.out:
        json.dump(received, open(args.out, "w"))
    print(f"received {len(received)} messages")
    return 0


if __name__ == "__main__":
    sys.exit(main())
