//! Resolving the keypoint labels with geometry. The trolley is nearly symmetric, and a small
//! keypoint net may not tell its joints apart: it can swap the left and right joint of a pair,
//! or (the bundled net does) give all four wheel maps the same peaks, one at every visible
//! wheel, and both handle maps the same two peaks. The orientation net can point front for
//! rear. Each observed point, cut with the plane at its label's height, gives its own centre
//! estimate, and a wrong labelling makes them disagree.
//!
//! [`resolve_peaks`] takes the net's heatmap peaks, each with the response of every joint's
//! map there ([`Peak`]), and chooses the labelling (each peak one label or none, no label
//! twice) × (yaw or yaw + π) of least cost: the confidence-weighted squared distances of the
//! per-point centres from their mean in units of [`CENTRE_SIGMA`], plus for each peak left
//! out its confidence × [`DROP_COST`], for each label a peak's own map ranks below its best
//! [`LABEL_COST`] × ln(best / own) (a joint responds as its mirror twin does: the geometry, not
//! the net, tells left from right), for each joint the labelling puts inside the view (the
//! picture) in front of the camera but no peak was given [`MISSING_COST`], and for the flip
//! (π/σ)² (a sharp orientation peak is not overturned). The missing-joint cost is what tells
//! the front wheels from the rear ones close up, where only one pair is in view: read as the
//! near pair, the far pair would be in the picture too; read as the far pair, the near one
//! is below the image's edge, as it is. The view is the whole picture, not the crop: the crop
//! is cut from the detector's visible box, so of a trolley half hidden the crop shows little
//! more than the visible half, and reading that half as the hidden side puts the trolley
//! beside where it stands with the rest of it outside the crop, where nothing would count
//! it missing; the detector saw the whole picture and boxed no more of the trolley.
//! The detector's box is also a bound of its own ([`View::detected`]): the trolley's body,
//! placed where a reading puts it, must cover the box, since the box is of the trolley's
//! visible part. Close up, with the near wheels at the image's bottom edge and no peak there,
//! reading the far wheels as the near pair shifts the trolley by its wheelbase (0.65 m) away
//! from the camera, and its body then ends well above the box's bottom edge
//! ([`BOX_SLACK`], [`BOX_SIGMA`]).
//! [`resolve`] does the same for one labelled keypoint per joint (a mirror swap
//! free, other labels not allowed).
use crate::camera::CameraSetup;
use crate::geometry::{
    keypoint_point_base, screen_keypoints, yaw_to_robot, GeometryParams, KeypointObs, Rejection, YawInput,
};
use crate::pose::{wrap_angle, Pose2};
use crate::trolley::TrolleyModel;
use glam::{DVec2, DVec3};
use std::f64::consts::PI;

/// Spread (m) of the per-keypoint centres that costs as much as a 1σ orientation disagreement.
pub const CENTRE_SIGMA: f64 = 0.08;
/// A point whose centre is farther than this (m) from the others' costs more kept than left out.
pub const OUTLIER_DIST: f64 = 0.3;
/// What leaving out a peak of confidence 1 costs: that of a centre [`OUTLIER_DIST`] off.
pub const DROP_COST: f64 = (OUTLIER_DIST / CENTRE_SIGMA) * (OUTLIER_DIST / CENTRE_SIGMA);
/// Cost per unit of ln(best response / this label's response) of giving a peak a label its
/// own maps rank lower: a label at half the best response costs as much as a centre 0.13 m off.
pub const LABEL_COST: f64 = 4.0;
/// Labels whose map responds with less than this share of the peak's best are not considered.
pub const LABEL_RATIO: f64 = 0.5;
/// Peaks considered per crop, strongest first (the search is exhaustive over labellings).
pub const MAX_PEAKS: usize = 8;
/// What a joint costs that the labelling puts in view but no peak was given to: less than
/// leaving out a peak, since people and the trolley's own body hide joints.
pub const MISSING_COST: f64 = 0.25 * DROP_COST;
/// What a joint in view behind the trolley's own deck ([`TrolleyModel::behind_deck`]) costs
/// missing, as a share of [`MISSING_COST`]: such a joint is seen a third as often as one in the
/// open (27 % of the rendered wheels behind the deck are visible, 83 % of the others).
pub const DECK_SEEN: f64 = 0.33;
/// Share of the detected box's longer side by which the box may reach beyond the body's
/// projection at no cost: the rendered trolley overflows its body box by up to 4 % of it at
/// the true pose (held-out sets), and the detector's boxes are a few pixels off.
pub const BOX_SLACK: f64 = 0.05;
/// Beyond [`BOX_SLACK`], each further share of the box's longer side this large costs as
/// much as the per-keypoint centres one [`CENTRE_SIGMA`] apart.
pub const BOX_SIGMA: f64 = 0.05;

/// Where the trolley was seen, what [`resolve_peaks`] checks a reading against.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct View {
    /// (u0, v0, u1, v1), pixels: where a joint could have been seen (the picture); all
    /// zero for nowhere, when no joint is known to be missing.
    pub picture: [f64; 4],
    /// The detector's box (x0, y0, x1, y1, pixels) of the trolley's visible part, and its
    /// confidence, which scales what the box costs a reading: a box the detector is unsure of
    /// is more often two trolleys boxed as one, or a trolley with what stands beside it.
    pub detected: Option<([f64; 4], f64)>,
}

impl View {
    /// The whole picture, no box.
    pub fn picture(picture: [f64; 4]) -> View {
        View { picture, detected: None }
    }
}

/// One heatmap peak: a place in the image (pixels) where the keypoint net sees a joint, and
/// the response of every joint's map there (`scores[j]`, heatmap values).
#[derive(Clone, Debug, PartialEq)]
pub struct Peak {
    /// Column, pixels.
    pub u: f64,
    /// Row, pixels.
    pub v: f64,
    /// Response of each joint's map at the peak, indexed by model keypoint id.
    pub scores: Vec<f64>,
    /// How close (pixels) two joints can come in the image and still show as this one peak
    /// (the heatmap's maxima that near are merged); 0 for one labelled keypoint per joint.
    pub reach: f64,
}

impl Peak {
    /// The joint whose map responds most here and its response.
    pub fn best(&self) -> (usize, f64) {
        self.scores
            .iter()
            .copied()
            .enumerate()
            .fold((0, f64::NEG_INFINITY), |b, (j, s)| if s > b.1 { (j, s) } else { b })
    }
}

/// What the relabeling chose.
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Relabeling {
    /// (the net's label, the label given) of every kept point whose label changed.
    pub moved: Vec<(usize, usize)>,
    /// Whether the yaw was turned by π.
    pub flipped: bool,
    /// The net's labels of the points left out as outliers.
    pub dropped: Vec<usize>,
    /// Weighted RMS distance of the per-keypoint centres from their mean, chosen labelling (m).
    pub spread: f64,
    /// Joints the chosen pose puts on a kept peak given to another joint, closer to it than
    /// the peak's reach (seen end on, the two handles are one peak): reported where the pose
    /// puts them beside that peak, and not used again for the position.
    #[serde(default)]
    pub shared: Vec<KeypointObs>,
    /// Joints with no peak of their own where the located pose puts them in view and their
    /// own map responds near there (at least `min_conf`; a heatmap whose joint's maximum was
    /// taken by a brighter twin shows it only as a shoulder): reported at that response, and
    /// not used for the position. Filled by the caller that holds the heatmaps.
    #[serde(default)]
    pub guided: Vec<KeypointObs>,
    /// Whether the detector's box decided the choice: without its bound ([`View::detected`])
    /// another labelling or yaw would have won.
    #[serde(default)]
    pub box_decided: bool,
}

impl Relabeling {
    /// Whether the answer differs from the network's own labels and yaw.
    pub fn changed(&self) -> bool {
        !self.moved.is_empty() || self.flipped || !self.dropped.is_empty()
    }

    /// Whether joint `id` was reported where the pose puts it ([`Relabeling::shared`],
    /// [`Relabeling::guided`]) rather than observed on a peak of its own.
    pub fn placed_by_pose(&self, id: usize) -> bool {
        self.shared.iter().chain(&self.guided).any(|k| k.id == id)
    }
}

/// The mirror pairs of a model: keypoints at (x, −y, ζ) of each other, y ≠ 0.
pub fn mirror_pairs(model: &TrolleyModel) -> Vec<(usize, usize)> {
    let k = &model.keypoints;
    let mut out = vec![];
    for i in 0..k.len() {
        for j in i + 1..k.len() {
            if k[i].y.abs() > 1e-6
                && (k[i].x - k[j].x).abs() < 1e-6
                && (k[i].y + k[j].y).abs() < 1e-6
                && (k[i].zeta - k[j].zeta).abs() < 1e-6
            {
                out.push((i, j));
            }
        }
    }
    out
}

/// Labelled keypoints (one per joint) as peaks, each responding to its own label only;
/// [`resolve_peaks`] lets its mirror twin have it too, so a mirror swap is free but other
/// labels are not allowed.
pub fn peaks_from_labels(model: &TrolleyModel, kps: &[KeypointObs]) -> Vec<Peak> {
    kps.iter()
        .map(|k| {
            let mut scores = vec![0.0; model.len().max(k.id + 1)];
            scores[k.id] = k.conf;
            Peak { u: k.u, v: k.v, scores, reach: 0.0 }
        })
        .collect()
}

/// The peak with each joint of a mirror pair responding as its twin does where the twin's
/// map responds more, a hair less than the twin (so a tie goes to the net's own label): a
/// mirror swap costs nothing. The net's left and right carry no weight, the geometry decides
/// them; a net trained with a swap-invariant loss has no left or right of its own at all.
fn with_mirror_scores(q: &Peak, pairs: &[(usize, usize)]) -> Peak {
    let mut scores = q.scores.clone();
    for &(a, b) in pairs {
        if let (Some(&sa), Some(&sb)) = (q.scores.get(a), q.scores.get(b)) {
            let twin = |own: f64, other: f64| own.max(other * (1.0 - 1e-6));
            scores[a] = twin(sa, sb);
            scores[b] = twin(sb, sa);
        }
    }
    Peak { scores, ..q.clone() }
}

/// [`resolve_peaks`] for labelled keypoints, one per joint ([`peaks_from_labels`]). A joint
/// the caller did not give is not evidence that it was out of sight (keypoints are dropped for
/// low confidence, or given as a subset), so no missing-joint cost applies; a keypoint with
/// the same label as a better one is passed on as it is, for `locate` to report.
pub fn resolve(
    setup: &CameraSetup,
    model: &TrolleyModel,
    kps: &[KeypointObs],
    yaw: &YawInput,
    p: &GeometryParams,
) -> (Vec<KeypointObs>, YawInput, Relabeling) {
    if !yaw.yaw.is_finite() {
        return (kps.to_vec(), *yaw, Relabeling::default());
    }
    let is_dup: Vec<bool> =
        screen_keypoints(setup, model, kps, p).iter().map(|o| o.result == Err(Rejection::Duplicate)).collect();
    let pick =
        |dup: bool| -> Vec<KeypointObs> { kps.iter().zip(&is_dup).filter(|d| *d.1 == dup).map(|d| *d.0).collect() };
    let (mut out, yaw, r) =
        resolve_peaks(setup, model, &peaks_from_labels(model, &pick(false)), View::default(), yaw, p);
    out.extend(pick(true));
    (out, yaw, r)
}

/// One way a peak can be read: as label `label`, at ground point `point` (robot base frame).
#[derive(Clone, Copy)]
struct Reading {
    label: usize,
    point: DVec3,
    weight: f64,
    cost: f64,
}

struct Search<'a> {
    setup: &'a CameraSetup,
    model: &'a TrolleyModel,
    view: View,
    readings: Vec<Vec<Reading>>,
    drop: Vec<f64>,
    thetas: [f64; 2],
    flip_cost: f64,
    used: Vec<bool>,
    chosen: Vec<Option<usize>>,
    best: Option<(f64, Vec<Option<usize>>, usize)>,
    /// The best leaving the box's cost out, to say whether the box decided ([`Relabeling::box_decided`]).
    best_unboxed: Option<(f64, Vec<Option<usize>>, usize)>,
}

impl Search<'_> {
    /// Weighted squared spread (in CENTRE_SIGMA units) of the chosen readings' centres for yaw θ,
    /// the weighted RMS spread in metres, and the mean centre.
    fn spread(&self, theta: f64) -> (f64, f64, [f64; 2]) {
        let (s, c) = theta.sin_cos();
        let mut pts = vec![];
        for (i, ch) in self.chosen.iter().enumerate() {
            if let Some(r) = ch.map(|k| self.readings[i][k]) {
                let m = &self.model.keypoints[r.label];
                pts.push((r.weight, r.point.x - (c * m.x - s * m.y), r.point.y - (s * m.x + c * m.y)));
            }
        }
        let w: f64 = pts.iter().map(|p| p.0).sum();
        let mx = pts.iter().map(|p| p.0 * p.1).sum::<f64>() / w;
        let my = pts.iter().map(|p| p.0 * p.2).sum::<f64>() / w;
        let ss: f64 = pts.iter().map(|p| p.0 * ((p.1 - mx).powi(2) + (p.2 - my).powi(2))).sum();
        (ss / (CENTRE_SIGMA * CENTRE_SIGMA), (ss / w).sqrt(), [mx, my])
    }

    /// [`MISSING_COST`] for every label not chosen whose joint, for the trolley at `centre`
    /// with yaw θ, projects into the view region in front of the camera; [`DECK_SEEN`] of it
    /// for one behind the trolley's deck.
    fn missing(&self, centre: [f64; 2], theta: f64) -> f64 {
        let pose = Pose2::new(centre[0], centre[1], theta);
        let [u0, v0, u1, v1] = self.view.picture;
        let camera = self.setup.mount.position();
        (0..self.model.len())
            .filter(|&l| !self.used[l])
            .filter_map(|l| {
                let x = self.model.point_at(l, &pose)?;
                let q = self.setup.project_base(x)?;
                (q.x >= u0 && q.x < u1 && q.y >= v0 && q.y < v1).then(|| {
                    if self.model.behind_deck(&pose, camera, x) {
                        DECK_SEEN
                    } else {
                        1.0
                    }
                })
            })
            .sum::<f64>()
            * MISSING_COST
    }

    fn run(&mut self, i: usize, cost: f64) {
        // The spread only adds, and the box's cost too: what cannot beat the best with the box
        // cannot beat the best without it either, which is never higher.
        if self.best.as_ref().is_some_and(|b| cost >= b.0) {
            return;
        }
        if i == self.readings.len() {
            if self.chosen.iter().all(Option::is_none) {
                return;
            }
            for f in 0..2 {
                let (spread, _, centre) = self.spread(self.thetas[f]);
                let flip = if f == 1 { self.flip_cost } else { 0.0 };
                let theta = self.thetas[f];
                let unboxed = cost + spread + flip + self.missing(centre, theta);
                let pose = Pose2::new(centre[0], centre[1], theta);
                let total = unboxed + box_cost(self.setup, self.model, &self.view, &pose);
                if self.best.as_ref().is_none_or(|b| total < b.0) {
                    self.best = Some((total, self.chosen.clone(), f));
                }
                if self.best_unboxed.as_ref().is_none_or(|b| unboxed < b.0) {
                    self.best_unboxed = Some((unboxed, self.chosen.clone(), f));
                }
            }
            return;
        }
        for k in 0..self.readings[i].len() {
            let r = self.readings[i][k];
            if !self.used[r.label] {
                self.used[r.label] = true;
                self.chosen[i] = Some(k);
                self.run(i + 1, cost + r.cost);
                self.chosen[i] = None;
                self.used[r.label] = false;
            }
        }
        self.run(i + 1, cost + self.drop[i]);
    }
}

/// What the detected box of `view` costs the trolley at `pose`: the overflow of the box's four
/// sides beyond the body's projection as a share of its longer side, less [`BOX_SLACK`], in
/// units of [`BOX_SIGMA`], squared, times the square of the box's confidence. Zero without a box
/// or when a corner of the body is behind the camera.
fn box_cost(setup: &CameraSetup, model: &TrolleyModel, view: &View, pose: &Pose2) -> f64 {
    let Some(([x0, y0, x1, y1], confidence)) = view.detected else { return 0.0 };
    let Some([u0, v0, u1, v1]) = body_box(setup, model, pose, view.picture) else { return 0.0 };
    let over = (u0 - x0).max(0.0) + (v0 - y0).max(0.0) + (x1 - u1).max(0.0) + (y1 - v1).max(0.0);
    let share = over / (x1 - x0).max(y1 - y0).max(1.0);
    confidence.clamp(0.0, 1.0).powi(2) * ((share - BOX_SLACK).max(0.0) / BOX_SIGMA).powi(2)
}

/// The box (u0, v0, u1, v1, pixels) of the trolley body's eight corners at `pose`, clipped to
/// `picture` when that is not empty; `None` when a corner is behind the camera.
fn body_box(setup: &CameraSetup, model: &TrolleyModel, pose: &Pose2, picture: [f64; 4]) -> Option<[f64; 4]> {
    let b = model.body;
    let (mut lo, mut hi) = (DVec2::splat(f64::INFINITY), DVec2::splat(f64::NEG_INFINITY));
    for corner in 0..8 {
        let sign = |bit: usize| if corner >> bit & 1 == 1 { 0.5 } else { -0.5 };
        let [x, y] = pose.transform_point([sign(0) * b.length, sign(1) * b.width]);
        let q = setup.project_base(DVec3::new(x, y, (sign(2) + 0.5) * b.height))?;
        (lo, hi) = (lo.min(q), hi.max(q));
    }
    let [u0, v0, u1, v1] = picture;
    if u1 > u0 && v1 > v0 {
        (lo, hi) = (lo.max(DVec2::new(u0, v0)), hi.min(DVec2::new(u1, v1)));
    }
    Some([lo.x, lo.y, hi.x, hi.y])
}

/// The joints left without a peak that the pose puts within a kept peak's reach of the joint
/// given that peak, where the peak's own map for them responds as for a label it could have
/// had: one peak for two joints that coincide in the image. Each is placed at the peak plus
/// the offset the pose predicts between the two.
fn shared_joints(search: &Search, peaks: &[&Peak], pose: Pose2, min_conf: f64) -> Vec<KeypointObs> {
    let project = |l: usize| search.model.point_at(l, &pose).and_then(|x| search.setup.project_base(x));
    // (peak, label given to it) of the chosen labelling.
    let given: Vec<(&Peak, usize)> = search
        .chosen
        .iter()
        .enumerate()
        .filter_map(|(i, ch)| Some((peaks[i], search.readings[i][(*ch)?].label)))
        .collect();
    (0..search.model.len())
        .filter(|l| given.iter().all(|g| g.1 != *l))
        .filter_map(|l| {
            let pl = project(l)?;
            given.iter().find_map(|&(q, k)| {
                let (own, score) = (project(k)?, *q.scores.get(l)?);
                let near = (pl - own).length() <= q.reach;
                (near && score >= min_conf && score >= LABEL_RATIO * q.best().1).then(|| {
                    let at = DVec2::new(q.u, q.v) + (pl - own);
                    KeypointObs::new(l, at.x, at.y, score)
                })
            })
        })
        .collect()
}

/// Chooses the labelling and yaw for the heatmap peaks of one crop (see the module doc),
/// seen in `view` (the picture and the detector's box). Returns the kept points as labelled keypoints (by label), the yaw input to use and what
/// was done. A peak none of whose labels passes the geometry's guards is passed on with its
/// best label (when free), so `locate` still reports why.
pub fn resolve_peaks(
    setup: &CameraSetup,
    model: &TrolleyModel,
    peaks: &[Peak],
    view: View,
    yaw: &YawInput,
    p: &GeometryParams,
) -> (Vec<KeypointObs>, YawInput, Relabeling) {
    let pairs = mirror_pairs(model);
    let peaks: Vec<Peak> = peaks.iter().map(|q| with_mirror_scores(q, &pairs)).collect();
    let mut order: Vec<&Peak> = peaks.iter().filter(|q| q.best().1.is_finite()).collect();
    order.sort_by(|a, b| b.best().1.total_cmp(&a.best().1));
    order.truncate(MAX_PEAKS);
    let mut readings = vec![];
    let mut drop = vec![];
    let mut kept_peaks = vec![];
    let mut unusable = vec![];
    for q in order {
        let (_, top) = q.best();
        let px = DVec2::new(q.u, q.v);
        let rs: Vec<Reading> = (0..model.len().min(q.scores.len()))
            .filter(|&l| {
                q.scores[l] >= p.min_conf && q.scores[l] >= LABEL_RATIO * top && q.u.is_finite() && q.v.is_finite()
            })
            .filter_map(|l| {
                let point = keypoint_point_base(setup, px, model.keypoints[l].zeta, p).ok()?;
                let weight = q.scores[l].max(1e-3);
                Some(Reading {
                    label: l,
                    point,
                    weight,
                    cost: LABEL_COST * weight * (top / q.scores[l]).ln(),
                })
            })
            .collect();
        if rs.is_empty() {
            unusable.push(q);
        } else {
            drop.push(DROP_COST * top.max(1e-3));
            readings.push(rs);
            kept_peaks.push(q);
        }
    }
    let passthrough = |q: &Peak| {
        let (id, conf) = q.best();
        KeypointObs::new(id, q.u, q.v, conf)
    };
    if readings.is_empty() || !yaw.yaw.is_finite() {
        let out = kept_peaks.iter().chain(&unusable).map(|q| passthrough(q)).collect();
        return (out, *yaw, Relabeling::default());
    }
    let pts: Vec<DVec3> = readings.iter().map(|r| r[0].point).collect();
    let centroid = [
        pts.iter().map(|x| x.x).sum::<f64>() / pts.len() as f64,
        pts.iter().map(|x| x.y).sum::<f64>() / pts.len() as f64,
    ];
    let theta0 = yaw_to_robot(setup, yaw, centroid);
    let n = readings.len();
    let mut search = Search {
        setup,
        model,
        view,
        readings,
        drop,
        thetas: [theta0, wrap_angle(theta0 + PI)],
        flip_cost: (PI / yaw.sigma.max(1e-3)).powi(2),
        used: vec![false; model.len()],
        chosen: vec![None; n],
        best: None,
        best_unboxed: None,
    };
    search.run(0, 0.0);
    let Some((_, chosen, f)) = search.best.take() else {
        let out = kept_peaks.iter().chain(&unusable).map(|q| passthrough(q)).collect();
        return (out, *yaw, Relabeling::default());
    };
    let box_decided = search.best_unboxed.take().is_some_and(|(_, c, g)| (c, g) != (chosen.clone(), f));
    search.chosen = chosen.clone();
    let (_, spread, centre) = search.spread(search.thetas[f]);
    let mut out = vec![];
    let mut r = Relabeling { flipped: f == 1, spread, box_decided, ..Default::default() };
    r.shared = shared_joints(&search, &kept_peaks, Pose2::new(centre[0], centre[1], search.thetas[f]), p.min_conf);
    for (i, ch) in chosen.iter().enumerate() {
        let q = kept_peaks[i];
        let own = q.best().0;
        match ch.map(|k| search.readings[i][k]) {
            Some(rd) => {
                if rd.label != own {
                    r.moved.push((own, rd.label));
                }
                out.push(KeypointObs::new(rd.label, q.u, q.v, q.scores[rd.label]));
            }
            None => r.dropped.push(own),
        }
    }
    for q in unusable {
        let k = passthrough(q);
        if !out.iter().any(|o| o.id == k.id) {
            out.push(k);
        }
    }
    out.sort_by_key(|k| k.id);
    let yaw_out = YawInput {
        yaw: wrap_angle(yaw.yaw + if r.flipped { PI } else { 0.0 }),
        ..*yaw
    };
    (out, yaw_out, r)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::{locate, locate_labelled, project_trolley, YawFrame};
    use crate::pose::angle_diff;

    fn setup() -> (CameraSetup, TrolleyModel, Pose2) {
        (CameraSetup::example(), TrolleyModel::default(), Pose2::new(4.0, 0.4, 0.6))
    }

    fn observe(s: &CameraSetup, m: &TrolleyModel, pose: &Pose2) -> Vec<KeypointObs> {
        project_trolley(s, m, pose)
            .iter()
            .enumerate()
            .filter_map(|(i, p)| p.map(|p| KeypointObs::new(i, p.x, p.y, 0.9)))
            .collect()
    }

    /// The whole picture of `s`'s camera, (u0, v0, u1, v1).
    fn picture(s: &CameraSetup) -> [f64; 4] {
        [0.0, 0.0, s.camera.width as f64, s.camera.height as f64]
    }

    fn robot_yaw(theta: f64, sigma: f64) -> YawInput {
        YawInput { yaw: theta, sigma, frame: YawFrame::Robot }
    }

    #[test]
    fn model_has_three_mirror_pairs() {
        assert_eq!(mirror_pairs(&TrolleyModel::default()), vec![(0, 1), (2, 3), (4, 5)]);
    }

    #[test]
    fn swapped_pairs_are_put_back() {
        let (s, m, pose) = setup();
        let truth = observe(&s, &m, &pose);
        let mut swapped = truth.clone();
        for k in swapped.iter_mut() {
            k.id = match k.id {
                0 => 1,
                1 => 0,
                4 => 5,
                5 => 4,
                x => x,
            };
        }
        // One wheel of the rear pair missing, so the mean centre is biased by the swap.
        swapped.retain(|k| k.id != 3);
        let (fixed, y, r) = resolve(&s, &m, &swapped, &robot_yaw(pose.theta, 0.05), &GeometryParams::default());
        let mut moved = r.moved.clone();
        moved.sort();
        assert_eq!(moved, vec![(0, 1), (1, 0), (4, 5), (5, 4)]);
        assert!(!r.flipped && r.changed() && r.spread < 1e-6, "{r:?}");
        for k in &fixed {
            let t = truth.iter().find(|t| t.id == k.id).unwrap();
            assert!((t.u - k.u).abs() < 1e-9 && (t.v - k.v).abs() < 1e-9);
        }
        let e = locate(&s, &m, &fixed, &y, &GeometryParams::default()).estimate.unwrap();
        assert!((e.pose.x - pose.x).hypot(e.pose.y - pose.y) < 1e-6);
    }

    #[test]
    fn a_yaw_flip_is_corrected_only_when_the_orientation_is_unsure() {
        let (s, m, pose) = setup();
        let kps = observe(&s, &m, &pose);
        let flipped = robot_yaw(wrap_angle(pose.theta + PI), 1.5);
        let (_, y, r) = resolve(&s, &m, &kps, &flipped, &GeometryParams::default());
        assert!(r.flipped, "{r:?}");
        assert!(angle_diff(y.yaw, pose.theta).abs() < 1e-12);
        // A sharp orientation peak is not overturned by keypoint geometry alone.
        let sharp = robot_yaw(wrap_angle(pose.theta + PI), 0.03);
        assert!(!resolve(&s, &m, &kps, &sharp, &GeometryParams::default()).2.flipped);
    }

    #[test]
    fn correct_labels_are_left_alone_and_an_outlier_is_dropped() {
        let (s, m, pose) = setup();
        let kps = observe(&s, &m, &pose);
        let (same, _, r) = resolve(&s, &m, &kps, &robot_yaw(pose.theta, 0.05), &GeometryParams::default());
        assert!(!r.changed(), "{r:?}");
        assert_eq!(same, kps);
        let mut bad = kps.clone();
        bad[2].u += 60.0;
        bad[2].v += 25.0;
        let (fixed, _, r) = resolve(&s, &m, &bad, &robot_yaw(pose.theta, 0.05), &GeometryParams::default());
        assert_eq!(r.dropped, vec![bad[2].id], "{r:?}");
        assert_eq!(fixed.len(), kps.len() - 1);
    }

    #[test]
    fn one_keypoint_or_none_passes_through() {
        let (s, m, pose) = setup();
        let kps = observe(&s, &m, &pose);
        let one = &kps[..1];
        let (o, _, r) = resolve(&s, &m, one, &robot_yaw(pose.theta, 0.05), &GeometryParams::default());
        assert_eq!(o, one);
        assert!(!r.changed());
        assert!(resolve(&s, &m, &[], &robot_yaw(0.0, 0.05), &GeometryParams::default()).0.is_empty());
    }

    #[test]
    fn a_joint_behind_the_trolleys_deck_costs_a_third_of_one_in_the_open() {
        let (s, m, _) = setup();
        // Close up and end on, front towards the camera: the rear wheels are behind the deck.
        let pose = Pose2::new(1.3, 0.0, PI);
        let search = |model: &TrolleyModel| {
            let mut used = vec![false; model.len()];
            for l in [0, 1, 4, 5] {
                used[l] = true;
            }
            let search = Search {
                setup: &s,
                model,
                view: View::picture(picture(&s)),
                readings: vec![],
                drop: vec![],
                thetas: [pose.theta, 0.0],
                flip_cost: 0.0,
                used,
                chosen: vec![],
                best: None,
                best_unboxed: None,
            };
            search.missing([pose.x, pose.y], pose.theta)
        };
        let camera = s.mount.position();
        for l in [2, 3] {
            let x = m.point_at(l, &pose).unwrap();
            assert!(s.project_base(x).is_some_and(|q| q.x >= 0.0 && q.x < 640.0 && q.y >= 0.0 && q.y < 480.0));
            assert!(m.behind_deck(&pose, camera, x), "rear wheel {l}");
        }
        assert!((search(&m) - 2.0 * DECK_SEEN * MISSING_COST).abs() < 1e-12);
        let bare = TrolleyModel { deck: None, ..m.clone() };
        assert!((search(&bare) - 2.0 * MISSING_COST).abs() < 1e-12);
    }

    #[test]
    fn heatmap_peaks_in_the_mirror_twins_maps_are_labelled_by_the_geometry() {
        // A net trained swap-invariant puts each joint of a pair in either map of the pair,
        // responding to the other map hardly at all: each peak here answers only its twin.
        let (s, m, _) = setup();
        let p = GeometryParams::default();
        for pose in [Pose2::new(4.0, 0.4, 0.6), Pose2::new(3.0, -0.5, 2.5)] {
            let truth = observe(&s, &m, &pose);
            let peaks: Vec<Peak> = truth
                .iter()
                .map(|k| {
                    let scores = (0..m.len()).map(|l| if l == (k.id ^ 1) { 0.9 } else { 0.05 }).collect();
                    Peak { u: k.u, v: k.v, scores, reach: 0.0 }
                })
                .collect();
            let view = View::picture([0.0, 0.0, 640.0, 480.0]);
            let (kps, y, r) = resolve_peaks(&s, &m, &peaks, view, &robot_yaw(pose.theta + 0.02, 0.05), &p);
            assert_eq!(kps.len(), truth.len(), "{pose:?}: {r:?}");
            for k in &kps {
                let t = truth.iter().find(|t| t.id == k.id).unwrap();
                assert!((t.u - k.u).abs() < 1e-9 && (t.v - k.v).abs() < 1e-9, "{pose:?}: label {} misplaced", k.id);
                assert!((k.conf - 0.9).abs() < 1e-5, "the twin's response is the joint's: {k:?}");
            }
            assert_eq!(r.moved.len(), truth.len(), "every peak changed label: {r:?}");
            let e = locate(&s, &m, &kps, &y, &p).estimate.unwrap();
            assert!((e.pose.x - pose.x).hypot(e.pose.y - pose.y) < 0.01, "{pose:?}: {:?}", e.pose);
        }
    }

    /// Peaks as a net that cannot tell the wheels (nor the handle ends) apart gives them: one
    /// at each visible joint, responding equally to every label of its kind.
    fn collapsed_peaks(s: &CameraSetup, m: &TrolleyModel, pose: &Pose2) -> Vec<Peak> {
        observe(s, m, pose)
            .iter()
            .map(|k| {
                let kind: Vec<usize> = if k.id < 4 { vec![0, 1, 2, 3] } else { vec![4, 5] };
                let scores =
                    (0..m.len()).map(|l| if kind.contains(&l) { 0.8 + 0.01 * l as f64 } else { 0.02 }).collect();
                Peak { u: k.u, v: k.v, scores, reach: 0.0 }
            })
            .collect()
    }

    #[test]
    fn collapsed_wheel_and_handle_maps_are_labelled_by_the_geometry() {
        let (s, m, _) = setup();
        let p = GeometryParams::default();
        for pose in [Pose2::new(4.0, 0.4, 0.6), Pose2::new(3.0, -0.5, 2.5), Pose2::new(6.0, 1.0, -1.2)] {
            let mut peaks = collapsed_peaks(&s, &m, &pose);
            // A wheel of another trolley 1 m to the side, in the crop.
            let other = observe(&s, &m, &Pose2::new(pose.x, pose.y + 1.0, pose.theta));
            let o = other.iter().find(|k| k.id < 4).unwrap();
            peaks.push(Peak {
                u: o.u,
                v: o.v,
                scores: (0..m.len()).map(|l| if l < 4 { 0.7 } else { 0.0 }).collect(),
                reach: 0.0,
            });
            let image = [0.0, 0.0, 640.0, 480.0];
            let (kps, y, r) =
                resolve_peaks(&s, &m, &peaks, View::picture(image), &robot_yaw(pose.theta + 0.02, 0.05), &p);
            let truth = observe(&s, &m, &pose);
            assert_eq!(kps.len(), truth.len(), "{pose:?}: {r:?}");
            for k in &kps {
                let t = truth.iter().find(|t| t.id == k.id).unwrap();
                assert!((t.u - k.u).abs() < 1e-9 && (t.v - k.v).abs() < 1e-9, "{pose:?}: label {} misplaced", k.id);
            }
            assert_eq!(r.dropped.len(), 1, "the other trolley's wheel is left out: {r:?}");
            let e = locate(&s, &m, &kps, &y, &p).estimate.unwrap();
            assert!((e.pose.x - pose.x).hypot(e.pose.y - pose.y) < 0.02, "{pose:?}: {:?}", e.pose);
        }
    }

    #[test]
    fn two_joints_on_one_peak_are_both_reported_and_the_position_counts_it_once() {
        // Seen nearly side on, the two handles are a few pixels apart and the heatmap shows
        // one peak for both: the joint without a peak of its own is put beside it.
        let (s, m, _) = setup();
        let p = GeometryParams::default();
        let pose = Pose2::new(7.0, 0.3, 1.62);
        let truth = observe(&s, &m, &pose);
        let at = |id: usize| truth.iter().find(|k| k.id == id).unwrap();
        let gap = (at(4).pixel() - at(5).pixel()).length();
        assert!(gap > 1.0 && gap < 10.0, "the handles {gap:.1} px apart");
        let image = [0.0, 0.0, 640.0, 480.0];
        let yaw = robot_yaw(pose.theta + 0.02, 0.05);
        for (reach, shared) in [(gap + 1.0, true), (gap - 1.0, false)] {
            let peaks: Vec<Peak> = collapsed_peaks(&s, &m, &pose)
                .into_iter()
                .filter(|q| (q.u - at(5).u).hypot(q.v - at(5).v) > 1e-9)
                .map(|q| Peak { reach, ..q })
                .collect();
            let (kps, _, r) = resolve_peaks(&s, &m, &peaks, View::picture(image), &yaw, &p);
            assert_eq!(kps.len(), 5, "one peak, one label, for the position: {kps:?}");
            assert_eq!(r.shared.len(), shared as usize, "reach {reach:.1} px: {r:?}");
            if let Some(k) = r.shared.first() {
                let t = at(k.id);
                // Off by the pose's error (the yaw given is 0.02 rad off), not by the gap.
                let off = (t.u - k.u).hypot(t.v - k.v);
                assert!(
                    k.id == 5 && off < 0.3 * gap,
                    "handle {} {off:.1} px from its place, {gap:.1} px from the other",
                    k.id
                );
            }
        }
    }

    #[test]
    fn close_up_the_one_wheel_pair_in_view_is_read_as_the_far_pair() {
        let (s, m, _) = setup();
        let p = GeometryParams::default();
        let image = picture(&s);
        for (pose, far) in [(Pose2::new(1.2, 0.05, PI), [2, 3]), (Pose2::new(1.2, -0.05, 0.0), [0, 1])] {
            let inside = |k: &KeypointObs| k.u >= 0.0 && k.u < image[2] && k.v >= 0.0 && k.v < image[3];
            let peaks: Vec<Peak> = collapsed_peaks(&s, &m, &pose)
                .into_iter()
                .filter(|q| inside(&KeypointObs::new(0, q.u, q.v, 1.0)))
                .collect();
            let wheels: Vec<&Peak> = peaks.iter().filter(|q| q.scores[0] > 0.5).collect();
            assert_eq!(wheels.len(), 2, "{pose:?}: only one pair in view");
            let (kps, y, r) = resolve_peaks(&s, &m, &peaks, View::picture(image), &robot_yaw(pose.theta, 0.05), &p);
            let ids: Vec<usize> = kps.iter().filter(|k| k.id < 4).map(|k| k.id).collect();
            assert_eq!(ids, far, "{pose:?}: {r:?}");
            let e = locate(&s, &m, &kps, &y, &p).estimate.unwrap();
            assert!((e.pose.x - pose.x).hypot(e.pose.y - pose.y) < 1e-6, "{pose:?}: {:?}", e.pose);
        }
    }

    #[test]
    fn close_up_the_detected_box_tells_the_far_wheels_from_the_near_ones() {
        // Front towards the camera at 1.5-2 m, all four wheels in the picture, but the net found
        // only the far (rear) pair, and ranks it as the front pair: the near wheels at the
        // picture's bottom edge and the handles gave no peak. Read as the near pair, the trolley
        // stands a wheelbase farther and misses as many joints in view as the right reading; but
        // its body would then end well above the bottom of the detector's box.
        let (s, m, _) = setup();
        let p = GeometryParams::default();
        let image = picture(&s);
        let mut misread = 0;
        for pose in [Pose2::new(1.5, 0.05, PI - 0.1), Pose2::new(1.7, -0.1, PI + 0.15), Pose2::new(2.0, 0.15, PI)] {
            let seen = observe(&s, &m, &pose);
            let inside = |k: &KeypointObs| k.u >= 0.0 && k.u < image[2] && k.v >= 0.0 && k.v < image[3];
            assert_eq!(seen.iter().filter(|k| k.id < 4 && inside(k)).count(), 4, "{pose:?}: four wheels in view");
            // The net's maps rank the front-wheel labels first there: it took them for the near pair.
            let peaks: Vec<Peak> = seen
                .iter()
                .filter(|k| k.id == 2 || k.id == 3)
                .map(|k| {
                    let scores = (0..m.len()).map(|l| [0.9, 0.9, 0.6, 0.6, 0.02, 0.02][l]).collect();
                    Peak { u: k.u, v: k.v, scores, reach: 0.0 }
                })
                .collect();
            // The detector's box: the body as the picture shows it, a few pixels tight.
            let b = body_box(&s, &m, &pose, image).unwrap();
            let detected = [b[0] + 3.0, b[1] + 3.0, b[2] - 3.0, b[3] - 3.0];
            let off = |view: View| {
                let (kps, y, r) = resolve_peaks(&s, &m, &peaks, view, &robot_yaw(pose.theta + 0.02, 0.05), &p);
                let e = locate_labelled(&s, &m, &kps, &y, &p).estimate.unwrap();
                ((e.pose.x - pose.x).hypot(e.pose.y - pose.y), r.box_decided)
            };
            let (with_box, decided) = off(View { picture: image, detected: Some((detected, 0.9)) });
            assert!(with_box < 0.05, "{pose:?}: {with_box} m off with the box");
            let (without, undecided) = off(View::picture(image));
            assert!(!undecided, "no box, nothing for it to decide");
            if without > 0.4 {
                misread += 1;
                assert!(decided, "{pose:?}: the box turned the reading, and says so");
            }
        }
        assert!(misread > 0, "without the box, the far pair passes for the near one at least once");
    }

    #[test]
    fn the_box_costs_what_it_overflows_the_body_by_times_the_square_of_its_confidence() {
        let (s, m, _) = setup();
        let image = picture(&s);
        let pose = Pose2::new(4.0, 0.3, 0.7);
        let body = body_box(&s, &m, &pose, image).unwrap();
        let side = (body[2] - body[0]).max(body[3] - body[1]);
        let cost = |detected: [f64; 4], confidence: f64| {
            box_cost(&s, &m, &View { picture: image, detected: Some((detected, confidence)) }, &pose)
        };
        // Inside the body, or beyond it by less than the slack: free.
        assert_eq!(cost([body[0] + 2.0, body[1] + 2.0, body[2] - 2.0, body[3] - 2.0], 1.0), 0.0);
        assert_eq!(cost([body[0] - 0.04 * side, body[1], body[2], body[3]], 1.0), 0.0);
        // 0.15 of the side beyond it on the left: two BOX_SIGMAs past the slack.
        let wide = [body[0] - 0.15 * side, body[1], body[2], body[3]];
        assert!((cost(wide, 1.0) - 4.0).abs() < 1e-9, "{}", cost(wide, 1.0));
        assert!((cost(wide, 0.5) - 1.0).abs() < 1e-9, "{}", cost(wide, 0.5));
        assert_eq!(View::picture(image).detected, None);
    }

    #[test]
    fn a_half_hidden_trolley_is_read_against_the_whole_picture_not_its_crop() {
        let (s, m, _) = setup();
        let p = GeometryParams::default();
        let image = picture(&s);
        let mut beside = 0;
        for pose in [Pose2::new(7.5, 1.0, 0.55), Pose2::new(6.0, -0.8, -0.4), Pose2::new(5.0, 0.3, 2.8)] {
            let all = observe(&s, &m, &pose);
            let (umin, umax) = all.iter().fold((f64::MAX, f64::MIN), |a, k| (a.0.min(k.u), a.1.max(k.u)));
            // Something the detector does not know hides the left half of the trolley.
            let cut = 0.5 * (umin + umax);
            let mut peaks: Vec<Peak> = collapsed_peaks(&s, &m, &pose).into_iter().filter(|q| q.u >= cut).collect();
            assert!(peaks.len() >= 2 && peaks.len() < all.len(), "{pose:?}");
            // Every label of a kind responds alike: nothing but the view tells the sides apart.
            for q in &mut peaks {
                let top = q.best().1;
                q.scores.iter_mut().filter(|x| **x > 0.5).for_each(|x| *x = top);
            }
            // The crop the keypoint stage cuts from the visible box: 3:4, padded by 1.25.
            let seen: Vec<&KeypointObs> = all.iter().filter(|k| k.u >= cut).collect();
            let (v0, v1) = seen.iter().fold((f64::MAX, f64::MIN), |a, k| (a.0.min(k.v), a.1.max(k.v)));
            let (cu, cv) = (0.5 * (cut + umax), 0.5 * (v0 + v1));
            let h = 1.25 * (v1 - v0).max((umax - cut) / 0.75);
            let crop = [cu - 0.375 * h, cv - 0.5 * h, cu + 0.375 * h, cv + 0.5 * h];
            let yaw = robot_yaw(pose.theta + 0.02, 0.05);
            let off = |region: [f64; 4]| {
                let (kps, y, _) = resolve_peaks(&s, &m, &peaks, View::picture(region), &yaw, &p);
                let e = locate_labelled(&s, &m, &kps, &y, &p).estimate.unwrap();
                (e.pose.x - pose.x).hypot(e.pose.y - pose.y)
            };
            assert!(off(image) < 0.02, "{pose:?}: {} m off", off(image));
            if off(crop) > 0.2 {
                beside += 1;
            }
        }
        assert!(beside > 0, "against the crop alone, the hidden side's labels fit at least once");
    }
}
