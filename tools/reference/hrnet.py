"""HRNet pose network and the MEBOW-style orientation head, with the official state_dict names.

Follows the deep-high-resolution-net / MEBOW ``PoseHighResolutionNet`` structure described in
networks.md §2-3. The stem width, layer1 width, stage configs and the orientation head widths
and bin count are parameters, so the official W32 / MEBOW models and the small golden configs
come from the same code. ``forward`` returns heatmaps (and orientation probabilities when the
head is present) plus a dict of named intermediate tensors.
"""
import torch
from torch import nn
import torch.nn.functional as F

BN_MOMENTUM = 0.1  # eps is the PyTorch default 1e-5


class BasicBlock(nn.Module):
    expansion = 1

    def __init__(self, inplanes, planes, stride=1, downsample=None):
        super().__init__()
        self.conv1 = nn.Conv2d(inplanes, planes, 3, stride, 1, bias=False)
        self.bn1 = nn.BatchNorm2d(planes, momentum=BN_MOMENTUM)
        self.relu = nn.ReLU()
        self.conv2 = nn.Conv2d(planes, planes, 3, 1, 1, bias=False)
        self.bn2 = nn.BatchNorm2d(planes, momentum=BN_MOMENTUM)
        self.downsample = downsample

    def forward(self, x):
        out = self.relu(self.bn1(self.conv1(x)))
        out = self.bn2(self.conv2(out))
        res = x if self.downsample is None else self.downsample(x)
        return self.relu(out + res)


class Bottleneck(nn.Module):
    expansion = 4

    def __init__(self, inplanes, planes, stride=1, downsample=None):
        super().__init__()
        self.conv1 = nn.Conv2d(inplanes, planes, 1, bias=False)
        self.bn1 = nn.BatchNorm2d(planes, momentum=BN_MOMENTUM)
        self.conv2 = nn.Conv2d(planes, planes, 3, stride, 1, bias=False)
        self.bn2 = nn.BatchNorm2d(planes, momentum=BN_MOMENTUM)
        self.conv3 = nn.Conv2d(planes, planes * 4, 1, bias=False)
        self.bn3 = nn.BatchNorm2d(planes * 4, momentum=BN_MOMENTUM)
        self.relu = nn.ReLU()
        self.downsample = downsample

    def forward(self, x):
        out = self.relu(self.bn1(self.conv1(x)))
        out = self.relu(self.bn2(self.conv2(out)))
        out = self.bn3(self.conv3(out))
        res = x if self.downsample is None else self.downsample(x)
        return self.relu(out + res)


BLOCKS = {"BASIC": BasicBlock, "BOTTLENECK": Bottleneck}


def make_layer(block, inplanes, planes, blocks, stride=1):
    """ResNet-style layer; block 0 gets a 1x1 conv + BN downsample when the shape changes."""
    downsample = None
    if stride != 1 or inplanes != planes * block.expansion:
        downsample = nn.Sequential(
            nn.Conv2d(inplanes, planes * block.expansion, 1, stride, bias=False),
            nn.BatchNorm2d(planes * block.expansion, momentum=BN_MOMENTUM),
        )
    layers = [block(inplanes, planes, stride, downsample)]
    inplanes = planes * block.expansion
    layers += [block(inplanes, planes) for _ in range(1, blocks)]
    return nn.Sequential(*layers), inplanes


class HighResolutionModule(nn.Module):
    """Parallel branches, then fuse: out[i] = ReLU(sum_j T_ij(x[j])), j summed in order."""

    def __init__(self, num_branches, block, num_blocks, num_inchannels, num_channels, multi_scale_output=True):
        super().__init__()
        self.num_branches = num_branches
        self.multi_scale_output = multi_scale_output
        self.num_inchannels = list(num_inchannels)
        branches = []
        for i in range(num_branches):
            layer, out_c = make_layer(block, self.num_inchannels[i], num_channels[i], num_blocks[i])
            branches.append(layer)
            self.num_inchannels[i] = out_c
        self.branches = nn.ModuleList(branches)
        self.fuse_layers = self._make_fuse_layers() if num_branches > 1 else None
        self.relu = nn.ReLU()

    def _make_fuse_layers(self):
        c = self.num_inchannels
        n_out = self.num_branches if self.multi_scale_output else 1
        fuse = []
        for i in range(n_out):
            row = []
            for j in range(self.num_branches):
                if j > i:
                    row.append(nn.Sequential(
                        nn.Conv2d(c[j], c[i], 1, 1, 0, bias=False),
                        nn.BatchNorm2d(c[i]),
                        nn.Upsample(scale_factor=2 ** (j - i), mode="nearest"),
                    ))
                elif j == i:
                    row.append(None)
                else:
                    chain = []
                    for t in range(i - j):
                        last = t == i - j - 1
                        c_out = c[i] if last else c[j]
                        ops = [nn.Conv2d(c[j], c_out, 3, 2, 1, bias=False), nn.BatchNorm2d(c_out)]
                        if not last:
                            ops.append(nn.ReLU())
                        chain.append(nn.Sequential(*ops))
                    row.append(nn.Sequential(*chain))
            fuse.append(nn.ModuleList(row))
        return nn.ModuleList(fuse)

    def forward(self, x):
        x = [self.branches[i](x[i]) for i in range(self.num_branches)]
        if self.fuse_layers is None:
            return x
        out = []
        for i, row in enumerate(self.fuse_layers):
            y = x[0] if i == 0 else row[0](x[0])
            for j in range(1, self.num_branches):
                y = y + (x[j] if i == j else row[j](x[j]))
            out.append(self.relu(y))
        return out


def w32_stages():
    """The official HRNet-W32 STAGE2/3/4 config (experiments/coco/hrnet/w32_256x192_adam_lr1e-3.yaml)."""
    return [
        dict(num_modules=1, num_branches=2, block="BASIC", num_blocks=[4, 4], num_channels=[32, 64]),
        dict(num_modules=4, num_branches=3, block="BASIC", num_blocks=[4, 4, 4], num_channels=[32, 64, 128]),
        dict(num_modules=3, num_branches=4, block="BASIC", num_blocks=[4] * 4, num_channels=[32, 64, 128, 256]),
    ]


class PoseHighResolutionNet(nn.Module):
    """HRNet keypoint net; with ``hoe_planes`` it is the MEBOW net (keypoints + orientation).

    stem_channels/layer1_planes/layer1_blocks are 64/64/4 in the official code (hard-coded there);
    hoe_planes is (128, 256, 512) and hoe_bins 72 in MEBOW.
    """

    def __init__(self, stages=None, num_joints=17, final_conv_kernel=1, stem_channels=64,
                 layer1_planes=64, layer1_blocks=4, hoe_planes=None, hoe_bins=72):
        super().__init__()
        stages = w32_stages() if stages is None else stages
        self.conv1 = nn.Conv2d(3, stem_channels, 3, 2, 1, bias=False)
        self.bn1 = nn.BatchNorm2d(stem_channels, momentum=BN_MOMENTUM)
        self.conv2 = nn.Conv2d(stem_channels, stem_channels, 3, 2, 1, bias=False)
        self.bn2 = nn.BatchNorm2d(stem_channels, momentum=BN_MOMENTUM)
        self.relu = nn.ReLU()
        self.layer1, pre = make_layer(Bottleneck, stem_channels, layer1_planes, layer1_blocks)
        pre_channels = [pre]
        self.stage_cfgs = stages
        for s, cfg in enumerate(stages, start=2):
            block = BLOCKS[cfg["block"]]
            channels = [c * block.expansion for c in cfg["num_channels"]]
            setattr(self, f"transition{s - 1}", self._make_transition(pre_channels, channels))
            stage, pre_channels = self._make_stage(cfg, channels, multi_scale_output=s < len(stages) + 1)
            setattr(self, f"stage{s}", stage)
        self.final_layer = nn.Conv2d(pre_channels[0], num_joints, final_conv_kernel, 1,
                                     1 if final_conv_kernel == 3 else 0)
        self.has_hoe = hoe_planes is not None
        if self.has_hoe:
            # MEBOW head input: concat of branch 0 of the stage 2, 3 and 4 outputs.
            inplanes = pre_channels[0] * len(stages)
            for name, planes in zip(("hoe_layer2", "hoe_layer3", "hoe_layer4"), hoe_planes):
                layer, inplanes = make_layer(BasicBlock, inplanes, planes, 2, stride=2)
                setattr(self, name, layer)
            self.hoe_avgpool = nn.AdaptiveAvgPool2d((1, 1))
            self.hoe_fc = nn.Linear(inplanes, hoe_bins)

    @staticmethod
    def _make_transition(pre, cur):
        layers = []
        for i, c in enumerate(cur):
            if i < len(pre):
                if c != pre[i]:
                    layers.append(nn.Sequential(nn.Conv2d(pre[i], c, 3, 1, 1, bias=False),
                                                nn.BatchNorm2d(c), nn.ReLU()))
                else:
                    layers.append(None)
            else:
                chain = []
                for t in range(i + 1 - len(pre)):
                    c_in = pre[-1]
                    c_out = c if t == i - len(pre) else c_in
                    chain.append(nn.Sequential(nn.Conv2d(c_in, c_out, 3, 2, 1, bias=False),
                                               nn.BatchNorm2d(c_out), nn.ReLU()))
                layers.append(nn.Sequential(*chain))
        return nn.ModuleList(layers)

    @staticmethod
    def _make_stage(cfg, in_channels, multi_scale_output=True):
        modules = []
        for m in range(cfg["num_modules"]):
            msd = multi_scale_output or m != cfg["num_modules"] - 1
            mod = HighResolutionModule(cfg["num_branches"], BLOCKS[cfg["block"]], cfg["num_blocks"],
                                       in_channels, cfg["num_channels"], msd)
            modules.append(mod)
            in_channels = mod.num_inchannels
        return nn.Sequential(*modules), in_channels

    def forward(self, x):
        """Return (heatmaps, orientation or None, taps) with taps named as in the goldens."""
        taps = {}
        x = self.relu(self.bn1(self.conv1(x)))
        x = self.relu(self.bn2(self.conv2(x)))
        taps["stem"] = x
        x = self.layer1(x)
        taps["layer1"] = x
        y_list = [x]
        branch0 = []
        for s in range(2, len(self.stage_cfgs) + 2):
            trans = getattr(self, f"transition{s - 1}")
            x_list = []
            for i, t in enumerate(trans):
                # As upstream: every non-None transition reads the LAST branch of the previous
                # stage (only new branches have one in any released config).
                x_list.append(y_list[i] if t is None else t(y_list[-1]))
            y_list = getattr(self, f"stage{s}")(x_list)
            for b, y in enumerate(y_list):
                taps[f"stage{s}.{b}"] = y
            branch0.append(y_list[0])
        heatmaps = self.final_layer(y_list[0])
        orientation = None
        if self.has_hoe:
            h = torch.cat(branch0, 1)
            for name in ("hoe_layer2", "hoe_layer3", "hoe_layer4"):
                h = getattr(self, name)(h)
                taps[name] = h
            h = torch.flatten(self.hoe_avgpool(h), 1)
            orientation = F.softmax(self.hoe_fc(h), dim=1)
        return heatmaps, orientation, taps


def hrnet_w32(num_joints=17):
    return PoseHighResolutionNet(num_joints=num_joints)


def mebow_w32(num_joints=17, bins=72):
    return PoseHighResolutionNet(num_joints=num_joints, hoe_planes=(128, 256, 512), hoe_bins=bins)


class ConfigError(ValueError):
    """A state_dict that is not an HRNet/MEBOW of the supported layout; the message names the key."""


def config_from_state_dict(sd):
    """Infer the PoseHighResolutionNet arguments from tensor names and shapes alone."""
    def need(key):
        if key not in sd:
            raise ConfigError(f"missing tensor '{key}' (not an HRNet pose state_dict?)")
        return sd[key]

    def count(fmt):
        n = 0
        while any(k.startswith(fmt.format(n) + ".") for k in sd):
            n += 1
        return n

    cfg = {"stem_channels": need("conv1.weight").shape[0]}
    cfg["layer1_planes"] = need("layer1.0.conv1.weight").shape[0]
    cfg["layer1_blocks"] = count("layer1.{}")
    stages = []
    s = 2
    while f"stage{s}.0.branches.0.0.conv1.weight" in sd:
        nb = count(f"stage{s}.0.branches.{{}}")
        bottleneck = f"stage{s}.0.branches.0.0.conv3.weight" in sd
        stages.append(dict(
            num_modules=count(f"stage{s}.{{}}"), num_branches=nb,
            block="BOTTLENECK" if bottleneck else "BASIC",
            num_blocks=[count(f"stage{s}.0.branches.{k}.{{}}") for k in range(nb)],
            num_channels=[sd[f"stage{s}.0.branches.{k}.0.conv1.weight"].shape[0] for k in range(nb)],
        ))
        s += 1
    if not stages:
        raise ConfigError("missing tensor 'stage2.0.branches.0.0.conv1.weight' (no HRNet stages)")
    w = need("final_layer.weight")
    cfg.update(stages=stages, num_joints=w.shape[0], final_conv_kernel=w.shape[-1])
    if any(k.startswith("hoe_") for k in sd):
        cfg["hoe_planes"] = tuple(need(f"hoe_layer{L}.0.conv1.weight").shape[0] for L in (2, 3, 4))
        cfg["hoe_bins"] = need("hoe_fc.weight").shape[0]
    return cfg


def load_checked(sd):
    """Build the model the state_dict describes and load it with strict=True.

    Missing ``num_batches_tracked`` counters (unused by the forward pass) are filled in first;
    any other missing, unexpected or wrongly shaped tensor raises ConfigError naming it.
    """
    cfg = config_from_state_dict(sd)
    model = PoseHighResolutionNet(**cfg)
    full = dict(sd)
    for k, v in model.state_dict().items():
        if k.endswith("num_batches_tracked") and k not in full:
            full[k] = v
    try:
        model.load_state_dict(full, strict=True)
    except RuntimeError as e:
        msg = " ".join(str(e).split())
        raise ConfigError(msg if len(msg) < 400 else msg[:400] + " ...") from None
    return model, cfg
