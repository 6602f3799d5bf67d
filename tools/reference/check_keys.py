"""Check that our reference modules produce exactly the official state_dict keys and shapes.

The expected lists are generated independently from the key patterns of networks.md
(§1.5-1.6 YOLOv5, §2.5 HRNet, §3.3 MEBOW) and compared name by name, in order, with shapes,
plus the official parameter counts. Prints one line per model; exits 1 on any mismatch.
Run: python tools/reference/check_keys.py
"""
import math
import os
import sys

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from reference.hrnet import hrnet_w32, mebow_w32  # noqa: E402
from reference.yolov5 import yolov5  # noqa: E402


def bn(prefix, c):
    return [(f"{prefix}.{k}", (c,)) for k in ("weight", "bias", "running_mean", "running_var")] + [
        (f"{prefix}.num_batches_tracked", ())
    ]


def conv_bn(prefix, cin, cout, k, conv="conv", bnn="bn"):
    return [(f"{prefix}.{conv}.weight", (cout, cin, k, k))] + bn(f"{prefix}.{bnn}", cout)


def expected_yolov5(gw, nc=80):
    c = lambda x: math.ceil(x * gw / 8) * 8  # noqa: E731
    keys = []

    def conv(i, cin, cout, k):
        keys.extend(conv_bn(f"model.{i}", cin, cout, k))

    def c3(i, cin, cout, n):
        h = cout // 2
        keys.extend(conv_bn(f"model.{i}.cv1", cin, h, 1))
        keys.extend(conv_bn(f"model.{i}.cv2", cin, h, 1))
        keys.extend(conv_bn(f"model.{i}.cv3", 2 * h, cout, 1))
        for b in range(n):
            keys.extend(conv_bn(f"model.{i}.m.{b}.cv1", h, h, 1))
            keys.extend(conv_bn(f"model.{i}.m.{b}.cv2", h, h, 3))

    conv(0, 3, c(64), 6)
    conv(1, c(64), c(128), 3)
    c3(2, c(128), c(128), 1)
    conv(3, c(128), c(256), 3)
    c3(4, c(256), c(256), 2)
    conv(5, c(256), c(512), 3)
    c3(6, c(512), c(512), 3)
    conv(7, c(512), c(1024), 3)
    c3(8, c(1024), c(1024), 1)
    keys.extend(conv_bn("model.9.cv1", c(1024), c(1024) // 2, 1))
    keys.extend(conv_bn("model.9.cv2", c(1024) * 2, c(1024), 1))
    conv(10, c(1024), c(512), 1)
    c3(13, c(512) * 2, c(512), 1)
    conv(14, c(512), c(256), 1)
    c3(17, c(256) * 2, c(256), 1)
    conv(18, c(256), c(256), 3)
    c3(20, c(256) * 2, c(512), 1)
    conv(21, c(512), c(512), 3)
    c3(23, c(512) * 2, c(1024), 1)
    no = 3 * (nc + 5)
    keys.append(("model.24.anchors", (3, 3, 2)))
    for i, ch in enumerate((c(256), c(512), c(1024))):
        keys += [(f"model.24.m.{i}.weight", (no, ch, 1, 1)), (f"model.24.m.{i}.bias", (no,))]
    return keys


def expected_hrnet(joints=17, hoe_bins=None):
    C = [32, 64, 128, 256]
    keys = [("conv1.weight", (64, 3, 3, 3))] + bn("bn1", 64) + [("conv2.weight", (64, 64, 3, 3))] + bn("bn2", 64)
    for b in range(4):
        p = f"layer1.{b}"
        keys += [(f"{p}.conv1.weight", (64, 64 if b == 0 else 256, 1, 1))] + bn(f"{p}.bn1", 64)
        keys += [(f"{p}.conv2.weight", (64, 64, 3, 3))] + bn(f"{p}.bn2", 64)
        keys += [(f"{p}.conv3.weight", (256, 64, 1, 1))] + bn(f"{p}.bn3", 256)
        if b == 0:
            keys += [("layer1.0.downsample.0.weight", (256, 64, 1, 1))] + bn("layer1.0.downsample.1", 256)
    transitions = {
        1: [("transition1.0.0.weight", (32, 256, 3, 3))] + bn("transition1.0.1", 32)
        + [("transition1.1.0.0.weight", (64, 256, 3, 3))] + bn("transition1.1.0.1", 64),
        2: [("transition2.2.0.0.weight", (128, 64, 3, 3))] + bn("transition2.2.0.1", 128),
        3: [("transition3.3.0.0.weight", (256, 128, 3, 3))] + bn("transition3.3.0.1", 256),
    }
    modules = {2: 1, 3: 4, 4: 3}
    for s in (2, 3, 4):
        keys += transitions[s - 1]
        nb = s
        for m in range(modules[s]):
            p = f"stage{s}.{m}"
            for k in range(nb):
                for blk in range(4):
                    q = f"{p}.branches.{k}.{blk}"
                    keys += [(f"{q}.conv1.weight", (C[k], C[k], 3, 3))] + bn(f"{q}.bn1", C[k])
                    keys += [(f"{q}.conv2.weight", (C[k], C[k], 3, 3))] + bn(f"{q}.bn2", C[k])
            n_out = 1 if (s == 4 and m == modules[s] - 1) else nb
            for i in range(n_out):
                for j in range(nb):
                    q = f"{p}.fuse_layers.{i}.{j}"
                    if j > i:
                        keys += [(f"{q}.0.weight", (C[i], C[j], 1, 1))] + bn(f"{q}.1", C[i])
                    elif j < i:
                        for t in range(i - j):
                            cout = C[i] if t == i - j - 1 else C[j]
                            keys += [(f"{q}.{t}.0.weight", (cout, C[j], 3, 3))] + bn(f"{q}.{t}.1", cout)
    keys += [("final_layer.weight", (joints, 32, 1, 1)), ("final_layer.bias", (joints,))]
    if hoe_bins is not None:
        cin = 96
        for L, c in zip((2, 3, 4), (128, 256, 512)):
            for b in range(2):
                p = f"hoe_layer{L}.{b}"
                keys += [(f"{p}.conv1.weight", (c, cin if b == 0 else c, 3, 3))] + bn(f"{p}.bn1", c)
                keys += [(f"{p}.conv2.weight", (c, c, 3, 3))] + bn(f"{p}.bn2", c)
                if b == 0:
                    keys += [(f"{p}.downsample.0.weight", (c, cin, 1, 1))] + bn(f"{p}.downsample.1", c)
            cin = c
        keys += [("hoe_fc.weight", (hoe_bins, 512)), ("hoe_fc.bias", (hoe_bins,))]
    return keys


def compare(name, model, expected, n_keys, n_params):
    got = [(k, tuple(v.shape)) for k, v in model.state_dict().items()]
    params = sum(p.numel() for p in model.parameters())
    ok = got == expected and len(got) == n_keys and params == n_params
    print(f"{name:10s} keys {len(got):5d} (official {n_keys}, pattern {len(expected)})  "
          f"params {params:,} (official {n_params:,})  {'OK' if ok else 'MISMATCH'}")
    if got != expected:
        gs, es = set(got), set(expected)
        for k in sorted(es - gs)[:10]:
            print("   missing/wrong:", k)
        for k in sorted(gs - es)[:10]:
            print("   unexpected:   ", k)
        if gs == es:
            print("   same set, different order")
    return ok


def main():
    checks = [
        ("yolov5n", yolov5("n"), expected_yolov5(0.25), 349, 1_872_157),
        ("yolov5s", yolov5("s"), expected_yolov5(0.50), 349, 7_235_389),
        ("hrnet-w32", hrnet_w32(), expected_hrnet(), 1754, 28_536_113),
        ("mebow-w32", mebow_w32(), expected_hrnet(hoe_bins=72), 1846, 39_633_017),
    ]
    ok = all([compare(*c) for c in checks])
    sys.exit(0 if ok else 1)


if __name__ == "__main__":
    main()
