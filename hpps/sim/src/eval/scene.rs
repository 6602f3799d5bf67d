//! Synthetic sequences for the localisation evaluation: a trolley pushed around a
//! loop in front of a static camera (like the paper's motion-capture experiment),
//! with self-occlusion, static obstacles or an occupied trolley in the way, and a
//! stated keypoint/orientation noise model.
use glam::{DVec2, DVec3};
use hpps::camera::CameraSetup;
use hpps::geometry::{yaw_from_robot, KeypointObs, YawFrame};
use hpps::orientation::{circular_gaussian_target, normalized};
use hpps::pose::{wrap_angle, Pose2};
use hpps::rng::Rng;
use hpps::trolley::TrolleyModel;
use serde::{Deserialize, Serialize};
use std::f64::consts::PI;

/// The three conditions of the paper's localisation table.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Condition {
    /// The target trolley alone in view (self-occlusion only).
    NoOcclusion,
    /// A pillar, a luggage stack and a sign board on and beside the trolley's loop.
    StaticObstacles,
    /// An occupied trolley (with luggage) parked in the way, which Xiao's detector may take for the target.
    OccupiedTrolley,
}

impl Condition {
    /// Every condition, in table order.
    pub const ALL: [Condition; 3] = [Condition::NoOcclusion, Condition::StaticObstacles, Condition::OccupiedTrolley];

    /// Row label, as in the paper's table.
    pub fn label(&self) -> &'static str {
        match self {
            Condition::NoOcclusion => "No occlusion",
            Condition::StaticObstacles => "Occluded by static obstacles",
            Condition::OccupiedTrolley => "Occluded by an occupied trolley",
        }
    }

    /// File-name stem.
    pub fn slug(&self) -> &'static str {
        match self {
            Condition::NoOcclusion => "no_occlusion",
            Condition::StaticObstacles => "static_obstacles",
            Condition::OccupiedTrolley => "occupied_trolley",
        }
    }
}

/// How keypoints and orientation outputs are corrupted.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct NoiseModel {
    /// Gaussian pixel noise on u and v (1σ), px.
    pub pixel_sigma: f64,
    /// Confidence of a true keypoint, uniform in this range.
    pub conf: (f64, f64),
    /// Probability that a visible keypoint is missed by the detector.
    pub dropout: f64,
    /// Probability that a visible keypoint is replaced by a false one.
    pub false_rate: f64,
    /// Displacement of a false keypoint, px, uniform in this range, random direction.
    pub false_offset: (f64, f64),
    /// Confidence of a false keypoint, uniform in this range.
    pub false_conf: (f64, f64),
    /// Self-occlusion: a keypoint is hidden by its own trolley when its outward
    /// horizontal direction n (from the centre) and the horizontal direction v to
    /// the camera satisfy n·v < this value.
    pub self_occlusion_cos: f64,
    /// Orientation network error (1σ, degrees) with ≥ 4 visible keypoints…
    pub orient_sigma_deg: f64,
    /// …and with fewer (a partly hidden trolley).
    pub orient_sigma_occluded_deg: f64,
    /// Probability of a front/back flip (+180°) of the orientation output.
    pub orient_flip: f64,
    /// Number of orientation bins over the full circle.
    pub bins: usize,
    /// Width (1σ, degrees) of the orientation output peak.
    pub bin_sigma_deg: f64,
    /// Probability that Xiao's detector, which cannot tell idle from occupied,
    /// locks onto the occupied trolley in a frame where it sees ≥ 4 of its keypoints.
    pub xiao_confusion: f64,
}

impl Default for NoiseModel {
    fn default() -> Self {
        NoiseModel {
            pixel_sigma: 1.5,
            conf: (0.6, 1.0),
            dropout: 0.05,
            false_rate: 0.03,
            false_offset: (15.0, 60.0),
            false_conf: (0.3, 0.7),
            self_occlusion_cos: -0.65,
            orient_sigma_deg: 3.0,
            orient_sigma_occluded_deg: 6.0,
            orient_flip: 0.02,
            bins: 360,
            bin_sigma_deg: 4.0,
            xiao_confusion: 0.6,
        }
    }
}

impl NoiseModel {
    /// A one-paragraph statement for the evaluation output.
    pub fn describe(&self) -> String {
        format!(
            "keypoints: pixel sigma {:.1} px, confidence U({:.1},{:.1}), dropout {:.0}% of visible, \
             false keypoints {:.0}% (offset {:.0}-{:.0} px, confidence U({:.1},{:.1})), self-occlusion when n.v < {:.2}, \
             plus occlusion by obstacles and the image border; orientation: {} bins, peak sigma {:.0} deg, \
             error sigma {:.0} deg ({:.0} deg with < 4 visible keypoints), {:.0}% front/back flips; \
             Xiao's detector takes the occupied trolley with p = {:.1} when it sees >= 4 of its keypoints",
            self.pixel_sigma,
            self.conf.0,
            self.conf.1,
            self.dropout * 100.0,
            self.false_rate * 100.0,
            self.false_offset.0,
            self.false_offset.1,
            self.false_conf.0,
            self.false_conf.1,
            self.self_occlusion_cos,
            self.bins,
            self.bin_sigma_deg,
            self.orient_sigma_deg,
            self.orient_sigma_occluded_deg,
            self.orient_flip * 100.0,
            self.xiao_confusion
        )
    }
}

/// An opaque box standing on the ground, axis-aligned in its own pose's frame.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Obstacle {
    /// Centre of the footprint on the ground and the box's heading (world frame).
    pub pose: Pose2,
    /// Half extent along its own x, metres.
    pub half_x: f64,
    /// Half extent along its own y, metres.
    pub half_y: f64,
    /// Height above the ground, metres.
    pub height: f64,
}

impl Obstacle {
    /// Whether the segment a→b (robot/world frame, static camera) passes through the
    /// box, ignoring the last `end_margin` metres before b.
    pub fn blocks(&self, a: DVec3, b: DVec3, end_margin: f64) -> bool {
        let la = self.pose.inverse_transform_point([a.x, a.y]);
        let lb = self.pose.inverse_transform_point([b.x, b.y]);
        let (p, q) = (DVec3::new(la[0], la[1], a.z), DVec3::new(lb[0], lb[1], b.z));
        let d = q - p;
        let len = d.length();
        if len < 1e-9 {
            return false;
        }
        let (mut t0, mut t1) = (0.0f64, 1.0 - end_margin / len);
        let lo = [-self.half_x, -self.half_y, 0.0];
        let hi = [self.half_x, self.half_y, self.height];
        let (pp, dd) = (p.to_array(), d.to_array());
        for k in 0..3 {
            if dd[k].abs() < 1e-12 {
                if pp[k] < lo[k] || pp[k] > hi[k] {
                    return false;
                }
            } else {
                let (mut ta, mut tb) = ((lo[k] - pp[k]) / dd[k], (hi[k] - pp[k]) / dd[k]);
                if ta > tb {
                    std::mem::swap(&mut ta, &mut tb);
                }
                t0 = t0.max(ta);
                t1 = t1.min(tb);
                if t0 > t1 {
                    return false;
                }
            }
        }
        true
    }

    /// The footprint outline (closed polyline) for plots.
    pub fn outline(&self) -> Vec<(f64, f64)> {
        let c = [[1.0, 1.0], [-1.0, 1.0], [-1.0, -1.0], [1.0, -1.0], [1.0, 1.0]];
        c.iter()
            .map(|s| {
                let [x, y] = self.pose.transform_point([s[0] * self.half_x, s[1] * self.half_y]);
                (x, y)
            })
            .collect()
    }
}

/// One frame of a sequence: ground truth and what each method is given.
#[derive(Clone, Debug)]
pub struct Frame {
    /// True trolley pose (robot base frame = world frame: the camera is static).
    pub truth: Pose2,
    /// Keypoints of the idle target trolley as the (state-aware) HPPS detector reports them.
    pub hpps_kps: Vec<KeypointObs>,
    /// Keypoints Xiao's pipeline works on (the target's, or the occupied trolley's when confused).
    pub xiao_kps: Vec<KeypointObs>,
    /// Whether Xiao's detector locked onto the occupied trolley this frame.
    pub xiao_confused: bool,
    /// Orientation network output (bins, viewing-ray convention).
    pub orientation: Vec<f64>,
    /// Number of truly visible target keypoints (before dropout and false keypoints).
    pub visible: usize,
}

/// A generated sequence.
#[derive(Clone, Debug)]
pub struct Sequence {
    /// The condition the sequence was generated for.
    pub condition: Condition,
    /// One entry per frame, `1 / fps` seconds apart.
    pub frames: Vec<Frame>,
    /// The condition's opaque boxes (the occupied trolley's body included).
    pub obstacles: Vec<Obstacle>,
    /// The occupied trolley's pose, if any.
    pub occupied: Option<Pose2>,
}

/// The target's path: a loop (ellipse, centre (4.5, 0), semi-axes 2.5 m × 1.3 m)
/// driven counter-clockwise at constant speed, heading along the path (the trolley
/// is pushed front-first), so ranges span 2–7 m and θ sweeps the full circle.
pub fn loop_pose(s: f64) -> Pose2 {
    // Arc-length parametrisation by a fixed-step table (cheap and exact enough).
    let (cx, a, b) = (4.5, 2.5, 1.3);
    let n = 4096;
    let pt = |u: f64| (cx + a * u.cos(), b * u.sin());
    let mut lens = Vec::with_capacity(n + 1);
    lens.push(0.0);
    for i in 0..n {
        let (u0, u1) = (2.0 * PI * i as f64 / n as f64, 2.0 * PI * (i + 1) as f64 / n as f64);
        let (p0, p1) = (pt(u0), pt(u1));
        lens.push(lens[i] + (p1.0 - p0.0).hypot(p1.1 - p0.1));
    }
    let total = lens[n];
    let s = s.rem_euclid(total);
    let i = lens.partition_point(|&l| l <= s).clamp(1, n) - 1;
    let frac = (s - lens[i]) / (lens[i + 1] - lens[i]);
    let u = 2.0 * PI * (i as f64 + frac) / n as f64;
    let (x, y) = pt(u);
    let (dx, dy) = (-a * u.sin(), b * u.cos());
    // Start at the far side, heading toward the camera's left.
    Pose2::new(x, y, wrap_angle(dy.atan2(dx)))
}

/// Sequence settings.
#[derive(Clone, Debug)]
pub struct SequenceConfig {
    /// The static camera (its mount defines the robot base = world frame).
    pub setup: CameraSetup,
    /// The trolley and its keypoints.
    pub model: TrolleyModel,
    /// Detector and orientation-network noise.
    pub noise: NoiseModel,
    /// Number of frames.
    pub frames: usize,
    /// Frame rate, frames per second.
    pub fps: f64,
    /// Trolley speed along the loop, m/s.
    pub speed: f64,
    /// Seed of the noise draws; each condition derives its own stream from it.
    pub seed: u64,
}

impl Default for SequenceConfig {
    fn default() -> Self {
        SequenceConfig {
            setup: CameraSetup::example(),
            model: TrolleyModel::default(),
            noise: NoiseModel::default(),
            frames: 300,
            fps: 10.0,
            speed: 0.4,
            seed: 2024,
        }
    }
}

fn obstacles_for(c: Condition) -> (Vec<Obstacle>, Option<Pose2>) {
    match c {
        Condition::NoOcclusion => (vec![], None),
        Condition::StaticObstacles => (
            vec![
                // A pillar, a luggage stack (hides wheels, not handles), a sign board.
                Obstacle {
                    pose: Pose2::new(3.0, 0.75, 0.0),
                    half_x: 0.2,
                    half_y: 0.2,
                    height: 2.0,
                },
                Obstacle {
                    pose: Pose2::new(3.4, -0.9, 0.3),
                    half_x: 0.35,
                    half_y: 0.25,
                    height: 0.7,
                },
                Obstacle {
                    pose: Pose2::new(5.0, -0.1, 0.0),
                    half_x: 0.1,
                    half_y: 0.45,
                    height: 1.6,
                },
            ],
            None,
        ),
        Condition::OccupiedTrolley => {
            let occ = Pose2::new(3.2, -0.45, 0.4);
            // Body plus luggage: opaque box slightly larger than the trolley.
            (vec![Obstacle { pose: occ, half_x: 0.42, half_y: 0.3, height: 1.25 }], Some(occ))
        }
    }
}

/// Visible keypoints (ids and exact pixels) of a trolley at `pose`.
pub(crate) fn visible_keypoints(
    cfg: &SequenceConfig,
    pose: &Pose2,
    obstacles: &[Obstacle],
    skip_self: Option<usize>,
) -> Vec<(usize, DVec2)> {
    let cam = cfg.setup.mount.position();
    let mut out = vec![];
    for (i, k) in cfg.model.keypoints.iter().enumerate() {
        let Some(p) = cfg.model.point_at(i, pose) else { continue };
        let Some(px) = cfg.setup.project_base(p) else { continue };
        if !cfg.setup.camera.contains(px) {
            continue;
        }
        let n = DVec2::new(k.x, k.y);
        let n = if n.length() > 1e-9 { n.normalize() } else { DVec2::ZERO };
        let [nx, ny] = Pose2::new(0.0, 0.0, pose.theta).transform_point([n.x, n.y]);
        let v = DVec2::new(cam.x - p.x, cam.y - p.y);
        let v = if v.length() > 1e-9 { v.normalize() } else { DVec2::ZERO };
        if nx * v.x + ny * v.y < cfg.noise.self_occlusion_cos {
            continue;
        }
        let blocked = obstacles.iter().enumerate().any(|(j, o)| Some(j) != skip_self && o.blocks(cam, p, 0.02));
        if !blocked {
            out.push((i, px));
        }
    }
    out
}

/// Applies detector noise: pixel noise, dropout, false keypoints, confidences.
pub(crate) fn detect(cfg: &SequenceConfig, vis: &[(usize, DVec2)], rng: &mut Rng) -> Vec<KeypointObs> {
    let nm = &cfg.noise;
    let mut out = vec![];
    for &(id, px) in vis {
        if rng.chance(nm.dropout) {
            continue;
        }
        if rng.chance(nm.false_rate) {
            let r = rng.range(nm.false_offset.0, nm.false_offset.1);
            let a = rng.range(0.0, 2.0 * PI);
            out.push(KeypointObs::new(
                id,
                px.x + r * a.cos(),
                px.y + r * a.sin(),
                rng.range(nm.false_conf.0, nm.false_conf.1),
            ));
        } else {
            out.push(KeypointObs::new(
                id,
                px.x + rng.gauss(0.0, nm.pixel_sigma),
                px.y + rng.gauss(0.0, nm.pixel_sigma),
                rng.range(nm.conf.0, nm.conf.1),
            ));
        }
    }
    out
}

/// Generates the sequence for one condition (deterministic for a given seed).
pub fn generate(condition: Condition, cfg: &SequenceConfig) -> Sequence {
    let seed = cfg.seed ^ (condition as u64 + 1).wrapping_mul(0x9E37_79B9_7F4A_7C15);
    let mut rng = Rng::new(seed);
    let (obstacles, occupied) = obstacles_for(condition);
    let nm = cfg.noise;
    let mut frames = Vec::with_capacity(cfg.frames);
    for f in 0..cfg.frames {
        let truth = loop_pose(f as f64 * cfg.speed / cfg.fps);
        let vis = visible_keypoints(cfg, &truth, &obstacles, None);
        let hpps_kps = detect(cfg, &vis, &mut rng);
        // Orientation output: true viewing-ray yaw plus network error, as a peaked distribution.
        let alpha = yaw_from_robot(&cfg.setup, truth.theta, YawFrame::ViewingRay, [truth.x, truth.y]);
        let sig = if vis.len() >= 4 { nm.orient_sigma_deg } else { nm.orient_sigma_occluded_deg };
        let mut a_deg = alpha.to_degrees() + rng.gauss(0.0, sig);
        if rng.chance(nm.orient_flip) {
            a_deg += 180.0;
        }
        let orientation = normalized(
            circular_gaussian_target(nm.bins, a_deg, nm.bin_sigma_deg).unwrap_or_else(|_| vec![1.0; nm.bins.max(2)]),
        );
        // Xiao: the same detector output, unless it locks onto the occupied trolley.
        let (mut xiao_kps, mut xiao_confused) = (hpps_kps.clone(), false);
        if let Some(occ) = occupied {
            let occ_vis = visible_keypoints(cfg, &occ, &obstacles, Some(0));
            if occ_vis.len() >= 4 && rng.chance(nm.xiao_confusion) {
                xiao_kps = detect(cfg, &occ_vis, &mut rng);
                xiao_confused = true;
            }
        }
        frames.push(Frame {
            truth,
            hpps_kps,
            xiao_kps,
            xiao_confused,
            orientation,
            visible: vis.len(),
        });
    }
    Sequence { condition, frames, obstacles, occupied }
}
