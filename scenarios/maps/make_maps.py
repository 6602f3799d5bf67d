#!/usr/bin/env python3
"""Regenerates the scenario maps (ROS map_server format: image + YAML).

hall.pgm       20 m x 12 m hall, a partition wall with a 6 m opening at the
               top, and square pillars.
concourse.png  24 m x 10 m concourse with two rows of pillars (PNG, to exercise
               the PNG path of the loader).
doorway.pgm    20 m x 8 m hall cut in two by a wall at x = 10 m with one 1.6 m
               door (y in [3.2, 4.8]).
Black = occupied, white = free (negate: 0). Resolution 0.05 m/px.
Run from this directory: python3 make_maps.py
"""
import struct
import zlib

RES = 0.05


def grid(w_m, h_m):
    w, h = int(round(w_m / RES)), int(round(h_m / RES))
    return w, h, [[255] * w for _ in range(h)]


def rect(img, h, x0, y0, x1, y1):
    """Marks the world rectangle [x0, x1] x [y0, y1] occupied (row 0 = top)."""
    for j in range(int(y0 / RES), int(round(y1 / RES))):
        for i in range(int(x0 / RES), int(round(x1 / RES))):
            if 0 <= j < h and 0 <= i < len(img[0]):
                img[h - 1 - j][i] = 0


def border(img, w, h):
    rect(img, h, 0, 0, w * RES, 0.15)
    rect(img, h, 0, h * RES - 0.15, w * RES, h * RES)
    rect(img, h, 0, 0, 0.15, h * RES)
    rect(img, h, w * RES - 0.15, 0, w * RES, h * RES)


def yaml(name, image):
    with open(name, "w") as f:
        f.write(f"image: {image}\nresolution: {RES}\norigin: [0.0, 0.0, 0.0]\n"
                "negate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.196\n")


def hall():
    w, h, img = grid(20.0, 12.0)
    border(img, w, h)
    rect(img, h, 9.0, 0.0, 9.3, 6.0)  # partition, opening y in [6, 12]
    for (x, y) in [(4.5, 8.5), (5.0, 4.0), (13.0, 9.5), (12.5, 5.0), (17.5, 9.0)]:
        rect(img, h, x - 0.3, y - 0.3, x + 0.3, y + 0.3)
    with open("hall.pgm", "wb") as f:
        f.write(f"P5\n# HPPS scenario map: hall\n{w} {h}\n255\n".encode())
        f.write(bytes(v for row in img for v in row))
    yaml("hall.yaml", "hall.pgm")


def png(path, w, h, img):
    raw = b"".join(b"\x00" + bytes(row) for row in img)
    def chunk(t, d):
        c = struct.pack(">I", len(d)) + t + d
        return c + struct.pack(">I", zlib.crc32(t + d) & 0xFFFFFFFF)
    with open(path, "wb") as f:
        f.write(b"\x89PNG\r\n\x1a\n")
        f.write(chunk(b"IHDR", struct.pack(">IIBBBBB", w, h, 8, 0, 0, 0, 0)))
        f.write(chunk(b"IDAT", zlib.compress(raw, 9)))
        f.write(chunk(b"IEND", b""))


def concourse():
    w, h, img = grid(24.0, 10.0)
    border(img, w, h)
    for x in (5.0, 16.0, 20.0):
        for y in (2.5, 7.5):
            rect(img, h, x - 0.3, y - 0.3, x + 0.3, y + 0.3)
    png("concourse.png", w, h, img)
    yaml("concourse.yaml", "concourse.png")


def doorway():
    w, h, img = grid(20.0, 8.0)
    border(img, w, h)
    rect(img, h, 10.0, 0.0, 10.3, 3.2)
    rect(img, h, 10.0, 4.8, 10.3, 8.0)
    with open("doorway.pgm", "wb") as f:
        f.write(f"P5\n# HPPS scenario map: doorway\n{w} {h}\n255\n".encode())
        f.write(bytes(v for row in img for v in row))
    yaml("doorway.yaml", "doorway.pgm")


if __name__ == "__main__":
    hall()
    concourse()
    doorway()
