"""Per-layer PyTorch reference for YOUR checkpoint and images, read by `hpps parity`.

    python tools/reference/make_reference.py CHECKPOINT IMAGE... [--out REF] [--size WxH] [--force]
    hpps parity --weights CHECKPOINT --reference REF       # the same tensors on your device

CHECKPOINT is the safetensors file hpps loads (made by tools/export/*_to_safetensors.py); the
network kind (YOLOv5 with its depth/width and classes, HRNet or MEBOW-style with its stages,
joints and bins) is inferred from the tensor names and shapes and the tensors are loaded into our
reference modules with strict=True, so a tensor that is missing, extra or of the wrong shape is
named here. The reference runs in float64 on exactly the stored weights.

Images (PNG, or any format Pillow reads when it is installed) are resized with a bilinear
filter to the input size, not letterboxed: parity compares the network, not the preprocessing.
YOLOv5 input is RGB/255 at --size (default: the checkpoint's `imgsz` metadata, else 320x320);
HRNet/MEBOW input is ImageNet-normalised RGB at --size (default 192x256). Sizes are WxH, as in
every hpps command, and multiples of 32.

The output (default: CHECKPOINT with .ref.safetensors) holds `images` [N,3,H,W] and every
intermediate the Rust networks can report (YOLOv5 `model.0`..`model.23` and `pred`; HRNet
`stem`, `layer1`, `stage{s}.{b}`, `heatmaps`; MEBOW also `hoe_layer{L}` and `orientation`), f32
storage of the float64 results, with metadata `kind`, `order` (the layers in execution order,
JSON), `checkpoint`, `images` and `size`. It never replaces an existing file without --force.
"""
import argparse
import json
import os
import struct
import sys
import zlib

import numpy as np
import torch

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from goldens.st_write import save_safetensors  # noqa: E402
from reference.hrnet import ConfigError, load_checked  # noqa: E402
from reference.yolov5 import STRIDES, YOLOv5  # noqa: E402

MEAN = np.array([0.485, 0.456, 0.406])
STD = np.array([0.229, 0.224, 0.225])
DEPTHS = (0.33, 0.67, 1.0, 1.33)


class RefError(Exception):
    """A problem with the user's input; printed as `error: ...` with exit status 2."""


# ---------------------------------------------------------------------------------------------
# Inputs
# ---------------------------------------------------------------------------------------------
def read_safetensors(path):
    if not os.path.isfile(path):
        raise RefError(f"{path}: no such file")
    try:
        from safetensors import safe_open
        with safe_open(path, framework="pt") as f:
            meta = f.metadata() or {}
            sd = {k: f.get_tensor(k) for k in f.keys()}
    except Exception as e:  # the library's message names the problem; keep its first line
        raise RefError(f"{path}: not a readable safetensors file ({str(e).splitlines()[0]})") from None
    return sd, meta


def _png_rgb(path, data):
    """Minimal PNG decoder (8-bit, non-interlaced, grey/RGB/grey+alpha/RGBA) for machines without Pillow."""
    if data[:8] != b"\x89PNG\r\n\x1a\n":
        raise RefError(f"{path}: not a PNG, and Pillow (pip install pillow) is not installed to read other formats")
    pos, idat, ihdr = 8, b"", None
    while pos < len(data):
        n, kind = struct.unpack(">I4s", data[pos:pos + 8])
        chunk = data[pos + 8:pos + 8 + n]
        pos += 12 + n
        if kind == b"IHDR":
            ihdr = struct.unpack(">IIBBBBB", chunk)
        elif kind == b"IDAT":
            idat += chunk
        elif kind == b"IEND":
            break
    if ihdr is None:
        raise RefError(f"{path}: PNG without IHDR")
    w, h, depth, ctype, _, _, interlace = ihdr
    channels = {0: 1, 2: 3, 4: 2, 6: 4}.get(ctype)
    if depth != 8 or channels is None or interlace:
        raise RefError(f"{path}: PNG bit depth {depth}, colour type {ctype}, interlace {interlace} needs Pillow "
                       "(pip install pillow)")
    raw = zlib.decompress(idat)
    stride = w * channels
    out = np.zeros((h, stride), dtype=np.int32)
    prev = np.zeros(stride, dtype=np.int32)
    for y in range(h):
        f, line = raw[y * (stride + 1)], np.frombuffer(raw, np.uint8, stride, y * (stride + 1) + 1).astype(np.int32)
        cur = line.copy()
        if f == 1:
            for x in range(channels, stride):
                cur[x] = (cur[x] + cur[x - channels]) & 255
        elif f == 2:
            cur = (cur + prev) & 255
        elif f == 3:
            for x in range(stride):
                left = cur[x - channels] if x >= channels else 0
                cur[x] = (cur[x] + ((left + prev[x]) >> 1)) & 255
        elif f == 4:
            for x in range(stride):
                a = cur[x - channels] if x >= channels else 0
                b, c = prev[x], (prev[x - channels] if x >= channels else 0)
                p = a + b - c
                pa, pb, pc = abs(p - a), abs(p - b), abs(p - c)
                cur[x] = (cur[x] + (a if pa <= pb and pa <= pc else b if pb <= pc else c)) & 255
        out[y], prev = cur, cur
    img = out.reshape(h, w, channels)
    if channels < 3:
        img = np.repeat(img[:, :, :1], 3, axis=2)
    return img[:, :, :3].astype(np.float64)


def read_rgb(path):
    """H x W x 3 float64 in 0..255."""
    if not os.path.isfile(path):
        raise RefError(f"{path}: no such file")
    try:
        from PIL import Image
    except ImportError:
        with open(path, "rb") as f:
            return _png_rgb(path, f.read())
    try:
        return np.asarray(Image.open(path).convert("RGB"), dtype=np.float64)
    except Exception as e:
        raise RefError(f"{path}: cannot decode the image ({e})") from None


def resize_bilinear(img, w, h):
    """Half-pixel-centre bilinear resize (the convention of OpenCV INTER_LINEAR, no antialiasing)."""
    ih, iw, _ = img.shape
    ys = np.clip((np.arange(h) + 0.5) * ih / h - 0.5, 0, ih - 1)
    xs = np.clip((np.arange(w) + 0.5) * iw / w - 0.5, 0, iw - 1)
    y0, x0 = np.floor(ys).astype(int), np.floor(xs).astype(int)
    y1, x1 = np.minimum(y0 + 1, ih - 1), np.minimum(x0 + 1, iw - 1)
    fy, fx = (ys - y0)[:, None, None], (xs - x0)[None, :, None]
    top = img[y0][:, x0] * (1 - fx) + img[y0][:, x1] * fx
    bot = img[y1][:, x0] * (1 - fx) + img[y1][:, x1] * fx
    return top * (1 - fy) + bot * fy


def parse_size(text):
    try:
        w, h = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise RefError(f"--size {text!r}: expected WxH, e.g. 320x256") from None
    if w <= 0 or h <= 0 or w % 32 or h % 32:
        raise RefError(f"--size {text}: width and height must be positive multiples of 32")
    return w, h


# ---------------------------------------------------------------------------------------------
# Models
# ---------------------------------------------------------------------------------------------
def count(sd, fmt):
    n = 0
    while any(k.startswith(fmt.format(n) + ".") for k in sd):
        n += 1
    return n


def build_yolov5(sd, path):
    anchors = sd.get("model.24.anchors")
    w0 = sd.get("model.24.m.0.weight")
    if anchors is None or w0 is None or "model.0.conv.weight" not in sd:
        raise RefError(f"{path}: not a YOLOv5 v6+ state_dict (needs model.0.conv.weight, model.24.m.0.weight, "
                       "model.24.anchors)")
    na = anchors.shape[1]
    nc = w0.shape[0] // na - 5
    width = sd["model.0.conv.weight"].shape[0] / 64
    n2 = count(sd, "model.2.m.{}")
    anchors_px = (anchors.double() * torch.tensor(STRIDES, dtype=torch.float64)[:, None, None]).tolist()
    full = {k: v for k, v in sd.items() if not k.endswith("num_batches_tracked")}
    last = None
    for depth in DEPTHS:
        if max(round(3 * depth), 1) != n2:
            continue
        model = YOLOv5(depth, width, nc, anchors_px)
        want = {k: v for k, v in model.state_dict().items() if not k.endswith("num_batches_tracked")}
        missing = sorted(set(want) - set(full))
        extra = sorted(set(full) - set(want))
        wrong = [k for k in want if k in full and tuple(full[k].shape) != tuple(want[k].shape)]
        if not (missing or extra or wrong):
            model.load_state_dict({k: v.double() for k, v in full.items()}, strict=False)
            cfg = {"depth_multiple": depth, "width_multiple": width, "nc": nc, "anchors_px": anchors_px}
            return model.double().eval(), cfg
        last = (missing, extra, wrong, want)
    if last is None:
        raise RefError(f"{path}: model.2 has {n2} bottlenecks, which no YOLOv5 depth multiple gives")
    missing, extra, wrong, want = last
    if wrong:
        k = wrong[0]
        raise RefError(f"{path}: `{k}` has shape {list(full[k].shape)}, a YOLOv5 of these multiples needs "
                       f"{list(want[k].shape)}")
    raise RefError(f"{path}: missing {missing[:3]} / unexpected {extra[:3]} tensors for a YOLOv5")


def run_yolov5(model, images):
    taps = set(range(24))
    with torch.no_grad():
        pred, tapped = model(images, taps=taps)
    out = {f"model.{i}": tapped[i] for i in sorted(tapped)}
    out["pred"] = pred
    return out


def run_pose(model, images, mebow):
    with torch.no_grad():
        heatmaps, orientation, taps = model(images)
    out = {k: v for k, v in taps.items() if not k.startswith("hoe_")}
    out["heatmaps"] = heatmaps
    if mebow:
        out.update({k: v for k, v in taps.items() if k.startswith("hoe_")})
        out["orientation"] = orientation
    return out


def main():
    ap = argparse.ArgumentParser(description="Write the per-layer PyTorch reference of a checkpoint for `hpps parity`")
    ap.add_argument("checkpoint", help="safetensors weights as hpps loads them")
    ap.add_argument("images", nargs="+", help="one or more images (PNG; other formats with Pillow)")
    ap.add_argument("--out", help="output file (default: CHECKPOINT with .ref.safetensors)")
    ap.add_argument("--size", help="network input WxH, multiples of 32 (default: YOLOv5 imgsz or 320x320, "
                                   "HRNet/MEBOW 192x256)")
    ap.add_argument("--force", action="store_true", help="replace OUT if it exists")
    args = ap.parse_args()
    out = args.out or (os.path.splitext(args.checkpoint)[0] + ".ref.safetensors")
    if os.path.abspath(out) in {os.path.abspath(p) for p in [args.checkpoint, *args.images]}:
        raise RefError(f"--out {out} is one of the inputs")
    if os.path.exists(out) and not args.force:
        raise RefError(f"{out} already exists; pass --force to replace it")
    sd, meta = read_safetensors(args.checkpoint)
    torch.set_num_threads(1)
    if "model.24.anchors" in sd or meta.get("model", "").startswith("yolo"):
        kind = "yolov5"
        model, cfg = build_yolov5(sd, args.checkpoint)
        default = meta.get("imgsz", "320")
        default = default if "x" in default else f"{default}x{default}"
    else:
        try:
            model, cfg = load_checked({k: v.double() for k, v in sd.items()})
        except ConfigError as e:
            raise RefError(f"{args.checkpoint}: {e}") from None
        model = model.double().eval()
        kind = "mebow" if "hoe_bins" in cfg else "hrnet"
        default = "192x256"
    w, h = parse_size(args.size or default)
    batch = []
    for p in args.images:
        img = resize_bilinear(read_rgb(p), w, h) / 255.0
        if kind != "yolov5":
            img = (img - MEAN) / STD
        batch.append(img.transpose(2, 0, 1))
    # The value the Rust side reads is the f32 input; run the reference on exactly that.
    images = torch.from_numpy(np.stack(batch).astype(np.float32).astype(np.float64))
    outs = run_yolov5(model, images) if kind == "yolov5" else run_pose(model, images, kind == "mebow")
    tensors = {"images": images.float()}
    tensors.update({k: v.detach().float().contiguous() for k, v in outs.items()})
    bad = [k for k, v in tensors.items() if not torch.isfinite(v).all()]
    if bad:
        raise RefError(f"{args.checkpoint}: the PyTorch reference itself gives non-finite values in {bad[0]}")
    meta_out = {"kind": kind, "order": json.dumps(list(outs)), "checkpoint": os.path.basename(args.checkpoint),
                "images": json.dumps([os.path.basename(p) for p in args.images]), "size": f"{w}x{h}",
                "config": json.dumps(cfg, sort_keys=True), "reference": "PyTorch float64"}
    tmp = out + ".tmp"
    save_safetensors(tensors, tmp, meta_out)
    os.replace(tmp, out)
    print(f"{out}: {kind}, {len(args.images)} image(s) at {w}x{h}, {len(outs)} tensors")
    print(f"check it with: hpps parity --weights {args.checkpoint} --reference {out}")


if __name__ == "__main__":
    try:
        main()
    except RefError as e:
        print(f"error: {e}", file=sys.stderr)
        sys.exit(2)
