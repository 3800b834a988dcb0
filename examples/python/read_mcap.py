#!/usr/bin/env python3
"""Read a run exported with `mrm export RUN_DIR --format mcap` with the `mcap` package, and
check it value by value against the run's ticks.bin (decoded by read_ticks.py, with numpy).

    pip install mcap numpy
    python3 examples/python/read_mcap.py RUN_DIR [RUN_DIR/ticks.mcap]

Prints the channels and their message counts, then `ok: N values match ticks.bin`, or the
first mismatch (exit 1). Non-finite values of ticks.bin (NaN when no command came) are null in
the MCAP's JSON.
"""

import json
import math
import os
import sys

from mcap.reader import make_reader

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from read_ticks import COMMON_FIELDS, read_ticks  # noqa: E402


def same(expected, got):
    expected = float(expected)
    if not math.isfinite(expected):
        return got is None
    return got is not None and float(got) == expected


def main(argv):
    if len(argv) < 2:
        print(__doc__.strip().splitlines()[3], file=sys.stderr)
        return 2
    run_dir = argv[1]
    path = argv[2] if len(argv) > 2 else os.path.join(run_dir, "ticks.mcap")
    log = os.path.join(run_dir, "ticks.bin")
    if not os.path.exists(log):
        log += ".zst"  # [record] compression = "zstd"
    ticks, names, terms = read_ticks(log)
    index = {int(t): k for k, t in enumerate(ticks["tick"])}
    counts, checked, events = {}, 0, 0
    with open(path, "rb") as f:
        for schema, channel, message in make_reader(f).iter_messages():
            counts[channel.topic] = counts.get(channel.topic, 0) + 1
            # The 3D channels (/tf, /scene, /log: the SDK's protobuf messages) and the robot
            # description are checked by examples/foxglove/check_mcap.py.
            if channel.message_encoding != "json" or channel.topic == "/robot_description":
                continue
            body = json.loads(message.data)
            if channel.topic == "/events":
                events += 1
                continue
            k = index[body["tick"]]
            frame = ticks[k]
            if message.log_time != round(float(frame["t"]) * 1e9):
                raise SystemExit(f"{channel.topic} tick {body['tick']}: log_time {message.log_time} against t {frame['t']}")
            if channel.topic == "/plant":
                for field in ["q", "qd", "tau_applied", "tau_s", "contact_torque"]:
                    for j, got in enumerate(body[field]):
                        expected = frame[f"joint{j}"][field]
                        if not same(expected, got):
                            raise SystemExit(f"/plant tick {body['tick']} {field}[{j}]: {got} against {expected}")
                        checked += 1
                continue
            j = names.index(channel.topic[len("/joint/"):])
            rec = frame[f"joint{j}"]
            if body["t"] != float(frame["t"]):
                raise SystemExit(f"{channel.topic} tick {body['tick']}: t {body['t']} against {frame['t']}")
            # The common fields, then the terms this joint's controller declares, by name.
            for field in COMMON_FIELDS + terms[j]:
                if not same(rec[field], body[field]):
                    raise SystemExit(f"{channel.topic} tick {body['tick']} {field}: {body[field]} against {rec[field]}")
                checked += 1
            if body["status"] != int(rec["status"]):
                raise SystemExit(f"{channel.topic} tick {body['tick']} status: {body['status']} against {rec['status']}")
            checked += 1
    for topic in sorted(counts):
        print(f"{topic}: {counts[topic]} messages")
    print(f"ok: {checked} values match ticks.bin; {events} events")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
