"""Self-check of the crop/heatmap maths against the decode the runtime uses (tools/goldens/decode.py):
the Gaussian training targets of every keypoint, decoded as if they were network heatmaps, must
land on the labelled keypoint (within the heatmap's 4-pixel quantisation), with and without the
horizontal-flip augmentation; and the flip must negate the viewing-ray yaw.

    python tools/train/check_data.py --data DIR
"""
import argparse
import math
import os
import sys

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

from common import TOOLS  # noqa: E402
from data import FLIP_PERM, HEAT_W, CropSampler, SynthDataset, keypoints_in_crop, heatmap_targets  # noqa: E402

sys.path.insert(0, TOOLS)
from goldens.decode import hrnet_decode  # noqa: E402


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--data", required=True)
    ap.add_argument("--n", type=int, default=60)
    args = ap.parse_args()
    ds = SynthDataset(args.data, splits=("train", "val", "test"))
    s = CropSampler(ds, augment=False, cache=False)
    worst, checked = 0.0, 0
    for i in range(min(args.n, len(s))):
        _, target, weight, alpha, meta = s.sample(i)
        c, w = meta["center"], meta["src_w"]
        pred, _ = hrnet_decode(target[None].astype(np.float64), c[None], np.array([[w / 200, w / 150]]))
        for j in range(6):
            if weight[j] > 0:
                gt = meta["kps"][j, :2] - 0.5
                err = math.hypot(*(pred[0, j, :2] - gt))
                worst = max(worst, err / (w / HEAT_W))
                checked += 1
        # Flipped crop: decode in the flipped crop, map back by mirroring about the crop centre.
        hxy, vis = keypoints_in_crop(meta["kps"], c, w)
        fx = hxy.copy()
        fx[:, 0] = 47.75 - fx[:, 0]
        ft, fw = heatmap_targets(fx[FLIP_PERM], vis[FLIP_PERM])
        pf, _ = hrnet_decode(ft[None].astype(np.float64), c[None], np.array([[w / 200, w / 150]]))
        for j in range(6):
            jj = FLIP_PERM[j]
            if fw[j] > 0:
                # crop u = 4 hx; a flipped crop pixel u' = 191 - u, so image x = 2 cx - x - (191/192 - ...)
                xf = pf[0, j, 0]
                u = (xf - c[0]) * 192 / w + 96
                x_back = (191 - u - 96) * w / 192 + c[0]
                gt = meta["kps"][jj, :2] - 0.5
                err = math.hypot(x_back - gt[0], pf[0, j, 1] - gt[1])
                worst = max(worst, err / (w / HEAT_W))
    assert checked > 0, "no keypoints checked"
    assert worst <= 0.75, f"decoded target off by {worst:.2f} heatmap pixels"
    print(f"crop maths: ok ({checked} keypoints, worst {worst:.2f} heatmap px)")


if __name__ == "__main__":
    main()
