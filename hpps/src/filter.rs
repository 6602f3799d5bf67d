//! The Modified Moving Average Filter (MMAF) of the paper, and its world-frame
//! wrapper for progressive perception while the robot drives.
//!
//! MMAF with parameters 𝓕 = (Δ, Θz): keep the last Δ observations O_i = (x, y, θ);
//! for each, z-scores Z = |O_i − μ_Δ|/σ_Δ per component (θ on the circle: circular
//! mean and wrapped differences, so there is no jump at 0/360°); an observation is
//! an inlier when all its components have Z ≤ Θz; the output is the mean of the
//! inliers (circular mean for θ) or, if there are none, the latest observation.
//! Where the range of each view is known (the world-frame filter, the tracker), the mean
//! weights each inlier by range^−p ([`MmafParams::range_power`]), so the estimate sharpens
//! as the robot closes in instead of carrying the window's far views along; the position's
//! z-scores take the same weights, so the close views also decide what is an outlier. The
//! heading, whose error does not grow with range, keeps the plain statistics.
//! A component with σ_Δ ≈ 0 gives Z = 0. Note that with n samples no z-score can
//! exceed (n − 1)/√n, so outliers are only rejected once the window holds enough
//! samples (n ≥ 6 for Θz = 2). Before the z-scores, observations whose heading is more
//! than 90° from the window's majority (a front/rear flip) are set aside, so a 180° jump
//! does not pass through a short window.
//!
//! Views with a known range also pass a validation gate first ([`MmafParams::gate_min`]): one
//! whose centre is far from the estimate for its range is set aside, and a run of them restarts
//! the window (the estimate was what was wrong).
//!
//! Progressive perception assumes views get better as the robot closes in; with the bundled
//! networks that holds down to about 1.5 m and fails below (the trolley overflows the image).
//! So the world-frame filter and the tracker do not admit views closer than
//! [`MmafParams::min_range`] once a farther one has been, and the estimate rides on odometry
//! for the last metres.
use crate::pose::{angle_diff, circular_mean, Pose2};
use serde::{Deserialize, Serialize};
use std::collections::VecDeque;
use std::f64::consts::FRAC_PI_2;

/// A row-major 3×3 covariance of (x, y, θ): m², m·rad, rad².
pub type Cov3 = [[f64; 3]; 3];

/// `cov` (of a pose in a frame B) expressed in a frame A rotated by `angle` from B: J·C·Jᵀ with
/// J the rotation of (x, y) by `angle` (θ is unchanged up to a constant offset).
pub fn rotate_covariance(cov: &Cov3, angle: f64) -> Cov3 {
    let (s, c) = angle.sin_cos();
    let j = [[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]];
    let mut jc = [[0.0; 3]; 3];
    for r in 0..3 {
        for q in 0..3 {
            jc[r][q] = (0..3).map(|m| j[r][m] * cov[m][q]).sum();
        }
    }
    let mut out = [[0.0; 3]; 3];
    for r in 0..3 {
        for q in 0..3 {
            out[r][q] = (0..3).map(|m| jc[r][m] * j[q][m]).sum();
        }
    }
    out
}

/// Filter parameters: the paper's 𝓕 = (Δ, Θz), and the range inside which views are not
/// trusted.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct MmafParams {
    /// Δ: window size (number of observations), ≥ 1.
    pub window: usize,
    /// Θz: z-score threshold.
    pub z_threshold: f64,
    /// Views of a trolley closer than this (m, robot frame) are not admitted once a view
    /// from at least this far has been ([`RangeGate`]); the estimate then rides on
    /// odometry. Close up the trolley fills and overflows the image: in `hpps sim-approach`
    /// (development seeds 3000–3006, the bundled networks, keypoints labelled from the
    /// heatmap peaks) the per-view centre error has a median of 0.02 m from 1.5 to 4 m,
    /// 0.055 m from 1 to 1.5 m (where a third of the views do not locate the trolley) and
    /// 0.6 m under 1 m. Since the mean weights views by range ([`MmafParams::range_power`]),
    /// an admitted close view outweighs the better ones from farther. 0 admits every view.
    #[serde(default = "default_min_range")]
    pub min_range: f64,
    /// p: an inlier's weight in the mean is range^−p (range in m, floored at 1 m). A
    /// ground-plane depth's error grows as the range squared (one pixel is d²/(f·Δh) metres),
    /// its variance as range⁴: with p = 4 a view from 3 m counts 16 times one from 6 m. The
    /// geometry's own covariance is not used for this: it models pixel noise only and is
    /// overconfident when the network misplaces a keypoint. The same weights give the
    /// position's z-scores their mean and σ, so a window of far views sharing one bias does
    /// not outvote the close view that is right. The heading is not weighted: its error does
    /// not grow with range (`hpps sim-approach`'s view table: a median of 1.0–1.3° from
    /// 1.5 m to beyond 4 m). 0 is the paper's plain mean; observations pushed without a
    /// range (`Mmaf::push`) weigh 1.
    #[serde(default = "default_range_power")]
    pub range_power: f64,
    /// Validation gate for views with a known range ([`Mmaf::push_view`]): once the window
    /// holds [`GATE_AFTER`] views, a view whose centre is farther than
    /// max(`gate_min`, `gate_per_metre` × range) m from the estimate is set aside, not
    /// averaged in: a view's error grows with range, and a close, heavily weighted view
    /// 0.5 m off (the trolley cut by the image edge, a mislabelled wheel pair) would
    /// otherwise drag the estimate. Infinity turns the gate off.
    #[serde(default = "default_gate_min")]
    pub gate_min: f64,
    /// See [`MmafParams::gate_min`].
    #[serde(default = "default_gate_per_metre")]
    pub gate_per_metre: f64,
    /// This many views set aside in a row, each within its own gate of their mean, restart
    /// the window from them: the estimate, not the views, was wrong. A run that does not agree
    /// with itself (in `hpps sim-approach` seed 7001, three wrong views 0.4–1.1 m off after the
    /// occupied trolley hid the target) restarts nothing.
    #[serde(default = "default_gate_reset")]
    pub gate_reset: usize,
}

/// Views in the window before the validation gate ([`MmafParams::gate_min`]) applies.
pub const GATE_AFTER: usize = 3;

fn default_gate_min() -> f64 {
    MmafParams::DEFAULT.gate_min
}

fn default_gate_per_metre() -> f64 {
    MmafParams::DEFAULT.gate_per_metre
}

fn default_gate_reset() -> usize {
    MmafParams::DEFAULT.gate_reset
}

fn default_min_range() -> f64 {
    MmafParams::DEFAULT.min_range
}

fn default_range_power() -> f64 {
    MmafParams::DEFAULT.range_power
}

impl Default for MmafParams {
    fn default() -> Self {
        MmafParams::DEFAULT
    }
}

impl MmafParams {
    /// The defaults, usable in constants.
    pub const DEFAULT: MmafParams = MmafParams {
        window: 10,
        z_threshold: 1.5,
        min_range: 1.5,
        range_power: 4.0,
        gate_min: 0.25,
        gate_per_metre: 0.1,
        gate_reset: 3,
    };

    /// The validation gate's radius (m) for a view from `range` m.
    pub fn gate(&self, range: f64) -> f64 {
        self.gate_min.max(self.gate_per_metre * range)
    }

    /// The weight of a view from `range` m ([`MmafParams::range_power`]); 1 when that is not
    /// a finite positive number (a NaN range or power).
    pub fn weight(&self, range: f64) -> f64 {
        let w = range.max(1.0).powf(-self.range_power);
        if w.is_finite() && w > 0.0 {
            w
        } else {
            1.0
        }
    }
}

/// Which views of one trolley enter its filter ([`MmafParams::min_range`]): every view from at
/// least `min_range`, and closer ones only until such a far view has come (with nothing
/// better, close views are used). A view's range is the closer of where it puts the trolley
/// and where the estimate has it: a close view the network gets wrong can put the trolley
/// farther than it is (in `hpps sim-approach`, views from 1–1.5 m were 0.3–0.4 m off), and a
/// robot lingering there would otherwise feed the filter a run of them.
#[derive(Clone, Copy, Debug, Default)]
pub struct RangeGate {
    far_seen: bool,
}

impl RangeGate {
    /// Whether a view from `range` m (robot frame; the closer of the view's and the
    /// estimate's range) is admitted; a far one is remembered.
    pub fn admit(&mut self, params: &MmafParams, range: f64) -> bool {
        if range >= params.min_range {
            self.far_seen = true;
            return true;
        }
        !self.far_seen
    }
}

/// A view the validation gate set aside, with what it needs to enter the window later.
#[derive(Clone, Copy, Debug)]
struct SetAside {
    obs: Pose2,
    cov: Option<Cov3>,
    weight: f64,
    /// Its gate radius (m), for the agreement test.
    radius: f64,
}

/// Whether every view of `run` is within its own gate radius of the run's mean centre and
/// on the same side of the circle (within 90°) as every other in heading. A front/rear flip
/// is not the same reading: in `hpps sim-approach` seed 7001 (static obstacles), a person
/// standing at the trolley hid its far half, and three views 0.6–0.7 m too far, the first of
/// them flipped, restarted a right window; the robot, too close for new views to be admitted,
/// drove into the trolley.
fn agree(run: &[SetAside]) -> bool {
    let n = run.len() as f64;
    let mx = run.iter().map(|v| v.obs.x).sum::<f64>() / n;
    let my = run.iter().map(|v| v.obs.y).sum::<f64>() / n;
    let same_side = |a: &SetAside, b: &SetAside| angle_diff(a.obs.theta, b.obs.theta).abs() <= FRAC_PI_2;
    run.iter().all(|v| (v.obs.x - mx).hypot(v.obs.y - my) <= v.radius && run.iter().all(|u| same_side(u, v)))
}

/// The MMAF over poses in one fixed frame.
#[derive(Clone, Debug)]
pub struct Mmaf {
    params: MmafParams,
    window: VecDeque<Pose2>,
    times: VecDeque<f64>,
    covs: VecDeque<Option<Cov3>>,
    weights: VecDeque<f64>,
    max_age: Option<f64>,
    last_inliers: usize,
    inlier_mask: Vec<bool>,
    /// The last views set aside by the gate since the last admitted one (at most `gate_reset`).
    set_aside: Vec<SetAside>,
    gated: usize,
}

impl Mmaf {
    /// A filter with an empty window (a window of 0 counts as 1).
    pub fn new(params: MmafParams) -> Self {
        let params = MmafParams { window: params.window.max(1), ..params };
        Mmaf {
            params,
            window: VecDeque::with_capacity(params.window),
            times: VecDeque::with_capacity(params.window),
            covs: VecDeque::with_capacity(params.window),
            weights: VecDeque::with_capacity(params.window),
            max_age: None,
            last_inliers: 0,
            inlier_mask: vec![],
            set_aside: vec![],
            gated: 0,
        }
    }

    /// Also drops observations older than `seconds` when [`Mmaf::push_at`] is
    /// used, so a moving target seen again after a gap is not averaged with stale
    /// poses. (The paper's window counts observations only.)
    pub fn with_max_age(mut self, seconds: f64) -> Self {
        self.max_age = Some(seconds);
        self
    }

    /// Adds an observation made at time `t` (seconds, non-decreasing) and returns
    /// the filtered pose; with a max age set, older observations leave the window.
    pub fn push_at(&mut self, t: f64, obs: Pose2) -> Pose2 {
        if let Some(age) = self.max_age {
            while self.times.front().is_some_and(|&t0| t - t0 > age) {
                self.times.pop_front();
                self.window.pop_front();
                self.covs.pop_front();
                self.weights.pop_front();
            }
        }
        self.push_inner(t, obs, None, 1.0)
    }

    /// Adds a view from `range` m (robot frame), weighted in the mean by
    /// [`MmafParams::weight`], with its covariance (same frame as `obs`) when there is one,
    /// so that [`Mmaf::covariance`] can propagate it.
    /// A view outside the validation gate ([`MmafParams::gate_min`]) is set aside and the
    /// estimate returned unchanged, until [`MmafParams::gate_reset`] in a row restart the
    /// window from them.
    pub fn push_view(&mut self, obs: Pose2, range: f64, cov: Option<Cov3>) -> Pose2 {
        let w = self.params.weight(range);
        if self.window.len() >= GATE_AFTER {
            if let Some(est) = self.estimate() {
                let radius = self.params.gate(range);
                if (obs.x - est.x).hypot(obs.y - est.y) > radius {
                    self.gated += 1;
                    self.set_aside.push(SetAside { obs, cov, weight: w, radius });
                    let n = self.params.gate_reset.max(1);
                    if self.set_aside.len() > n {
                        self.set_aside.remove(0);
                    }
                    // Only a run that agrees with itself says the estimate was wrong; views
                    // scattered around it are each wrong in their own way.
                    if self.set_aside.len() < n || !agree(&self.set_aside) {
                        return est;
                    }
                    self.window.clear();
                    self.times.clear();
                    self.covs.clear();
                    self.weights.clear();
                    let mut out = est;
                    for v in std::mem::take(&mut self.set_aside) {
                        out = self.push_inner(f64::NAN, v.obs, v.cov, v.weight);
                    }
                    return out;
                }
            }
        }
        self.set_aside.clear();
        self.push_inner(f64::NAN, obs, cov, w)
    }

    /// Views the validation gate set aside so far (restarts included).
    pub fn gated(&self) -> usize {
        self.gated
    }

    /// The parameters in use (window at least 1).
    pub fn params(&self) -> MmafParams {
        self.params
    }

    /// Adds an observation and returns the filtered pose.
    pub fn push(&mut self, obs: Pose2) -> Pose2 {
        self.push_inner(f64::NAN, obs, None, 1.0)
    }

    fn push_inner(&mut self, t: f64, obs: Pose2, cov: Option<Cov3>, weight: f64) -> Pose2 {
        if self.window.len() == self.params.window {
            self.window.pop_front();
            self.times.pop_front();
            self.covs.pop_front();
            self.weights.pop_front();
        }
        self.window.push_back(obs.wrapped());
        self.times.push_back(t);
        self.covs.push_back(cov);
        self.weights.push_back(weight);
        self.estimate().unwrap_or(obs)
    }

    /// Covariance of the last estimate: the mean of k inliers with normalised weights ωᵢ has
    /// Σ ωᵢ² Cᵢ (Σ Cᵢ / k² for equal weights) when every inlier came with its covariance (the
    /// fallback to the latest observation has that one's); otherwise the inliers' sample
    /// covariance times Σ ωᵢ² (over k for equal weights; needs k ≥ 2). `None` when neither applies.
    pub fn covariance(&self) -> Option<Cov3> {
        if self.window.is_empty() || self.inlier_mask.len() != self.window.len() {
            return None;
        }
        let mut idx: Vec<usize> = (0..self.window.len()).filter(|&i| self.inlier_mask[i]).collect();
        if idx.is_empty() {
            idx = vec![self.window.len() - 1];
        }
        let k = idx.len() as f64;
        let wsum: f64 = idx.iter().map(|&i| self.weights[i]).sum();
        let omega: Vec<f64> = idx.iter().map(|&i| self.weights[i] / wsum).collect();
        let covs: Option<Vec<Cov3>> = idx.iter().map(|&i| self.covs[i]).collect();
        let omega2: f64 = omega.iter().map(|w| w * w).sum();
        if let Some(covs) = covs {
            let mut c = [[0.0; 3]; 3];
            for (ci, w) in covs.iter().zip(&omega) {
                for (r, row) in c.iter_mut().enumerate() {
                    for (q, v) in row.iter_mut().enumerate() {
                        *v += w * w * ci[r][q];
                    }
                }
            }
            return Some(c);
        }
        if idx.len() < 2 {
            return None;
        }
        let pts: Vec<Pose2> = idx.iter().map(|&i| self.window[i]).collect();
        let mt = circular_mean(pts.iter().map(|o| (o.theta, 1.0)))?;
        let mean = [pts.iter().map(|o| o.x).sum::<f64>() / k, pts.iter().map(|o| o.y).sum::<f64>() / k];
        let d: Vec<[f64; 3]> = pts.iter().map(|o| [o.x - mean[0], o.y - mean[1], angle_diff(o.theta, mt)]).collect();
        let mut c = [[0.0; 3]; 3];
        for (r, row) in c.iter_mut().enumerate() {
            for (q, v) in row.iter_mut().enumerate() {
                *v = d.iter().map(|e| e[r] * e[q]).sum::<f64>() / (k - 1.0) * omega2;
            }
        }
        Some(c)
    }

    /// Number of inliers in the last estimate.
    pub fn last_inliers(&self) -> usize {
        self.last_inliers
    }

    /// Number of observations in the window.
    pub fn len(&self) -> usize {
        self.window.len()
    }

    /// Whether no observation has been pushed since the start or the last [`Mmaf::clear`].
    pub fn is_empty(&self) -> bool {
        self.window.is_empty()
    }

    /// The latest observation.
    pub fn latest(&self) -> Option<Pose2> {
        self.window.back().copied()
    }

    /// Empties the window; the parameters and max age are kept.
    pub fn clear(&mut self) {
        self.window.clear();
        self.times.clear();
        self.covs.clear();
        self.weights.clear();
        self.inlier_mask.clear();
    }

    /// The observations whose heading agrees (within 90°) with the window's majority. A
    /// trolley's front/rear flip is a 180° jump, not noise, and with a few samples the
    /// z-scores cannot reject it, so observations on the other side of the circle from the
    /// majority are left out until they are the majority themselves; on a tie the older
    /// heading stands.
    fn heading_consensus(&self) -> Vec<usize> {
        let w: Vec<Pose2> = self.window.iter().copied().collect();
        let agree = |a: &Pose2, b: &Pose2| angle_diff(a.theta, b.theta).abs() <= FRAC_PI_2;
        // The anchor with the most agreeing observations; the oldest wins a tie.
        let mut best = (0usize, 0usize);
        for (i, a) in w.iter().enumerate() {
            let c = w.iter().filter(|b| agree(a, b)).count();
            if c > best.1 {
                best = (i, c);
            }
        }
        let anchor = w[best.0];
        (0..w.len()).filter(|&i| agree(&w[i], &anchor)).collect()
    }

    /// The filtered pose for the current window (`None` when empty).
    pub fn estimate(&mut self) -> Option<Pose2> {
        let latest = *self.window.back()?;
        let idx = self.heading_consensus();
        let win: Vec<Pose2> = idx.iter().map(|&i| self.window[i]).collect();
        // The z-scores use the mean's own weights: with unweighted statistics a window of
        // far views sharing one bias outvotes the close view that is right, and the mean
        // never sees it. Equal weights give the paper's plain z-scores.
        let wsum: f64 = idx.iter().map(|&i| self.weights[i]).sum();
        let om: Vec<f64> = idx.iter().map(|&i| self.weights[i] / wsum).collect();
        let wmean = |f: &dyn Fn(&Pose2) -> f64| win.iter().zip(&om).map(|(o, w)| w * f(o)).sum::<f64>();
        let mx = wmean(&|o| o.x);
        let my = wmean(&|o| o.y);
        let sx = wmean(&|o| (o.x - mx).powi(2)).sqrt();
        let sy = wmean(&|o| (o.y - my).powi(2)).sqrt();
        // The heading's error does not grow with range: its statistics and mean are plain.
        let n = win.len() as f64;
        let mt = circular_mean(win.iter().map(|o| (o.theta, 1.0))).unwrap_or(latest.theta);
        let st = (win.iter().map(|o| angle_diff(o.theta, mt).powi(2)).sum::<f64>() / n).sqrt();
        let z = |d: f64, s: f64| if s > 1e-12 { d.abs() / s } else { 0.0 };
        let th = self.params.z_threshold;
        let pass: Vec<bool> = win
            .iter()
            .map(|o| z(o.x - mx, sx) <= th && z(o.y - my, sy) <= th && z(angle_diff(o.theta, mt), st) <= th)
            .collect();
        self.inlier_mask = vec![false; self.window.len()];
        for (&i, &ok) in idx.iter().zip(&pass) {
            self.inlier_mask[i] = ok;
        }
        let inliers: Vec<(&Pose2, f64)> =
            idx.iter().zip(&win).zip(&pass).filter(|(_, &m)| m).map(|((&i, o), _)| (o, self.weights[i])).collect();
        self.last_inliers = inliers.len();
        if inliers.is_empty() {
            // The fallback: the latest observation that agrees with the majority heading.
            if let Some(&i) = idx.last() {
                self.inlier_mask[i] = true;
            }
            return Some(*win.last().unwrap_or(&latest));
        }
        let wsum: f64 = inliers.iter().map(|(_, w)| w).sum();
        let x = inliers.iter().map(|(o, w)| w * o.x).sum::<f64>() / wsum;
        let y = inliers.iter().map(|(o, w)| w * o.y).sum::<f64>() / wsum;
        let theta = circular_mean(inliers.iter().map(|(o, _)| (o.theta, 1.0))).unwrap_or(latest.theta);
        Some(Pose2::new(x, y, theta))
    }
}

/// MMAF in a fixed world (odometry) frame. Each observation, made in the robot
/// base frame, is moved to the world frame with the robot's odometry pose at that
/// moment: world←trolley = world←robot ∘ robot←trolley. The filtered world pose is
/// then re-expressed in the current robot frame, so refinement keeps working while
/// the robot drives toward the trolley.
#[derive(Clone, Debug)]
pub struct WorldFilter {
    mmaf: Mmaf,
    gate: RangeGate,
    held_close: usize,
}

impl WorldFilter {
    /// A world-frame filter with an empty window.
    pub fn new(params: MmafParams) -> Self {
        WorldFilter {
            mmaf: Mmaf::new(params),
            gate: RangeGate::default(),
            held_close: 0,
        }
    }

    /// Adds an observation `obs_robot` (robot base frame) taken at odometry pose
    /// `robot_world`; returns the filtered trolley pose in the world frame. A close view is
    /// not admitted once a far one has been ([`RangeGate`]); the estimate is then
    /// returned unchanged.
    pub fn push(&mut self, obs_robot: Pose2, robot_world: Pose2) -> Pose2 {
        let world = robot_world.compose(&obs_robot);
        let range = obs_robot.x.hypot(obs_robot.y);
        let est = self.mmaf.estimate();
        let est_range = est.map_or(f64::INFINITY, |e| robot_world.distance(&e));
        if !self.gate.admit(&self.mmaf.params(), range.min(est_range)) {
            // Not admitted means a far view was, so there is an estimate to return.
            if let Some(held) = est {
                self.held_close += 1;
                return held;
            }
        }
        self.mmaf.push_view(world, range, None)
    }

    /// How many close views were not admitted.
    pub fn held_close(&self) -> usize {
        self.held_close
    }

    /// The filtered pose in the world frame.
    pub fn world(&mut self) -> Option<Pose2> {
        self.mmaf.estimate()
    }

    /// The filtered pose in the frame of a robot now at `robot_world`.
    pub fn in_robot_frame(&mut self, robot_world: Pose2) -> Option<Pose2> {
        self.mmaf.estimate().map(|w| robot_world.between(&w))
    }

    /// The underlying filter, over world-frame poses.
    pub fn mmaf(&self) -> &Mmaf {
        &self.mmaf
    }
}
