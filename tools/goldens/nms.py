"""YOLOv5 non_max_suppression (utils/general.py defaults) in float64 numpy, with robustness checks.

Semantics as documented in networks.md §1.9: filter obj > conf, conf = obj * cls, best class
only, filter conf > conf, sort by conf descending, class-aware greedy NMS (suppress IoU > iou),
max_det. With ``check_margins`` it also reports (second return value) why the result could flip
under ~1e-5 float error: a value within 1e-3 of a threshold, two class scores or two competing
confidences that nearly tie, or an IoU within 1e-3 of iou_thres between a kept box and a later one.
"""
import numpy as np


def iou_one(box, boxes):
    x0 = np.maximum(box[0], boxes[:, 0])
    y0 = np.maximum(box[1], boxes[:, 1])
    x1 = np.minimum(box[2], boxes[:, 2])
    y1 = np.minimum(box[3], boxes[:, 3])
    inter = np.clip(x1 - x0, 0, None) * np.clip(y1 - y0, 0, None)
    area = lambda b: (b[..., 2] - b[..., 0]) * (b[..., 3] - b[..., 1])  # noqa: E731
    return inter / (area(box) + area(boxes) - inter)


def yolov5_nms(pred, conf_thres=0.25, iou_thres=0.45, max_det=300, check_margins=False, margin=1e-3):
    """pred [N, A, 5+nc] -> det [D, 7] = (batch, x0, y0, x1, y1, conf, class), and a reason or None."""
    rows, why = [], None
    for b in range(pred.shape[0]):
        x = pred[b]
        obj = x[:, 4]
        if check_margins and np.any(np.abs(obj - conf_thres) < margin):
            why = why or "objectness near conf_thres"
        x = x[obj > conf_thres]
        scores = x[:, 5:] * x[:, 4:5]
        cls = scores.argmax(1)
        conf = scores.max(1)
        if check_margins:
            if np.any(np.abs(conf - conf_thres) < margin):
                why = why or "class confidence near conf_thres"
            if scores.shape[1] > 1:
                s = np.sort(scores, axis=1)
                if np.any((s[:, -1] - s[:, -2] < margin) & (conf > conf_thres)):
                    why = why or "two class scores nearly tie"
        boxes = np.stack([x[:, 0] - x[:, 2] / 2, x[:, 1] - x[:, 3] / 2,
                          x[:, 0] + x[:, 2] / 2, x[:, 1] + x[:, 3] / 2], 1)
        keep = conf > conf_thres
        boxes, conf, cls = boxes[keep], conf[keep], cls[keep]
        order = np.argsort(-conf, kind="stable")[:30000]
        boxes, conf, cls = boxes[order], conf[order], cls[order]
        alive = np.ones(len(conf), bool)
        kept = []
        for i in range(len(conf)):
            if not alive[i]:
                continue
            kept.append(i)
            later = np.arange(i + 1, len(conf))
            later = later[cls[later] == cls[i]]
            if len(later) == 0:
                continue
            iou = iou_one(boxes[i], boxes[later])
            if check_margins:
                if np.any(np.abs(iou - iou_thres) < margin):
                    why = why or "IoU near iou_thres"
                close = later[(iou > iou_thres - margin) & (conf[i] - conf[later] < 1e-4)]
                if len(close):
                    why = why or "competing confidences nearly tie"
            alive[later[iou > iou_thres]] = False
        kept = kept[:max_det]
        for i in kept:
            rows.append([b, *boxes[i], conf[i], cls[i]])
    det = np.array(rows, dtype=np.float64).reshape(-1, 7)
    return det, why
