"""Cross-check our reference modules and the goldens against the original upstream code.

Offline, optional: needs local clones of the upstream repositories (they are run, not copied):
    python tools/reference/crosscheck_official.py --yolov5-repo ../yolov5 --hrnet-repo ../hrnet --mebow-repo ../MEBOW
  * ultralytics/yolov5 (tag v7.0): its DetectionModel built from models/yolov5n.yaml and
    yolov5s.yaml loads our state_dicts with strict=True and gives the same output as our module;
    on the yolov5n_nc2 golden it reproduces `pred`, the tapped layers and, with its own
    non_max_suppression (torchvision), `det`. Needs torchvision, pyyaml, packaging; the third-party
    modules it imports only for plotting/data (cv2, pandas, IPython, ...) are stubbed if absent.
  * leoxiaobin/deep-high-resolution-net.pytorch: PoseHighResolutionNet (W32 config) loads our
    state_dict strictly, same heatmaps; its _xywh2cs and get_final_preds (needs opencv) reproduce the
    `center`, `scale` and `keypoints` of the hrnet_small_k6 golden from its heatmaps.
  * ChenyanWu/MEBOW: PoseHighResolutionNet (W32, 72 bins) loads our MEBOW state_dict strictly, same
    heatmaps and orientation.
Exits 1 on any mismatch.
"""
import argparse
import ast
import importlib.machinery
import importlib.util
import os
import sys
import types
from unittest import mock

import numpy as np
import torch
from safetensors import safe_open

TOOLS = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, TOOLS)

from reference.hrnet import hrnet_w32, mebow_w32  # noqa: E402
from reference.random_init import init_weights  # noqa: E402
from reference.yolov5 import yolov5  # noqa: E402

FAILS = []


def report(ok, what):
    print(("ok    " if ok else "FAIL  ") + what)
    if not ok:
        FAILS.append(what)


def rel(a, b):
    a, b = a.double(), b.double()
    return float((a - b).norm() / b.norm())


def read(path):
    with safe_open(path, "pt") as f:
        return {k: f.get_tensor(k) for k in f.keys()}


def full_state(model, sd):
    """Our exported dicts omit num_batches_tracked; give the target's own counters back."""
    out = {k: v.double() if v.is_floating_point() else v for k, v in sd.items()}
    for k, v in model.state_dict().items():
        out.setdefault(k, v)
    return out


def stub_modules(names):
    for n in names:
        try:
            __import__(n)
        except Exception:
            m = mock.MagicMock()
            m.__spec__ = importlib.machinery.ModuleSpec(n, None)
            m.__path__ = []
            sys.modules[n] = m
    try:
        import pkg_resources  # noqa: F401
    except Exception:
        from packaging.version import Version
        m = types.ModuleType("pkg_resources")
        m.parse_version = lambda v: Version(str(v).split("+")[0])
        m.require = lambda *a, **k: None
        sys.modules["pkg_resources"] = m


_inserted = []


def use_repo(path):
    """Upstream repos all have top-level 'utils'/'models'/'core' packages: switch cleanly."""
    for k in [k for k in sys.modules if k.split(".")[0] in ("utils", "models", "core", "dataset")]:
        del sys.modules[k]
    while _inserted:
        sys.path.remove(_inserted.pop())
    _inserted.append(os.path.abspath(path))
    sys.path.insert(0, _inserted[0])


def load_file_module(name, path):
    spec = importlib.util.spec_from_file_location(name, path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def check_yolov5(repo, goldens):
    stub_modules(["cv2", "pandas", "IPython", "IPython.display", "matplotlib", "matplotlib.pyplot",
                  "seaborn", "psutil", "tqdm", "thop"])
    use_repo(repo)
    from models.yolo import DetectionModel
    from utils.general import non_max_suppression

    for v in ("n", "s"):
        ours = yolov5(v, nc=80)
        init_weights(ours, 21)
        ours.double().eval()
        off = DetectionModel(os.path.join(repo, "models", f"yolov5{v}.yaml"), nc=80).double().eval()
        off.load_state_dict(ours.state_dict(), strict=True)
        x = torch.rand(2, 3, 192, 256, dtype=torch.float64)
        with torch.no_grad():
            e = rel(ours(x), off(x)[0])
        report(e < 1e-12, f"yolov5{v}: upstream DetectionModel loads our state_dict strictly, pred rel diff {e:.1e}")
    check_yolov5_export(repo, DetectionModel)
    w = read(os.path.join(goldens, "yolov5n_nc2.weights.safetensors"))
    r = read(os.path.join(goldens, "yolov5n_nc2.ref.safetensors"))
    off = DetectionModel(os.path.join(repo, "models", "yolov5n.yaml"), nc=2).double().eval()
    off.load_state_dict(full_state(off, w), strict=True)
    taps = {}
    for i in (2, 4, 9, 17, 20, 23):
        off.model[i].register_forward_hook(lambda m, a, o, i=i: taps.setdefault(i, o))
    with torch.no_grad():
        pred = off(r["images"].double())[0]
    report(rel(pred, r["pred"]) < 1e-6, f"golden yolov5n_nc2: upstream pred rel diff {rel(pred, r['pred']):.1e}")
    worst = max(rel(taps[i], r[f"model.{i}"]) for i in taps)
    report(worst < 1e-6, f"golden yolov5n_nc2: upstream model.2/4/9/17/20/23 worst rel diff {worst:.1e}")
    out = non_max_suppression(pred.float(), 0.25, 0.45, max_det=300)
    det = torch.cat([torch.cat([torch.full((len(d), 1), float(b)), d], 1) for b, d in enumerate(out)])
    same = det.shape == r["det"].shape and torch.allclose(det, r["det"], atol=1e-3)
    report(same, f"golden yolov5n_nc2: upstream non_max_suppression gives det {list(det.shape)} "
                 f"{'equal to' if same else 'DIFFERENT from'} the golden {list(r['det'].shape)}")


def check_yolov5_export(repo, DetectionModel):
    """A checkpoint pickled from the upstream classes, as strip_optimizer leaves it, must convert
    (with stand-in classes, and with --yolov5-repo) to exactly its state_dict."""
    import subprocess
    import tempfile
    m = DetectionModel(os.path.join(repo, "models", "yolov5s.yaml"), nc=3)
    init_weights(m, 23)
    m.names = {0: "a", 1: "b", 2: "c"}
    want = {k: v.float() for k, v in m.half().state_dict().items() if not k.endswith("num_batches_tracked")}
    exporter = os.path.join(TOOLS, "export", "yolov5_to_safetensors.py")
    with tempfile.TemporaryDirectory() as tmp:
        ckpt = os.path.join(tmp, "yolov5s.pt")
        torch.save({"epoch": -1, "best_fitness": None, "model": m, "ema": None, "updates": None,
                    "optimizer": None, "opt": {}, "git": None, "date": "x"}, ckpt)
        # The real-class path needs the repo's own requirements in a clean process.
        probe = subprocess.run([sys.executable, "-c", "import pandas, cv2, yaml, torchvision, IPython"],
                               capture_output=True)
        if probe.returncode == 0:
            modes = ([], ["--yolov5-repo", repo])
        else:
            print("skip  export with --yolov5-repo: the repo's requirements (pandas, opencv) are not installed")
            modes = ([],)
        for extra in modes:
            out = os.path.join(tmp, f"out{len(extra)}.safetensors")
            env = dict(os.environ, PYTHONPATH="")
            p = subprocess.run([sys.executable, exporter, ckpt, out, *extra], capture_output=True, text=True, env=env)
            got = read(out) if p.returncode == 0 else {}
            same = got.keys() == want.keys() and all(torch.equal(got[k], want[k]) for k in want)
            with safe_open(out, "pt") if p.returncode == 0 else open(os.devnull) as f:
                meta = f.metadata() if p.returncode == 0 else {}
            report(same and meta.get("names") == '["a", "b", "c"]' and meta.get("model") == "yolov5s",
                   f"upstream yolov5s checkpoint exports {'(--yolov5-repo)' if extra else '(stand-in classes)'}: "
                   f"{len(got)} tensors, metadata {meta} {p.stderr.strip()[-200:]}")


class Cfg(dict):
    """Attribute and item access, like the yacs CfgNode the upstream code expects."""

    def __getattr__(self, k):
        return self[k]


def w32_cfg(mebow):
    stage = lambda m, b, c: Cfg(NUM_MODULES=m, NUM_BRANCHES=b, BLOCK="BASIC", NUM_BLOCKS=[4] * b,  # noqa: E731
                                NUM_CHANNELS=c, FUSE_METHOD="SUM")
    extra = Cfg(FINAL_CONV_KERNEL=1, PRETRAINED_LAYERS=["*"], STAGE2=stage(1, 2, [32, 64]),
                STAGE3=stage(4, 3, [32, 64, 128]), STAGE4=stage(3, 4, [32, 64, 128, 256]))
    model = Cfg(NUM_JOINTS=17, EXTRA=extra, INIT_WEIGHTS=False, PRETRAINED="", USE_FEATUREMAP=True)
    return Cfg(MODEL=model, TEST=Cfg(POST_PROCESS=True))


def check_pose(name, repo, ours, goldens):
    mod = load_file_module(f"upstream_{name}", os.path.join(repo, "lib", "models", "pose_hrnet.py"))
    init_weights(ours, 22)
    ours.double().eval()
    off = mod.PoseHighResolutionNet(w32_cfg(name == "mebow")).double().eval()
    off.load_state_dict(ours.state_dict(), strict=True)
    x = torch.randn(2, 3, 256, 192, dtype=torch.float64)
    with torch.no_grad():
        hm, ori, _ = ours(x)
        o = off(x)
    if name == "mebow":
        report(rel(hm, o[0]) < 1e-12 and rel(ori, o[1]) < 1e-12,
               f"mebow-w32: upstream net loads our state_dict strictly, heatmaps {rel(hm, o[0]):.1e}, "
               f"orientation {rel(ori, o[1]):.1e}")
        return
    report(rel(hm, o) < 1e-12, f"hrnet-w32: upstream net loads our state_dict strictly, heatmaps rel diff {rel(hm, o):.1e}")
    use_repo(os.path.join(repo, "lib"))
    from core.inference import get_final_preds
    tree = ast.parse(open(os.path.join(repo, "lib", "dataset", "coco.py")).read())
    fn = next(n for c in tree.body if isinstance(c, ast.ClassDef) for n in c.body
              if isinstance(n, ast.FunctionDef) and n.name == "_xywh2cs")
    ns = {"np": np}
    exec(compile(ast.Module(body=[fn], type_ignores=[]), "coco.py", "exec"), ns)
    r = read(os.path.join(goldens, "hrnet_small_k6.ref.safetensors"))
    me = types.SimpleNamespace(aspect_ratio=192 / 256, pixel_std=200)
    cs = [ns["_xywh2cs"](me, x0, y0, x1 - x0, y1 - y0) for x0, y0, x1, y1 in r["boxes"].tolist()]
    c = np.stack([a for a, _ in cs])
    s = np.stack([b for _, b in cs])
    report(np.allclose(c, r["center"].numpy(), rtol=1e-6) and np.allclose(s, r["scale"].numpy(), rtol=1e-6),
           "golden hrnet_small_k6: upstream _xywh2cs gives the stored center and scale")
    preds, maxvals = get_final_preds(w32_cfg(False), r["heatmaps"].numpy().copy(), c, s)
    d = np.abs(preds - r["keypoints"][..., :2].numpy()).max()
    dv = np.abs(maxvals[..., 0] - r["keypoints"][..., 2].numpy()).max()
    report(d < 1e-3 and dv < 1e-6, f"golden hrnet_small_k6: upstream get_final_preds max |dxy| {d:.1e} px, |dmaxval| {dv:.1e}")


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--yolov5-repo")
    ap.add_argument("--hrnet-repo")
    ap.add_argument("--mebow-repo")
    ap.add_argument("--goldens", default=os.path.join("tests", "goldens"))
    args = ap.parse_args()
    torch.set_num_threads(1)
    if args.hrnet_repo:
        check_pose("hrnet", args.hrnet_repo, hrnet_w32(), args.goldens)
    if args.mebow_repo:
        check_pose("mebow", args.mebow_repo, mebow_w32(), args.goldens)
    if args.yolov5_repo:
        check_yolov5(args.yolov5_repo, args.goldens)
    print("all cross-checks passed" if not FAILS else f"{len(FAILS)} FAILED")
    sys.exit(1 if FAILS else 0)


if __name__ == "__main__":
    main()
