#!/usr/bin/env python3
"""Check the 3D channels of `mrm export RUN --format mcap` against independent computations.

    pip install mcap protobuf numpy
    python3 examples/foxglove/check_mcap.py RUN_DIR [--mcap FILE] [--mrm PATH] [--tf-rate HZ]

- the channels' schema names are the SDK's (`foxglove.FrameTransforms` on /tf, `foxglove.Log`
  on /log, `foxglove.SceneUpdate` on /scene for a run with obstacles), `/robot_description`
  carries the URDF that is also attached as `robot.urdf`;
- /tf has one message per sampled tick (every round(1 / (rate * period)) ticks), stamped with
  the tick's simulated time, and each link's pose composed from it equals the forward
  kinematics of `mrm dynamics --config RUN_DIR/config.toml` at the logged q (ticks.bin) to 1e-12;
- every JSON channel's schema is one that Foxglove's and Lichtblick's JSON Schema reader accepts
  (one type name per field, typed array items: a type list such as ["number", "null"] makes
  them refuse the channel);
- /log has one line per line of events.jsonl, an event with a tick at that tick's time, every
  other within the run, `run_finished` at the log's last tick;
- /scene (a run with obstacles) draws every obstacle in every message (a viewer that seeks
  shows the topic's last message only) and says at how many samples a probe
  point was in contact: the samples where any joint's logged contact torque is non-zero.

Prints `ok: ...` with the largest pose difference, or the first mismatch (exit 1).
"""

import argparse
import json
import os
import sys

import numpy as np
from mcap.reader import make_reader

here = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, here)
sys.path.insert(0, os.path.join(here, "..", "python"))
from foxglove_messages import dynamics_link_poses, message_class, world_poses  # noqa: E402
from read_ticks import read_ticks  # noqa: E402

TOLERANCE = 1e-12
READABLE_TYPES = {"number", "integer", "string", "boolean", "object", "array"}


def unreadable(schema, path):
    """The first field of a JSON Schema that Foxglove's reader refuses, or None."""
    kind = schema.get("type")
    if not isinstance(kind, str) or kind not in READABLE_TYPES:
        return f"{path}: type {kind!r}"
    if kind == "array":
        return unreadable(schema.get("items", {}), path + "[]")
    for key, sub in schema.get("properties", {}).items():
        bad = unreadable(sub, f"{path}.{key}")
        if bad:
            return bad
    return None


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("run_dir")
    ap.add_argument("--mcap")
    ap.add_argument("--mrm", default="mrm")
    ap.add_argument("--tf-rate", type=float, default=100.0)
    args = ap.parse_args()
    run = args.run_dir
    path = args.mcap or os.path.join(run, "ticks.mcap")
    log = os.path.join(run, "ticks.bin")
    if not os.path.exists(log):
        log += ".zst"
    ticks, names, _ = read_ticks(log)
    plant = json.load(open(os.path.join(run, "spec", "plant.json")))
    period = plant["plant"]["control_period_s"]
    base = plant["plant"]["model"]["base_link"]
    links = [j["link_name"] for j in plant["plant"]["model"]["joints"]]
    stride = max(1, round(1.0 / (args.tf_rate * period)))
    by_tick = {int(t): k for k, t in enumerate(ticks["tick"])}

    tf, logs, description, schemas, classes = [], [], None, {}, {}
    obstacles, contact_samples = set(), 0
    with open(path, "rb") as f:
        reader = make_reader(f)
        attachments = {a.name: a.data for a in reader.iter_attachments()}
    with open(path, "rb") as f:
        for schema, channel, message in make_reader(f).iter_messages():
            if channel.topic not in schemas and schema.encoding == "jsonschema":
                bad = unreadable(json.loads(schema.data), channel.topic)
                if bad:
                    raise SystemExit(f"schema {schema.name} of {bad}: Foxglove's JSON Schema reader refuses it")
            schemas[channel.topic] = schema.name
            if channel.topic == "/tf":
                if schema.name not in classes:
                    classes[schema.name] = message_class(schema.name, schema.data)
                tf.append((message.log_time, classes[schema.name].FromString(message.data)))
            elif channel.topic == "/scene":
                if schema.name not in classes:
                    classes[schema.name] = message_class(schema.name, schema.data)
                drawn = set()
                for entity in classes[schema.name].FromString(message.data).entities:
                    if entity.id.startswith("obstacle/"):
                        drawn.add(entity.id)
                    elif entity.id == "contacts" and len(entity.spheres) > 0:
                        contact_samples += 1
                if len(drawn) != len(plant["plant"].get("obstacles", [])):
                    # A viewer that seeks shows the topic's last message only.
                    raise SystemExit(f"/scene at {message.log_time} ns draws {len(drawn)} obstacles, not every one")
                obstacles |= drawn
            elif channel.topic == "/log":
                logs.append(message.log_time)
            elif channel.topic == "/robot_description":
                description = json.loads(message.data)["data"]
    expect = {"/tf": "foxglove.FrameTransforms", "/log": "foxglove.Log", "/robot_description": "std_msgs/msg/String"}
    if plant["plant"].get("obstacles"):
        expect["/scene"] = "foxglove.SceneUpdate"
    for topic, name in expect.items():
        if schemas.get(topic) != name:
            raise SystemExit(f"{topic}: schema {schemas.get(topic)!r}, expected {name!r}")
    if description is None or attachments.get("robot.urdf", b"").decode() != description:
        raise SystemExit("/robot_description is missing or differs from the robot.urdf attachment")
    if len(obstacles) != len(plant["plant"].get("obstacles", [])):
        raise SystemExit(f"/scene draws {len(obstacles)} obstacles, the run has {len(plant['plant'].get('obstacles', []))}")
    if obstacles:
        touching = sum(1 for t in ticks if int(t["tick"]) % stride == 0
                       and any(float(t[f"joint{j}"]["contact_torque"]) != 0.0 for j in range(len(names))))
        if touching != contact_samples:
            raise SystemExit(f"/scene shows a contact at {contact_samples} samples, the log a contact torque at {touching}")
    events = [json.loads(line) for line in open(os.path.join(run, "events.jsonl")) if line.strip()]
    if len(logs) != len(events):
        raise SystemExit(f"/log has {len(logs)} messages, events.jsonl {len(events)} lines")
    end = round(float(ticks["t"][-1]) * 1e9)
    logged = sorted(logs)
    if logged[0] < 0 or logged[-1] > end:
        raise SystemExit(f"/log spans {logged[0]}..{logged[-1]} ns, the run 0..{end}")
    # The reader yields messages in log-time order; match each event's expected time.
    expected = [round(e["tick"] * period * 1e9) for e in events if "tick" in e]
    expected += [end for e in events if e["kind"] == "run_finished"]
    missing = [t for t in expected if t not in set(logs)]
    if missing:
        raise SystemExit(f"/log has no line at {missing[0]} ns (an event's tick, or the end of the log)")

    sampled = [int(t) for t in ticks["tick"] if int(t) % stride == 0]
    if len(tf) != len(sampled):
        raise SystemExit(f"/tf has {len(tf)} messages, expected {len(sampled)} (every {stride} ticks)")
    qs = []
    for (log_time, _), tick in zip(tf, sampled):
        frame = ticks[by_tick[tick]]
        if log_time != round(float(frame["t"]) * 1e9):
            raise SystemExit(f"/tf at tick {tick}: log time {log_time}, t {frame['t']}")
        qs.append([float(frame[f"joint{j}"]["q"]) for j in range(len(names))])
    reference = dynamics_link_poses(args.mrm, os.path.join(run, "config.toml"), qs)
    worst = 0.0
    for (log_time, msg), ref, tick in zip(tf, reference, sampled):
        got = world_poses(msg, base)
        for link in links:
            r, p = got[link]
            rr, pr = ref[link]
            worst = max(worst, float(np.abs(r - rr).max()), float(np.abs(p - pr).max()))
            if worst > TOLERANCE:
                raise SystemExit(f"/tf at tick {tick}: {link} differs from mrm dynamics by {worst:.3e}")
    print(f"/tf: {len(tf)} messages (every {stride} ticks); /log: {len(logs)}; channels: {', '.join(sorted(schemas))}")
    if obstacles:
        print(f"/scene: {len(obstacles)} obstacles, a contact at {contact_samples} of {len(tf)} samples")
    print(f"ok: {len(tf) * len(links)} link poses match mrm dynamics (largest difference {worst:.1e}, tolerance {TOLERANCE:.0e})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
