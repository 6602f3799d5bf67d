"""Readers for a `hpps synth` dataset: detector samples (letterboxed, YOLO labels) and crop samples
(HRNet centre/scale affine, 6 keypoints, viewing-ray yaw) for the keypoint/orientation net.

The dataset layout is documented in hpps/src/synth/dataset.rs: YOLO labels in images' pixel-edge
convention, COCO keypoints [x, y, v] (v 0 outside / 1 occluded / 2 visible), per trolley
`pose_base`, `visible_fraction`, `visibility_level`. Crop maths follow tools/goldens/decode.py and
networks.md §2.6 (aspect 0.75, padding 1.25, pixel_std 200, cv2.warpAffine with black borders).
"""
import json
import math
import os

import cv2
import numpy as np

MEAN = np.array([0.485, 0.456, 0.406], dtype=np.float32)
STD = np.array([0.229, 0.224, 0.225], dtype=np.float32)
CROP_W, CROP_H = 192, 256
HEAT_W, HEAT_H = 48, 64
NAMES = ["idle_trolley", "occupied_trolley"]
# Horizontal flip swaps left and right: front wheels 0<->1, rear wheels 2<->3, handle ends 4<->5.
FLIP_PAIRS = [(0, 1), (2, 3), (4, 5)]
FLIP_PERM = [1, 0, 3, 2, 5, 4]
LEVELS = ["lt40", "40to80", "gt80"]


class DataError(Exception):
    """A dataset that cannot be read; the message names the file and the field."""


def read_toml_mount(path):
    """(x, y) of the camera mount from camera.toml, read without a TOML dependency."""
    section, vals = None, {}
    try:
        with open(path) as f:
            for n, line in enumerate(f, 1):
                s = line.split("#", 1)[0].strip()
                if not s:
                    continue
                if s.startswith("["):
                    section = s.strip("[]").strip()
                elif section == "mount" and "=" in s:
                    k, v = (p.strip() for p in s.split("=", 1))
                    try:
                        vals[k] = float(v)
                    except ValueError:
                        raise DataError(f"{path} line {n}: mount.{k} is not a number: {v!r}") from None
    except OSError as e:
        raise DataError(f"cannot read {path}: {e}") from None
    return vals.get("x", 0.0), vals.get("y", 0.0)


def viewing_ray_yaw(pose_base, mount_xy):
    """Yaw alpha (radians, wrapped to (-pi, pi]) relative to the horizontal viewing ray from the
    camera to the trolley centre: mirrors hpps::geometry::yaw_from_robot(.., YawFrame::ViewingRay,
    ..), the convention hpps/src/orientation.rs gives the bins (bin j = j degrees)."""
    bearing = math.atan2(pose_base["y"] - mount_xy[1], pose_base["x"] - mount_xy[0])
    a = pose_base["theta"] - bearing
    a = math.atan2(math.sin(a), math.cos(a))
    return a if a > -math.pi else math.pi


class SynthDataset:
    """One `hpps synth` output folder, indexed by split."""

    def __init__(self, root, splits=("train",)):
        self.root = root
        ann_path = os.path.join(root, "annotations.json")
        try:
            with open(ann_path) as f:
                coco = json.load(f)
        except OSError as e:
            raise DataError(f"cannot read {ann_path}: {e} (is {root} a `hpps synth` output?)") from None
        except json.JSONDecodeError as e:
            raise DataError(f"{ann_path}: not valid JSON (line {e.lineno}): {e.msg}") from None
        for key in ("images", "annotations"):
            if key not in coco:
                raise DataError(f"{ann_path}: missing field '{key}'")
        self.mount = read_toml_mount(os.path.join(root, "camera.toml"))
        by_image = {}
        for i, a in enumerate(coco["annotations"]):
            for key in ("image_id", "category_id", "bbox", "keypoints", "pose_base", "visibility_level"):
                if key not in a:
                    raise DataError(f"{ann_path}: annotations[{i}] has no field '{key}'")
            by_image.setdefault(a["image_id"], []).append(a)
        self.images = [im for im in coco["images"] if im.get("split", "train") in splits]
        if not self.images:
            raise DataError(f"{ann_path}: no images in split(s) {list(splits)}")
        self.anns = {im["id"]: by_image.get(im["id"], []) for im in self.images}

    def path(self, im):
        return os.path.join(self.root, im["file_name"])

    def load_rgb(self, im):
        p = self.path(im)
        img = cv2.imread(p, cv2.IMREAD_COLOR | cv2.IMREAD_IGNORE_ORIENTATION)
        if img is None:
            raise DataError(f"cannot read image {p}")
        return cv2.cvtColor(img, cv2.COLOR_BGR2RGB)

    def boxes(self, im):
        """[n, 5] = class, x0, y0, x1, y1 (pixel edges) of the trolleys with a visible box."""
        rows = []
        for a in self.anns[im["id"]]:
            if a["bbox"] is None:
                continue
            x, y, w, h = a["bbox"]
            rows.append([a["category_id"] - 1, x, y, x + w, y + h])
        return np.array(rows, dtype=np.float32).reshape(-1, 5)

    def crop_items(self):
        """(image, annotation) for every trolley with a visible box: the keypoint/orientation samples."""
        return [(im, a) for im in self.images for a in self.anns[im["id"]] if a["bbox"] is not None]


# ---------------------------------------------------------------------------------------------
# Detector input
# ---------------------------------------------------------------------------------------------

def letterbox(img, size):
    """YOLOv5 letterbox (auto=False): scale to fit, gray 114 pad; returns image, gain, (padx, pady)."""
    h0, w0 = img.shape[:2]
    r = min(size / h0, size / w0)
    nw, nh = int(round(w0 * r)), int(round(h0 * r))
    if (nw, nh) != (w0, h0):
        img = cv2.resize(img, (nw, nh), interpolation=cv2.INTER_LINEAR)
    dw, dh = (size - nw) / 2, (size - nh) / 2
    top, bottom = int(round(dh - 0.1)), int(round(dh + 0.1))
    left, right = int(round(dw - 0.1)), int(round(dw + 0.1))
    img = cv2.copyMakeBorder(img, top, bottom, left, right, cv2.BORDER_CONSTANT, value=(114, 114, 114))
    return img, r, (dw, dh)


def load_detection_set(ds, size):
    """All images letterboxed to size x size (uint8 [N, size, size, 3]) and their boxes in
    letterboxed pixels (list of [n, 5] = class, x0, y0, x1, y1)."""
    imgs, labels = [], []
    for im in ds.images:
        img, r, (dw, dh) = letterbox(ds.load_rgb(im), size)
        b = ds.boxes(im).copy()
        b[:, [1, 3]] = b[:, [1, 3]] * r + dw
        b[:, [2, 4]] = b[:, [2, 4]] * r + dh
        imgs.append(img)
        labels.append(b)
    return np.stack(imgs), labels


def hsv_jitter(img, rng, hgain=0.015, sgain=0.5, vgain=0.35):
    """YOLOv5-style random HSV gains on a uint8 RGB image."""
    r = rng.uniform(-1, 1, 3) * [hgain, sgain, vgain] + 1
    hue, sat, val = cv2.split(cv2.cvtColor(img, cv2.COLOR_RGB2HSV))
    x = np.arange(0, 256, dtype=np.float32)
    lut_h = ((x * r[0]) % 180).astype(np.uint8)
    lut_s = np.clip(x * r[1], 0, 255).astype(np.uint8)
    lut_v = np.clip(x * r[2], 0, 255).astype(np.uint8)
    hsv = cv2.merge((cv2.LUT(hue, lut_h), cv2.LUT(sat, lut_s), cv2.LUT(val, lut_v)))
    return cv2.cvtColor(hsv, cv2.COLOR_HSV2RGB)


# ---------------------------------------------------------------------------------------------
# Crops for the keypoint / orientation net
# ---------------------------------------------------------------------------------------------

def random_affine(img, boxes, rng, scale=0.3, translate=0.1, min_area=0.1):
    """YOLOv5's scale/translate augmentation on a letterboxed detector image: zoom by a factor
    in [1 - scale, 1 + scale] about the centre and shift by up to `translate` of the side, gray
    114 outside. Boxes ([n, 5] = class, x0, y0, x1, y1 in pixels) are moved, clipped to the image,
    and dropped when under 2 px on a side or under `min_area` of their zoomed area (YOLOv5's
    `box_candidates`): a zoom in makes trolleys cut by the edge, a zoom out small ones."""
    h, w = img.shape[:2]
    s = rng.uniform(1 - scale, 1 + scale)
    tx, ty = rng.uniform(-translate, translate, 2) * (w, h)
    m = np.array([[s, 0, (1 - s) * w / 2 + tx], [0, s, (1 - s) * h / 2 + ty]], np.float64)
    out = cv2.warpAffine(img, m, (w, h), flags=cv2.INTER_LINEAR, borderValue=(114, 114, 114))
    b = boxes.copy()
    b[:, [1, 3]] = b[:, [1, 3]] * s + m[0, 2]
    b[:, [2, 4]] = b[:, [2, 4]] * s + m[1, 2]
    full = (b[:, 3] - b[:, 1]) * (b[:, 4] - b[:, 2])
    b[:, [1, 3]] = b[:, [1, 3]].clip(0, w)
    b[:, [2, 4]] = b[:, [2, 4]].clip(0, h)
    bw, bh = b[:, 3] - b[:, 1], b[:, 4] - b[:, 2]
    keep = (bw > 2) & (bh > 2) & (bw * bh > min_area * np.maximum(full, 1e-9))
    return out, b[keep]


def randomise_domain(crop, rng):
    """Photometric domain randomisation on a uint8 RGB crop: Gaussian blur or motion-free defocus,
    per-pixel sensor noise, and JPEG re-encoding, each with its own probability, so the nets do
    not learn the renderer's exact sharpness and noise."""
    if rng.uniform() < 0.3:
        k = int(rng.choice([3, 5]))
        crop = cv2.GaussianBlur(crop, (k, k), rng.uniform(0.5, 1.5))
    if rng.uniform() < 0.3:
        crop = np.clip(crop.astype(np.float32) + rng.normal(0, rng.uniform(2, 12), crop.shape), 0, 255).astype(np.uint8)
    if rng.uniform() < 0.3:
        ok, enc = cv2.imencode(".jpg", crop, [cv2.IMWRITE_JPEG_QUALITY, int(rng.uniform(30, 90))])
        if ok:
            crop = cv2.imdecode(enc, cv2.IMREAD_COLOR)
    return crop


def box_to_center_scale(x0, y0, x1, y1, aspect=CROP_W / CROP_H, pixel_std=200.0, padding=1.25):
    """HRNet `_xywh2cs` (see tools/goldens/decode.py)."""
    w, h = x1 - x0, y1 - y0
    c = np.array([x0 + 0.5 * w, y0 + 0.5 * h], dtype=np.float64)
    if w > aspect * h:
        h = w / aspect
    elif w < aspect * h:
        w = h * aspect
    return c, np.array([w, h]) / pixel_std * padding


def crop_affine(center, src_w, out_w=CROP_W, out_h=CROP_H):
    """The rot=0 HRNet affine: u = (x - cx) * out_w / src_w + out_w / 2 (same for v)."""
    s = out_w / src_w
    return np.array([[s, 0, out_w / 2 - center[0] * s], [0, s, out_h / 2 - center[1] * s]], dtype=np.float64)


def warp_crop(img, center, src_w):
    return cv2.warpAffine(img, crop_affine(center, src_w), (CROP_W, CROP_H), flags=cv2.INTER_LINEAR,
                          borderMode=cv2.BORDER_CONSTANT, borderValue=(0, 0, 0))


def normalise(crop_rgb):
    """uint8 HWC RGB -> float32 CHW, ImageNet mean/std (networks.md §2.6)."""
    x = crop_rgb.astype(np.float32) / 255.0
    return ((x - MEAN) / STD).transpose(2, 0, 1)


def keypoints_in_crop(kps, center, src_w):
    """[6, 3] image keypoints (pixel-edge x, y, v) -> heatmap coordinates [6, 2] and v.

    The dataset's x, y are pixel-centre coordinates + 0.5; the HRNet maps work on pixel centres,
    so 0.5 is taken off first (decode.py returns pixel-centre coordinates)."""
    k = np.asarray(kps, dtype=np.float64).reshape(-1, 3)
    xy = k[:, :2] - 0.5
    hs = HEAT_W / src_w
    hx = (xy[:, 0] - center[0]) * hs + HEAT_W / 2
    hy = (xy[:, 1] - center[1]) * hs + HEAT_H / 2
    return np.stack([hx, hy], 1), k[:, 2].astype(np.int64)


def heatmap_targets(hxy, vis, sigma=2.0, occluded_amp=0.5):
    """Gaussian targets [6, 64, 48] (sigma in heatmap pixels) and per-joint weights [6].

    Visible joints peak at 1, occluded ones (v = 1, position known from the renderer) at
    `occluded_amp`, so the peak value also says how visible a joint is; joints outside the image
    (v = 0) or outside the heatmap get weight 0."""
    k = len(vis)
    target = np.zeros((k, HEAT_H, HEAT_W), dtype=np.float32)
    weight = np.zeros(k, dtype=np.float32)
    ys, xs = np.mgrid[0:HEAT_H, 0:HEAT_W]
    for j in range(k):
        if vis[j] == 0:
            continue
        x, y = hxy[j]
        if not (-0.5 <= x < HEAT_W - 0.5 and -0.5 <= y < HEAT_H - 0.5):
            continue
        amp = 1.0 if vis[j] == 2 else occluded_amp
        target[j] = amp * np.exp(-((xs - x) ** 2 + (ys - y) ** 2) / (2 * sigma * sigma))
        weight[j] = 1.0
    return target, weight


class CropSampler:
    """Keypoint/orientation samples from the visible boxes, with optional augmentation
    (centre shift, scale jitter, horizontal flip, HSV jitter). Images are cached in memory."""

    def __init__(self, datasets, augment, seed=0, cache=True, randomise=False):
        """`datasets`: one SynthDataset or a list of them (e.g. renders of two renderer versions);
        `randomise`: also blur, noise and JPEG (see `randomise_domain`)."""
        datasets = datasets if isinstance(datasets, (list, tuple)) else [datasets]
        self.augment = augment
        self.randomise = randomise
        self.items = [(d, im, a) for d in datasets for im, a in d.crop_items()]
        if not self.items:
            raise DataError(f"{', '.join(d.root for d in datasets)}: no trolley with a visible box in the chosen split")
        self.rng = np.random.default_rng(seed)
        self.cache = {} if cache else None

    def __len__(self):
        return len(self.items)

    def hard_weights(self, hard=2.0):
        """Sampling weights: trolleys under 80 % visible or touching the image edge count `hard`
        times, so the rarer hard cases (occlusion, truncation) are seen more often."""
        w = np.ones(len(self.items))
        for i, (ds, im, a) in enumerate(self.items):
            x, y, bw, bh = a["bbox"]
            edge = x < 2 or y < 2 or x + bw > im["width"] - 2 or y + bh > im["height"] - 2
            if a["visibility_level"] != "gt80" or edge:
                w[i] = hard
        return w / w.sum()

    def image(self, ds, im):
        if self.cache is None:
            return ds.load_rgb(im)
        key = (ds.root, im["id"])
        if key not in self.cache:
            self.cache[key] = ds.load_rgb(im)
        return self.cache[key]

    def sample(self, i):
        """(input [3,256,192], heatmaps [6,64,48], weights [6], alpha radians, meta dict)."""
        ds, im, a = self.items[i]
        img = self.image(ds, im)
        x, y, w, h = a["bbox"]
        center, scale = box_to_center_scale(x - 0.5, y - 0.5, x - 0.5 + w, y - 0.5 + h)
        src_w = scale[0] * 200.0
        alpha = viewing_ray_yaw(a["pose_base"], ds.mount)
        kps = np.asarray(a["keypoints"], dtype=np.float64).reshape(-1, 3)
        flip = False
        if self.augment:
            r = self.rng
            center = center + r.uniform(-0.1, 0.1, 2) * src_w
            src_w = src_w * math.exp(r.uniform(-0.25, 0.25))
            flip = r.uniform() < 0.5
        crop = warp_crop(img, center, src_w)
        hxy, vis = keypoints_in_crop(kps, center, src_w)
        if flip:
            crop = crop[:, ::-1].copy()
            # Crop pixel u = 4 * hx (the HRNet maps, rot 0); u -> CROP_W - 1 - u is hx -> 47.75 - hx.
            hxy[:, 0] = (CROP_W - 1) / (CROP_W / HEAT_W) - hxy[:, 0]
            hxy, vis = hxy[FLIP_PERM], vis[FLIP_PERM]
            alpha = -alpha
        if self.augment:
            crop = hsv_jitter(crop, self.rng)
        if self.randomise:
            crop = randomise_domain(crop, self.rng)
        target, weight = heatmap_targets(hxy, vis)
        meta = {"center": center, "src_w": src_w, "level": a["visibility_level"], "vis": vis,
                "kps": kps, "occupied": a["category_id"] == 2, "bbox_full": a.get("bbox_full")}
        return normalise(crop), target, weight, alpha, meta
