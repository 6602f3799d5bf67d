"""Shared by the training scripts: thread limits, seeding, the wall-time budget, checkpoints and
the safetensors export (the state_dict names the Rust runtime loads)."""
import json
import os
import random
import sys
import time

import numpy as np
import torch

TOOLS = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
if TOOLS not in sys.path:
    sys.path.insert(0, TOOLS)

from goldens.st_write import save_safetensors  # noqa: E402


def setup(threads, seed):
    """Few threads (the build machine is shared) and every RNG seeded."""
    torch.set_num_threads(threads)
    try:
        torch.set_num_interop_threads(1)
    except RuntimeError:
        pass  # already set in this process
    import cv2
    cv2.setNumThreads(1)
    random.seed(seed)
    np.random.seed(seed)
    torch.manual_seed(seed)


class Budget:
    """Wall-clock budget in minutes; `left()` says whether another step fits."""

    def __init__(self, minutes):
        self.t0 = time.time()
        self.limit = minutes * 60.0

    def elapsed(self):
        return time.time() - self.t0

    def left(self):
        return self.elapsed() < self.limit


def refuse_existing(path, force):
    if os.path.exists(path) and not force:
        raise SystemExit(f"error: {path} already exists; pass --force to overwrite it")
    parent = os.path.dirname(os.path.abspath(path))
    if not os.path.isdir(parent):
        raise SystemExit(f"error: output folder {parent} does not exist")


def export_state(model, half, drop_prefix=None):
    """state_dict without num_batches_tracked, floats as f16 (half) or f32, optionally without
    keys starting with drop_prefix (e.g. 'hoe_' to keep only the HRNet part)."""
    out = {}
    dtype = torch.float16 if half else torch.float32
    for k, v in model.state_dict().items():
        if k.endswith("num_batches_tracked") or (drop_prefix and k.startswith(drop_prefix)):
            continue
        out[k] = (v.to(dtype) if v.is_floating_point() else v).detach().cpu().contiguous()
    return out


def save_weights(tensors, path, metadata):
    save_safetensors(tensors, path, {k: v if isinstance(v, str) else json.dumps(v) for k, v in metadata.items()})


def save_checkpoint(path, model, opt, step, epoch, extra=None):
    tmp = path + ".tmp"
    torch.save({"model": model.state_dict(), "opt": opt.state_dict(), "step": step, "epoch": epoch,
                "extra": extra or {}}, tmp)
    os.replace(tmp, path)


def log(msg, file=None):
    line = f"[{time.strftime('%H:%M:%S')}] {msg}"
    print(line, flush=True)
    if file:
        with open(file, "a") as f:
            f.write(line + "\n")


def save_curves(logfile, png, fields):
    """Training curves from a run's log as a PNG drawn with OpenCV (no plotting library needed):
    one panel per (name, title) in `fields`, where the log lines read `step N ... name VALUE`."""
    import re

    import cv2
    rows = []
    try:
        with open(logfile) as f:
            for line in f:
                m = re.search(r"step (\d+) ", line)
                vals = [re.search(rf" {re.escape(k)} ([-0-9.e]+)", line) for k, _ in fields]
                if m and all(vals):
                    rows.append([int(m.group(1))] + [float(v.group(1)) for v in vals])
    except OSError:
        return
    if len(rows) < 2:
        return
    rows.sort()
    w, h, pad = 900, 300, 50
    img = np.full((h * len(fields), w, 3), 255, np.uint8)
    steps = np.array([r[0] for r in rows], float)
    span = max(1.0, steps[-1] - steps[0])
    for k, (_, title) in enumerate(fields):
        v = np.array([r[k + 1] for r in rows], float)
        lo, hi = float(v.min()), float(v.max())
        hi = hi if hi > lo else lo + 1.0
        y0 = k * h
        cv2.rectangle(img, (pad, y0 + pad // 2), (w - pad // 2, y0 + h - pad), (0, 0, 0), 1)
        pts = [(int(pad + (s - steps[0]) / span * (w - 1.5 * pad)),
                int(y0 + h - pad - (x - lo) / (hi - lo) * (h - 1.5 * pad))) for s, x in zip(steps, v)]
        cv2.polylines(img, [np.array(pts, np.int32)], False, (200, 60, 20), 2)
        cv2.putText(img, title, (pad + 8, y0 + pad // 2 + 18), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (0, 0, 0), 1)
        cv2.putText(img, f"{hi:.4g}", (2, y0 + pad // 2 + 10), cv2.FONT_HERSHEY_SIMPLEX, 0.4, (0, 0, 0), 1)
        cv2.putText(img, f"{lo:.4g}", (2, y0 + h - pad), cv2.FONT_HERSHEY_SIMPLEX, 0.4, (0, 0, 0), 1)
        cv2.putText(img, f"step {int(steps[0])} .. {int(steps[-1])}", (w // 2 - 60, y0 + h - pad + 20),
                    cv2.FONT_HERSHEY_SIMPLEX, 0.45, (0, 0, 0), 1)
    cv2.imwrite(png, img)
