#!/usr/bin/env python3
"""Read a run's ticks.bin with numpy, without the CSV.

    python3 examples/python/read_ticks.py RUN_DIR/ticks.bin            # a summary per joint
    python3 examples/python/read_ticks.py RUN_DIR/ticks.bin --json     # the same as JSON

As a module: `ticks, names, terms = read_ticks(path)`; `ticks[f"joint{j}"]["q"]` is joint j's
position over the run (rad), `ticks["t"]` the simulated time (s), `terms[j]` the names of the
terms joint j's controller logs (`ticks["joint0"]["u3"]` for the paper's law). Field names and
units are those of ticks.csv (docs/outputs.md).

ticks.bin is a header line `MRMLOG v1 <json>\n` (joint names and each joint's term names) and
then fixed-size frames: a little-endian u32 byte count, then the record: tick u64, t f64, the
joint count u64, and per joint its 12 common f64, its declared terms (f64 each) and a u32
status. A truncated last frame (a crash while writing) is ignored, as the Rust reader does.

A compressed log (`[record] compression = "zstd"`, RUN_DIR/ticks.bin.zst) is the same bytes in
one zstd stream: it is read through the `zstandard` package (pip install zstandard) or, without
it, through the `zstd` command line tool. Either decompresses what a killed writer left, up to
the last flush.
"""

import json
import sys

import numpy as np

# The common fields of every joint record, in order (docs/protocol.md, "Run log").
COMMON_FIELDS = [
    "q", "qd", "qdd", "q_des", "qd_des", "tau_cmd", "tau_applied", "tau_s", "tau_s_true",
    "friction", "contact_torque", "encoder",
]

# The terms of a log whose header names none (a v1 log: the paper's law on every joint).
V1_TERMS = [
    "e", "e_dot", "s", "u1", "u2f", "u2h", "u3", "probe", "p_hat", "s_dot", "hji_residual",
] + [f"w{k}{i}" for k in "cap" for i in range(1, 6)]

# Status bits (docs/outputs.md).
COMMAND_APPLIED, FALLBACK_HOLD, FALLBACK_SAFE, SATURATED, REJECTED, AGENT_DOWN = 1, 2, 4, 8, 16, 32


def joint_dtype(terms):
    """One joint's record: the common fields, its terms, its status."""
    return np.dtype([(f, "<f8") for f in COMMON_FIELDS] + [(t, "<f8") for t in terms] + [("status", "<u4")])


def frame_dtype(terms):
    """A frame of a log whose joints log `terms` (a list of name lists, one per joint)."""
    return np.dtype(
        [("len", "<u4"), ("tick", "<u8"), ("t", "<f8"), ("n", "<u8")]
        + [(f"joint{k}", joint_dtype(t)) for k, t in enumerate(terms)]
    )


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
    """(structured array of every complete frame, joint names, per joint its term names)."""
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
    terms = meta.get("terms") or [V1_TERMS] * len(names)
    dtype = frame_dtype(terms)
    body = data[nl + 1:]
    count = len(body) // dtype.itemsize
    ticks = np.frombuffer(body, dtype=dtype, count=count)
    if count and not (ticks["len"] == dtype.itemsize - 4).all():
        raise ValueError(f"{path}: frame sizes differ from {dtype.itemsize - 4} bytes")
    return ticks, names, terms


def main(argv):
    if len(argv) < 2:
        print(__doc__.strip().splitlines()[2], file=sys.stderr)
        return 2
    ticks, names, terms = read_ticks(argv[1])
    critic = [f"wc{i}" for i in range(1, 6)]

    def weights(k):
        j = ticks[f"joint{k}"]
        return np.array([j[w][-1] for w in critic]) if set(critic) <= set(terms[k]) else np.zeros(0)

    out = {
        "ticks": int(len(ticks)),
        "first_tick": int(ticks["tick"][0]) if len(ticks) else None,
        "last_t": float(ticks["t"][-1]) if len(ticks) else None,
        "joints": [
            {
                "name": name,
                "terms": terms[k],
                "rms_error_rad": float(np.sqrt(np.mean((j["q"] - j["q_des"]) ** 2))),
                "peak_torque_nm": float(np.max(np.abs(j["tau_applied"]))),
                "fallback_ticks": int(np.count_nonzero(j["status"] & (FALLBACK_HOLD | FALLBACK_SAFE))),
                "q_last": float(j["q"][-1]),
                "critic_weights_last": [float(w) for w in weights(k)],
                # The same, as IEEE-754 bit patterns, for exact comparisons.
                "q_last_bits": int(j["q"][-1:].view(np.uint64)[0]),
                "critic_weights_last_bits": [int(w) for w in weights(k).view(np.uint64)],
            }
            for k, name in enumerate(names)
            for j in [ticks[f"joint{k}"]]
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
