//! Trolley position from detected keypoints (the paper's Keypoints Process Module).
//!
//! For a keypoint i seen at pixel p̂_i = [u, v, 1]ᵀ with model height ζ_i:
//!
//! 1. ray ρ = K⁻¹·p̂_i (camera frame, x right, y down, z forward);
//! 2. with N the unit ground normal in the camera frame pointing up and λ the
//!    camera height, points at height ζ satisfy N·X = ζ − λ, so
//!    X_i = s·ρ with s = (ζ_i − λ)/(N·ρ). The paper writes
//!    X_i = |λ − ζ_i| / |Nᵀρ| · ρ; the absolute values hide the sign checks, which
//!    are the guards below;
//! 3. X_i is moved to the robot base frame, and the centre estimate of keypoint i
//!    is C_i = X_i − R(θ)·Y_i (horizontal parts), where Y_i = (x_i, y_i) is the
//!    keypoint's offset in the trolley model and θ the trolley yaw in the base frame;
//! 4. C = Σ w_i·C_i / Σ w_i with w_i the keypoint confidence.
//!
//! **Note on the paper's formula.** The paper writes C = (1/N_vis)·Σ (X_i − Y_i),
//! i.e. without rotating the model offsets by the trolley's yaw. That is only right
//! when θ = 0 (trolley frame aligned with the camera/robot frame); for any other yaw
//! it is off by up to the offset length (≈0.5 m for the handle points). This module
//! applies R(θ), which is why the position needs the yaw from the orientation module.
//!
//! **Guards** (each keypoint gets a [`Rejection`] instead of being used silently):
//! the ray is (nearly) parallel to the plane at height ζ_i; the intersection lies
//! behind the camera (s ≤ 0: e.g. a floor keypoint above the horizon); the keypoint's
//! height is within `min_height_gap` of the camera's (ill-conditioned: s → 0/0); the
//! point is beyond `max_range`; the confidence is below `min_conf`; the id is not in
//! the model; the pixel is not finite; the id is repeated.
//!
//! One keypoint that passes the guards is enough for a pose.
use crate::camera::CameraSetup;
use crate::error::Error;
use crate::pose::{wrap_angle, Pose2};
use crate::trolley::TrolleyModel;
use glam::{DVec2, DVec3};
use serde::{Deserialize, Serialize};

/// A detected keypoint: model index `id`, pixel (u, v) (pixel centres at integer
/// coordinates) and detector confidence in [0, 1].
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct KeypointObs {
    /// Index into the trolley model's keypoints.
    pub id: usize,
    /// Column, pixels (u right).
    pub u: f64,
    /// Row, pixels (v down).
    pub v: f64,
    /// Detector confidence in [0, 1]; the keypoint's weight in the centre estimate.
    pub conf: f64,
}

impl KeypointObs {
    /// A keypoint from its id, pixel and confidence.
    pub fn new(id: usize, u: f64, v: f64, conf: f64) -> Self {
        KeypointObs { id, u, v, conf }
    }
    /// (u, v) as a vector.
    pub fn pixel(&self) -> DVec2 {
        DVec2::new(self.u, self.v)
    }
}

/// Why a keypoint was not used.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "reason", rename_all = "snake_case")]
pub enum Rejection {
    /// The id is not a keypoint of the trolley model.
    UnknownId,
    /// u, v or conf is NaN or infinite.
    NotFinite,
    /// Confidence below `GeometryParams::min_conf`.
    LowConfidence {
        /// The keypoint's confidence.
        conf: f64,
    },
    /// The same id appeared earlier with a higher confidence.
    Duplicate,
    /// |N·ρ̂| below `min_ray_plane_cos`: the ray grazes the plane at height ζ.
    ParallelToPlane {
        /// |N·ρ̂|.
        cos: f64,
    },
    /// The ray meets the plane behind the camera (s ≤ 0).
    BehindCamera,
    /// |λ − ζ| below `min_height_gap`: the keypoint is at about the camera's height.
    NearCameraHeight {
        /// |λ − ζ|, metres.
        gap: f64,
    },
    /// The intersection is farther than `max_range`.
    BeyondRange {
        /// Distance from the camera to the intersection, metres.
        range: f64,
    },
}

impl std::fmt::Display for Rejection {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Rejection::UnknownId => write!(f, "id is not a keypoint of the trolley model"),
            Rejection::NotFinite => write!(f, "u, v or conf is not a finite number"),
            Rejection::LowConfidence { conf } => write!(f, "confidence {conf:.3} below the threshold"),
            Rejection::Duplicate => write!(f, "repeated id (kept the most confident one)"),
            Rejection::ParallelToPlane { cos } => {
                write!(f, "ray almost parallel to the keypoint's height plane (|cos| = {cos:.2e})")
            }
            Rejection::BehindCamera => write!(f, "the ray meets the keypoint's height plane behind the camera"),
            Rejection::NearCameraHeight { gap } => {
                write!(f, "keypoint height within {gap:.3} m of the camera height (ill-conditioned)")
            }
            Rejection::BeyondRange { range } => write!(f, "intersection {range:.1} m away, beyond the range limit"),
        }
    }
}

/// Thresholds and noise levels for [`locate`].
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct GeometryParams {
    /// Keypoints below this confidence are rejected.
    pub min_conf: f64,
    /// Minimum |N·ρ̂| (cosine between the unit ray and the plane normal).
    pub min_ray_plane_cos: f64,
    /// Minimum |λ − ζ_i|, metres.
    pub min_height_gap: f64,
    /// Maximum distance from the camera to an intersection, metres.
    pub max_range: f64,
    /// Assumed keypoint pixel noise (1σ) for the uncertainty estimate.
    pub pixel_sigma: f64,
    /// Resolve the symmetric labels and a front/rear yaw flip first ([`crate::relabel`]).
    #[serde(default = "yes")]
    pub relabel: bool,
}

fn yes() -> bool {
    true
}

impl GeometryParams {
    /// Every threshold a finite number in its range (a NaN threshold would reject nothing).
    pub fn validate(&self) -> crate::error::Result<()> {
        let field = |f: &str, v: f64, ok: bool, range: &str| {
            if v.is_finite() && ok {
                Ok(())
            } else {
                Err(Error::invalid(f, format!("must be a finite number {range}, got {v}")))
            }
        };
        field("min_conf", self.min_conf, (0.0..=1.0).contains(&self.min_conf), "in [0, 1]")?;
        field("min_ray_plane_cos", self.min_ray_plane_cos, (0.0..=1.0).contains(&self.min_ray_plane_cos), "in [0, 1]")?;
        field("min_height_gap", self.min_height_gap, self.min_height_gap >= 0.0, ">= 0")?;
        field("max_range", self.max_range, self.max_range > 0.0, "> 0")?;
        field("pixel_sigma", self.pixel_sigma, self.pixel_sigma >= 0.0, ">= 0")
    }
}

impl Default for GeometryParams {
    fn default() -> Self {
        GeometryParams {
            min_conf: 0.2,
            min_ray_plane_cos: 0.01,
            min_height_gap: 0.05,
            max_range: 30.0,
            pixel_sigma: 1.5,
            relabel: true,
        }
    }
}

/// What the yaw input means.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum YawFrame {
    /// Already the trolley yaw in the robot base frame.
    Robot,
    /// Relative to the horizontal viewing ray from the camera to the trolley
    /// centre (the orientation network's convention, see [`crate::orientation`]).
    ViewingRay,
    /// Relative to the heading of the camera's optical axis (`mount.yaw`).
    OpticalAxis,
}

/// A yaw measurement with its 1σ uncertainty, radians.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct YawInput {
    /// Yaw, radians, CCW, in the convention `frame` names.
    pub yaw: f64,
    /// 1σ of `yaw`, radians.
    pub sigma: f64,
    /// What `yaw` is relative to.
    pub frame: YawFrame,
}

/// The outcome for one input keypoint: the 3D point (robot base frame) or why not.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct KeypointOutcome {
    /// The input keypoint's id.
    pub id: usize,
    /// The keypoint's 3D point at its model height (robot base frame, metres), or why it was not used.
    pub result: Result<DVec3, Rejection>,
}

/// A trolley pose in the robot base frame with its uncertainty.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TrolleyEstimate {
    /// Centre (x, y) on the ground and yaw θ, robot base frame.
    pub pose: Pose2,
    /// Covariance of (x, y), m², from pixel noise and yaw uncertainty.
    pub cov_xy: [[f64; 2]; 2],
    /// 1σ of θ, radians (from the yaw input).
    pub sigma_theta: f64,
    /// Cross-covariance of (x, y) with θ, m·rad: the yaw error moves the centre through the
    /// rotated model offsets.
    #[serde(default)]
    pub cov_xy_theta: [f64; 2],
    /// Ids of the keypoints used.
    pub used: Vec<usize>,
    /// RMS distance of the per-keypoint centre estimates C_i from C, metres
    /// (0 for one keypoint): a consistency check independent of the noise model.
    pub spread: f64,
    /// What [`crate::relabel`] changed before the estimate (empty when it was off).
    #[serde(default)]
    pub relabel: crate::relabel::Relabeling,
}

impl TrolleyEstimate {
    /// 1σ of x, metres.
    pub fn sigma_x(&self) -> f64 {
        self.cov_xy[0][0].max(0.0).sqrt()
    }
    /// 1σ of y, metres.
    pub fn sigma_y(&self) -> f64 {
        self.cov_xy[1][1].max(0.0).sqrt()
    }
    /// The full 3×3 covariance of (x, y, θ), row-major.
    pub fn covariance(&self) -> [[f64; 3]; 3] {
        let (c, t) = (&self.cov_xy, &self.cov_xy_theta);
        let st2 = self.sigma_theta * self.sigma_theta;
        [[c[0][0], c[0][1], t[0]], [c[1][0], c[1][1], t[1]], [t[0], t[1], st2]]
    }
}

/// Result of [`locate`]: an estimate if at least one keypoint passed, plus the
/// per-keypoint outcomes (in input order).
#[derive(Clone, Debug, PartialEq)]
pub struct Located {
    /// The pose; `None` when every keypoint was rejected.
    pub estimate: Option<TrolleyEstimate>,
    /// One outcome per input keypoint, in input order.
    pub keypoints: Vec<KeypointOutcome>,
}

impl Located {
    /// The rejected keypoints with their reasons.
    pub fn rejections(&self) -> Vec<(usize, Rejection)> {
        self.keypoints.iter().filter_map(|k| k.result.err().map(|r| (k.id, r))).collect()
    }
}

/// Intersects the viewing ray of pixel `px` with the horizontal plane at height
/// `zeta`; returns the point in the **camera** frame.
pub fn intersect_height(setup: &CameraSetup, px: DVec2, zeta: f64, p: &GeometryParams) -> Result<DVec3, Rejection> {
    if !(px.x.is_finite() && px.y.is_finite() && zeta.is_finite()) {
        return Err(Rejection::NotFinite);
    }
    let lambda = setup.mount.height;
    let gap = zeta - lambda;
    if gap.abs() < p.min_height_gap {
        return Err(Rejection::NearCameraHeight { gap: gap.abs() });
    }
    let rho = setup.camera.unproject(px);
    let n = setup.mount.ground_normal_cam();
    let nr = n.dot(rho);
    let cos = nr / rho.length();
    if cos.abs() < p.min_ray_plane_cos {
        return Err(Rejection::ParallelToPlane { cos: cos.abs() });
    }
    let s = gap / nr;
    if s <= 0.0 {
        return Err(Rejection::BehindCamera);
    }
    let x = rho * s;
    let range = x.length();
    if range > p.max_range {
        return Err(Rejection::BeyondRange { range });
    }
    Ok(x)
}

/// The keypoint's 3D point in the robot base frame (see [`intersect_height`]).
pub fn keypoint_point_base(setup: &CameraSetup, px: DVec2, zeta: f64, p: &GeometryParams) -> Result<DVec3, Rejection> {
    intersect_height(setup, px, zeta, p).map(|x| setup.mount.cam_to_base(x))
}

/// Screens the keypoints: finite, known id, confident, not repeated, and ray
/// intersection valid. Returns per-keypoint outcomes in input order.
pub fn screen_keypoints(
    setup: &CameraSetup,
    model: &TrolleyModel,
    kps: &[KeypointObs],
    p: &GeometryParams,
) -> Vec<KeypointOutcome> {
    let mut out = Vec::with_capacity(kps.len());
    for (i, k) in kps.iter().enumerate() {
        let result = (|| {
            if !(k.u.is_finite() && k.v.is_finite() && k.conf.is_finite()) {
                return Err(Rejection::NotFinite);
            }
            let Some(mk) = model.keypoints.get(k.id) else {
                return Err(Rejection::UnknownId);
            };
            if k.conf < p.min_conf {
                return Err(Rejection::LowConfidence { conf: k.conf });
            }
            let better_elsewhere = kps.iter().enumerate().any(|(j, o)| {
                j != i && o.id == k.id && o.conf.is_finite() && (o.conf > k.conf || (o.conf == k.conf && j < i))
            });
            if better_elsewhere {
                return Err(Rejection::Duplicate);
            }
            keypoint_point_base(setup, k.pixel(), mk.zeta, p)
        })();
        out.push(KeypointOutcome { id: k.id, result });
    }
    out
}

/// Converts a yaw input to the robot base frame, given the current centre estimate
/// (needed for [`YawFrame::ViewingRay`]).
pub fn yaw_to_robot(setup: &CameraSetup, yaw: &YawInput, centre_xy: [f64; 2]) -> f64 {
    match yaw.frame {
        YawFrame::Robot => wrap_angle(yaw.yaw),
        YawFrame::OpticalAxis => wrap_angle(yaw.yaw + setup.mount.yaw),
        YawFrame::ViewingRay => {
            let bearing = (centre_xy[1] - setup.mount.y).atan2(centre_xy[0] - setup.mount.x);
            wrap_angle(yaw.yaw + bearing)
        }
    }
}

/// The inverse of [`yaw_to_robot`]: expresses a robot-frame yaw in `frame` for a
/// trolley centred at `centre_xy` (used by simulators to produce network targets).
pub fn yaw_from_robot(setup: &CameraSetup, theta: f64, frame: YawFrame, centre_xy: [f64; 2]) -> f64 {
    match frame {
        YawFrame::Robot => wrap_angle(theta),
        YawFrame::OpticalAxis => wrap_angle(theta - setup.mount.yaw),
        YawFrame::ViewingRay => {
            let bearing = (centre_xy[1] - setup.mount.y).atan2(centre_xy[0] - setup.mount.x);
            wrap_angle(theta - bearing)
        }
    }
}

/// Weighted centre for a given robot-frame yaw from screened points.
fn centre_for_yaw(model: &TrolleyModel, pts: &[(usize, DVec3, f64)], theta: f64) -> [f64; 2] {
    let (s, c) = theta.sin_cos();
    let (mut cx, mut cy, mut w) = (0.0, 0.0, 0.0);
    for &(id, x, wi) in pts {
        let y = &model.keypoints[id];
        cx += wi * (x.x - (c * y.x - s * y.y));
        cy += wi * (x.y - (s * y.x + c * y.y));
        w += wi;
    }
    [cx / w, cy / w]
}

/// Locates the trolley from keypoints and a yaw. See the module docs for the
/// formulas and guards. Confidence weights are clamped to at least 1e-3 so a
/// keypoint that passed the `min_conf` screen always counts.
pub fn locate(
    setup: &CameraSetup,
    model: &TrolleyModel,
    kps: &[KeypointObs],
    yaw: &YawInput,
    p: &GeometryParams,
) -> Located {
    if p.relabel {
        let (kps, yaw, relabel) = crate::relabel::resolve(setup, model, kps, yaw, p);
        let mut out = locate_labelled(setup, model, &kps, &yaw, p);
        if let Some(e) = out.estimate.as_mut() {
            e.relabel = relabel;
        }
        return out;
    }
    locate_labelled(setup, model, kps, yaw, p)
}

/// [`locate`] with the keypoint labels and the yaw taken as given.
pub fn locate_labelled(
    setup: &CameraSetup,
    model: &TrolleyModel,
    kps: &[KeypointObs],
    yaw: &YawInput,
    p: &GeometryParams,
) -> Located {
    let outcomes = screen_keypoints(setup, model, kps, p);
    let pts: Vec<(usize, DVec3, f64, DVec2)> = outcomes
        .iter()
        .zip(kps)
        .filter_map(|(o, k)| o.result.ok().map(|x| (o.id, x, k.conf.max(1e-3), k.pixel())))
        .collect();
    if pts.is_empty() {
        return Located { estimate: None, keypoints: outcomes };
    }
    let simple: Vec<(usize, DVec3, f64)> = pts.iter().map(|&(id, x, w, _)| (id, x, w)).collect();
    // Yaw in the robot frame; for the viewing-ray convention iterate, since the
    // bearing depends on the centre (converges in a few steps: the offsets are
    // small next to the range).
    let wsum: f64 = simple.iter().map(|t| t.2).sum();
    let mut centre = [
        simple.iter().map(|t| t.2 * t.1.x).sum::<f64>() / wsum,
        simple.iter().map(|t| t.2 * t.1.y).sum::<f64>() / wsum,
    ];
    let mut theta = yaw_to_robot(setup, yaw, centre);
    for _ in 0..20 {
        centre = centre_for_yaw(model, &simple, theta);
        let next = yaw_to_robot(setup, yaw, centre);
        let done = (next - theta).abs() < 1e-13;
        theta = next;
        if done {
            break;
        }
    }
    centre = centre_for_yaw(model, &simple, theta);

    // Uncertainty: pixel noise through each intersection (finite differences),
    // independent across keypoints, plus the yaw error, shared by all keypoints.
    let (s, c) = theta.sin_cos();
    let mut cov = [[0.0; 2]; 2];
    let mut dyaw = [0.0; 2];
    let h = 0.25;
    for &(id, x, wi, px) in &pts {
        let zeta = model.keypoints[id].zeta;
        let mut j = [[0.0; 2]; 2]; // d(x, y)/d(u, v)
        for (col, d) in [DVec2::new(h, 0.0), DVec2::new(0.0, h)].iter().enumerate() {
            let a = keypoint_point_base(setup, px + *d, zeta, p);
            let b = keypoint_point_base(setup, px - *d, zeta, p);
            let (xa, xb) = match (a, b) {
                (Ok(a), Ok(b)) => (a, b),
                (Ok(a), Err(_)) => (a, x),
                (Err(_), Ok(b)) => (x, b),
                _ => (x, x),
            };
            let denom = if a.is_ok() && b.is_ok() { 2.0 * h } else { h };
            j[0][col] = (xa.x - xb.x) / denom;
            j[1][col] = (xa.y - xb.y) / denom;
        }
        let f = (wi / wsum).powi(2) * p.pixel_sigma * p.pixel_sigma;
        for r in 0..2 {
            for q in 0..2 {
                cov[r][q] += f * (j[r][0] * j[q][0] + j[r][1] * j[q][1]);
            }
        }
        let y = &model.keypoints[id];
        // d/dθ of −R(θ)·Y.
        dyaw[0] += wi / wsum * (s * y.x + c * y.y);
        dyaw[1] += wi / wsum * (-c * y.x + s * y.y);
    }
    let sy2 = yaw.sigma * yaw.sigma;
    for r in 0..2 {
        for q in 0..2 {
            cov[r][q] += sy2 * dyaw[r] * dyaw[q];
        }
    }
    let spread = {
        let mut acc = 0.0;
        for &(id, x, wi) in &simple {
            let ci = centre_for_yaw(model, &[(id, x, 1.0)], theta);
            acc += wi * ((ci[0] - centre[0]).powi(2) + (ci[1] - centre[1]).powi(2));
        }
        (acc / wsum).sqrt()
    };
    let est = TrolleyEstimate {
        pose: Pose2::new(centre[0], centre[1], theta),
        cov_xy: cov,
        sigma_theta: yaw.sigma,
        cov_xy_theta: [sy2 * dyaw[0], sy2 * dyaw[1]],
        used: pts.iter().map(|t| t.0).collect(),
        spread,
        relabel: Default::default(),
    };
    Located { estimate: Some(est), keypoints: outcomes }
}

/// Projects the model keypoints of a trolley at `pose` (robot base frame) to pixels,
/// for simulation and tests. `None` entries are behind the camera; pixels outside
/// the image are still returned (check [`crate::camera::Camera::contains`]).
pub fn project_trolley(setup: &CameraSetup, model: &TrolleyModel, pose: &Pose2) -> Vec<Option<DVec2>> {
    (0..model.len()).map(|i| model.point_at(i, pose).and_then(|p| setup.project_base(p))).collect()
}
