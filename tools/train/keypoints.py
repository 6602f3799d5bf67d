"""Train one small MEBOW-style network (HRNet backbone + 360-bin orientation head) on trolley crops
from a `hpps synth` dataset: 6 keypoint heatmaps (MSE, Gaussian targets sigma 2, visibility
weights) and the paper's orientation loss together, since one net is cheaper than two on a CPU.

    python tools/train/keypoints.py --data DIR --minutes 40

It exports two files from the same weights: --out-keypoints (the HRNet part only, `model` =
`hrnet`) and --out-orientation (the whole net, `model` = `mebow`, `bins` = 360), both with the
official state_dict names, f32. Checkpoints as in detector.py (--ckpt, --resume, --export-only).
"""
import argparse
import json
import math
import os
import sys

import numpy as np
import torch

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

from common import (TOOLS, Budget, export_state, log, refuse_existing, save_checkpoint, save_curves,  # noqa: E402
                    save_weights, setup)
from data import CropSampler, DataError, SynthDataset  # noqa: E402
from orientation import circular_gaussian_target, paper_loss  # noqa: E402

sys.path.insert(0, TOOLS)
from reference.hrnet import PoseHighResolutionNet  # noqa: E402

BINS = 360
# The widths of tests/goldens hrnet_small_k6 / mebow_small_b360 (branches 8/16/32/64), which the
# Rust runtime is parity-tested on; layer1 has 2 bottlenecks. Wider nets trained too few epochs
# in the CPU budget.
POSE_CFG = dict(
    stem_channels=16, layer1_planes=8, layer1_blocks=2, num_joints=6, final_conv_kernel=1,
    stages=[
        dict(num_modules=1, num_branches=2, block="BASIC", num_blocks=[2, 2], num_channels=[8, 16]),
        dict(num_modules=1, num_branches=3, block="BASIC", num_blocks=[2, 2, 2], num_channels=[8, 16, 32]),
        dict(num_modules=1, num_branches=4, block="BASIC", num_blocks=[2] * 4, num_channels=[8, 16, 32, 64]),
    ],
    hoe_planes=(16, 32, 64), hoe_bins=BINS,
)


def joints_mse(pred, target, weight, fg=0.0):
    """HRNet JointsMSELoss: mean over joints of 0.5 * MSE(pred_j * w_j, gt_j * w_j); with fg > 0
    each pixel's squared error is also weighted by 1 + fg * target, so that a net trained from
    scratch leaves the all-zero plateau sooner (the Gaussian covers ~1 % of the map)."""
    w = weight[:, :, None, None]
    err = (pred * w - target * w) ** 2
    if fg > 0:
        err = err * (1.0 + fg * target)
    return 0.5 * err.mean()


# Symmetric pairs of the trolley model (left/right of the front wheels, rear wheels, handle ends).
SYM_PAIRS = [(0, 1), (2, 3), (4, 5)]


def swap_invariant_mse(pred, target, weight, fg=0.0, labelled=0.1):
    """Per-sample heatmap loss that does not care which joint of a symmetric pair gets which
    peak: for each pair, the cheaper of the two assignments. The net then learns two sharp
    peaks where it cannot tell left from right, instead of their average, and the assignment is
    left to geometry and orientation (`hpps::relabel`). `labelled` adds that much of the
    labelled loss, so the net keeps the true labels where the image does tell them apart."""
    w = weight[:, :, None, None]

    def per_joint(p, t, ww):
        err = (p * ww - t * ww) ** 2
        if fg > 0:
            err = err * (1.0 + fg * t)
        return 0.5 * err.mean(dim=(2, 3))  # [B, J]

    direct = per_joint(pred, target, w)
    total = torch.zeros(pred.shape[0], dtype=pred.dtype)
    used = set()
    for a, b in SYM_PAIRS:
        sw = [b, a]
        crossed = per_joint(pred[:, [a, b]], target[:, sw], w[:, sw]).sum(1)
        total = total + torch.minimum(direct[:, [a, b]].sum(1), crossed)
        used.update((a, b))
    rest = [j for j in range(pred.shape[1]) if j not in used]
    if rest:
        total = total + direct[:, rest].sum(1)
    inv = total.mean() / pred.shape[1]
    return inv + labelled * direct.mean()


def ce_to_target(probs, psi):
    q = psi / psi.sum(1, keepdim=True)
    return -(q * torch.log(probs.clamp_min(1e-12))).sum(1).mean()


def batch(sampler, idx):
    xs, ts, ws, al = [], [], [], []
    for i in idx:
        x, t, w, a, _ = sampler.sample(int(i))
        xs.append(x)
        ts.append(t)
        ws.append(w)
        al.append(math.degrees(a))
    return (torch.from_numpy(np.stack(xs)), torch.from_numpy(np.stack(ts)), torch.from_numpy(np.stack(ws)),
            torch.tensor(al, dtype=torch.float32))


def lr_factor(frac, warm=0.03, final=0.02):
    if frac < warm:
        return 0.1 + 0.9 * frac / warm
    f = min(1.0, (frac - warm) / (1 - warm))
    return final + (1 - final) * 0.5 * (1 + math.cos(math.pi * f))


def export(model, out_kp, out_or, meta_extra):
    cfg = {k: v for k, v in POSE_CFG.items() if not k.startswith("hoe_")}
    base = {"num_joints": "6", "crop": "256x192 HRNet affine, padding 1.25, ImageNet mean/std",
            "keypoints": json.dumps(["front_left_wheel", "front_right_wheel", "rear_left_wheel",
                                     "rear_right_wheel", "handle_left", "handle_right"])}
    base.update(meta_extra)
    save_weights(export_state(model, half=False, drop_prefix="hoe_"), out_kp,
                 dict(base, model="hrnet", config=json.dumps(cfg, sort_keys=True)))
    save_weights(export_state(model, half=False), out_or,
                 dict(base, model="mebow", bins=str(BINS), config=json.dumps(POSE_CFG, sort_keys=True),
                      orientation="softmax over 360 bins; bin j = j degrees of yaw relative to the "
                                  "horizontal viewing ray (hpps/src/orientation.rs)"))


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--data", required=True, nargs="+", help="`hpps synth --count N` output folder(s)")
    ap.add_argument("--out-keypoints", default="models/weights/keypoints.safetensors")
    ap.add_argument("--out-orientation", default="models/weights/orientation.safetensors")
    ap.add_argument("--ckpt", default="target-train/pose.ckpt")
    ap.add_argument("--minutes", type=float, default=40.0)
    ap.add_argument("--ckpt-minutes", type=float, default=3.0)
    ap.add_argument("--batch", type=int, default=16)
    ap.add_argument("--lr", type=float, default=2e-3)
    ap.add_argument("--sigma-deg", type=float, default=6.0, help="sigma of the circular-Gaussian target")
    ap.add_argument("--orientation-weight", type=float, default=0.01, help="lambda in kp_mse + lambda * J")
    ap.add_argument("--ce-weight", type=float, default=0.0,
                    help="mu of an auxiliary cross-entropy to the normalised target (0 = the paper's loss only)")
    ap.add_argument("--fg-weight", type=float, default=0.0, help="heatmap pixel weight 1 + fg * target")
    ap.add_argument("--head-lr-mult", type=float, default=1.0, help="learning-rate factor of the orientation head")
    ap.add_argument("--new-optimizer", action="store_true", help="on --resume, start a fresh optimiser")
    ap.add_argument("--reinit-head", action="store_true",
                    help="on --resume, re-initialise the orientation head (e.g. after its ReLUs died)")
    ap.add_argument("--swap-invariant", type=float, default=None, metavar="LABELLED",
                    help="swap-invariant heatmap loss over the symmetric pairs, plus LABELLED x the labelled loss")
    ap.add_argument("--init-from", help="start from these weights (a `mebow` safetensors, e.g. the bundled orientation file)")
    ap.add_argument("--randomise", action="store_true", help="blur, noise and JPEG domain randomisation")
    ap.add_argument("--hard", type=float, default=1.0,
                    help="sampling weight of hard crops (under 80 %% visible or at the image edge)")
    ap.add_argument("--curves", help="training curves PNG (default: beside --out-keypoints)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--resume", action="store_true")
    ap.add_argument("--export-only", action="store_true")
    ap.add_argument("--force", action="store_true", help="overwrite the output files")
    args = ap.parse_args()
    setup(args.threads, args.seed)
    for p in (args.out_keypoints, args.out_orientation):
        refuse_existing(p, args.force)

    model = PoseHighResolutionNet(**POSE_CFG)
    head = [p for n, p in model.named_parameters() if n.startswith("hoe_")]
    body = [p for n, p in model.named_parameters() if not n.startswith("hoe_")]
    # The 360-way softmax head needs logits several units apart; at the body's rate that takes
    # thousands of steps, so it learns --head-lr-mult times faster.
    opt = torch.optim.Adam([{"params": body, "mult": 1.0}, {"params": head, "mult": args.head_lr_mult}], lr=args.lr)
    step, epoch, spent = 0, 0, 0.0
    if args.init_from and not (args.resume or args.export_only):
        from safetensors.torch import load_file
        sd = load_file(args.init_from)
        missing, unexpected = model.load_state_dict({k: v.float() for k, v in sd.items()}, strict=False)
        missing = [k for k in missing if not k.endswith("num_batches_tracked")]
        if missing or unexpected:
            raise SystemExit(f"error: {args.init_from} does not fit the net: missing {missing[:4]}, unexpected {unexpected[:4]}")
        log(f"initialised from {args.init_from}")
    if args.resume or args.export_only:
        ck = torch.load(args.ckpt, weights_only=False)
        model.load_state_dict(ck["model"])
        if args.reinit_head:
            fresh = PoseHighResolutionNet(**POSE_CFG).state_dict()
            model.load_state_dict({k: (fresh[k] if k.startswith("hoe_") else v) for k, v in model.state_dict().items()})
        if not args.new_optimizer:
            opt.load_state_dict(ck["opt"])
            for g, m in zip(opt.param_groups, (1.0, args.head_lr_mult)):
                g["mult"] = m
        step, epoch, spent = ck["step"], ck["epoch"], ck["extra"].get("spent_s", 0.0)
        log(f"resumed {args.ckpt}: step {step}, epoch {epoch}, {spent / 60:.1f} min trained")
    meta = lambda: {"train_steps": str(step), "train_epochs": str(epoch), "train_minutes": f"{spent / 60:.1f}",  # noqa: E731
                    "seed": str(args.seed), "sigma_deg": str(args.sigma_deg),
                    "orientation_loss": f"kp_mse + {args.orientation_weight} * J + {args.ce_weight} * CE",
                    "fg_weight": str(args.fg_weight), "head_lr_mult": str(args.head_lr_mult),
                    "keypoint_loss": ("labelled JointsMSE" if args.swap_invariant is None else
                                      f"swap-invariant over symmetric pairs + {args.swap_invariant} x labelled"),
                    "augment": "shift, scale, flip, HSV" + (", blur, noise, JPEG" if args.randomise else "")
                    + (f", hard crops x{args.hard}" if args.hard != 1.0 else ""),
                    "init_from": os.path.basename(args.init_from) if args.init_from else "scratch"}
    if args.export_only:
        model.eval()
        export(model, args.out_keypoints, args.out_orientation, meta())
        log(f"wrote {args.out_keypoints} and {args.out_orientation}")
        return
    try:
        sampler = CropSampler([SynthDataset(d, splits=("train",)) for d in args.data], augment=True,
                              seed=args.seed + 7 * epoch, randomise=args.randomise)
    except DataError as e:
        raise SystemExit(f"error: {e}")
    n = len(sampler)
    log(f"{n} trolley crops; net {sum(p.numel() for p in model.parameters()):,} parameters")
    rng = np.random.default_rng(args.seed + 1000 * epoch)
    budget = Budget(args.minutes)
    total = args.minutes * 60.0 + spent
    last_ck = budget.elapsed()
    logfile = os.path.splitext(args.ckpt)[0] + ".log"
    curves = args.curves or os.path.join(os.path.dirname(os.path.abspath(args.out_keypoints)), "keypoints-curves.png")
    run = None
    model.train()
    while budget.left():
        perm = rng.permutation(n) if args.hard == 1.0 else rng.choice(n, n, p=sampler.hard_weights(args.hard))
        for s in range(0, n - args.batch + 1, args.batch):
            if not budget.left():
                break
            for g in opt.param_groups:
                g["lr"] = args.lr * g.get("mult", 1.0) * lr_factor((spent + budget.elapsed()) / total)
            x, t, w, alpha = batch(sampler, perm[s:s + args.batch])
            heat, probs, _ = model(x)
            if args.swap_invariant is None:
                lk = joints_mse(heat, t, w, args.fg_weight)
            else:
                lk = swap_invariant_mse(heat, t, w, args.fg_weight, args.swap_invariant)
            psi = circular_gaussian_target(BINS, alpha, args.sigma_deg)
            lo = paper_loss(probs, psi)
            loss = lk + args.orientation_weight * lo
            if args.ce_weight > 0:
                # From a near-uniform softmax over 360 bins, J's gradient is ~1/360 of the target's
                # and the head barely moves in a CPU-sized run; the cross-entropy to psi / sum(psi)
                # has the same minimiser direction and starts it.
                loss = loss + args.ce_weight * ce_to_target(probs, psi)
            opt.zero_grad(set_to_none=True)
            loss.backward()
            opt.step()
            step += 1
            with torch.no_grad():
                d = (probs.argmax(1).float() - alpha.remainder(360)).abs().remainder(360)
                err = torch.minimum(d, 360 - d).mean().item()
            cur = np.array([lk.item(), lo.item(), err])
            run = cur if run is None else 0.95 * run + 0.05 * cur
            if step % 20 == 0:
                log(f"step {step} epoch {epoch} lr {opt.param_groups[0]['lr']:.2e} kp {run[0]:.5f} "
                    f"orient J {run[1]:.4f} train-err {run[2]:.1f} deg ({(spent + budget.elapsed()) / 60:.1f} min)",
                    logfile)
            if budget.elapsed() - last_ck > args.ckpt_minutes * 60:
                save_checkpoint(args.ckpt, model, opt, step, epoch, {"spent_s": spent + budget.elapsed()})
                save_curves(logfile, curves, [("kp", "keypoint heatmap loss (EMA)"), ("train-err", "orientation train error, deg (EMA)")])
                last_ck = budget.elapsed()
        else:
            epoch += 1
    spent += budget.elapsed()
    save_checkpoint(args.ckpt, model, opt, step, epoch, {"spent_s": spent})
    model.eval()
    export(model, args.out_keypoints, args.out_orientation, meta())
    save_curves(logfile, curves, [("kp", "keypoint heatmap loss (EMA)"), ("train-err", "orientation train error, deg (EMA)")])
    log(f"done: {step} steps, {epoch} epochs, {spent / 60:.1f} min; wrote {args.out_keypoints}, "
        f"{args.out_orientation} and {args.ckpt}", logfile)


if __name__ == "__main__":
    main()
