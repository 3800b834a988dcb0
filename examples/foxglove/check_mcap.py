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
- /log has one line per line of events.jsonl;
- /scene (a run with obstacles) draws every obstacle once and says at how many samples a probe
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

    tf, logs, description, schemas, classes = [], 0, None, {}, {}
    obstacles, contact_samples = set(), 0
    with open(path, "rb") as f:
        reader = make_reader(f)
        attachments = {a.name: a.data for a in reader.iter_attachments()}
    with open(path, "rb") as f:
        for schema, channel, message in make_reader(f).iter_messages():
            schemas[channel.topic] = schema.name
            if channel.topic == "/tf":
                if schema.name not in classes:
                    classes[schema.name] = message_class(schema.name, schema.data)
                tf.append((message.log_time, classes[schema.name].FromString(message.data)))
            elif channel.topic == "/scene":
                if schema.name not in classes:
                    classes[schema.name] = message_class(schema.name, schema.data)
                for entity in classes[schema.name].FromString(message.data).entities:
                    if entity.id.startswith("obstacle/"):
                        obstacles.add(entity.id)
                    elif entity.id == "contacts" and len(entity.spheres) > 0:
                        contact_samples += 1
            elif channel.topic == "/log":
                logs += 1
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
    events = sum(1 for line in open(os.path.join(run, "events.jsonl")) if line.strip())
    if logs != events:
        raise SystemExit(f"/log has {logs} messages, events.jsonl {events} lines")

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
    print(f"/tf: {len(tf)} messages (every {stride} ticks); /log: {logs}; channels: {', '.join(sorted(schemas))}")
    if obstacles:
        print(f"/scene: {len(obstacles)} obstacles, a contact at {contact_samples} of {len(tf)} samples")
    print(f"ok: {len(tf) * len(links)} link poses match mrm dynamics (largest difference {worst:.1e}, tolerance {TOLERANCE:.0e})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
