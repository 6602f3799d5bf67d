"""Re-check committed goldens from the files alone: rebuild each reference model from the
"config" metadata, load the stored weights with strict=True (only num_batches_tracked may be
absent), rerun the float64 forward, NMS and decode, and compare with every stored tensor.
Run: python tools/goldens/verify_goldens.py [DIR]   (exits 1 on any mismatch)
"""
import json
import os
import sys

import numpy as np
import torch
from safetensors import safe_open

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from reference.hrnet import PoseHighResolutionNet  # noqa: E402
from reference.yolov5 import YOLOv5  # noqa: E402
from goldens.decode import hrnet_decode, xyxy_to_center_scale  # noqa: E402
from goldens.nms import yolov5_nms  # noqa: E402


def read(path):
    with safe_open(path, "pt") as f:
        return {k: f.get_tensor(k) for k in f.keys()}, f.metadata() or {}


def load_strict(model, weights):
    missing, unexpected = model.load_state_dict({k: v.double() for k, v in weights.items()}, strict=False)
    bad = [k for k in missing if not k.endswith("num_batches_tracked")] + list(unexpected)
    if bad:
        raise SystemExit(f"state_dict mismatch: {bad[:5]}")
    return model.double().eval()


def close(name, got, want, failures):
    got, want = got.detach().double(), want.double()
    err = (got - want).norm() / max(want.norm(), 1e-30)
    print(f"  {name:12s} {list(want.shape)!s:20s} rel L2 {err:.2e}")
    if got.shape != want.shape or err > 1e-6:
        failures.append(name)


def main():
    d = sys.argv[1] if len(sys.argv) > 1 else os.path.join("tests", "goldens")
    torch.set_num_threads(1)
    failures = []
    for name in ("yolov5n_nc2", "hrnet_small_k6", "mebow_small_b360"):
        w, wmeta = read(os.path.join(d, f"{name}.weights.safetensors"))
        r, rmeta = read(os.path.join(d, f"{name}.ref.safetensors"))
        cfg = json.loads(rmeta["config"])
        print(f"{name}: weights {len(w)} tensors ({next(iter(w.values())).dtype}), metadata {wmeta}")
        x = r["images"].double()
        with torch.no_grad():
            if cfg["model"] == "yolov5n":
                m = load_strict(YOLOv5(cfg["depth_multiple"], cfg["width_multiple"], cfg["nc"], cfg["anchors_px"]), w)
                taps = [int(t.split(".")[1]) for t in cfg["taps"]]
                pred, out = m(x, taps=set(taps))
                close("pred", pred, r["pred"], failures)
                for i in taps:
                    close(f"model.{i}", out[i], r[f"model.{i}"], failures)
                det, why = yolov5_nms(pred.numpy(), check_margins=True)
                ok = why is None and det.shape == tuple(r["det"].shape) and np.allclose(det, r["det"].numpy(), atol=1e-3)
                print(f"  det          {list(det.shape)} {'equal' if ok else 'DIFFERENT ' + str(why)}")
                if not ok:
                    failures.append("det")
                # An f32 forward (what the GPU does) must give the same detections.
                pred32 = m.float()(x.float())
                det32, _ = yolov5_nms(pred32.double().numpy())
                same = det32.shape == det.shape and np.allclose(det32, det, atol=1e-2)
                print(f"  f32 forward  pred rel L2 {((pred32.double() - pred).norm() / pred.norm()):.2e}, "
                      f"det {'equal' if same else 'DIFFERENT'}")
                if not same:
                    failures.append("det from f32 forward")
                if json.loads(wmeta["names"]) != cfg["names"]:
                    failures.append("names")
            else:
                keys = ("stem_channels", "layer1_planes", "layer1_blocks", "num_joints", "final_conv_kernel",
                        "stages", "hoe_planes", "hoe_bins")
                m = load_strict(PoseHighResolutionNet(**{k: cfg[k] for k in keys if k in cfg}), w)
                hm, ori, taps = m(x)
                close("heatmaps", hm, r["heatmaps"], failures)
                if ori is not None:
                    close("orientation", ori, r["orientation"], failures)
                    if not torch.equal(ori.argmax(1), r["orientation"].argmax(1)):
                        failures.append("orientation argmax")
                    ori32 = m.float()(x.float())[1].double()
                    m.double()
                    e32 = (ori32 - ori).abs().max().item()
                    print(f"  f32 forward  orientation max abs error {e32:.1e}, argmax "
                          f"{'same' if torch.equal(ori32.argmax(1), ori.argmax(1)) else 'DIFFERENT'}")
                    if e32 > 1e-6 or not torch.equal(ori32.argmax(1), ori.argmax(1)):
                        failures.append("orientation from f32 forward")
                for k, v in taps.items():
                    if k in r:
                        close(k, v, r[k], failures)
                if "keypoints" in r:
                    c, s = xyxy_to_center_scale(r["boxes"].double().numpy())
                    close("center", torch.from_numpy(c), r["center"], failures)
                    close("scale", torch.from_numpy(s), r["scale"], failures)
                    kp, why = hrnet_decode(hm.numpy(), r["center"].double().numpy(), r["scale"].double().numpy(),
                                           check_margins=True)
                    close("keypoints", torch.from_numpy(kp), r["keypoints"], failures)
                    if why:
                        failures.append(why)
                    kp32, _ = hrnet_decode(m.float()(x.float())[0].double().numpy(), r["center"].double().numpy(),
                                           r["scale"].double().numpy())
                    dmax = np.abs(kp32[..., :2] - kp[..., :2]).max()
                    print(f"  f32 forward  keypoints max |dx| {dmax:.2e} px")
                    if dmax > 0.01:
                        failures.append("keypoints from f32 forward")
    print("OK" if not failures else f"FAILED: {failures}")
    sys.exit(1 if failures else 0)


if __name__ == "__main__":
    main()
