"""Offline self-test of the exporters on checkpoints built here the way the originals are saved.

No official checkpoint can be downloaded in this environment, so this builds them:
  * YOLOv5: a throw-away "yolov5 repo" (models/common.py, models/yolo.py whose classes are our
    reference modules under the official class names) is put on sys.path, a yolov5n DetectionModel
    is given names/yaml/stride attributes, .half()'d and torch.save'd in the strip_optimizer dict
    layout ({'model', 'ema': None, 'optimizer': None, 'epoch': -1, ...}) by a subprocess. The
    exporter then runs in a clean process, with stand-in classes and with --yolov5-repo; both outputs
    must be identical and load into the reference model (strict) to give the same forward output.
  * a fake anchor-free 'ultralytics' checkpoint must be refused with a clear message;
  * HRNet-W32 and MEBOW-W32 state_dicts saved with torch.save(model.state_dict()) (also with a
    'module.' prefix in a {'state_dict': ...} wrapper) convert and load strictly.
Run: python tools/export/selftest.py   (exits 1 on failure)
"""
import json
import os
import subprocess
import sys
import tempfile
import textwrap

import torch
from safetensors import safe_open

TOOLS = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
HERE = os.path.join(TOOLS, "export")
sys.path.insert(0, TOOLS)

from reference.hrnet import PoseHighResolutionNet, mebow_w32, hrnet_w32  # noqa: E402
from reference.random_init import init_weights  # noqa: E402
from reference.yolov5 import YOLOv5  # noqa: E402

FAILS = []


def check(cond, what):
    print(("ok    " if cond else "FAIL  ") + what)
    if not cond:
        FAILS.append(what)


def run(*args, env_path=None):
    env = dict(os.environ)
    env["PYTHONPATH"] = env_path or ""
    return subprocess.run([sys.executable, *args], capture_output=True, text=True, env=env)


def read(path):
    with safe_open(path, "pt") as f:
        return {k: f.get_tensor(k) for k in f.keys()}, f.metadata() or {}


FAKE_COMMON = """
from reference import yolov5 as _r
class Conv(_r.Conv): pass
class Bottleneck(_r.Bottleneck): pass
class C3(_r.C3): pass
class SPPF(_r.SPPF): pass
class Concat(_r.Concat): pass
"""
FAKE_YOLO = """
from reference import yolov5 as _r
class Detect(_r.Detect): pass
class DetectionModel(_r.YOLOv5): pass
Model = DetectionModel
"""
SAVE_YOLO = """
import sys, torch
import models.common as common, models.yolo as yolo
from reference.yolov5 import YOLOv5
from reference.random_init import init_weights
m = YOLOv5(0.33, 0.25, 3)
init_weights(m, 11)
for mod in m.modules():  # give every module its official class, as the real build would
    name = type(mod).__name__
    cls = getattr(common, name, None) or getattr(yolo, name, None)
    if cls is not None:
        mod.__class__ = cls
m.__class__ = yolo.DetectionModel
m.names = {0: "trolley", 1: "person", 2: "bag"}
m.yaml_file = "yolov5n.yaml"  # DetectionModel(cfg=path) keeps the file name here
m.yaml = {"nc": 3, "depth_multiple": 0.33, "width_multiple": 0.25, "anchors": 3}
m.stride = torch.tensor([8.0, 16.0, 32.0])
ckpt = {"epoch": -1, "best_fitness": None, "model": m.half(), "ema": None, "updates": None,
        "optimizer": None, "opt": {"imgsz": 640}, "git": None, "date": "2022-11-22T00:00:00"}
torch.save(ckpt, sys.argv[1])
torch.save(m.float().state_dict(), sys.argv[2])
"""
FAKE_ULTRA = """
import torch
from torch import nn
class DFL(nn.Module):
    def __init__(self):
        super().__init__(); self.conv = nn.Conv2d(16, 1, 1, bias=False)
class Detect(nn.Module):
    def __init__(self):
        super().__init__(); self.dfl = DFL(); self.cv2 = nn.ModuleList([nn.Conv2d(4, 64, 1)])
class DetectionModel(nn.Module):
    def __init__(self):
        super().__init__(); self.model = nn.Sequential(nn.Conv2d(3, 4, 3), Detect())
"""


def test_yolov5(tmp):
    repo = os.path.join(tmp, "yolov5")
    os.makedirs(os.path.join(repo, "models"))
    for name, text in (("__init__.py", ""), ("common.py", FAKE_COMMON), ("yolo.py", FAKE_YOLO)):
        with open(os.path.join(repo, "models", name), "w") as f:
            f.write(textwrap.dedent(text))
    ckpt, sd_path = os.path.join(tmp, "yolov5n.pt"), os.path.join(tmp, "yolov5n_sd.pt")
    with open(os.path.join(tmp, "save_yolo.py"), "w") as f:
        f.write(SAVE_YOLO)
    r = run(os.path.join(tmp, "save_yolo.py"), ckpt, sd_path, env_path=os.pathsep.join([repo, TOOLS]))
    check(r.returncode == 0, "build an ultralytics-layout yolov5n checkpoint " + r.stderr[-300:])
    exporter = os.path.join(HERE, "yolov5_to_safetensors.py")
    out1, out2, out3 = (os.path.join(tmp, f"y{i}.safetensors") for i in (1, 2, 3))
    r = run(exporter, ckpt, out1)
    check(r.returncode == 0, "export with stand-in classes: " + (r.stdout + r.stderr).strip()[-300:])
    r = run(exporter, ckpt, out2, "--yolov5-repo", repo, env_path=TOOLS)
    check(r.returncode == 0, "export with --yolov5-repo: " + (r.stdout + r.stderr).strip()[-300:])
    r = run(exporter, ckpt, out1)
    check(r.returncode == 2 and "--force" in r.stderr, "refuses to overwrite without --force: " + r.stderr.strip())
    r = run(exporter, ckpt, out3, "--half")
    check(r.returncode == 0, "export --half")
    a, meta = read(out1)
    b, _ = read(out2)
    h, _ = read(out3)
    check(a.keys() == b.keys() and all(torch.equal(a[k], b[k]) for k in a), "both unpickling paths give the same tensors")
    check(len(a) == 349 - 57 and all(v.dtype == torch.float32 for v in a.values()),
          f"{len(a)} f32 tensors = 349 official entries less 57 num_batches_tracked")
    check(all(v.dtype == torch.float16 for v in h.values()) and all(torch.equal(h[k].float(), a[k]) for k in a),
          "--half stores the checkpoint's f16 values exactly")
    check(json.loads(meta.get("names", "null")) == ["trolley", "person", "bag"] and meta.get("model") == "yolov5n"
          and meta.get("nc") == "3", f"metadata kept: {meta}")
    check(torch.equal(a["model.24.anchors"], torch.tensor([[[10, 13], [16, 30], [33, 23]], [[30, 61], [62, 45], [59, 119]],
          [[116, 90], [156, 198], [373, 326]]]) / torch.tensor([8.0, 16.0, 32.0]).view(3, 1, 1)), "anchors in stride units")
    ref = YOLOv5(0.33, 0.25, 3)
    missing, unexpected = ref.load_state_dict(a, strict=False)
    check(not unexpected and all(k.endswith("num_batches_tracked") for k in missing),
          "exported file loads into the reference model (only num_batches_tracked absent)")
    orig = YOLOv5(0.33, 0.25, 3)
    orig.load_state_dict(torch.load(sd_path, weights_only=True), strict=True)
    x = torch.rand(1, 3, 128, 160)
    with torch.no_grad():
        check(torch.equal(ref.eval()(x), orig.eval()(x)), "exported weights give the checkpoint model's output")
    # Anchor-free ultralytics checkpoint
    ul = os.path.join(tmp, "ul")
    os.makedirs(os.path.join(ul, "ultralytics", "nn"))
    for p in ("ultralytics/__init__.py", "ultralytics/nn/__init__.py"):
        open(os.path.join(ul, p), "w").close()
    with open(os.path.join(ul, "ultralytics", "nn", "tasks.py"), "w") as f:
        f.write(FAKE_ULTRA)
    uckpt = os.path.join(tmp, "yolov5nu.pt")
    r = run("-c", f"import torch; from ultralytics.nn.tasks import DetectionModel; "
            f"torch.save({{'model': DetectionModel().half()}}, {uckpt!r})", env_path=ul)
    check(r.returncode == 0, "build a fake anchor-free ultralytics checkpoint")
    r = run(exporter, uckpt, os.path.join(tmp, "u.safetensors"))
    check(r.returncode == 2 and "anchor-free" in r.stderr, "anchor-free 'u' model refused: " + r.stderr.strip())
    r = run(exporter, os.path.join(tmp, "missing.pt"), os.path.join(tmp, "m.safetensors"))
    check(r.returncode == 2 and "no such file" in r.stderr, "missing input named: " + r.stderr.strip())


def test_hrnet(tmp):
    exporter = os.path.join(HERE, "hrnet_to_safetensors.py")
    cases = [("hrnet_w32", hrnet_w32(), 1754 - 292, False), ("mebow_w32", mebow_w32(), 1846 - 292 - 15, True)]
    for name, model, n, wrap in cases:
        init_weights(model, 3)
        sd = model.state_dict()
        path = os.path.join(tmp, f"{name}.pth")
        torch.save({"state_dict": {"module." + k: v for k, v in sd.items()}} if wrap else sd, path)
        out = os.path.join(tmp, f"{name}.safetensors")
        r = run(exporter, path, out)
        check(r.returncode == 0, f"export {name}: " + (r.stdout + r.stderr).strip()[-300:])
        t, meta = read(out)
        check(len(t) == n and all(torch.equal(t[k], sd[k]) for k in t), f"{name}: {len(t)} tensors, same names and values")
        ref = PoseHighResolutionNet(**json.loads(meta["config"]))
        missing, unexpected = ref.load_state_dict(t, strict=False)
        check(not unexpected and all(k.endswith("num_batches_tracked") for k in missing), f"{name}: loads into the reference")
        check(meta["model"] == ("mebow" if "mebow" in name else "hrnet") and meta["num_joints"] == "17"
              and meta.get("bins", "72") == "72", f"{name}: metadata {dict((k, meta[k]) for k in meta if k != 'config')}")
    bad = os.path.join(tmp, "bad.pth")
    sd = hrnet_w32().state_dict()
    sd["stage3.0.branches.1.0.conv1.weight"] = torch.zeros(64, 32, 3, 3)
    torch.save(sd, bad)
    r = run(exporter, bad, os.path.join(tmp, "bad.safetensors"))
    check(r.returncode == 2 and "stage3.0.branches.1.0.conv1.weight" in r.stderr, "wrong shape named: " + r.stderr.strip()[:200])
    del sd["final_layer.weight"]
    torch.save(sd, bad)
    r = run(exporter, bad, os.path.join(tmp, "bad2.safetensors"))
    check(r.returncode == 2 and "final_layer.weight" in r.stderr, "missing tensor named: " + r.stderr.strip())


def main():
    with tempfile.TemporaryDirectory() as tmp:
        test_yolov5(tmp)
        test_hrnet(tmp)
    print("all exporter checks passed" if not FAILS else f"{len(FAILS)} FAILED")
    sys.exit(1 if FAILS else 0)


if __name__ == "__main__":
    main()
