"""Rebuild tests/parity/: a small committed test picture and the `make_reference.py` outputs for the
committed golden checkpoints, which the `hpps parity` test reads. Run from the repository root:

    python tools/reference/parity_fixture.py

The picture is a deterministic 96x72 RGB pattern (gradients, a rectangle, a disc), written as a
plain PNG with zlib; rerunning writes the same bytes.
"""
import os
import struct
import subprocess
import sys
import zlib

import numpy as np

OUT = os.path.join("tests", "parity")
GOLDENS = os.path.join("tests", "goldens")


def write_png(path, rgb):
    h, w, _ = rgb.shape
    raw = b"".join(b"\x00" + rgb[y].astype(np.uint8).tobytes() for y in range(h))

    def chunk(kind, data):
        return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data) & 0xFFFFFFFF)

    with open(path, "wb") as f:
        f.write(b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", w, h, 8, 2, 0, 0, 0))
                + chunk(b"IDAT", zlib.compress(raw, 9)) + chunk(b"IEND", b""))


def picture():
    h, w = 72, 96
    yy, xx = np.mgrid[0:h, 0:w]
    img = np.stack([xx * 255 / (w - 1), yy * 255 / (h - 1), (xx + yy) % 64 * 4], axis=2)
    img[20:50, 10:40] = [200, 40, 40]
    img[(xx - 65) ** 2 + (yy - 36) ** 2 < 15 ** 2] = [30, 30, 220]
    return np.round(img)


def main():
    os.makedirs(OUT, exist_ok=True)
    png = os.path.join(OUT, "pattern.png")
    write_png(png, picture())
    script = os.path.join(os.path.dirname(os.path.abspath(__file__)), "make_reference.py")
    for name, size in [("yolov5n_nc2", "64x64"), ("mebow_small_b360", "64x64")]:
        ck = os.path.join(GOLDENS, f"{name}.weights.safetensors")
        out = os.path.join(OUT, f"{name}.ref.safetensors")
        subprocess.run([sys.executable, script, ck, png, "--size", size, "--out", out, "--force"], check=True)


if __name__ == "__main__":
    main()
