"""Evaluate the bundled weights on a held-out `hpps synth` set and write tools/train/METRICS.md.

    python tools/train/evaluate.py --data DIR [--weights models/weights] [--out tools/train/METRICS.md]

In the paper's terms (its Tab. I and II):
* detection: precision and recall at confidence 0.25 and IoU 0.5, AP50 and AP50-95 (IoU 0.50:0.05:0.95,
  101-point interpolated precision envelope, detections at confidence >= 0.001 after class-aware
  NMS at IoU 0.6, 300 per image, boxes clipped to the image as val.py clips them) per class, on
  images letterboxed to the detector's own input size (`imgsz` in its metadata, else 320);
* keypoints: keypoint detection accuracy (KDA) by the trolley's visibility level, PCK style: a
  keypoint is correct when the decoded heatmap peak lies within 0.1 x the longer side of the
  trolley's full (unoccluded, unclipped) box of the true position; over visible keypoints (v = 2)
  and over all keypoints inside the image (v >= 1); crops from the true visible box;
* orientation: ADE (mean circular error, degrees) and Acc-5/15/30 (error <= 5/15/30 degrees) of
  argmax x 1 degree against the true viewing-ray yaw, same crops.
The whole test folder is used (every split), so pass a set rendered with a seed not used for training.
"""
import argparse
import datetime
import hashlib
import math
import os
import sys

import numpy as np
import torch
from safetensors.torch import load_file
from safetensors import safe_open

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

from common import TOOLS, setup  # noqa: E402
from data import FLIP_PAIRS, LEVELS, NAMES, CropSampler, DataError, SynthDataset, load_detection_set  # noqa: E402
from orientation import angle_error_deg, decode_deg  # noqa: E402

sys.path.insert(0, TOOLS)
from goldens.decode import hrnet_decode  # noqa: E402
from reference.hrnet import load_checked  # noqa: E402
from reference.yolov5 import yolov5  # noqa: E402

IOUS = np.linspace(0.5, 0.95, 10)
LEVEL_TEXT = {"lt40": "< 40 %", "40to80": "40-80 %", "gt80": "> 80 %"}


def load_detector(path):
    sd = {k: v.float() for k, v in load_file(path).items()}
    with safe_open(path, "pt") as f:
        meta = f.metadata() or {}
    model = yolov5(meta.get("model", "yolov5n")[-1], nc=sd["model.24.m.0.weight"].shape[0] // 3 - 5)
    missing, unexpected = model.load_state_dict(sd, strict=False)
    bad = [k for k in missing if not k.endswith("num_batches_tracked")] + list(unexpected)
    if bad:
        raise SystemExit(f"error: {path}: tensors do not match a YOLOv5n: {bad[:5]}")
    return model.eval(), meta


def detect(model, imgs, conf=0.001, iou=0.6, max_det=300, batch=8):
    out = []
    with torch.no_grad():
        for s in range(0, len(imgs), batch):
            x = torch.from_numpy(np.ascontiguousarray(imgs[s:s + batch].transpose(0, 3, 1, 2))).float() / 255
            for p in model(x):
                scores = p[:, 5:] * p[:, 4:5]
                c, cls = scores.max(1)
                keep = c > conf
                p, c, cls = p[keep], c[keep], cls[keep]
                boxes = torch.stack([p[:, 0] - p[:, 2] / 2, p[:, 1] - p[:, 3] / 2,
                                     p[:, 0] + p[:, 2] / 2, p[:, 1] + p[:, 3] / 2], 1)
                k = torch.from_numpy(batched_nms(boxes.numpy(), c.numpy(), cls.numpy(), iou)[:max_det])
                out.append(torch.cat([boxes[k], c[k, None], cls[k, None].float()], 1).numpy())
    return out


def clip_to_images(dets, ds, size):
    """Each image's boxes clipped to where the letterbox put the image, as YOLOv5's val.py
    (`scale_boxes`) and the runtime (`Detection::unletterbox`) clip them to the original image:
    a box of a trolley cut by the image edge otherwise reaches into the padding and loses IoU."""
    out = []
    for d, im in zip(dets, ds.images):
        h0, w0 = im["height"], im["width"]
        r = min(size / h0, size / w0)
        dw, dh = (size - w0 * r) / 2, (size - h0 * r) / 2
        d = d.copy()
        d[:, [0, 2]] = d[:, [0, 2]].clip(dw, dw + w0 * r)
        d[:, [1, 3]] = d[:, [1, 3]].clip(dh, dh + h0 * r)
        out.append(d)
    return out


def box_iou(a, b):
    """IoU matrix [len(a), len(b)] of x0, y0, x1, y1 boxes."""
    a, b = np.asarray(a, np.float64), np.asarray(b, np.float64)
    iw = np.clip(np.minimum(a[:, None, 2], b[None, :, 2]) - np.maximum(a[:, None, 0], b[None, :, 0]), 0, None)
    ih = np.clip(np.minimum(a[:, None, 3], b[None, :, 3]) - np.maximum(a[:, None, 1], b[None, :, 1]), 0, None)
    inter = iw * ih
    area = lambda r: (r[:, 2] - r[:, 0]).clip(0) * (r[:, 3] - r[:, 1]).clip(0)  # noqa: E731
    union = area(a)[:, None] + area(b)[None, :] - inter
    return np.where(union > 0, inter / np.maximum(union, 1e-12), 0.0)


def batched_nms(boxes, scores, classes, iou):
    """Class-aware greedy NMS; indices of the kept boxes, highest score first."""
    order = np.argsort(-scores, kind="stable")
    keep = []
    suppressed = np.zeros(len(boxes), bool)
    ious = box_iou(boxes, boxes) if len(boxes) else np.zeros((0, 0))
    for i in order:
        if suppressed[i]:
            continue
        keep.append(i)
        suppressed |= (ious[i] > iou) & (classes == classes[i])
    return np.array(keep, dtype=np.int64)


def greedy_pairs(iou, order, thr):
    """(detection, truth) pairs, greedy by `order` (confidence): each detection takes the unused
    truth it overlaps most, at IoU >= thr."""
    used = np.zeros(iou.shape[1], bool)
    pairs = []
    for i in order:
        cand = np.where(~used & (iou[i] >= thr))[0]
        if len(cand):
            j = cand[np.argmax(iou[i, cand])]
            used[j] = True
            pairs.append((i, j))
    return pairs


def match(dets, gts):
    """Per detection: TP flags at each IoU threshold (greedy by confidence, same class)."""
    tp = np.zeros((len(dets), len(IOUS)), bool)
    if len(dets) == 0 or len(gts) == 0:
        return tp
    iou = box_iou(dets[:, :4], gts[:, 1:5])
    iou = np.where(dets[:, 5:6] == gts[None, :, 0], iou, 0.0)
    order = np.argsort(-dets[:, 4], kind="stable")
    for t, thr in enumerate(IOUS):
        for i, _ in greedy_pairs(iou, order, thr):
            tp[i, t] = True
    return tp


def average_precision(tp, conf, n_gt):
    """101-point interpolated AP per IoU threshold."""
    if n_gt == 0:
        return np.full(len(IOUS), np.nan)
    order = np.argsort(-conf, kind="stable")
    tp = tp[order]
    ctp = np.cumsum(tp, 0)
    cfp = np.cumsum(~tp, 0)
    ap = np.zeros(len(IOUS))
    for t in range(len(IOUS)):
        rec = ctp[:, t] / n_gt
        prec = ctp[:, t] / np.maximum(ctp[:, t] + cfp[:, t], 1)
        mpre = np.concatenate([[1.0], prec, [0.0]])
        mrec = np.concatenate([[0.0], rec, [1.0]])
        mpre = np.flip(np.maximum.accumulate(np.flip(mpre)))
        xs = np.linspace(0, 1, 101)
        ap[t] = np.trapezoid(np.interp(xs, mrec, mpre), xs)
    return ap


def detection_metrics(dets, gts, conf_pr=0.25):
    rows = {}
    for c, name in enumerate(NAMES):
        tps, confs, n_gt, tp_pr, fp_pr = [], [], 0, 0, 0
        for d, g in zip(dets, gts):
            d = d[d[:, 5] == c]
            g = g[g[:, 0] == c]
            n_gt += len(g)
            tp = match(d, g)
            tps.append(tp)
            confs.append(d[:, 4])
            hi = d[:, 4] >= conf_pr
            tp_pr += int(tp[hi, 0].sum())
            fp_pr += int((~tp[hi, 0]).sum())
        tp = np.concatenate(tps) if tps else np.zeros((0, len(IOUS)), bool)
        conf = np.concatenate(confs) if confs else np.zeros(0)
        ap = average_precision(tp, conf, n_gt)
        rows[name] = dict(n=n_gt, P=tp_pr / max(tp_pr + fp_pr, 1), R=tp_pr / max(n_gt, 1),
                          mAP50=ap[0], mAP5095=float(np.mean(ap)))
    return rows


def recall_by_visibility(ds, dets, gts, conf=0.25, iou_thr=0.5):
    """Per visibility level: [trolleys, found with the right class, found with either class] at
    `conf` and `iou_thr` (greedy by confidence): where the mAP is lost."""
    out = {lv: [0, 0, 0] for lv in LEVELS}
    for im, d, g in zip(ds.images, dets, gts):
        levels = [a["visibility_level"] for a in ds.anns[im["id"]] if a["bbox"] is not None]
        d = d[d[:, 4] >= conf]
        if len(d) and len(g):
            iou = box_iou(d[:, :4], g[:, 1:5])
            order = np.argsort(-d[:, 4], kind="stable")
            for col, mask in ((1, d[:, 5:6] == g[None, :, 0]), (2, True)):
                for _, j in greedy_pairs(np.where(mask, iou, 0.0), order, iou_thr):
                    out[levels[j]][col] += 1
        for lv in levels:
            out[lv][0] += 1
    return out


def pose_metrics(pose_path, ds):
    sd = load_file(pose_path)
    model, cfg = load_checked({k: v.float() for k, v in sd.items()})
    model.eval()
    sampler = CropSampler(ds, augment=False, cache=False)
    # visible ok, visible n, in-image ok, in-image n, visible within 6 px L1, visible ok up to mirror swaps
    kp_hits = {lv: [0, 0, 0, 0, 0, 0] for lv in LEVELS}
    errs = {lv: [] for lv in LEVELS}
    items = list(range(len(sampler)))
    with torch.no_grad():
        for s in range(0, len(items), 16):
            batch = [sampler.sample(i) for i in items[s:s + 16]]
            x = torch.from_numpy(np.stack([b[0] for b in batch]))
            heat, probs, _ = model(x)
            centers = np.array([b[4]["center"] for b in batch])
            scales = np.array([[b[4]["src_w"] / 200.0, b[4]["src_w"] / 200.0 / 0.75] for b in batch])
            pred, _ = hrnet_decode(heat.double().numpy(), centers, scales)
            pred_deg = decode_deg(probs).numpy() if probs is not None else None
            for k, b in enumerate(batch):
                meta = b[4]
                lv = meta["level"]
                gt = meta["kps"]
                bf = meta["bbox_full"] or [0, 0, 1, 1]
                thr = 0.1 * max(bf[2], bf[3])
                def hit(pj, j):
                    return math.hypot(pred[k, pj, 0] - (gt[j, 0] - 0.5), pred[k, pj, 1] - (gt[j, 1] - 0.5)) <= thr
                for j in range(len(gt)):
                    v = int(gt[j, 2])
                    if v == 0:
                        continue
                    ok = hit(j, j)
                    kp_hits[lv][2] += ok
                    kp_hits[lv][3] += 1
                    if v == 2:
                        kp_hits[lv][0] += ok
                        kp_hits[lv][1] += 1
                        kp_hits[lv][4] += (abs(pred[k, j, 0] - (gt[j, 0] - 0.5)) + abs(pred[k, j, 1] - (gt[j, 1] - 0.5))) <= 6.0
                # Up to mirror swaps: per left/right pair, the better of the two assignments.
                for a, c in FLIP_PAIRS:
                    vis = [j for j in (a, c) if int(gt[j, 2]) == 2]
                    direct = sum(hit(j, j) for j in vis)
                    crossed = sum(hit(c if j == a else a, j) for j in vis)
                    kp_hits[lv][5] += max(direct, crossed)
                if pred_deg is not None:
                    errs[lv].append(float(angle_error_deg(pred_deg[k], math.degrees(b[3]))))
    return kp_hits, errs, cfg


def sha(path):
    return hashlib.sha256(open(path, "rb").read()).hexdigest()[:16]


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--data", required=True, help="held-out `hpps synth` folder (seed not used in training)")
    ap.add_argument("--weights", default="models/weights")
    ap.add_argument("--out", default="tools/train/METRICS.md")
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--force", action="store_true", help="overwrite --out")
    args = ap.parse_args()
    setup(args.threads, 0)
    if os.path.exists(args.out) and not args.force:
        raise SystemExit(f"error: {args.out} exists; pass --force to overwrite it")
    det_path = os.path.join(args.weights, "detector.safetensors")
    kp_path = os.path.join(args.weights, "keypoints.safetensors")
    or_path = os.path.join(args.weights, "orientation.safetensors")
    for p in (det_path, kp_path, or_path):
        if not os.path.isfile(p):
            raise SystemExit(f"error: {p} not found")
    try:
        ds = SynthDataset(args.data, splits=("train", "val", "test"))
    except DataError as e:
        raise SystemExit(f"error: {e}")
    import json
    try:
        synth = json.load(open(os.path.join(args.data, "synth.json")))
    except (OSError, ValueError):
        synth = {}

    model, meta = load_detector(det_path)
    size = int(meta.get("imgsz", "320"))
    imgs, gts = load_detection_set(ds, size)
    dets = clip_to_images(detect(model, imgs), ds, size)
    det = detection_metrics(dets, gts)
    by_vis = recall_by_visibility(ds, dets, gts)
    print("detection", det, by_vis, flush=True)
    kp_hits, _, kp_cfg = pose_metrics(kp_path, ds)
    print("keypoints", kp_hits, flush=True)
    _, errs, _ = pose_metrics(or_path, ds)

    L = ["# Metrics of the bundled weights on a held-out synthetic test set", "",
         f"Written by `python tools/train/evaluate.py --data {os.path.basename(os.path.normpath(args.data))} ...` on "
         f"{datetime.date.today().isoformat()}; rerun it to reproduce. Test set: `hpps synth --count "
         f"{synth.get('count', len(ds.images))} --seed {synth.get('seed', '?')}` (all of it; training used other "
         f"seeds), {len(ds.images)} images, {sum(len(g) for g in gts)} trolleys with a visible box.", "",
         "Weights: " + ", ".join(f"`{os.path.basename(p)}` sha256 {sha(p)}…" for p in (det_path, kp_path, or_path)),
         "", f"## Detection (YOLOv5n, {size}x{size})", "",
         "Precision and recall at confidence 0.25, IoU 0.5; AP 101-point interpolated; NMS IoU 0.6.", "",
         "| class | trolleys | P | R | mAP50 | mAP50-95 |", "|---|---|---|---|---|---|"]
    for name, r in det.items():
        L.append(f"| {name} | {r['n']} | {r['P']:.3f} | {r['R']:.3f} | {r['mAP50']:.3f} | {r['mAP5095']:.3f} |")
    allr = list(det.values())
    L.append(f"| all | {sum(r['n'] for r in allr)} | {np.mean([r['P'] for r in allr]):.3f} | "
             f"{np.mean([r['R'] for r in allr]):.3f} | {np.nanmean([r['mAP50'] for r in allr]):.3f} | "
             f"{np.nanmean([r['mAP5095'] for r in allr]):.3f} |")
    L += ["", "Recall by the trolley's visibility (confidence 0.25, IoU 0.5; 'either class': a box on the "
          "trolley with the other class also counts), which says where the mAP is lost:", "",
          "| visibility | trolleys | recall | recall, either class |", "|---|---|---|---|"]
    for lv in LEVELS:
        n, ok, anyc = by_vis[lv]
        L.append(f"| {LEVEL_TEXT[lv]} | {n} | {ok / max(n, 1):.3f} | {anyc / max(n, 1):.3f} |")
    L += ["", "## Keypoints (6, HRNet small) by trolley visibility", "",
          "KDA = share of keypoints whose decoded peak is within 0.1 x the longer side of the trolley's full box "
          "of the truth (crops from the true visible box, 256x192, padding 1.25).", "",
          "The 6 px column is the paper's criterion (|dx| + |dy| <= 6 px in the 640x480 image, visible keypoints); "
          "'up to mirror' counts a visible keypoint as right when it or its left/right twin's prediction hits it "
          "(the better assignment per pair), what a swap-invariant net is trained for before the geometry's relabeling.", "",
          "| visibility | trolleys | KDA visible kps (v=2) | 6 px (v=2) | up to mirror (v=2) | n | KDA in-image kps (v>=1) | n |",
          "|---|---|---|---|---|---|---|---|"]
    tot = [0, 0, 0, 0, 0, 0]
    for lv in LEVELS:
        h = kp_hits[lv]
        tot = [a + b for a, b in zip(tot, h)]
        L.append(f"| {LEVEL_TEXT[lv]} | {len(errs[lv])} | {h[0] / max(h[1], 1):.3f} | {h[4] / max(h[1], 1):.3f} | "
                 f"{h[5] / max(h[1], 1):.3f} | {h[1]} | {h[2] / max(h[3], 1):.3f} | {h[3]} |")
    L.append(f"| all | {sum(len(e) for e in errs.values())} | {tot[0] / max(tot[1], 1):.3f} | "
             f"{tot[4] / max(tot[1], 1):.3f} | {tot[5] / max(tot[1], 1):.3f} | {tot[1]} | "
             f"{tot[2] / max(tot[3], 1):.3f} | {tot[3]} |")
    L += ["", "## Orientation (360 bins, argmax x 1 degree, viewing-ray yaw)", "",
          "Flips: errors over 90 degrees (front read as rear); the last column is the ADE of the others.", "",
          "| visibility | trolleys | ADE (deg) | Acc-5 | Acc-15 | Acc-30 | flips | ADE w/o flips |",
          "|---|---|---|---|---|---|---|---|"]
    for lv in LEVELS + ["all"]:
        e = np.array(sum(errs.values(), []) if lv == "all" else errs[lv])
        if len(e) == 0:
            continue
        L.append(f"| {LEVEL_TEXT.get(lv, 'all')} | {len(e)} | {e.mean():.1f} | {(e <= 5).mean():.3f} | "
                 f"{(e <= 15).mean():.3f} | {(e <= 30).mean():.3f} | {int((e > 90).sum())} | "
                 f"{e[e <= 90].mean() if (e <= 90).any() else float('nan'):.1f} |")
    L.append("")
    with open(args.out, "w") as f:
        f.write("\n".join(L))
    print("\n".join(L))


if __name__ == "__main__":
    main()
