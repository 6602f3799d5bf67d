//! Orientation from the network's B-bin distribution (the paper's Orientation
//! Process Module), and the circular-Gaussian training target ψ(μ, σ).
//!
//! **What a bin means.** With B bins of width w = 360°/B, bin j is centred on
//! α_j = j·w and covers [α_j − w/2, α_j + w/2) (the paper, with B = 360: bin j is
//! j° ± 0.5°). α is the trolley's yaw **relative to the horizontal viewing ray**
//! from the camera to the trolley centre, counter-clockwise seen from above
//! ([`YawFrame::ViewingRay`]): α = 0 means the trolley's front (+x, away from the
//! handle) points straight away from the camera, so the camera sees the handle
//! end; α = 180° means the front faces the camera. A crop only shows the trolley's
//! appearance, which depends on this relative angle and not on where the trolley
//! sits in the image, so this is what a network can learn. The robot-frame yaw is
//! θ = α + β with β the bearing of the trolley centre seen from the camera
//! ([`crate::geometry::yaw_to_robot`]). A horizontal flip of the crop maps α → −α
//! (bin j → (B − j) mod B), for training-time augmentation.
use crate::error::{Error, Result};
use crate::geometry::{YawFrame, YawInput};
use crate::pose::wrap_angle;
use serde::{Deserialize, Serialize};
use std::f64::consts::PI;

/// How to refine the argmax bin.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Refine {
    /// The paper: θ = argmax·w, no refinement.
    Argmax,
    /// Parabola through the logs of the peak and its two neighbours: exact for a
    /// (circular) Gaussian peak such as the training target; falls back to
    /// `Argmax` when a neighbour is zero.
    LogParabola,
    /// Probability-weighted circular mean around the peak, under a Gaussian window of
    /// `half_window` bins re-centred on the mean; σ is the
    /// circular standard deviation √(−2 ln R̄) of the *whole* distribution (at most π), so a
    /// flat or two-peaked (front/rear) output says it is unsure.
    CircularMean {
        /// Half-width of the window, bins.
        half_window: usize,
    },
}

impl Refine {
    /// The one decoding every HPPS path uses (the GPU pipeline, `hpps locate`, the
    /// evaluations): the circular mean over the peak ± 10°.
    pub fn standard(bins: usize) -> Refine {
        Refine::CircularMean { half_window: ((bins as f64 / 36.0).round() as usize).max(1) }
    }
}

/// [`decode`] with [`Refine::standard`].
pub fn decode_standard(probs: &[f64]) -> Result<OrientationEstimate> {
    decode(probs, Refine::standard(probs.len()))
}

/// A decoded orientation.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct OrientationEstimate {
    /// α in radians, wrapped to (−π, π], in the viewing-ray convention.
    pub yaw: f64,
    /// 1σ uncertainty of α, radians (from the peak's width; at least w/√12).
    pub sigma: f64,
    /// Index of the highest bin.
    pub peak_bin: usize,
    /// Probability mass of the highest bin.
    pub peak_prob: f64,
}

impl OrientationEstimate {
    /// As a yaw input for [`crate::geometry::locate`].
    pub fn yaw_input(&self) -> YawInput {
        YawInput {
            yaw: self.yaw,
            sigma: self.sigma,
            frame: YawFrame::ViewingRay,
        }
    }
}

/// Decodes a B-bin distribution (B ≥ 2; entries ≥ 0, not all zero; need not sum to 1).
pub fn decode(probs: &[f64], refine: Refine) -> Result<OrientationEstimate> {
    let b = probs.len();
    if b < 2 {
        return Err(Error::invalid("orientation", format!("need at least 2 bins, got {b}")));
    }
    for (j, &p) in probs.iter().enumerate() {
        if !p.is_finite() || p < 0.0 {
            return Err(Error::invalid(format!("orientation[{j}]"), format!("must be a finite value ≥ 0, got {p}")));
        }
    }
    let (peak, &pmax) =
        probs.iter().enumerate().fold((0, &probs[0]), |acc, (j, p)| if *p > *acc.1 { (j, p) } else { acc });
    if pmax <= 0.0 {
        return Err(Error::invalid("orientation", "all bins are zero"));
    }
    let w = 2.0 * PI / b as f64;
    let min_sigma = w / 12f64.sqrt();
    let argmax = OrientationEstimate {
        yaw: wrap_angle(peak as f64 * w),
        sigma: min_sigma,
        peak_bin: peak,
        peak_prob: pmax,
    };
    let at = |k: isize| probs[(peak as isize + k).rem_euclid(b as isize) as usize];
    match refine {
        Refine::Argmax => Ok(argmax),
        Refine::LogParabola => {
            let (l, c, r) = (at(-1), pmax, at(1));
            if l <= 0.0 || r <= 0.0 {
                return Ok(argmax);
            }
            let (ll, lc, lr) = (l.ln(), c.ln(), r.ln());
            let curv = ll - 2.0 * lc + lr; // < 0 at a strict peak
            if curv.is_nan() || curv >= -1e-12 {
                return Ok(argmax);
            }
            let delta = (0.5 * (ll - lr) / curv).clamp(-0.5, 0.5);
            let sigma_bins = (-1.0 / curv).sqrt();
            Ok(OrientationEstimate {
                yaw: wrap_angle((peak as f64 + delta) * w),
                sigma: (sigma_bins * w).max(min_sigma),
                ..argmax
            })
        }
        Refine::CircularMean { half_window } => {
            // A smooth (Gaussian, σ = half_window bins) window re-centred on the mean a few
            // times: it ends symmetric about the answer, so a symmetric peak is decoded without
            // bias, and a second mode far away (front for rear) does not pull the mean.
            let hw = (half_window.min((b - 1) / 2) as f64).max(0.5);
            let mut mean = peak as f64 * w;
            for _ in 0..10 {
                let (mut s, mut cc) = (0.0, 0.0);
                for (j, &p) in probs.iter().enumerate() {
                    let a = j as f64 * w;
                    let d = wrap_angle(a - mean).abs() / w;
                    let wt = (-0.5 * (d / hw).powi(2)).exp();
                    s += wt * p * a.sin();
                    cc += wt * p * a.cos();
                }
                if s * s + cc * cc > 0.0 {
                    mean = s.atan2(cc);
                }
            }
            // Spread of the whole distribution, not of the window: the window alone would
            // call a flat output sharp.
            let (mut fs, mut fc, mut fsum) = (0.0, 0.0, 0.0);
            for (j, &p) in probs.iter().enumerate() {
                let a = j as f64 * w;
                fs += p * a.sin();
                fc += p * a.cos();
                fsum += p;
            }
            let rlen = (fs * fs + fc * fc).sqrt() / fsum;
            let sigma = if rlen >= 1.0 {
                0.0
            } else if rlen > (-0.5 * PI * PI).exp() {
                (-2.0 * rlen.ln()).sqrt()
            } else {
                PI
            };
            Ok(OrientationEstimate { yaw: wrap_angle(mean), sigma: sigma.max(min_sigma), ..argmax })
        }
    }
}

/// The paper's circular-Gaussian training target over B bins:
/// ψ_j = 1/(√(2π)·σ) · exp(−d_j²/(2σ²)), with d_j = min(|μ_j − τ|, 360 − |μ_j − τ|)
/// the circular distance in degrees between bin centre μ_j = j·360/B and the true
/// orientation τ (degrees, any value; wrapped to [0, 360)). σ is in degrees.
/// As in the paper the values are not renormalised: for 1° bins they sum to ≈1,
/// for w-degree bins to ≈1/w (use [`normalized`] if a distribution is needed).
pub fn circular_gaussian_target(bins: usize, tau_deg: f64, sigma_deg: f64) -> Result<Vec<f64>> {
    if bins < 2 {
        return Err(Error::invalid("bins", format!("need at least 2, got {bins}")));
    }
    if !(sigma_deg > 0.0 && sigma_deg.is_finite()) {
        return Err(Error::invalid("sigma", format!("must be > 0 degrees, got {sigma_deg}")));
    }
    if !tau_deg.is_finite() {
        return Err(Error::invalid("tau", "must be finite"));
    }
    let tau = tau_deg.rem_euclid(360.0);
    let w = 360.0 / bins as f64;
    let norm = 1.0 / ((2.0 * PI).sqrt() * sigma_deg);
    Ok((0..bins)
        .map(|j| {
            let diff = (j as f64 * w - tau).abs();
            let d = diff.min(360.0 - diff);
            norm * (-(d * d) / (2.0 * sigma_deg * sigma_deg)).exp()
        })
        .collect())
}

/// Scales a non-negative vector to sum to 1 (returns it unchanged if the sum is 0).
pub fn normalized(mut v: Vec<f64>) -> Vec<f64> {
    let s: f64 = v.iter().sum();
    if s > 0.0 {
        v.iter_mut().for_each(|x| *x /= s);
    }
    v
}
