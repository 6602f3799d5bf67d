"""Convert an official ultralytics YOLOv5 v6.x/v7.0 checkpoint (.pt) to safetensors.

    python tools/export/yolov5_to_safetensors.py yolov5s.pt yolov5s.safetensors [--half] [--force]
        [--yolov5-repo PATH/TO/yolov5]

The .pt file is a pickled dict whose 'model' (or 'ema') entry is a whole DetectionModel object,
so unpickling needs classes named models.yolo.DetectionModel, models.common.Conv, ... Two ways:
  * default: those classes are replaced by empty nn.Module stand-ins while unpickling. A pickled
    module keeps its parameters, buffers and submodules in its own state, so state_dict() of the
    stand-in tree gives exactly the official names without any ultralytics code.
  * --yolov5-repo DIR: put a clone of github.com/ultralytics/yolov5 (v6.x/v7.0) on sys.path and
    unpickle with the real classes (the same as torch.load inside that repo).
Only torch.load of a trusted file: unpickling runs code from the file, as torch.load always does.
Output: the unfused state_dict (conv.weight + bn.*, Detect m.*, model.24.anchors in stride units),
num_batches_tracked dropped, f32 (or f16 with --half); metadata "names" (JSON list of class
names), "model" (e.g. yolov5s, from the yaml file name), "nc". The anchor-free YOLOv5u/YOLOv8
checkpoints of the ultralytics package are refused.
"""
import argparse
import json
import os
import pickle
import sys
import types

import torch
from torch import nn

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

from common import ExportError, check_output, clean_state, run_main, save_safetensors  # noqa: E402

STAND_IN_PACKAGES = ("models", "utils", "ultralytics")


class StandIn(nn.Module):
    """Placeholder for any yolov5/ultralytics class: keeps whatever state was pickled."""

    def __init__(self, *args, **kwargs):
        super().__init__()

    def __setstate__(self, state):
        if isinstance(state, dict):
            super().__setstate__(state)
        else:
            super().__setstate__({})
            self._stand_in_state = state


_stand_ins = {}


def stand_in(module, name):
    key = (module, name)
    if key not in _stand_ins:
        _stand_ins[key] = type(name, (StandIn,), {"__module__": module})
    return _stand_ins[key]


class _StandInUnpickler(pickle.Unpickler):
    def find_class(self, module, name):
        if module.split(".")[0] in STAND_IN_PACKAGES:
            return stand_in(module, name)
        try:
            return super().find_class(module, name)
        except (ImportError, AttributeError):
            return stand_in(module, name)


stand_in_pickle = types.SimpleNamespace(Unpickler=_StandInUnpickler, load=lambda f, **kw: _StandInUnpickler(f, **kw).load(),
                                        __name__="stand_in_pickle")


def load_checkpoint(path, repo):
    if not os.path.isfile(path):
        raise ExportError(f"{path}: no such file")
    try:
        if repo:
            if not os.path.isfile(os.path.join(repo, "models", "yolo.py")):
                raise ExportError(f"--yolov5-repo {repo}: models/yolo.py not found (not a yolov5 clone)")
            sys.path.insert(0, os.path.abspath(repo))
            try:
                return torch.load(path, map_location="cpu", weights_only=False)
            except ImportError as e:
                raise ExportError(f"--yolov5-repo {repo}: its code needs '{e.name}' ({e}); install the repo's "
                                  "requirements.txt, or leave out --yolov5-repo to use stand-in classes") from None
        return torch.load(path, map_location="cpu", weights_only=False, pickle_module=stand_in_pickle)
    except ExportError:
        raise
    except Exception as e:  # a corrupt or foreign file: say which and why
        raise ExportError(f"{path}: cannot be read as a PyTorch checkpoint ({type(e).__name__}: {e})") from None


def class_path(obj):
    return f"{type(obj).__module__}.{type(obj).__qualname__}"


def extract(ckpt, path):
    """Return (state_dict, names or None, model name or None) from a loaded checkpoint."""
    model = None
    if isinstance(ckpt, dict):
        model = ckpt.get("ema") if ckpt.get("ema") is not None else ckpt.get("model")
    elif isinstance(ckpt, nn.Module):
        model = ckpt
    if model is None:
        raise ExportError(f"{path}: no 'model' or 'ema' entry (keys: {sorted(ckpt)[:8] if isinstance(ckpt, dict) else type(ckpt).__name__})")
    if isinstance(model, dict):  # someone saved a plain state_dict under 'model'
        return model, None, None
    if not isinstance(model, nn.Module):
        raise ExportError(f"{path}: 'model' is a {type(model).__name__}, not a module")
    if class_path(model).startswith("ultralytics."):
        raise ExportError(f"{path}: {class_path(model)} is an anchor-free YOLOv5u/YOLOv8-style model of the "
                          "'ultralytics' package; only the anchor-based YOLOv5 v6.x/v7.0 models are supported")
    names = getattr(model, "names", None)
    if isinstance(names, dict):
        names = [names[k] for k in sorted(names)]
    return model.float().state_dict(), (list(names) if names is not None else None), model_name(model)


VARIANTS = {(0.33, 0.25): "yolov5n", (0.33, 0.5): "yolov5s", (0.67, 0.75): "yolov5m", (1.0, 1.0): "yolov5l",
            (1.33, 1.25): "yolov5x"}


def model_name(model):
    """yolov5s etc.: from the yaml file name the model was built from, else from its multiples."""
    yaml_file = getattr(model, "yaml_file", None)
    yaml = getattr(model, "yaml", None)
    if not yaml_file and isinstance(yaml, dict):
        yaml_file = yaml.get("yaml_file")
    if yaml_file:
        return os.path.splitext(os.path.basename(str(yaml_file)))[0]
    if isinstance(yaml, dict):
        return VARIANTS.get((yaml.get("depth_multiple"), yaml.get("width_multiple")))
    return None


def check_layout(sd, path):
    """Refuse what the runtime cannot run, naming the tensor that shows it."""
    keys = list(sd)
    if any(".dfl." in k for k in keys):
        raise ExportError(f"{path}: has '{next(k for k in keys if '.dfl.' in k)}', an anchor-free (DFL) head of "
                          "YOLOv5u/YOLOv8; only the anchor-based YOLOv5 v6.x/v7.0 models are supported")
    if "model.0.conv.conv.weight" in sd:
        raise ExportError(f"{path}: has 'model.0.conv.conv.weight' (Focus stem of YOLOv5 <= v5.0); "
                          "only the v6.0+ architecture is supported")
    anchors = [k for k in keys if k.endswith(".anchors")]
    if not anchors:
        raise ExportError(f"{path}: no '<detect>.anchors' tensor, so this is not an anchor-based YOLOv5 checkpoint")
    a = sd[anchors[0]]
    det = anchors[0][: -len(".anchors")]
    w = sd.get(f"{det}.m.0.weight")
    if w is None:
        raise ExportError(f"{path}: missing '{det}.m.0.weight' of the Detect layer")
    na = a.shape[1]
    if w.shape[0] % na:
        raise ExportError(f"{path}: '{det}.m.0.weight' has {w.shape[0]} outputs, not a multiple of {na} anchors")
    return det, w.shape[0] // na - 5


def main():
    ap = argparse.ArgumentParser(description="Convert a YOLOv5 v6.x/v7.0 .pt checkpoint to safetensors")
    ap.add_argument("ckpt")
    ap.add_argument("out")
    ap.add_argument("--half", action="store_true", help="store f16 (the checkpoints are f16 already: exact)")
    ap.add_argument("--force", action="store_true", help="overwrite OUT if it exists")
    ap.add_argument("--yolov5-repo", help="unpickle with the real classes of this yolov5 clone")
    args = ap.parse_args()
    check_output(args.out, args.force)
    ckpt = load_checkpoint(args.ckpt, args.yolov5_repo)
    sd, names, stem = extract(ckpt, args.ckpt)
    det, nc = check_layout(sd, args.ckpt)
    if names is not None and len(names) != nc:
        raise ExportError(f"{args.ckpt}: {len(names)} class names but the Detect layer has {nc} classes")
    meta = {"nc": str(nc), "model": stem or "yolov5", "source": os.path.basename(args.ckpt)}
    if names is not None:
        meta["names"] = json.dumps([str(n) for n in names])
    out = clean_state(sd, args.half)
    save_safetensors(out, args.out, meta)
    print(f"{args.out}: {len(out)} tensors ({'f16' if args.half else 'f32'}), detect layer {det}, nc {nc}, "
          f"names {'kept' if names is not None else 'absent'}")


if __name__ == "__main__":
    run_main(main)
