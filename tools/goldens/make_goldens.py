"""Make the seeded golden tensors in tests/goldens/ for the Rust parity tests.

Run offline from the repository root:  python tools/goldens/make_goldens.py [--out DIR] [--only NAME]
Each golden is two safetensors files: <name>.weights.safetensors (state_dict, official names, no
num_batches_tracked) and <name>.ref.safetensors (input, expected outputs and intermediates, f32
storage of float64 PyTorch results, metadata "config" as JSON). The reference always runs on the
exact stored (rounded) weights and input. Rerunning reproduces the same bytes.
"""
import argparse
import json
import math
import os
import sys

import numpy as np
import torch

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from reference.hrnet import PoseHighResolutionNet  # noqa: E402
from reference.random_init import calibrate_convs, export_state, init_weights, round_to  # noqa: E402
from reference.yolov5 import ANCHORS_PX, STRIDES, YOLOv5  # noqa: E402
from goldens.decode import hrnet_decode, xyxy_to_center_scale  # noqa: E402
from goldens.nms import yolov5_nms  # noqa: E402
from goldens.st_write import save_safetensors  # noqa: E402

MEAN = np.array([0.485, 0.456, 0.406])
STD = np.array([0.229, 0.224, 0.225])
MAX_TRIES = 50


def smooth_image(rng, n, h, w):
    """Blurred colour noise plus random rectangles and ellipses, quantised to k/255 like a photo."""
    out = np.empty((n, 3, h, w))
    k = np.exp(-0.5 * (np.arange(-12, 13) / 4.0) ** 2)
    k /= k.sum()
    yy, xx = np.mgrid[0:h, 0:w]
    for b in range(n):
        img = rng.normal(0.0, 1.0, (3, h, w))
        for c in range(3):
            img[c] = np.apply_along_axis(lambda r: np.convolve(r, k, mode="same"), 1, img[c])
            img[c] = np.apply_along_axis(lambda r: np.convolve(r, k, mode="same"), 0, img[c])
        img = 0.5 + img / (6 * img.std())
        for _ in range(6):
            colour = rng.uniform(0.0, 1.0, 3)
            cx, cy = rng.uniform(0, w), rng.uniform(0, h)
            rx, ry = rng.uniform(w / 20, w / 4), rng.uniform(h / 20, h / 4)
            if rng.uniform() < 0.5:
                mask = (np.abs(xx - cx) < rx) & (np.abs(yy - cy) < ry)
            else:
                mask = ((xx - cx) / rx) ** 2 + ((yy - cy) / ry) ** 2 < 1.0
            img[:, mask] = colour[:, None] * 0.8 + 0.2 * img[:, mask]
        out[b] = np.clip(img, 0.0, 1.0)
    return np.round(out * 255.0) / 255.0


def as_f32(a):
    """The value the Rust side sees: float64 rounded to f32, returned as float64 again."""
    return torch.from_numpy(np.asarray(a, dtype=np.float32).astype(np.float64))


def f32(t):
    return t.detach().to(torch.float32).contiguous()


def save_pair(out_dir, name, weights, weights_meta, ref, config):
    save_safetensors(weights, os.path.join(out_dir, f"{name}.weights.safetensors"), weights_meta)
    meta = {"config": json.dumps(config, sort_keys=True)}
    save_safetensors({k: f32(v) for k, v in ref.items()}, os.path.join(out_dir, f"{name}.ref.safetensors"), meta)
    print(f"{name}: " + ", ".join(f"{k} {list(v.shape)}" for k, v in ref.items()))


# --------------------------------------------------------------------------------------------
# 1. yolov5n, nc=2
# --------------------------------------------------------------------------------------------
YOLO_SEED = 5000
YOLO_TAPS = (2, 4, 9, 17, 20, 23)


def detect_bias_init(detect, delta):
    """Ultralytics' _initialize_biases priors, plus a common objectness offset ``delta``."""
    with torch.no_grad():
        for conv, s in zip(detect.m, STRIDES):
            b = conv.bias.view(detect.na, -1)
            b[:, 4] += math.log(8 / (640 / s) ** 2) + delta
            b[:, 5:] += math.log(0.6 / (detect.nc - 0.99))


def make_yolov5(out_dir):
    names = ["idle_trolley", "occupied_trolley"]
    nc, shape = len(names), (2, 3, 256, 320)
    for attempt in range(MAX_TRIES):
        seed = YOLO_SEED + attempt
        rng = np.random.default_rng(seed + 100000)
        images = as_f32(smooth_image(rng, shape[0], shape[2], shape[3]))
        model = YOLOv5(0.33, 0.25, nc, ANCHORS_PX)
        init_weights(model, seed)
        model.double().eval()
        calibrate_convs(model, lambda: model(images), skip={f"model.24.m.{i}" for i in range(3)})
        round_to(model, torch.float16)
        detect = model.model[24]
        base_bias = [conv.bias.detach().clone() for conv in detect.m]
        with torch.no_grad():
            _, taps = model(images, taps={17, 20, 23})
        feats = [taps[17], taps[20], taps[23]]
        # Try objectness offsets nearest the ultralytics prior first.
        for delta in sorted(np.arange(-2.0, 10.0001, 0.05), key=lambda d: (abs(d - 4.0), d)):
            with torch.no_grad():
                for conv, b in zip(detect.m, base_bias):
                    conv.bias.copy_(b)
            detect_bias_init(detect, float(delta))
            round_to(detect, torch.float16)
            with torch.no_grad():
                pred = detect(feats)
            det, why = yolov5_nms(pred.numpy(), check_margins=True)
            if why is None and 5 <= len(det) <= 60 and all((det[:, 0] == b).sum() >= 2 for b in range(shape[0])):
                break
        else:
            print(f"yolov5 seed {seed}: no objectness offset gives a robust NMS result, next seed")
            continue
        with torch.no_grad():
            pred, taps = model(images, taps=set(YOLO_TAPS))
        det2, why = yolov5_nms(pred.numpy(), check_margins=True)
        assert why is None and np.array_equal(det, det2)
        break
    else:
        raise SystemExit("yolov5: no seed gave a robust golden")
    ref = {"images": images, "pred": pred, "det": torch.from_numpy(det)}
    ref.update({f"model.{i}": taps[i] for i in YOLO_TAPS})
    config = {
        "model": "yolov5n", "depth_multiple": 0.33, "width_multiple": 0.25, "nc": nc, "names": names,
        "anchors_px": ANCHORS_PX, "strides": STRIDES, "bn_eps": 1e-3, "input_shape": list(shape),
        "weights_dtype": "f16", "weights_seed": seed, "image_seed": seed + 100000,
        "obj_bias_offset": round(float(delta), 4),
        "nms": {"conf_thres": 0.25, "iou_thres": 0.45, "max_det": 300, "class_aware": True,
                "multi_label": False, "margin_conf": 1e-3, "margin_iou": 1e-3},
        "taps": [f"model.{i}" for i in YOLO_TAPS], "reference": "PyTorch float64",
    }
    weights_meta = {"names": json.dumps(names), "model": "yolov5n"}
    save_pair(out_dir, "yolov5n_nc2", export_state(model, torch.float16), weights_meta, ref, config)
    print(f"  {len(det)} detections (per image {[int((det[:, 0] == b).sum()) for b in range(shape[0])]}), "
          f"seed {seed}, obj offset {delta:.2f}")


# --------------------------------------------------------------------------------------------
# 2./3. small HRNet (keypoints) and MEBOW-style (orientation, 360 bins)
# --------------------------------------------------------------------------------------------
HRNET_SEED = 6000
MEBOW_SEED = 7000
SMALL = dict(
    stem_channels=16, layer1_planes=8, layer1_blocks=4, num_joints=6, final_conv_kernel=1,
    stages=[
        dict(num_modules=1, num_branches=2, block="BASIC", num_blocks=[2, 2], num_channels=[8, 16]),
        dict(num_modules=1, num_branches=3, block="BASIC", num_blocks=[2, 2, 2], num_channels=[8, 16, 32]),
        dict(num_modules=1, num_branches=4, block="BASIC", num_blocks=[2] * 4, num_channels=[8, 16, 32, 64]),
    ],
)
HOE = dict(hoe_planes=(16, 32, 64), hoe_bins=360)
# Boxes x0,y0,x1,y1 in a 640x480 original image: one taller and one wider than 3:4 (both branches
# of _xywh2cs); all values exact in f32.
BOXES = [[100.5, 50.25, 260.75, 400.0], [300.0, 200.0, 620.0, 330.5]]


def normalised_input(seed, shape):
    rng = np.random.default_rng(seed)
    img = smooth_image(rng, shape[0], shape[2], shape[3])
    return as_f32((img - MEAN[None, :, None, None]) / STD[None, :, None, None])


def build_small(seed, images, hoe):
    cfg = dict(SMALL, **(HOE if hoe else {}))
    model = PoseHighResolutionNet(**cfg)
    init_weights(model, seed, linear_gain=6.0)
    model.double().eval()
    calibrate_convs(model, lambda: model(images), skip={"final_layer"})
    round_to(model, torch.float32)
    return model, cfg


def make_hrnet(out_dir):
    shape = (2, 3, 256, 192)
    for attempt in range(MAX_TRIES):
        seed = HRNET_SEED + attempt
        images = normalised_input(seed + 100000, shape)
        model, cfg = build_small(seed, images, hoe=False)
        with torch.no_grad():
            heatmaps, _, taps = model(images)
        boxes = np.array(BOXES, dtype=np.float64)
        center, scale = xyxy_to_center_scale(boxes)
        center, scale = as_f32(center).numpy(), as_f32(scale).numpy()
        keypoints, why = hrnet_decode(heatmaps.numpy(), center, scale, check_margins=True)
        if why is None:
            break
        print(f"hrnet seed {seed}: {why}, next seed")
    else:
        raise SystemExit("hrnet: no seed gave a robust golden")
    ref = {"images": images, "heatmaps": heatmaps}
    ref.update({k: v for k, v in taps.items()})
    ref.update({"boxes": torch.from_numpy(boxes), "center": torch.from_numpy(center),
                "scale": torch.from_numpy(scale), "keypoints": torch.from_numpy(keypoints)})
    config = {
        "model": "hrnet", **cfg, "bn_eps": 1e-5, "input_shape": list(shape), "weights_dtype": "f32",
        "weights_seed": seed, "image_seed": seed + 100000, "normalised": "ImageNet mean/std applied",
        "decode": {"aspect_ratio": 0.75, "padding": 1.25, "pixel_std": 200, "heatmap_size_wh": [48, 64],
                   "quarter_pixel_shift": True, "original_image_wh": [640, 480]},
        "reference": "PyTorch float64",
    }
    weights_meta = {"model": "hrnet", "num_joints": "6"}
    save_pair(out_dir, "hrnet_small_k6", export_state(model, torch.float32), weights_meta, ref, config)
    print(f"  seed {seed}, keypoints[0] {np.round(keypoints[0], 2).tolist()}")


def make_mebow(out_dir):
    shape = (2, 3, 256, 192)
    for attempt in range(MAX_TRIES):
        seed = MEBOW_SEED + attempt
        images = normalised_input(seed + 100000, shape)
        model, cfg = build_small(seed, images, hoe=True)
        with torch.no_grad():
            heatmaps, orientation, taps = model(images)
        top2 = np.sort(orientation.numpy(), axis=1)[:, -2:]
        if np.all(top2[:, 1] - top2[:, 0] > 1e-2 * top2[:, 1]):
            break
        print(f"mebow seed {seed}: orientation argmax not robust, next seed")
    else:
        raise SystemExit("mebow: no seed gave a robust golden")
    ref = {"images": images, "heatmaps": heatmaps, "orientation": orientation}
    ref.update({k: taps[k] for k in ("stage4.0", "hoe_layer2", "hoe_layer3", "hoe_layer4")})
    config = {
        "model": "mebow", **cfg, "bn_eps": 1e-5, "input_shape": list(shape), "weights_dtype": "f32",
        "weights_seed": seed, "image_seed": seed + 100000, "normalised": "ImageNet mean/std applied",
        "orientation": "softmax over bins, bin k = k * 360/bins degrees",
        "argmax": orientation.argmax(1).tolist(), "reference": "PyTorch float64",
    }
    weights_meta = {"model": "mebow", "num_joints": "6", "bins": "360"}
    save_pair(out_dir, "mebow_small_b360", export_state(model, torch.float32), weights_meta, ref, config)
    print(f"  seed {seed}, argmax {orientation.argmax(1).tolist()}, "
          f"pmax {[round(v, 4) for v in orientation.max(1).values.tolist()]}")


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default=os.path.join("tests", "goldens"), help="output folder (default tests/goldens)")
    ap.add_argument("--only", choices=["yolov5", "hrnet", "mebow"], help="make one golden only")
    args = ap.parse_args()
    torch.set_num_threads(1)  # fixed reduction order, so reruns give the same bytes
    os.makedirs(args.out, exist_ok=True)
    for name, fn in (("yolov5", make_yolov5), ("hrnet", make_hrnet), ("mebow", make_mebow)):
        if args.only in (None, name):
            fn(args.out)


if __name__ == "__main__":
    main()
