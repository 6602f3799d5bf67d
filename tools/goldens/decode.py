"""HRNet box -> centre/scale and heatmap -> keypoint decode, as the official code does (float64).

xyxy_to_center_scale: coco.py _xywh2cs (aspect 0.75, pixel_std 200, padding 1.25).
hrnet_decode: inference.py get_final_preds: get_max_preds (first argmax, maxval <= 0 -> (0,0)),
quarter-pixel shift toward the higher neighbour only when 1 < px < W-1 and 1 < py < H-1, then
transform_preds with the inverse heatmap affine (rot 0: X = (hx - W/2) * src_w / W + cx).
With ``check_margins`` it also says why the decode could flip under small float error.
"""
import numpy as np


def xyxy_to_center_scale(boxes, aspect_ratio=0.75, pixel_std=200.0, padding=1.25):
    centers, scales = [], []
    for x0, y0, x1, y1 in boxes:
        w, h = x1 - x0, y1 - y0
        c = [x0 + w * 0.5, y0 + h * 0.5]
        if w > aspect_ratio * h:
            h = w / aspect_ratio
        elif w < aspect_ratio * h:
            w = h * aspect_ratio
        centers.append(c)
        scales.append([w / pixel_std * padding, h / pixel_std * padding])
    return np.array(centers), np.array(scales)


def hrnet_decode(heatmaps, center, scale, pixel_std=200.0, check_margins=False, margin=1e-3):
    """heatmaps [N,K,H,W] -> keypoints [N,K,3] = (x, y in original pixels, maxval), reason or None."""
    n, k, h, w = heatmaps.shape
    out = np.zeros((n, k, 3))
    why = None
    for b in range(n):
        src_w = scale[b][0] * pixel_std
        for j in range(k):
            hm = heatmaps[b, j]
            flat = hm.reshape(-1)
            idx = int(np.argmax(flat))
            maxval = flat[idx]
            x, y = float(idx % w), float(idx // w)
            tol = margin * hm.std()
            if check_margins:
                second = np.partition(flat, -2)[-2]
                if maxval - second < tol:
                    why = why or f"heatmap {b},{j}: top two values nearly tie"
                if abs(maxval) < tol:
                    why = why or f"heatmap {b},{j}: maxval near 0"
            if maxval <= 0:
                x = y = 0.0
            px, py = int(np.floor(x + 0.5)), int(np.floor(y + 0.5))
            if 1 < px < w - 1 and 1 < py < h - 1:
                dx = hm[py][px + 1] - hm[py][px - 1]
                dy = hm[py + 1][px] - hm[py - 1][px]
                if check_margins and (abs(dx) < tol or abs(dy) < tol):
                    why = why or f"heatmap {b},{j}: neighbour difference near 0"
                x += np.sign(dx) * 0.25
                y += np.sign(dy) * 0.25
            out[b, j, 0] = (x - w * 0.5) * (src_w / w) + center[b][0]
            out[b, j, 1] = (y - h * 0.5) * (src_w / w) + center[b][1]
            out[b, j, 2] = maxval
    return out, why
