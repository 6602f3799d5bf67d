"""Train the YOLOv5n-size trolley detector (nc = 2: idle_trolley, occupied_trolley) on a
`hpps synth` dataset at 320x320, within a wall-time budget, and export it as safetensors.

    python tools/train/detector.py --data DIR --minutes 25 --out models/weights/detector.safetensors

Checkpoints (model, EMA, optimiser) go to --ckpt every --ckpt-minutes; `--resume` continues from one
and `--export-only` writes the safetensors from one. The EMA weights are exported, f16, with the
metadata the Rust loader reads (`names` as a JSON list, `model`, `nc`, `imgsz`).
"""
import argparse
import copy
import math
import os
import sys

import numpy as np
import torch

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

from common import (TOOLS, Budget, export_state, log, refuse_existing, save_checkpoint, save_curves,  # noqa: E402
                    save_weights, setup)
from data import (NAMES, DataError, SynthDataset, hsv_jitter, load_detection_set, random_affine,  # noqa: E402
                  randomise_domain)
from yolo_loss import YoloLoss, init_detect_biases, raw_forward  # noqa: E402

sys.path.insert(0, TOOLS)
from reference.yolov5 import yolov5  # noqa: E402


class ModelEMA:
    """Exponential moving average of the weights (decay ramps up as in YOLOv5)."""

    def __init__(self, model, decay=0.999, tau=1000):
        self.ema = copy.deepcopy(model).eval()
        self.updates, self.decay, self.tau = 0, decay, tau
        for p in self.ema.parameters():
            p.requires_grad_(False)

    def update(self, model):
        self.updates += 1
        d = self.decay * (1 - math.exp(-self.updates / self.tau))
        msd = model.state_dict()
        with torch.no_grad():
            for k, v in self.ema.state_dict().items():
                if v.dtype.is_floating_point:
                    v.mul_(d).add_(msd[k].detach(), alpha=1 - d)
                else:
                    v.copy_(msd[k])


def make_batch(imgs, labels, idx, rng, augment, size, randomise=False, zoom=None):
    """uint8 images -> float tensor [B,3,S,S] /255 and targets [nt, 6] (normalised cxcywh).
    `zoom`: (scale, translate) of `random_affine`, applied to half the images."""
    xs, ts = [], []
    for bi, i in enumerate(idx):
        img = imgs[i]
        b = labels[i].copy()
        if augment and zoom and rng.uniform() < 0.5:
            img, b = random_affine(img, b, rng, *zoom)
        if augment:
            if rng.uniform() < 0.5:
                img = img[:, ::-1]
                b[:, [1, 3]] = size - b[:, [3, 1]]
            img = hsv_jitter(np.ascontiguousarray(img), rng)
            if randomise:
                img = randomise_domain(img, rng)
        xs.append(np.ascontiguousarray(img).transpose(2, 0, 1))
        for c, x0, y0, x1, y1 in b:
            ts.append([bi, c, (x0 + x1) / 2 / size, (y0 + y1) / 2 / size, (x1 - x0) / size, (y1 - y0) / size])
    x = torch.from_numpy(np.stack(xs)).float() / 255.0
    t = torch.tensor(ts, dtype=torch.float32).reshape(-1, 6)
    return x, t


def has_hidden_trolley(ds, im):
    """Whether the image has a labelled trolley under 40 % visible: the held-out recall there is
    0.57 against 0.98 and above, so `--hard` shows such images more often."""
    return any(a["bbox"] is not None and a["visibility_level"] == "lt40" for a in ds.anns[im["id"]])


def lr_factor(frac, warm=0.03, final=0.05):
    """Warm-up, then cosine decay over the *time* budget (the step count is not known ahead)."""
    if frac < warm:
        return 0.1 + 0.9 * frac / warm
    f = min(1.0, (frac - warm) / (1 - warm))
    return final + (1 - final) * 0.5 * (1 + math.cos(math.pi * f))


def build_optimizer(model, lr, wd):
    decay, no_decay = [], []
    for n, p in model.named_parameters():
        (no_decay if p.ndim <= 1 else decay).append(p)
    return torch.optim.AdamW([{"params": decay, "weight_decay": wd}, {"params": no_decay, "weight_decay": 0.0}],
                             lr=lr, betas=(0.937, 0.999))


def export(ema_model, path, imgsz, meta_extra):
    meta = {"names": NAMES, "model": "yolov5n", "nc": str(len(NAMES)), "imgsz": str(imgsz)}
    meta.update(meta_extra)
    save_weights(export_state(ema_model, half=True), path, meta)


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--data", required=True, nargs="+", help="`hpps synth --count N` output folder(s)")
    ap.add_argument("--out", default="models/weights/detector.safetensors")
    ap.add_argument("--ckpt", default="target-train/detector.ckpt")
    ap.add_argument("--minutes", type=float, default=25.0, help="wall-time budget for training")
    ap.add_argument("--ckpt-minutes", type=float, default=3.0)
    ap.add_argument("--imgsz", type=int, default=320)
    ap.add_argument("--batch", type=int, default=16)
    ap.add_argument("--lr", type=float, default=2e-3)
    ap.add_argument("--wd", type=float, default=5e-4)
    ap.add_argument("--init-from", help="start from these weights (a yolov5n safetensors, e.g. the bundled detector)")
    ap.add_argument("--randomise", action="store_true", help="blur, noise and JPEG domain randomisation")
    ap.add_argument("--scale", type=float, default=0.0,
                    help="zoom half the images by 1 +- SCALE with --translate shifts (YOLOv5's scale/translate); 0: off")
    ap.add_argument("--translate", type=float, default=0.1, help="shift of --scale's zoom, share of the side")
    ap.add_argument("--curves", help="training curves PNG (default: beside --out)")
    ap.add_argument("--hard", type=float, default=1.0,
                    help="sampling weight of images with a trolley under 40 %% visible (where the recall is lost)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--resume", action="store_true")
    ap.add_argument("--export-only", action="store_true", help="write --out from --ckpt and stop")
    ap.add_argument("--force", action="store_true", help="overwrite --out")
    args = ap.parse_args()
    setup(args.threads, args.seed)
    refuse_existing(args.out, args.force)

    model = yolov5("n", nc=len(NAMES))
    init_detect_biases(model)
    ema = ModelEMA(model)
    opt = build_optimizer(model, args.lr, args.wd)
    step, epoch, spent = 0, 0, 0.0
    if args.init_from and not (args.resume or args.export_only):
        from safetensors.torch import load_file
        sd = {k: v.float() for k, v in load_file(args.init_from).items()}
        missing, unexpected = model.load_state_dict(sd, strict=False)
        missing = [k for k in missing if not k.endswith("num_batches_tracked")]
        if missing or unexpected:
            raise SystemExit(f"error: {args.init_from} does not fit the net: missing {missing[:4]}, unexpected {unexpected[:4]}")
        ema.ema.load_state_dict(model.state_dict())
        log(f"initialised from {args.init_from}")
    if args.resume or args.export_only:
        ck = torch.load(args.ckpt, weights_only=False)
        model.load_state_dict(ck["model"])
        ema.ema.load_state_dict(ck["extra"]["ema"])
        ema.updates = ck["extra"]["ema_updates"]
        opt.load_state_dict(ck["opt"])
        step, epoch, spent = ck["step"], ck["epoch"], ck["extra"].get("spent_s", 0.0)
        log(f"resumed {args.ckpt}: step {step}, epoch {epoch}, {spent / 60:.1f} min trained")
    if args.export_only:
        export(ema.ema, args.out, args.imgsz, {"train_steps": str(step), "train_epochs": str(epoch)})
        log(f"wrote {args.out}")
        return

    imgs, labels, hard = [], [], []
    for d in args.data:
        try:
            ds = SynthDataset(d, splits=("train",))
            i, lb = load_detection_set(ds, args.imgsz)
        except DataError as e:
            raise SystemExit(f"error: {e}")
        imgs.append(i)
        labels += lb
        hard += [has_hidden_trolley(ds, im) for im in ds.images]
    imgs = np.concatenate(imgs)
    n = len(imgs)
    log(f"{n} training images ({sum(hard)} with a trolley under 40 % visible), "
        f"{sum(len(b) for b in labels)} boxes, imgsz {args.imgsz}")
    weights = np.where(hard, args.hard, 1.0)
    weights /= weights.sum()
    loss_fn = YoloLoss(model, args.imgsz)
    rng = np.random.default_rng(args.seed + 1000 * epoch)
    budget = Budget(args.minutes)
    total = args.minutes * 60.0 + spent
    last_ck = budget.elapsed()
    logfile = os.path.splitext(args.ckpt)[0] + ".log"
    curves = args.curves or os.path.splitext(args.out)[0] + "-curves.png"
    fields = [("box", "box loss (EMA)"), ("obj", "objectness loss (EMA)"), ("cls", "class loss (EMA)")]
    run = None  # the running mean starts from the first step of this process, also on --resume
    model.train()
    while budget.left():
        perm = rng.permutation(n) if args.hard == 1.0 else rng.choice(n, n, p=weights)
        for s in range(0, n - args.batch + 1, args.batch):
            if not budget.left():
                break
            frac = (spent + budget.elapsed()) / total
            for gi, g in enumerate(opt.param_groups):
                g["lr"] = args.lr * lr_factor(frac)
            zoom = (args.scale, args.translate) if args.scale > 0 else None
            x, t = make_batch(imgs, labels, perm[s:s + args.batch], rng, True, args.imgsz, args.randomise, zoom)
            loss, parts = loss_fn(raw_forward(model, x), t)
            opt.zero_grad(set_to_none=True)
            loss.backward()
            torch.nn.utils.clip_grad_norm_(model.parameters(), 10.0)
            opt.step()
            ema.update(model)
            step += 1
            run = parts.numpy() if run is None else 0.95 * run + 0.05 * parts.numpy()
            if step % 20 == 0:
                log(f"step {step} epoch {epoch} lr {opt.param_groups[0]['lr']:.2e} box {run[0]:.4f} "
                    f"obj {run[1]:.4f} cls {run[2]:.4f} ({(spent + budget.elapsed()) / 60:.1f} min)", logfile)
            if budget.elapsed() - last_ck > args.ckpt_minutes * 60:
                save_checkpoint(args.ckpt, model, opt, step, epoch,
                                {"ema": ema.ema.state_dict(), "ema_updates": ema.updates,
                                 "spent_s": spent + budget.elapsed()})
                save_curves(logfile, curves, fields)
                last_ck = budget.elapsed()
        else:
            epoch += 1
    spent += budget.elapsed()
    save_checkpoint(args.ckpt, model, opt, step, epoch,
                    {"ema": ema.ema.state_dict(), "ema_updates": ema.updates, "spent_s": spent})
    export(ema.ema, args.out, args.imgsz, {"train_steps": str(step), "train_epochs": str(epoch),
                                           "train_minutes": f"{spent / 60:.1f}", "seed": str(args.seed),
                                           "init_from": os.path.basename(args.init_from) if args.init_from else "scratch",
                                           "augment": "flip, HSV" + (", blur, noise, JPEG" if args.randomise else "")
                                           + (f", zoom {args.scale} shift {args.translate}" if args.scale > 0 else "")
                                           + (f", images with a hidden trolley x{args.hard}" if args.hard != 1.0 else "")})
    save_curves(logfile, curves, fields)
    log(f"done: {step} steps, {epoch} epochs, {spent / 60:.1f} min; wrote {args.out} and {args.ckpt}", logfile)


if __name__ == "__main__":
    main()
