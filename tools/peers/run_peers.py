#!/usr/bin/env python3
"""Side by side: the same YOLOv5 weights through PyTorch (CPU), ncnn (Vulkan and CPU) and ours.

Weights are seeded random tensors in the official layout built with tools/reference (speed does not
depend on their values). Every backend is timed the same way: warm-up runs, then the median of
``--runs`` timed runs of one full forward (input in, decoded [1, A, 85] predictions out).
A backend that cannot run here (package missing, conversion failed) is reported with the reason
and the others still run.
"""
import argparse
import json
import os
import platform
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
import warnings
from pathlib import Path

TOOLS = Path(__file__).resolve().parents[1]
REPO = TOOLS.parent
MODELS = {"yolov5n": "n", "yolov5s": "s"}
BACKENDS = ["pytorch-cpu", "ncnn-vulkan", "ncnn-cpu", "ours"]
SEED = 2026


class Skip(Exception):
    """A backend that cannot run on this machine; the message says why."""


def parse_args(argv):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--models", default="yolov5n,yolov5s", help="comma list of " + ", ".join(MODELS))
    p.add_argument("--size", type=int, default=640, help="square input size (multiple of 32)")
    p.add_argument("--runs", type=int, default=10, help="timed runs per backend (median reported)")
    p.add_argument("--warmup", type=int, default=2, help="untimed runs before timing")
    p.add_argument("--ours", default="target/release/hpps", help="path of the hpps binary")
    p.add_argument("--backends", default=",".join(BACKENDS), help="comma list of " + ", ".join(BACKENDS))
    p.add_argument("--threads", type=int, default=os.cpu_count() or 1, help="CPU threads for PyTorch and ncnn")
    p.add_argument("--ncnn-fp32", action="store_true",
                   help="turn off ncnn's fp16 storage/arithmetic (on by default where the device has it)")
    p.add_argument("--workdir", help="keep the traced/converted models here (default: a temporary dir)")
    p.add_argument("--markdown", help="also write the table as markdown to this file")
    p.add_argument("--force", action="store_true", help="overwrite --markdown if it exists")
    a = p.parse_args(argv)
    a.models = [m.strip() for m in a.models.split(",") if m.strip()]
    a.backends = [b.strip() for b in a.backends.split(",") if b.strip()]
    for m in a.models:
        if m not in MODELS:
            p.error(f"--models: unknown `{m}`; expected one of {', '.join(MODELS)}")
    for b in a.backends:
        if b not in BACKENDS:
            p.error(f"--backends: unknown `{b}`; expected one of {', '.join(BACKENDS)}")
    if a.size <= 0 or a.size % 32:
        p.error(f"--size: {a.size} is not a positive multiple of 32")
    if a.runs < 1 or a.warmup < 0 or a.threads < 1:
        p.error("--runs and --threads must be at least 1, --warmup at least 0")
    if a.markdown and Path(a.markdown).exists() and not a.force:
        p.error(f"--markdown: {a.markdown} exists; pass --force to overwrite it")
    return a


def median_of(fn, runs, warmup):
    for _ in range(warmup):
        fn()
    times = []
    for _ in range(runs):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return statistics.median(times)


def build_model(name):
    """The reference YOLOv5 with seeded weights, in eval mode (BN uses running statistics)."""
    sys.path.insert(0, str(TOOLS))
    from reference.random_init import init_weights
    from reference.yolov5 import yolov5

    return init_weights(yolov5(MODELS[name], nc=80), SEED).eval()


def sample_input(size):
    import torch

    g = torch.Generator().manual_seed(SEED)
    return torch.rand(1, 3, size, size, generator=g)


def time_pytorch(model, x, a):
    import torch

    torch.set_num_threads(a.threads)
    with torch.no_grad():
        ref = model(x)
        return median_of(lambda: model(x), a.runs, a.warmup), ref


def convert_ncnn(model, x, name, workdir):
    """torch.jit.trace, then pnnx to .ncnn.param/.ncnn.bin; returns their paths."""
    try:
        import pnnx
    except ImportError as e:
        raise Skip(f"pnnx is not installed (`pip install pnnx`): {e}")
    import torch

    warnings.filterwarnings("ignore", category=FutureWarning)  # torch.jit.trace deprecation
    warnings.filterwarnings("ignore", category=torch.jit.TracerWarning)  # stride constant: fine for a fixed shape
    stem = workdir / f"{name}_{x.shape[-1]}"
    pt = stem.with_suffix(".pt")
    with torch.no_grad():
        torch.jit.trace(model, x).save(str(pt))
    exe = getattr(pnnx, "EXEC_PATH", None) or shutil.which("pnnx")
    if not exe:
        raise Skip("pnnx is installed but its executable was not found")
    outs = {k: f"{stem}.{v}" for k, v in [("pnnxparam", "pnnx.param"), ("pnnxbin", "pnnx.bin"),
                                         ("pnnxpy", "pnnx.py"), ("pnnxonnx", "pnnx.onnx"),
                                         ("ncnnparam", "ncnn.param"), ("ncnnbin", "ncnn.bin"),
                                         ("ncnnpy", "ncnn.py")]}
    cmd = [exe, str(pt), f"inputshape=[1,3,{x.shape[2]},{x.shape[3]}]"] + [f"{k}={v}" for k, v in outs.items()]
    r = subprocess.run(cmd, capture_output=True, text=True)
    if r.returncode != 0 or not Path(outs["ncnnparam"]).is_file():
        tail = (r.stderr or r.stdout).strip().splitlines()[-5:]
        raise Skip(f"pnnx failed (exit {r.returncode}): " + " | ".join(tail))
    return outs["ncnnparam"], outs["ncnnbin"]


def time_ncnn(param, binf, x, vulkan, a):
    try:
        import ncnn
    except ImportError as e:
        raise Skip(f"ncnn is not installed (`pip install ncnn`): {e}")
    import numpy as np

    if vulkan and ncnn.get_gpu_count() == 0:
        raise Skip("ncnn sees no Vulkan device")
    net = ncnn.Net()
    net.opt.use_vulkan_compute = vulkan
    net.opt.num_threads = a.threads
    if a.ncnn_fp32:
        for k in ("use_fp16_packed", "use_fp16_storage", "use_fp16_arithmetic"):
            setattr(net.opt, k, False)
    if net.load_param(param) != 0 or net.load_model(binf) != 0:
        raise Skip(f"ncnn could not load {param}")
    img = np.ascontiguousarray(x[0].numpy())

    def once():
        ex = net.create_extractor()
        ex.input("in0", ncnn.Mat(img).clone())
        rc, out = ex.extract("out0")
        if rc != 0:
            raise RuntimeError(f"ncnn extract failed with {rc}")
        return np.array(out)

    out = once()
    t = median_of(once, a.runs, a.warmup)
    net.clear()
    return t, out


def time_ours(name, a):
    exe = Path(a.ours)
    if not exe.is_file():
        raise Skip(f"--ours: {exe} does not exist (build with `cargo build --release` and pass its path)")
    cmd = [str(exe), "bench", "--model", name, "--size", str(a.size), "--runs", str(a.runs), "--json"]
    r = subprocess.run(cmd, capture_output=True, text=True)
    if r.returncode != 0:
        raise Skip(f"`{' '.join(cmd)}` failed (exit {r.returncode}): {r.stderr.strip()[-400:]}")
    try:
        report = json.loads(r.stdout[r.stdout.index("{"):])
        return float(report["median_s"]), report
    except (ValueError, KeyError) as e:
        raise Skip(f"`{' '.join(cmd)}` printed no JSON with median_s: {e}")


def versions(a):
    v = {"python": platform.python_version(), "machine": f"{platform.machine()}, {os.cpu_count()} logical CPUs"}
    for mod in ("torch", "ncnn", "pnnx"):
        try:
            v[mod] = __import__(mod).__version__
        except Exception as e:  # a missing package is a reported fact, not an error
            v[mod] = f"not available ({type(e).__name__}: {e})"
    exe = Path(a.ours)
    if exe.is_file():
        r = subprocess.run([str(exe), "devices"], capture_output=True, text=True)
        lines = [ln.strip() for ln in r.stdout.splitlines() if ln.strip()]
        v["hpps devices"] = " / ".join(lines[:2]) if lines else f"(no output, exit {r.returncode})"
        built = time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime(exe.stat().st_mtime))
        v["ours binary"] = f"{a.ours} (built {built})"
    return v


def load_average():
    try:
        return "%.2f %.2f %.2f" % os.getloadavg()
    except OSError:
        return "unknown"


def fmt_ms(s):
    return "-" if s is None else f"{s * 1e3:.1f}"


def run(a):
    workdir = Path(a.workdir) if a.workdir else Path(tempfile.mkdtemp(prefix="hpps-peers-"))
    workdir.mkdir(parents=True, exist_ok=True)
    results, notes = [], []  # (model, backend, median_s or None, note)
    load_before = load_average()
    for name in a.models:
        model, x, ref, conv = build_model(name), sample_input(a.size), None, None
        timed = {}
        for b in a.backends:
            print(f"[{name}] {b} ...", file=sys.stderr, flush=True)
            try:
                if b == "pytorch-cpu":
                    timed[b], ref = time_pytorch(model, x, a)
                elif b in ("ncnn-vulkan", "ncnn-cpu"):
                    if conv is None:
                        try:
                            conv = convert_ncnn(model, x, name, workdir)
                        except Skip as e:
                            conv = e
                    if isinstance(conv, Skip):
                        raise conv
                    timed[b], out = time_ncnn(*conv, x, b == "ncnn-vulkan", a)
                    if ref is not None:
                        import numpy as np

                        r = ref[0].numpy()
                        if out.shape != r.shape:
                            notes.append(f"{name} {b}: output shape {out.shape} differs from PyTorch {r.shape}")
                        else:
                            # Boxes are in pixels and objectness in [0, 1]: compare scores (cols 4:) absolutely.
                            d = float(np.abs(out[:, 4:] - r[:, 4:]).max())
                            notes.append(f"{name} {b}: max |score - PyTorch| = {d:.2e} (same weights check)")
                else:
                    timed[b], rep = time_ours(name, a)
                    dev = rep.get("device", {})
                    notes.append(f"{name} ours: device {dev.get('name')} ({dev.get('driver_info')}), "
                                 f"conv kernel {dev.get('conv_kernel')}, {rep.get('gflop_per_frame', 0):.2f} GFLOP/frame")
                results.append((name, b, timed[b], ""))
            except Skip as e:
                results.append((name, b, None, str(e)))
                print(f"[{name}] {b}: skipped: {e}", file=sys.stderr, flush=True)
        del model
    return results, notes, load_before, load_average()


def table(results, size):
    """Rows: backend, model, median ms, ours/theirs (>1: ours is slower)."""
    ours = {m: t for m, b, t, _ in results if b == "ours"}
    rows = []
    for m, b, t, why in results:
        o = ours.get(m)
        ratio = "-" if b == "ours" or t is None or o is None else f"{o / t:.2f}"
        rows.append((b, m, f"{size}x{size}", fmt_ms(t), ratio, why))
    return rows


HEAD = ("backend", "model", "input", "median ms", "ours / theirs", "note")


def print_table(rows):
    w = [max(len(str(r[i])) for r in rows + [HEAD]) for i in range(5)]
    line = lambda r: "  ".join(str(c).ljust(w[i]) if i < 2 else str(c).rjust(w[i]) for i, c in enumerate(r[:5]))
    print(line(HEAD))
    for r in rows:
        print(line(r) + (f"  ({r[5]})" if r[5] else ""))


def markdown(rows, notes, a, vers, loads, argv):
    out = ["| " + " | ".join(HEAD) + " |", "|" + "---|" * len(HEAD)]
    out += ["| " + " | ".join(str(c).replace("|", "\\|") for c in r) + " |" for r in rows]
    out += ["", f"Command: `python tools/peers/run_peers.py {' '.join(argv)}`", "",
            f"Runs: {a.runs} timed after {a.warmup} warm-up, median; CPU threads {a.threads}; "
            f"ncnn fp16 {'off' if a.ncnn_fp32 else 'default (on where supported)'}.", "",
            f"Load average (1/5/15 min): before {loads[0]}, after {loads[1]}.", "", "Versions:", ""]
    out += [f"- {k}: {v}" for k, v in vers.items()]
    if notes:
        out += ["", "Notes:", ""] + [f"- {n}" for n in notes]
    return "\n".join(out) + "\n"


def main(argv=None):
    argv = sys.argv[1:] if argv is None else argv
    a = parse_args(argv)
    vers = versions(a)
    results, notes, before, after = run(a)
    rows = table(results, a.size)
    print_table(rows)
    for n in notes:
        print("note:", n)
    print(f"load average: before {before}, after {after}")
    for k, v in vers.items():
        print(f"{k}: {v}")
    if a.markdown:
        if Path(a.markdown).exists() and not a.force:
            sys.exit(f"--markdown: {a.markdown} appeared during the run; not overwriting without --force")
        Path(a.markdown).write_text(markdown(rows, notes, a, vers, (before, after), argv))
        print(f"wrote {a.markdown}")


if __name__ == "__main__":
    main()
