#!/usr/bin/env python3
"""Offline compression ratios of a tick log (the numbers of docs/protocol.md, "Compression").

Usage: log_compression.py RUN_DIR/ticks.bin [--mb 20]

Takes the first MB megabytes of whole frames of an uncompressed `ticks.bin` and prints, for
each method, the compressed size over the raw size and the compression time:
zstd levels 1, 3 and 19; zstd level 3 after a byte shuffle of 1000-frame blocks (byte k of
every frame together, as Blosc does); the same with each frame XORed with the previous one
before the shuffle. Needs numpy and zstandard.
"""
import sys
import time

import numpy as np
import zstandard

from read_ticks import read_ticks


def shuffled(frames, block=1000):
    """Byte k of every frame of each block of `block` frames together."""
    out = []
    for start in range(0, len(frames), block):
        b = frames[start:start + block]
        out.append(np.ascontiguousarray(b.T).tobytes())
    return b"".join(out)


def main(argv):
    if len(argv) not in (2, 4) or (len(argv) == 4 and argv[2] != "--mb"):
        raise SystemExit(__doc__)
    megabytes = float(argv[3]) if len(argv) == 4 else 20.0
    ticks, _, _ = read_ticks(argv[1])
    size = ticks.dtype.itemsize
    count = min(len(ticks), int(megabytes * 1e6) // size)
    if count == 0:
        raise SystemExit(f"{argv[1]}: no complete frame")
    frames = np.frombuffer(ticks[:count].tobytes(), dtype=np.uint8).reshape(count, size)
    raw = frames.tobytes()
    xored = frames.copy()
    xored[1:] ^= frames[:-1]
    methods = [
        ("zstd level 1", lambda: zstandard.ZstdCompressor(level=1).compress(raw)),
        ("zstd level 3", lambda: zstandard.ZstdCompressor(level=3).compress(raw)),
        ("zstd level 19", lambda: zstandard.ZstdCompressor(level=19).compress(raw)),
        ("shuffle + zstd level 3", lambda: zstandard.ZstdCompressor(level=3).compress(shuffled(frames))),
        ("xor + shuffle + zstd level 3", lambda: zstandard.ZstdCompressor(level=3).compress(shuffled(xored))),
    ]
    print(f"{count} frames of {size} bytes ({len(raw) / 1e6:.1f} MB)")
    print("| method | ratio | seconds |\n|---|---|---|")
    for name, compress in methods:
        start = time.perf_counter()
        out = compress()
        print(f"| {name} | {len(out) / len(raw):.3f} | {time.perf_counter() - start:.2f} |")


if __name__ == "__main__":
    main(sys.argv)
