"""The YOLOv5 (v6/v7) training loss, written from its description: targets matched to anchors whose
width/height ratio is within `anchor_t` (4.0), each target also assigned to the two neighbouring
cells nearest its centre, CIoU box loss, BCE objectness with the IoU as target, BCE classes."""
import math

import torch
from torch import nn


def bbox_ciou(p, t, eps=1e-7):
    """Complete IoU of boxes p and t, both [n, 4] as (cx, cy, w, h)."""
    px0, px1 = p[:, 0] - p[:, 2] / 2, p[:, 0] + p[:, 2] / 2
    py0, py1 = p[:, 1] - p[:, 3] / 2, p[:, 1] + p[:, 3] / 2
    tx0, tx1 = t[:, 0] - t[:, 2] / 2, t[:, 0] + t[:, 2] / 2
    ty0, ty1 = t[:, 1] - t[:, 3] / 2, t[:, 1] + t[:, 3] / 2
    inter = (torch.min(px1, tx1) - torch.max(px0, tx0)).clamp(0) * (torch.min(py1, ty1) - torch.max(py0, ty0)).clamp(0)
    w1, h1, w2, h2 = p[:, 2], p[:, 3] + eps, t[:, 2], t[:, 3] + eps
    union = w1 * h1 + w2 * h2 - inter + eps
    iou = inter / union
    cw = torch.max(px1, tx1) - torch.min(px0, tx0)
    ch = torch.max(py1, ty1) - torch.min(py0, ty0)
    c2 = cw ** 2 + ch ** 2 + eps
    rho2 = (p[:, 0] - t[:, 0]) ** 2 + (p[:, 1] - t[:, 1]) ** 2
    v = (4 / math.pi ** 2) * (torch.atan(w2 / h2) - torch.atan(w1 / h1)) ** 2
    with torch.no_grad():
        alpha = v / (v - iou + (1 + eps))
    return iou - (rho2 / c2 + v * alpha)


def raw_forward(model, x):
    """The three Detect conv outputs [B, na, ny, nx, 5 + nc] (no decode) of reference.yolov5.YOLOv5."""
    outs = []
    layers = list(model.model)
    for m in layers[:-1]:
        if m.f != -1:
            x = outs[m.f] if isinstance(m.f, int) else [x if j == -1 else outs[j] for j in m.f]
        x = m(x)
        outs.append(x)
    det = layers[-1]
    feats = [outs[j] for j in det.f]
    res = []
    for i, f in enumerate(feats):
        t = det.m[i](f)
        bs, _, ny, nx = t.shape
        res.append(t.view(bs, det.na, det.no, ny, nx).permute(0, 1, 3, 4, 2).contiguous())
    return res


def init_detect_biases(model, image_size=640):
    """YOLOv5's prior for the Detect biases: ~8 objects per 640 image, class prob 0.6/(nc-0.99)."""
    det = model.model[-1]
    for mi, s in zip(det.m, det.stride):
        b = mi.bias.view(det.na, -1)
        with torch.no_grad():
            b[:, 4] += math.log(8 / (image_size / float(s)) ** 2)
            b[:, 5:] += math.log(0.6 / (det.nc - 0.99))


class YoloLoss:
    def __init__(self, model, image_size, anchor_t=4.0, box=0.05, obj=1.0, cls=0.5):
        det = model.model[-1]
        self.na, self.nc, self.nl = det.na, det.nc, det.nl
        self.anchors = det.anchors  # grid units, [nl, na, 2]
        self.anchor_t = anchor_t
        self.balance = [4.0, 1.0, 0.4]
        self.hyp_box = box * 3 / self.nl
        self.hyp_cls = cls * self.nc / 80 * 3 / self.nl
        self.hyp_obj = obj * (image_size / 640) ** 2 * 3 / self.nl
        self.bce = nn.BCEWithLogitsLoss()

    def build_targets(self, preds, targets):
        """targets [nt, 6] = image index, class, cx, cy, w, h (normalised to the input size)."""
        na, nt = self.na, targets.shape[0]
        tcls, tbox, indices, anch = [], [], [], []
        gain = torch.ones(7)
        ai = torch.arange(na, dtype=torch.float32).view(na, 1).repeat(1, nt)
        targets = torch.cat((targets.repeat(na, 1, 1), ai[:, :, None]), 2)  # [na, nt, 7]
        g = 0.5
        off = torch.tensor([[0, 0], [1, 0], [0, 1], [-1, 0], [0, -1]], dtype=torch.float32) * g
        for i in range(self.nl):
            anchors = self.anchors[i]
            ny, nx = preds[i].shape[2:4]
            gain[2:6] = torch.tensor([nx, ny, nx, ny], dtype=torch.float32)
            t = targets * gain
            if nt:
                r = t[..., 4:6] / anchors[:, None]
                keep = torch.max(r, 1 / r).max(2)[0] < self.anchor_t
                t = t[keep]
                gxy = t[:, 2:4]
                gxi = gain[[2, 3]] - gxy
                j, k = ((gxy % 1 < g) & (gxy > 1)).T
                l, m = ((gxi % 1 < g) & (gxi > 1)).T
                sel = torch.stack((torch.ones_like(j), j, k, l, m))
                t = t.repeat((5, 1, 1))[sel]
                offsets = (torch.zeros_like(gxy)[None] + off[:, None])[sel]
            else:
                t = targets[0]
                offsets = 0
            b, c = t[:, :2].long().T
            gxy, gwh = t[:, 2:4], t[:, 4:6]
            gij = (gxy - offsets).long()
            gi = gij[:, 0].clamp_(0, nx - 1)
            gj = gij[:, 1].clamp_(0, ny - 1)
            a = t[:, 6].long()
            indices.append((b, a, gj, gi))
            tbox.append(torch.cat((gxy - torch.stack((gi, gj), 1), gwh), 1))
            anch.append(anchors[a])
            tcls.append(c)
        return tcls, tbox, indices, anch

    def __call__(self, preds, targets):
        lcls, lbox, lobj = torch.zeros(()), torch.zeros(()), torch.zeros(())
        tcls, tbox, indices, anch = self.build_targets(preds, targets)
        for i, p in enumerate(preds):
            b, a, gj, gi = indices[i]
            tobj = torch.zeros(p.shape[:4])
            if b.shape[0]:
                ps = p[b, a, gj, gi]
                pxy = ps[:, :2].sigmoid() * 2 - 0.5
                pwh = (ps[:, 2:4].sigmoid() * 2) ** 2 * anch[i]
                iou = bbox_ciou(torch.cat((pxy, pwh), 1), tbox[i])
                lbox = lbox + (1.0 - iou).mean()
                tobj[b, a, gj, gi] = iou.detach().clamp(0).to(tobj.dtype)
                if self.nc > 1:
                    tc = torch.zeros_like(ps[:, 5:])
                    tc[torch.arange(b.shape[0]), tcls[i]] = 1.0
                    lcls = lcls + self.bce(ps[:, 5:], tc)
            lobj = lobj + self.bce(p[..., 4], tobj) * self.balance[i]
        bs = preds[0].shape[0]
        parts = (lbox * self.hyp_box, lobj * self.hyp_obj, lcls * self.hyp_cls)
        return sum(parts) * bs, torch.stack([x.detach() for x in parts])
