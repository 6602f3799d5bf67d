"""Convert an official HRNet pose or MEBOW orientation .pth state_dict to safetensors.

    python tools/export/hrnet_to_safetensors.py pose_hrnet_w32_256x192.pth hrnet_w32.safetensors [--half] [--force]
    python tools/export/hrnet_to_safetensors.py model_hboe.pth mebow.safetensors

The released files are plain state_dicts (model.module.state_dict()), loaded here with
torch.load(weights_only=True), so no repository code is needed. A 'state_dict'/'model' wrapper
and a DataParallel 'module.' prefix are accepted. The configuration (stem, layer1, stages,
joints, orientation head and bins) is inferred from the names and shapes, and the tensors are
loaded into our reference PoseHighResolutionNet with strict=True, so a file that converts is
known to be complete. Output: same names, num_batches_tracked dropped, f32 (or f16), metadata
"model" (hrnet|mebow), "num_joints", "bins" (mebow), "config" (JSON).
"""
import argparse
import json
import os
import sys

import torch

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

from common import ExportError, check_output, clean_state, run_main, save_safetensors  # noqa: E402
from reference.hrnet import ConfigError, load_checked  # noqa: E402


def load_state(path):
    if not os.path.isfile(path):
        raise ExportError(f"{path}: no such file")
    try:
        obj = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as e:
        raise ExportError(f"{path}: not a plain PyTorch state_dict ({type(e).__name__}: {str(e).splitlines()[0]})") from None
    for key in ("state_dict", "model"):
        if isinstance(obj, dict) and isinstance(obj.get(key), dict):
            obj = obj[key]
    if not isinstance(obj, dict) or not obj:
        raise ExportError(f"{path}: expected a dict of tensors, found {type(obj).__name__}")
    if all(k.startswith("module.") for k in obj):
        obj = {k[len("module."):]: v for k, v in obj.items()}
    return obj


def main():
    ap = argparse.ArgumentParser(description="Convert an HRNet / MEBOW .pth state_dict to safetensors")
    ap.add_argument("ckpt")
    ap.add_argument("out")
    ap.add_argument("--half", action="store_true", help="store f16 instead of f32")
    ap.add_argument("--force", action="store_true", help="overwrite OUT if it exists")
    args = ap.parse_args()
    check_output(args.out, args.force)
    sd = load_state(args.ckpt)
    try:
        _, cfg = load_checked(sd)
    except ConfigError as e:
        raise ExportError(f"{args.ckpt}: {e}") from None
    mebow = "hoe_bins" in cfg
    meta = {"model": "mebow" if mebow else "hrnet", "num_joints": str(cfg["num_joints"]),
            "config": json.dumps(cfg, sort_keys=True), "source": os.path.basename(args.ckpt)}
    if mebow:
        meta["bins"] = str(cfg["hoe_bins"])
    out = clean_state(sd, args.half)
    save_safetensors(out, args.out, meta)
    print(f"{args.out}: {len(out)} tensors ({'f16' if args.half else 'f32'}), {meta['model']}, "
          f"{cfg['num_joints']} joints" + (f", {cfg['hoe_bins']} bins" if mebow else ""))


if __name__ == "__main__":
    run_main(main)
