#!/usr/bin/env python3
"""Read a run's ticks.bin with numpy, without the CSV.

    python3 examples/python/read_ticks.py RUN_DIR/ticks.bin            # a summary per joint
    python3 examples/python/read_ticks.py RUN_DIR/ticks.bin --json     # the same as JSON

As a module: `ticks, names = read_ticks(path)`; `ticks["joints"]["q"][:, j]` is joint j's
position over the run (rad), `ticks["t"]` the simulated time (s). Field names and units are
those of ticks.csv (docs/outputs.md).

ticks.bin is a header line `MRMLOG v1 <json>\\n` and then fixed-size frames: a little-endian
u32 byte count, then the record (bincode, fixed-width little-endian): tick u64, t f64, the joint
count u64, and per joint 38 f64 and a u32 status. A truncated last frame (a crash while writing)
is ignored, as the Rust reader does.

A compressed log (`[record] compression = "zstd"`, RUN_DIR/ticks.bin.zst) is the same bytes in
one zstd stream: it is read through the `zstandard` package (pip install zstandard) or, without
it, through the `zstd` command line tool. Either decompresses what a killed writer left, up to
the last flush.
"""

import json
import sys

import numpy as np

# The per-joint record, in order (docs/protocol.md, "Run log").
JOINT_FIELDS = [
    "q", "qd", "qdd", "q_des", "qd_des", "tau_cmd", "tau_applied", "tau_s", "tau_s_true",
    "friction", "contact_torque", "encoder", "e", "e_dot", "s", "u1", "u2f", "u2h", "u3",
    "probe", "p_hat", "s_dot", "hji_residual",
]

JOINT_DTYPE = np.dtype(
    [(f, "<f8") for f in JOINT_FIELDS]
    + [("critic_weights", "<f8", (5,)), ("actor_weights", "<f8", (5,)), ("disturbance_weights", "<f8", (5,)), ("status", "<u4")]
)
assert JOINT_DTYPE.itemsize == 308

# Status bits (docs/outputs.md).
COMMAND_APPLIED, FALLBACK_HOLD, FALLBACK_SAFE, SATURATED, REJECTED, AGENT_DOWN = 1, 2, 4, 8, 16, 32


def frame_dtype(joints):
    return np.dtype([("len", "<u4"), ("tick", "<u8"), ("t", "<f8"), ("n", "<u8"), ("joints", JOINT_DTYPE, (joints,))])


ZSTD_MAGIC = b"\x28\xb5\x2f\xfd"


def decompress(data):
    """The bytes of a zstd stream, as far as they decode (an unfinished stream is cut, not refused)."""
    try:
        import zstandard
    except ImportError:
        import subprocess

        # `zstd -dc` writes what it decoded before it reports an unfinished stream.
        return subprocess.run(["zstd", "-dcq"], input=data, capture_output=True).stdout
    out = bytearray()
    reader = zstandard.ZstdDecompressor().stream_reader(data, read_across_frames=True)
    try:
        while chunk := reader.read(1 << 20):
            out += chunk
    except zstandard.ZstdError:
        pass
    return bytes(out)


def read_ticks(path):
    """(structured array of every complete frame, joint names)."""
    with open(path, "rb") as f:
        data = f.read()
    if data[:4] == ZSTD_MAGIC:
        data = decompress(data)
    nl = data.index(b"\n")
    header = data[:nl].decode()
    if not header.startswith("MRMLOG v1 "):
        raise ValueError(f"{path}: not an mrm tick log")
    meta = json.loads(header[len("MRMLOG v1 "):])
    names = meta["joints"]
    dtype = frame_dtype(len(names))
    body = data[nl + 1:]
    count = len(body) // dtype.itemsize
    ticks = np.frombuffer(body, dtype=dtype, count=count)
    if count and not (ticks["len"] == dtype.itemsize - 4).all():
        raise ValueError(f"{path}: frame sizes differ from {dtype.itemsize - 4} bytes")
    return ticks, names


def main(argv):
    if len(argv) < 2:
        print(__doc__.strip().splitlines()[2], file=sys.stderr)
        return 2
    ticks, names = read_ticks(argv[1])
    j = ticks["joints"]
    out = {
        "ticks": int(len(ticks)),
        "first_tick": int(ticks["tick"][0]) if len(ticks) else None,
        "last_t": float(ticks["t"][-1]) if len(ticks) else None,
        "joints": [
            {
                "name": name,
                "rms_error_rad": float(np.sqrt(np.mean((j["q"][:, k] - j["q_des"][:, k]) ** 2))),
                "peak_torque_nm": float(np.max(np.abs(j["tau_applied"][:, k]))),
                "fallback_ticks": int(np.count_nonzero(j["status"][:, k] & (FALLBACK_HOLD | FALLBACK_SAFE))),
                "q_last": float(j["q"][-1, k]),
                "critic_weights_last": [float(w) for w in j["critic_weights"][-1, k]],
                # The same, as IEEE-754 bit patterns, for exact comparisons.
                "q_last_bits": int(j["q"][-1, k].view(np.uint64)),
                "critic_weights_last_bits": [int(w) for w in j["critic_weights"][-1, k].view(np.uint64)],
            }
            for k, name in enumerate(names)
        ],
    }
    if "--json" in argv:
        print(json.dumps(out))
    else:
        print(f"{out['ticks']} ticks to t = {out['last_t']} s")
        for r in out["joints"]:
            print(f"  {r['name']}: rms error {r['rms_error_rad']:.3e} rad, peak torque {r['peak_torque_nm']:.4f} N m, "
                  f"{r['fallback_ticks']} fallback ticks")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
