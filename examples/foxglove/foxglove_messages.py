"""Helpers shared by the Foxglove examples: decode the SDK's protobuf messages from the schema
an MCAP file or a WebSocket advertisement carries, turn transforms into matrices, and ask
`mrm dynamics` for the forward kinematics of a list of joint positions.

Needs `protobuf` and `numpy` (pip install protobuf numpy).
"""

import json
import subprocess

import numpy as np
from google.protobuf import descriptor_pb2, descriptor_pool, message_factory


def message_class(schema_name, file_descriptor_set):
    """The protobuf class of `schema_name` (e.g. foxglove.FrameTransforms) from the serialized
    FileDescriptorSet that comes with it."""
    files = list(descriptor_pb2.FileDescriptorSet.FromString(file_descriptor_set).file)
    pool = descriptor_pool.DescriptorPool()
    # Dependencies first: add what can be added until everything is in.
    while files:
        left = []
        for f in files:
            try:
                pool.Add(f)
            except (TypeError, KeyError):
                left.append(f)
        if len(left) == len(files):
            raise SystemExit(f"cannot resolve the descriptors of {schema_name}")
        files = left
    return message_factory.GetMessageClass(pool.FindMessageTypeByName(schema_name))


def rotation(q):
    """Rotation matrix of a unit quaternion message (x, y, z, w)."""
    x, y, z, w = q.x, q.y, q.z, q.w
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ])


def world_poses(frame_transforms, base):
    """{frame: (R, p)} in the base frame, composed from a FrameTransforms message."""
    local = {
        t.child_frame_id: (t.parent_frame_id, rotation(t.rotation), np.array([t.translation.x, t.translation.y, t.translation.z]))
        for t in frame_transforms.transforms
    }
    world = {base: (np.eye(3), np.zeros(3))}

    def pose(frame):
        if frame not in world:
            parent, r, p = local[frame]
            rp, pp = pose(parent)
            world[frame] = (rp @ r, rp @ p + pp)
        return world[frame]

    for frame in local:
        pose(frame)
    return world


def dynamics_link_poses(mrm, config, qs):
    """`mrm dynamics --config CONFIG` for every q of `qs`: per q, {link: (R, p)}."""
    lines = "".join(json.dumps({"q": [float(x) for x in q]}) + "\n" for q in qs)
    out = subprocess.run([mrm, "dynamics", "--config", config], input=lines, capture_output=True, text=True, check=True)
    poses = []
    for line in out.stdout.splitlines():
        d = json.loads(line)
        poses.append({lp["link"]: (np.array(lp["R"]), np.array(lp["p"])) for lp in d["link_poses"]})
    return poses
