#!/usr/bin/env python3
"""Checks of run_peers.py: argument errors, the ratio column, markdown refusal, and a tiny
end-to-end run (PyTorch + ncnn CPU at 64x64) whose outputs must agree, proving both ran the same weights.

    python tools/peers/selftest.py
"""
import subprocess
import sys
import tempfile
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
import run_peers  # noqa: E402


def expect_exit(argv, needle):
    r = subprocess.run([sys.executable, str(HERE / "run_peers.py"), *argv], capture_output=True, text=True)
    assert r.returncode != 0, f"{argv} should fail"
    assert needle in r.stderr, f"{argv}: `{needle}` not in stderr: {r.stderr[-300:]}"


def check_args():
    expect_exit(["--models", "yolov5q"], "unknown `yolov5q`")
    expect_exit(["--size", "100"], "not a positive multiple of 32")
    expect_exit(["--backends", "tensorrt"], "unknown `tensorrt`")
    expect_exit(["--runs", "0"], "at least 1")
    with tempfile.NamedTemporaryFile(suffix=".md") as f:
        expect_exit(["--markdown", f.name], "pass --force")


def check_table():
    results = [("yolov5n", "pytorch-cpu", 0.200, ""), ("yolov5n", "ncnn-cpu", None, "ncnn is not installed"),
               ("yolov5n", "ours", 0.100, ""), ("yolov5s", "pytorch-cpu", 0.5, "")]
    rows = run_peers.table(results, 640)
    by = {(r[0], r[1]): r for r in rows}
    assert by[("pytorch-cpu", "yolov5n")][3:5] == ("200.0", "0.50"), by[("pytorch-cpu", "yolov5n")]
    assert by[("ncnn-cpu", "yolov5n")][3:] == ("-", "-", "ncnn is not installed")
    assert by[("ours", "yolov5n")][4] == "-"
    assert by[("pytorch-cpu", "yolov5s")][4] == "-", "no ours for yolov5s: no ratio"
    md = run_peers.markdown(rows, ["n1"], run_peers.parse_args(["--runs", "3"]), {"torch": "x"}, ("1", "2"), ["--runs", "3"])
    assert "| ncnn-cpu | yolov5n | 640x640 | - | - | ncnn is not installed |" in md, md
    assert "before 1, after 2" in md and "- torch: x" in md and "- n1" in md


def check_end_to_end():
    a = run_peers.parse_args(["--models", "yolov5n", "--size", "64", "--runs", "1", "--warmup", "0",
                              "--backends", "pytorch-cpu,ncnn-cpu", "--ours", "/nonexistent"])
    with tempfile.TemporaryDirectory() as d:
        a.workdir = d
        results, notes, _, _ = run_peers.run(a)
    got = {b: (t, why) for _, b, t, why in results}
    assert got["pytorch-cpu"][0] and got["pytorch-cpu"][0] > 0, got
    if got["ncnn-cpu"][0] is None:
        print("ncnn-cpu skipped (reported, as designed):", got["ncnn-cpu"][1])
        return
    diffs = [float(n.rsplit("= ", 1)[1].split()[0]) for n in notes if "max |score - PyTorch|" in n]
    assert diffs and diffs[0] < 1e-3, notes
    print("ncnn-cpu agrees with PyTorch:", notes[0])


if __name__ == "__main__":
    check_args()
    check_table()
    check_end_to_end()
    print("selftest ok")
