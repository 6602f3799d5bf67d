"""Helpers shared by the checkpoint exporters: output-file guard, cleaning and saving."""
import os
import sys

import torch

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from goldens.st_write import save_safetensors  # noqa: E402,F401


class ExportError(Exception):
    """A problem with the user's input; main() prints it and exits with status 2."""


def check_output(path, force):
    if os.path.exists(path) and not force:
        raise ExportError(f"{path} already exists; pass --force to overwrite it")
    parent = os.path.dirname(os.path.abspath(path))
    if not os.path.isdir(parent):
        raise ExportError(f"output folder {parent} does not exist")


def clean_state(sd, half):
    """Drop num_batches_tracked, cast floats to f16 (--half) or f32, make contiguous."""
    out = {}
    dtype = torch.float16 if half else torch.float32
    for k, v in sd.items():
        if k.endswith("num_batches_tracked"):
            continue
        if not isinstance(v, torch.Tensor):
            raise ExportError(f"entry '{k}' is a {type(v).__name__}, not a tensor")
        out[k] = (v.to(dtype) if v.is_floating_point() else v).detach().cpu().contiguous()
    return out


def run_main(fn):
    try:
        fn()
    except ExportError as e:
        print(f"error: {e}", file=sys.stderr)
        sys.exit(2)
