"""Anchor-based YOLOv5 (ultralytics v6.0-v7.0 architecture) with the official state_dict names.

The model is built from depth/width multiples the way ``parse_model`` scales the yolov5*.yaml
backbone and head, so ``yolov5n``/``yolov5s`` give exactly the official 349 state_dict entries.
``forward`` returns the eval output of Detect (xywh in input pixels, sigmoid obj and classes)
and, on request, the outputs of chosen layers.
"""
import math

import torch
from torch import nn

# Official P3/P4/P5 anchors in pixels (yolov5*.yaml); the buffer stores them divided by stride.
ANCHORS_PX = [
    [[10, 13], [16, 30], [33, 23]],
    [[30, 61], [62, 45], [59, 119]],
    [[116, 90], [156, 198], [373, 326]],
]
STRIDES = [8, 16, 32]
BN_EPS = 1e-3  # initialize_weights sets every YOLOv5 BN to eps 1e-3
VARIANTS = {"n": (0.33, 0.25), "s": (0.33, 0.50), "m": (0.67, 0.75), "l": (1.0, 1.0), "x": (1.33, 1.25)}

# (from, repeats, module, args) of yolov5*.yaml v6.0+, args before width scaling.
BACKBONE_HEAD = [
    (-1, 1, "Conv", [64, 6, 2, 2]),
    (-1, 1, "Conv", [128, 3, 2]),
    (-1, 3, "C3", [128]),
    (-1, 1, "Conv", [256, 3, 2]),
    (-1, 6, "C3", [256]),
    (-1, 1, "Conv", [512, 3, 2]),
    (-1, 9, "C3", [512]),
    (-1, 1, "Conv", [1024, 3, 2]),
    (-1, 3, "C3", [1024]),
    (-1, 1, "SPPF", [1024, 5]),
    (-1, 1, "Conv", [512, 1, 1]),
    (-1, 1, "Upsample", []),
    ([-1, 6], 1, "Concat", []),
    (-1, 3, "C3", [512, False]),
    (-1, 1, "Conv", [256, 1, 1]),
    (-1, 1, "Upsample", []),
    ([-1, 4], 1, "Concat", []),
    (-1, 3, "C3", [256, False]),
    (-1, 1, "Conv", [256, 3, 2]),
    ([-1, 14], 1, "Concat", []),
    (-1, 3, "C3", [512, False]),
    (-1, 1, "Conv", [512, 3, 2]),
    ([-1, 10], 1, "Concat", []),
    (-1, 3, "C3", [1024, False]),
    ([17, 20, 23], 1, "Detect", []),
]


class Conv(nn.Module):
    """Conv2d (no bias) + BatchNorm (eps 1e-3) + SiLU; padding k//2 unless given."""

    def __init__(self, c1, c2, k=1, s=1, p=None):
        super().__init__()
        self.conv = nn.Conv2d(c1, c2, k, s, k // 2 if p is None else p, bias=False)
        self.bn = nn.BatchNorm2d(c2, eps=BN_EPS, momentum=0.03)
        self.act = nn.SiLU()

    def forward(self, x):
        return self.act(self.bn(self.conv(x)))


class Bottleneck(nn.Module):
    """1x1 then 3x3 Conv; the residual is added after the second SiLU when shapes allow."""

    def __init__(self, c1, c2, shortcut=True, e=1.0):
        super().__init__()
        c_ = int(c2 * e)
        self.cv1 = Conv(c1, c_, 1, 1)
        self.cv2 = Conv(c_, c2, 3, 1)
        self.add = shortcut and c1 == c2

    def forward(self, x):
        y = self.cv2(self.cv1(x))
        return x + y if self.add else y


class C3(nn.Module):
    """CSP block: cv3(cat[m(cv1(x)), cv2(x)]) -- the bottleneck branch comes first."""

    def __init__(self, c1, c2, n=1, shortcut=True):
        super().__init__()
        c_ = int(c2 * 0.5)
        self.cv1 = Conv(c1, c_, 1, 1)
        self.cv2 = Conv(c1, c_, 1, 1)
        self.cv3 = Conv(2 * c_, c2, 1)
        self.m = nn.Sequential(*(Bottleneck(c_, c_, shortcut, e=1.0) for _ in range(n)))

    def forward(self, x):
        return self.cv3(torch.cat([self.m(self.cv1(x)), self.cv2(x)], dim=1))


class SPPF(nn.Module):
    """cv1, three chained 5x5 stride-1 max pools (-inf padding), concat, cv2."""

    def __init__(self, c1, c2, k=5):
        super().__init__()
        c_ = c1 // 2
        self.cv1 = Conv(c1, c_, 1, 1)
        self.cv2 = Conv(c_ * 4, c2, 1, 1)
        self.m = nn.MaxPool2d(kernel_size=k, stride=1, padding=k // 2)

    def forward(self, x):
        x = self.cv1(x)
        y1 = self.m(x)
        y2 = self.m(y1)
        return self.cv2(torch.cat([x, y1, y2, self.m(y2)], dim=1))


class Concat(nn.Module):
    def __init__(self, dim=1):
        super().__init__()
        self.d = dim

    def forward(self, xs):
        return torch.cat(xs, self.d)


class Detect(nn.Module):
    """Three 1x1 convs with bias; eval decode with sigmoid on every field, wh = (2p)^2 * anchor."""

    def __init__(self, nc, anchors_grid, ch):
        super().__init__()
        self.nc = nc
        self.no = nc + 5
        self.nl = len(anchors_grid)
        self.na = len(anchors_grid[0])
        # Stored in grid units (pixels / stride), as the official build leaves the buffer.
        self.register_buffer("anchors", torch.tensor(anchors_grid, dtype=torch.float32).view(self.nl, -1, 2))
        self.m = nn.ModuleList(nn.Conv2d(c, self.no * self.na, 1) for c in ch)
        self.stride = torch.tensor(STRIDES[: self.nl], dtype=torch.float32)

    def forward(self, xs):
        z = []
        for i in range(self.nl):
            t = self.m[i](xs[i])
            bs, _, ny, nx = t.shape
            t = t.view(bs, self.na, self.no, ny, nx).permute(0, 1, 3, 4, 2)
            p = t.sigmoid()
            s = float(self.stride[i])
            gy, gx = torch.meshgrid(torch.arange(ny, dtype=p.dtype), torch.arange(nx, dtype=p.dtype), indexing="ij")
            grid = torch.stack((gx, gy), 2).view(1, 1, ny, nx, 2)
            anchor_px = (self.anchors[i].to(p.dtype) * s).view(1, self.na, 1, 1, 2)
            xy = (p[..., 0:2] * 2 - 0.5 + grid) * s
            wh = (p[..., 2:4] * 2) ** 2 * anchor_px
            z.append(torch.cat((xy, wh, p[..., 4:]), -1).reshape(bs, -1, self.no))
        return torch.cat(z, 1)


def make_divisible(x, divisor=8):
    return math.ceil(x / divisor) * divisor


class YOLOv5(nn.Module):
    """DetectionModel stand-in: ``self.model`` is the Sequential, so keys are ``model.<i>...``."""

    def __init__(self, depth_multiple=0.33, width_multiple=0.25, nc=80, anchors_px=None):
        super().__init__()
        anchors_px = ANCHORS_PX if anchors_px is None else anchors_px
        anchors_grid = [[[w / s, h / s] for w, h in lvl] for lvl, s in zip(anchors_px, STRIDES)]
        self.depth_multiple, self.width_multiple, self.nc = depth_multiple, width_multiple, nc
        ch = [3]
        layers = []
        for i, (f, n, name, args) in enumerate(BACKBONE_HEAD):
            n = max(round(n * depth_multiple), 1) if n > 1 else n
            if name in ("Conv", "C3", "SPPF"):
                c1 = ch[f]
                c2 = make_divisible(args[0] * width_multiple, 8)
                if name == "Conv":
                    m = Conv(c1, c2, *args[1:])
                elif name == "C3":
                    m = C3(c1, c2, n, *args[1:])
                else:
                    m = SPPF(c1, c2, *args[1:])
            elif name == "Upsample":
                m, c2 = nn.Upsample(None, 2, "nearest"), ch[f]
            elif name == "Concat":
                m, c2 = Concat(1), sum(ch[x] for x in f)
            else:
                m, c2 = Detect(nc, anchors_grid, [ch[x] for x in f]), None
            m.f, m.i = f, i
            layers.append(m)
            if i == 0:
                ch = []
            ch.append(c2)
        self.model = nn.Sequential(*layers)

    def forward(self, x, taps=()):
        """Return ``pred`` [N, A, 5+nc]; with ``taps`` also a dict {index: layer output}."""
        outs, tapped = [], {}
        for m in self.model:
            if m.f != -1:
                x = outs[m.f] if isinstance(m.f, int) else [x if j == -1 else outs[j] for j in m.f]
            x = m(x)
            outs.append(x)
            if m.i in taps:
                tapped[m.i] = x
        return (x, tapped) if taps else x


def yolov5(variant="n", nc=80):
    gd, gw = VARIANTS[variant]
    return YOLOv5(gd, gw, nc)
