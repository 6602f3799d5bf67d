"""Orientation target, loss and decode for the MEBOW-style head (360 bins), as in the paper.

Bin j is centred on alpha_j = j * 360/B degrees, alpha being the yaw relative to the horizontal
viewing ray from the camera to the trolley centre (hpps/src/orientation.rs, YawFrame::ViewingRay;
data.viewing_ray_yaw computes it from the labels). The target is the paper's circular Gaussian
    psi_j = 1 / (sqrt(2 pi) sigma) * exp(-d_j^2 / (2 sigma^2)),  d_j = min(|mu_j - tau|, 360 - |mu_j - tau|)
mirroring hpps::orientation::circular_gaussian_target (not renormalised), and the loss is the
paper's J = sum_j (vartheta_j - psi_j)^2 on the softmax output, averaged over the batch.

    python tools/train/orientation.py    # self-check of the target against the Rust definition
"""
import math

import numpy as np
import torch


def circular_gaussian_target(bins, tau_deg, sigma_deg):
    """psi over `bins` bins for true orientations tau_deg ([N] tensor, degrees): [N, bins]."""
    tau = torch.as_tensor(tau_deg, dtype=torch.float32).reshape(-1, 1).remainder(360.0)
    mu = torch.arange(bins, dtype=torch.float32).reshape(1, -1) * (360.0 / bins)
    diff = (mu - tau).abs()
    d = torch.minimum(diff, 360.0 - diff)
    return torch.exp(-(d * d) / (2 * sigma_deg * sigma_deg)) / (math.sqrt(2 * math.pi) * sigma_deg)


def paper_loss(probs, target):
    """J = sum_j (vartheta_j - psi_j)^2, mean over the batch."""
    return ((probs - target) ** 2).sum(1).mean()


def decode_deg(probs):
    """The paper's theta = argmax * (360 / B), degrees in [0, 360)."""
    bins = probs.shape[1]
    return probs.argmax(1).float() * (360.0 / bins)


def angle_error_deg(pred_deg, true_deg):
    d = (np.asarray(pred_deg) - np.asarray(true_deg)) % 360.0
    return np.minimum(d, 360.0 - d)


def _self_check():
    # The same numbers as hpps/src/orientation.rs computes: peak 1/(sqrt(2pi) sigma) at tau's bin,
    # circular wrap (bin 359 is 1 degree from tau = 0), sum ~ 1 for 1-degree bins.
    t = circular_gaussian_target(360, torch.tensor([0.0, 359.5, 725.0]), 4.0)
    assert abs(float(t[0, 0]) - 1 / (math.sqrt(2 * math.pi) * 4)) < 1e-7
    assert abs(float(t[0, 359]) - float(t[0, 1])) < 1e-9
    assert abs(float(t[0].sum()) - 1.0) < 1e-4
    assert int(t[2].argmax()) == 5
    assert abs(float(t[1, 359]) - float(t[1, 0])) < 1e-9
    t5 = circular_gaussian_target(72, torch.tensor([10.0]), 10.0)
    assert abs(float(t5.sum()) - 1 / 5) < 1e-3, "5-degree bins sum to ~1/w as in the Rust docs"
    print("orientation target: ok")


if __name__ == "__main__":
    _self_check()
