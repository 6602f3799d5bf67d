"""Seeded "realistic" random weights for the reference models (numpy PCG64, platform independent).

Convs get Kaiming-normal weights, BatchNorms get statistics of a trained net (gamma U(0.5,1.5),
beta N(0,0.1), running_mean N(0,0.1), running_var U(0.5,2)), so activations stay O(1) through
the net and BN folding is exercised with non-trivial values. Biases are U(+-1/sqrt(fan_in)).
"""
import numpy as np
import torch
from torch import nn


def init_weights(model, seed, conv_gain=2.0 ** 0.5, linear_gain=1.0):
    rng = np.random.default_rng(seed)

    def put(t, values):
        with torch.no_grad():
            t.copy_(torch.from_numpy(np.asarray(values, dtype=np.float64).reshape(t.shape)))

    for _, m in model.named_modules():
        if isinstance(m, (nn.Conv2d, nn.Linear)):
            fan_in = m.weight[0].numel()
            gain = conv_gain if isinstance(m, nn.Conv2d) else linear_gain
            put(m.weight, rng.normal(0.0, gain / np.sqrt(fan_in), m.weight.shape))
            if m.bias is not None:
                b = 1.0 / np.sqrt(fan_in)
                put(m.bias, rng.uniform(-b, b, m.bias.shape))
        elif isinstance(m, nn.BatchNorm2d):
            c = m.num_features
            put(m.weight, rng.uniform(0.5, 1.5, c))
            put(m.bias, rng.normal(0.0, 0.1, c))
            put(m.running_mean, rng.normal(0.0, 0.1, c))
            put(m.running_var, rng.uniform(0.5, 2.0, c))
    return model


def round_to(model, dtype):
    """Round every float tensor of the state_dict to ``dtype`` (the storage precision) in place."""
    with torch.no_grad():
        for t in model.state_dict().values():
            if t.is_floating_point():
                t.copy_(t.to(dtype).to(t.dtype))
    return model


def export_state(model, dtype):
    """state_dict without num_batches_tracked, as contiguous tensors of the storage dtype."""
    return {k: v.detach().to(dtype).contiguous() for k, v in model.state_dict().items()
            if not k.endswith("num_batches_tracked")}


def calibrate_convs(model, run, skip=(), target_std=1.0):
    """Rescale each conv (in execution order) so its output std on the golden input is target_std.

    Data-dependent, LSUV-style: with BN statistics that do not match the real activations, plain
    Kaiming weights make a 24-layer net with residuals either fade or explode; rescaling keeps every
    activation O(1) while the weights keep their random Kaiming shape. ``run()`` does one forward.
    """
    convs = [m for n, m in model.named_modules() if isinstance(m, nn.Conv2d) and n not in skip]
    order, hooks = [], []
    for m in convs:
        hooks.append(m.register_forward_hook(lambda mod, i, o: order.append(mod)))
    with torch.no_grad():
        run()
    for h in hooks:
        h.remove()
    seen = []
    for m in order:
        if m not in seen:
            seen.append(m)
    for m in seen:
        out = {}
        h = m.register_forward_hook(lambda mod, i, o: out.setdefault("y", o))
        with torch.no_grad():
            run()
            h.remove()
            std = out["y"].std().item()
            m.weight.mul_(target_std / std)
    return model
