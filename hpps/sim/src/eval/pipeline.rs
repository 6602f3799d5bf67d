//! The evaluation from pixels behind `hpps eval-pipeline`: the paper's three conditions and
//! the progressive approach are rendered as image sequences, the caller runs the networks
//! on every frame ([`NetFrame`]), and this module scores what came out: the localisation
//! table of [`super::run_sequence`] (HPPS, HPPS + MMAF, Xiao's EPnP on the same network
//! keypoints), keypoint accuracy and orientation error per visibility bucket, and the
//! detector's AP per class. No GPU here: the networks run in the caller.
use super::scene::{loop_pose, Condition, Frame, Sequence};
use crate::synth::approach::ApproachSequence;
use crate::synth::labels::{ImageLabels, KeypointLabel, TrolleyLabel};
use crate::synth::render::{render, Rendered};
use crate::synth::rng::Rng;
use crate::synth::scene::{random_light, PersonPlacement, PropKind, PropPlacement, Scene, SynthConfig};
use crate::synth::{background::Room, props::PersonStyle};
use hpps::geometry::KeypointObs;
use hpps::pose::{angle_diff, Pose2};
use std::fmt::Write as _;

/// Visibility buckets of the paper's keypoint table (visible fraction of the trolley).
pub const BUCKETS: [&str; 3] = ["< 40 %", "40-80 %", "> 80 %"];

/// Index into [`BUCKETS`] for a visible fraction in [0, 1].
pub fn bucket(visible_fraction: f64) -> usize {
    if visible_fraction < 0.4 {
        0
    } else if visible_fraction <= 0.8 {
        1
    } else {
        2
    }
}

/// One detection as the caller's detector reported it (pixel edges).
#[derive(Clone, Copy, Debug)]
pub struct NetDetection {
    /// Class index: 0 idle trolley, 1 occupied.
    pub class: usize,
    /// Detector confidence.
    pub conf: f64,
    /// Box `[x0, y0, x1, y1]` in pixels, pixel-edge convention.
    pub bbox: [f64; 4],
}

/// What the networks gave for the evaluated trolley of a frame.
#[derive(Clone, Debug, Default)]
pub struct NetTrolley {
    /// Keypoints after the pipeline (pixel centres), as the geometry labelled them.
    pub keypoints: Vec<KeypointObs>,
    /// The network's own keypoints (each joint's strongest heatmap peak), one per joint.
    pub net_keypoints: Vec<KeypointObs>,
    /// Orientation bins (viewing-ray convention).
    pub orientation: Vec<f64>,
    /// Decoded viewing-ray yaw, radians.
    pub yaw: Option<f64>,
    /// Robot-frame pose of the pipeline (after relabeling).
    pub pose: Option<Pose2>,
    /// Robot-frame pose of plain geometry, without relabeling.
    pub pose_plain: Option<Pose2>,
    /// What relabeling did (`None` when it was off).
    pub relabel: Option<hpps::relabel::Relabeling>,
}

/// The networks' output on one frame.
#[derive(Clone, Debug, Default)]
pub struct NetFrame {
    /// Every detection of the frame, for the detector's AP.
    pub detections: Vec<NetDetection>,
    /// The idle detection matched to the evaluated trolley (IoU ≥ 0.3 with its visible box).
    pub target: Option<NetTrolley>,
}

/// A rendered frame with its truth: the evaluated trolley is `labels.trolleys[target]`.
pub struct TruthFrame {
    /// The rendered image with its labels.
    pub rendered: Rendered,
    /// Index of the evaluated trolley in `rendered.labels.trolleys`.
    pub target: usize,
}

impl TruthFrame {
    /// The evaluated trolley's label.
    pub fn target_label(&self) -> &TrolleyLabel {
        &self.rendered.labels.trolleys[self.target]
    }
}

/// Index of the label of the trolley placed at `world` (the scene's trolley order).
fn label_index(labels: &ImageLabels, world: &Pose2) -> usize {
    labels
        .trolleys
        .iter()
        .enumerate()
        .min_by(|a, b| {
            let d = |t: &TrolleyLabel| (t.pose_world.x - world.x).hypot(t.pose_world.y - world.y);
            d(a.1).total_cmp(&d(b.1))
        })
        .map(|(i, _)| i)
        .unwrap_or(0)
}

/// The static scene of one condition (the idle trolley is added per frame): the room and
/// light of `seed`, and the condition's obstacles as rendered objects — two pillars and a
/// standing person for static obstacles, an occupied trolley with luggage for the last one.
pub fn condition_scene(condition: Condition, seed: u64) -> Scene {
    let mut rng = Rng::new(seed ^ (condition as u64 + 1).wrapping_mul(0x9E37_79B9_7F4A_7C15));
    let mut room = Room::random(&mut rng);
    room.x_range = [-4.0, 14.0];
    room.y_range = [-7.0, 7.0];
    let light = random_light(&mut rng);
    let mut scene = Scene {
        room,
        light,
        trolleys: vec![],
        people: vec![],
        props: vec![],
        noise_seed: rng.next_u64(),
    };
    match condition {
        Condition::NoOcclusion => {}
        Condition::StaticObstacles => {
            for (x, y) in [(3.0, 0.75), (5.0, -0.1)] {
                scene.props.push(PropPlacement { x, y, yaw: 0.0, kind: PropKind::Pillar, seed: rng.next_u64() });
            }
            let mut st = PersonStyle::random(&mut rng);
            st.stride = 0.0;
            scene.people.push(PersonPlacement { x: 3.4, y: -0.9, yaw: 1.2, style: st });
        }
        Condition::OccupiedTrolley => {
            let s = rng.next_u64();
            scene.add_trolley(Pose2::new(3.2, -0.45, 0.4), true, s);
        }
    }
    scene
}

/// Renders frame `k` of a condition: the idle trolley at `loop_pose(k * speed / fps)`, the
/// camera static at the world origin (as the paper's motion-capture experiment).
pub fn render_condition_frame(cfg: &SynthConfig, base: &Scene, k: usize, speed: f64, fps: f64) -> TruthFrame {
    let truth = loop_pose(k as f64 * speed / fps);
    let mut scene = base.clone();
    let s = Rng::derive(base.noise_seed, 0x7a).next_u64();
    scene.add_trolley(truth, false, s);
    scene.noise_seed = Rng::derive(base.noise_seed, k as u64).next_u64();
    let rendered = render(cfg, &scene, &Pose2::IDENTITY);
    let target = label_index(&rendered.labels, &truth);
    TruthFrame { rendered, target }
}

/// Renders frame `k` of an approach sequence; the evaluated trolley is the target.
pub fn render_approach_frame(cfg: &SynthConfig, seq: &ApproachSequence, k: usize) -> TruthFrame {
    let rendered = seq.render(cfg, k);
    let world = seq.scene.trolleys[seq.target].pose;
    let target = label_index(&rendered.labels, &world);
    TruthFrame { rendered, target }
}

/// Intersection over union of two `[x0, y0, x1, y1]` boxes (0 when both are empty).
pub fn iou(a: &[f64; 4], b: &[f64; 4]) -> f64 {
    let iw = (a[2].min(b[2]) - a[0].max(b[0])).max(0.0);
    let ih = (a[3].min(b[3]) - a[1].max(b[1])).max(0.0);
    let inter = iw * ih;
    let area = |r: &[f64; 4]| (r[2] - r[0]).max(0.0) * (r[3] - r[1]).max(0.0);
    let u = area(a) + area(b) - inter;
    if u <= 0.0 {
        0.0
    } else {
        inter / u
    }
}

/// Keypoint hits of one bucket by both criteria.
#[derive(Clone, Copy, Debug, Default, serde::Serialize)]
pub struct KeypointCounts {
    /// Visible keypoints (v = 2) of evaluated trolleys that had a matched detection.
    pub n: usize,
    /// Within 0.1 × the longer side of the full box.
    pub within_box: usize,
    /// |Δx| + |Δy| ≤ 6 px (the paper's criterion, 640×480 image).
    pub within_6px: usize,
    /// Within 0.1 × the longer side, the network's own labels (before the geometry's).
    pub within_box_net: usize,
}

/// A yaw error over this many degrees is a front/rear flip: nearer the reversed yaw than the
/// true one.
pub const FLIP_DEG: f64 = 90.0;

/// Orientation errors of one bucket (degrees).
#[derive(Clone, Debug, Default)]
pub struct OrientationErrors {
    /// Absolute yaw error of each matched frame, degrees.
    pub errors_deg: Vec<f64>,
}

impl OrientationErrors {
    /// Mean absolute error, degrees (NaN when empty).
    pub fn ade(&self) -> f64 {
        mean(&self.errors_deg)
    }

    /// Share of errors at most `deg` degrees (NaN when empty).
    pub fn acc(&self, deg: f64) -> f64 {
        if self.errors_deg.is_empty() {
            return f64::NAN;
        }
        self.errors_deg.iter().filter(|e| **e <= deg).count() as f64 / self.errors_deg.len() as f64
    }

    /// Front/rear flips: errors over [`FLIP_DEG`]. On the nearly symmetric trolley a few of
    /// them (about 175° each) set most of the ADE.
    pub fn flips(&self) -> usize {
        self.errors_deg.iter().filter(|e| **e > FLIP_DEG).count()
    }

    /// Mean absolute error over the frames that are not flips (NaN when there are none).
    pub fn ade_unflipped(&self) -> f64 {
        let rest: Vec<f64> = self.errors_deg.iter().copied().filter(|e| *e <= FLIP_DEG).collect();
        mean(&rest)
    }
}

/// numpy's `interp(x, xp, fp)` for a non-decreasing `xp` that starts at or below `x`: the
/// last `xp[j] <= x`, then linear towards `xp[j + 1]`; `fp`'s last value from `xp`'s last on.
fn interp(x: f64, xp: &[f64], fp: &[f64]) -> f64 {
    let j = xp.partition_point(|&v| v <= x).saturating_sub(1);
    if j + 1 >= xp.len() {
        return fp[fp.len() - 1];
    }
    fp[j] + (fp[j + 1] - fp[j]) * (x - xp[j]) / (xp[j + 1] - xp[j])
}

fn mean(v: &[f64]) -> f64 {
    if v.is_empty() {
        f64::NAN
    } else {
        v.iter().sum::<f64>() / v.len() as f64
    }
}

fn std(v: &[f64]) -> f64 {
    if v.len() < 2 {
        return f64::NAN;
    }
    let m = mean(v);
    (v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / v.len() as f64).sqrt()
}

/// Detector bookkeeping for AP: per class, (confidence, true positive at each IoU threshold)
/// and the number of labelled trolleys.
#[derive(Clone, Debug, Default)]
pub struct DetectionTally {
    /// Per class: each detection's confidence and whether it was a true positive at each of the 10 IoU thresholds.
    pub dets: [Vec<(f64, [bool; 10])>; 2],
    /// Per class: labelled trolleys with a visible box.
    pub gt: [usize; 2],
}

impl DetectionTally {
    /// Adds one image: greedy matching by confidence, per IoU threshold 0.50:0.05:0.95,
    /// against the labelled trolleys' visible boxes (class 0 idle, 1 occupied).
    pub fn add(&mut self, labels: &ImageLabels, dets: &[NetDetection]) {
        let gts: Vec<(usize, [f64; 4])> = labels
            .trolleys
            .iter()
            .filter(|t| t.labelled)
            .filter_map(|t| t.bbox_visible.map(|b| (t.occupied as usize, b)))
            .collect();
        for c in 0..2 {
            self.gt[c] += gts.iter().filter(|g| g.0 == c).count();
            let mut ds: Vec<&NetDetection> = dets.iter().filter(|d| d.class == c).collect();
            ds.sort_by(|a, b| b.conf.total_cmp(&a.conf));
            let mut used = vec![[false; 10]; gts.len()];
            for d in ds {
                let mut tp = [false; 10];
                for (ti, t) in tp.iter_mut().enumerate() {
                    let thr = 0.5 + 0.05 * ti as f64;
                    let best = gts
                        .iter()
                        .enumerate()
                        .filter(|(gi, g)| g.0 == c && !used[*gi][ti])
                        .map(|(gi, g)| (gi, iou(&d.bbox, &g.1)))
                        .filter(|(_, v)| *v >= thr)
                        .max_by(|a, b| a.1.total_cmp(&b.1));
                    if let Some((gi, _)) = best {
                        used[gi][ti] = true;
                        *t = true;
                    }
                }
                self.dets[c].push((d.conf, tp));
            }
        }
    }

    /// AP of class `c` at IoU threshold index `ti`, integrated as YOLOv5's `val.py` does
    /// (`utils/metrics.py`, `compute_ap`, and `tools/train/evaluate.py`): the precision envelope
    /// over recall, closed by (0, 1) and (1, 0), interpolated linearly at recall 0, 0.01, .., 1 and
    /// integrated by the trapezoid rule. A perfect detector scores 0.995 this way (the envelope
    /// falls to 0 at recall 1); COCO's step sampling scores a curve that stops short of recall 1
    /// lower, which left this 0.002-0.01 below `evaluate.py` on the same folders.
    pub fn ap(&self, c: usize, ti: usize) -> f64 {
        if self.gt[c] == 0 {
            return f64::NAN;
        }
        let mut d = self.dets[c].clone();
        d.sort_by(|a, b| b.0.total_cmp(&a.0));
        let (mut tp, mut fp) = (0.0, 0.0);
        let (mut rec, mut pre) = (vec![0.0], vec![1.0]);
        for (_, t) in &d {
            if t[ti] {
                tp += 1.0;
            } else {
                fp += 1.0;
            }
            rec.push(tp / self.gt[c] as f64);
            pre.push(tp / (tp + fp));
        }
        rec.push(1.0);
        pre.push(0.0);
        for i in (0..pre.len() - 1).rev() {
            pre[i] = pre[i].max(pre[i + 1]);
        }
        // np.linspace(0, 1, 101) is k * 0.01; a recall on a grid point decides which side of a drop counts.
        let xs: Vec<f64> = (0..=100).map(|k| k as f64 * 0.01).collect();
        let ys: Vec<f64> = xs.iter().map(|&x| interp(x, &rec, &pre)).collect();
        (0..100).map(|k| (xs[k + 1] - xs[k]) * (ys[k + 1] + ys[k]) / 2.0).sum()
    }

    /// AP of class `c` at IoU 0.5 (NaN without labelled trolleys of that class).
    pub fn map50(&self, c: usize) -> f64 {
        self.ap(c, 0)
    }

    /// AP of class `c` averaged over IoU 0.50:0.05:0.95, COCO's mAP50-95.
    pub fn map50_95(&self, c: usize) -> f64 {
        (0..10).map(|t| self.ap(c, t)).sum::<f64>() / 10.0
    }
}

/// Everything measured on the evaluated trolleys.
#[derive(Clone, Debug, Default)]
pub struct PerceptionTally {
    /// Keypoint hits per visibility bucket ([`BUCKETS`]).
    pub keypoints: [KeypointCounts; 3],
    /// Orientation errors per visibility bucket.
    pub orientation: [OrientationErrors; 3],
    /// Detector AP bookkeeping over the labelled trolleys of every frame.
    pub detection: DetectionTally,
    /// Per visibility bucket: evaluated trolleys (with a visible box).
    pub targets: [usize; 3],
    /// Per visibility bucket: evaluated trolleys with a matched detection.
    pub matched: [usize; 3],
    /// Frames where relabeling changed the answer.
    pub relabelled: usize,
    /// Of those: frames with a keypoint given another label than the network's.
    pub moved: usize,
    /// Of those: frames with the yaw flipped.
    pub flipped: usize,
    /// Of those: frames with a keypoint dropped.
    pub dropped: usize,
    /// Of those: frames where the detector's box decided the labelling or the yaw.
    pub box_decided: usize,
    /// Position error with relabeling on those frames, metres (where both poses exist).
    pub relabel_err: Vec<f64>,
    /// Position error without relabeling on the same frames, metres.
    pub plain_err: Vec<f64>,
    /// Joints reported where the pose put them ([`hpps::relabel::Relabeling::placed_by_pose`]):
    /// on a visible joint within 0.1 × the box, on a visible joint farther off, on a hidden
    /// joint (in the picture, behind something) within 0.1 × the box, anywhere else.
    pub placed: [usize; 4],
    /// Per visibility bucket: the located pose's error against the truth (robot frame),
    /// `[position m, |yaw| deg]`, after relabeling (front/rear resolved).
    pub poses: [Vec<[f64; 2]>; 3],
}

impl PerceptionTally {
    /// Scores one frame: its detections and its evaluated trolley.
    pub fn add(&mut self, truth: &TruthFrame, net: &NetFrame) {
        self.detection.add(&truth.rendered.labels, &net.detections);
        self.add_trolley(truth.target_label(), net.target.as_ref());
    }

    /// Scores one evaluated idle trolley `t` against what the networks gave for it (`None`:
    /// no detection matched it). The detections of its image go to [`Self::detection`] apart,
    /// once per image.
    pub fn add_trolley(&mut self, t: &TrolleyLabel, n: Option<&NetTrolley>) {
        if t.bbox_visible.is_none() {
            return;
        }
        let b = bucket(t.visible_fraction);
        self.targets[b] += 1;
        let Some(n) = n else { return };
        self.matched[b] += 1;
        if let Some(p) = &n.pose {
            let (d, yaw) = pose_error(p, &t.pose_base);
            self.poses[b].push([d, yaw.to_degrees()]);
        }
        if let Some(full) = t.bbox_full {
            let side = (full[2] - full[0]).max(full[3] - full[1]);
            for (j, k) in t.keypoints.iter().enumerate() {
                if k.visibility != 2 {
                    continue;
                }
                let c = &mut self.keypoints[b];
                c.n += 1;
                if let Some(p) = n.keypoints.iter().find(|p| p.id == j) {
                    let (dx, dy) = (p.u - k.u, p.v - k.v);
                    c.within_box += (dx.hypot(dy) <= 0.1 * side) as usize;
                    c.within_6px += (dx.abs() + dy.abs() <= 6.0) as usize;
                }
                if let Some(p) = n.net_keypoints.iter().find(|p| p.id == j) {
                    c.within_box_net += ((p.u - k.u).hypot(p.v - k.v) <= 0.1 * side) as usize;
                }
            }
            let placed = |id: usize| n.relabel.as_ref().is_some_and(|r| r.placed_by_pose(id));
            for p in n.keypoints.iter().filter(|p| placed(p.id)) {
                let near = |k: &KeypointLabel| (p.u - k.u).hypot(p.v - k.v) <= 0.1 * side;
                match t.keypoints.get(p.id) {
                    Some(k) if k.visibility == 2 && near(k) => self.placed[0] += 1,
                    Some(k) if k.visibility == 2 => self.placed[1] += 1,
                    Some(k) if k.visibility == 1 && near(k) => self.placed[2] += 1,
                    _ => self.placed[3] += 1,
                }
            }
        }
        if let Some(y) = n.yaw {
            self.orientation[b].errors_deg.push(angle_diff(y, t.yaw_relative).abs().to_degrees());
        }
        if let Some(r) = n.relabel.as_ref().filter(|r| r.changed()) {
            self.relabelled += 1;
            self.moved += !r.moved.is_empty() as usize;
            self.flipped += r.flipped as usize;
            self.dropped += !r.dropped.is_empty() as usize;
            self.box_decided += r.box_decided as usize;
            let e = |p: &Option<Pose2>| p.map(|p| (p.x - t.pose_base.x).hypot(p.y - t.pose_base.y));
            if let (Some(a), Some(b)) = (e(&n.pose), e(&n.pose_plain)) {
                self.relabel_err.push(a);
                self.plain_err.push(b);
            }
        }
    }

    /// The printed perception tables (detector, keypoints, orientation, relabeling);
    /// `names` are the detector's class names, `unit` what an evaluated trolley is counted in
    /// (`frames` of one trolley, or `trolleys` of a dataset).
    pub fn format(&self, names: &[String], unit: &str) -> String {
        let mut s = String::new();
        let _ = writeln!(
            s,
            "Detector (all images; every detection from confidence 0.001 and AP integrated as YOLOv5's \
             val.py does, IoU with the labelled visible boxes):"
        );
        let _ = writeln!(s, "{:<20} {:>8} {:>8} {:>10}", "class", "labelled", "mAP50", "mAP50-95");
        for c in 0..2 {
            let _ = writeln!(
                s,
                "{:<20} {:>8} {:>8.3} {:>10.3}",
                names.get(c).map(String::as_str).unwrap_or("?"),
                self.detection.gt[c],
                self.detection.map50(c),
                self.detection.map50_95(c)
            );
        }
        let _ = writeln!(s);
        let _ = writeln!(
            s,
            "Keypoints of the evaluated idle trolleys (pipeline output: crop from the detected box, labels chosen by \
             the geometry from the heatmap peaks; the last column with the network's own labels), visible ones:"
        );
        let _ = writeln!(
            s,
            "{:<10} {:>8} {:>8} {:>6} {:>14} {:>14} {:>14}",
            "visibility", unit, "matched", "kps", "<=0.1 box", "|dx|+|dy|<=6", "net's labels"
        );
        for (b, name) in BUCKETS.iter().enumerate() {
            let k = &self.keypoints[b];
            let r = |x: usize| if k.n == 0 { f64::NAN } else { x as f64 / k.n as f64 };
            let _ = writeln!(
                s,
                "{:<10} {:>8} {:>8} {:>6} {:>14.3} {:>14.3} {:>14.3}",
                name,
                self.targets[b],
                self.matched[b],
                k.n,
                r(k.within_box),
                r(k.within_6px),
                r(k.within_box_net)
            );
        }
        let _ = writeln!(s);
        let _ = writeln!(s, "Orientation of the evaluated idle trolleys (the network's viewing-ray yaw):");
        let _ = writeln!(
            s,
            "{:<10} {:>6} {:>9} {:>7} {:>7} {:>7} {:>6} {:>13}",
            "visibility", "n", "ADE deg", "Acc-5", "Acc-15", "Acc-30", "flips", "ADE w/o flips"
        );
        let mut all = OrientationErrors::default();
        for (o, name) in self.orientation.iter().zip(BUCKETS) {
            all.errors_deg.extend(&o.errors_deg);
            let _ = writeln!(
                s,
                "{:<10} {:>6} {:>9.2} {:>7.3} {:>7.3} {:>7.3} {:>6} {:>13.2}",
                name,
                o.errors_deg.len(),
                o.ade(),
                o.acc(5.0),
                o.acc(15.0),
                o.acc(30.0),
                o.flips(),
                o.ade_unflipped()
            );
        }
        let _ = writeln!(
            s,
            "{:<10} {:>6} {:>9.2} {:>7.3} {:>7.3} {:>7.3} {:>6} {:>13.2}",
            "all",
            all.errors_deg.len(),
            all.ade(),
            all.acc(5.0),
            all.acc(15.0),
            all.acc(30.0),
            all.flips(),
            all.ade_unflipped()
        );
        let _ = writeln!(s);
        let _ = writeln!(
            s,
            "Located pose of the evaluated idle trolleys (robot frame, front and rear as the geometry resolved them):"
        );
        let _ = writeln!(
            s,
            "{:<10} {:>8} {:>8} {:>12} {:>10} {:>9} {:>7} {:>7}",
            "visibility", "matched", "located", "pos. median", "pos. mean", "yaw mean", "yaw<=5", "yaw<=15"
        );
        let mut all: Vec<[f64; 2]> = vec![];
        for (b, name) in BUCKETS.iter().enumerate() {
            all.extend(&self.poses[b]);
            let _ = writeln!(s, "{}", pose_row(name, self.matched[b], &self.poses[b]));
        }
        let _ = writeln!(s, "{}", pose_row("all", self.matched.iter().sum(), &all));
        let _ = writeln!(s);
        let _ = writeln!(
            s,
            "Relabeling changed the answer in {} of {} matched {unit} (a keypoint given another label in {}, the yaw \
             flipped in {}, an outlier keypoint dropped in {}, decided by the detector's box in {}); position error \
             on those {unit} {:.3} m with it, {:.3} m without",
            self.relabelled,
            self.matched.iter().sum::<usize>(),
            self.moved,
            self.flipped,
            self.dropped,
            self.box_decided,
            mean(&self.relabel_err),
            mean(&self.plain_err)
        );
        let _ = writeln!(
            s,
            "Joints reported where the pose put them (one peak for two joints, or a joint's map responding beside \
             another's peak; not used for the position): {} on a visible joint within 0.1 x box, {} farther off; {} \
             on a hidden joint within 0.1 x box, {} elsewhere",
            self.placed[0], self.placed[1], self.placed[2], self.placed[3]
        );
        s
    }

    /// The same numbers as JSON (NaN as `null`).
    pub fn to_json(&self, names: &[String]) -> serde_json::Value {
        let det: Vec<serde_json::Value> = (0..2)
            .map(|c| {
                serde_json::json!({"class": names.get(c), "labelled": self.detection.gt[c],
                    "map50": nan_null(self.detection.map50(c)), "map50_95": nan_null(self.detection.map50_95(c))})
            })
            .collect();
        let kp: Vec<serde_json::Value> = (0..3)
            .map(|b| {
                let k = &self.keypoints[b];
                let r = |x: usize| nan_null(if k.n == 0 { f64::NAN } else { x as f64 / k.n as f64 });
                serde_json::json!({"visibility": BUCKETS[b], "frames": self.targets[b], "matched": self.matched[b],
                    "keypoints": k.n, "within_0.1_box": r(k.within_box), "within_6px_l1": r(k.within_6px),
                    "within_0.1_box_net_labels": r(k.within_box_net)})
            })
            .collect();
        let or: Vec<serde_json::Value> = (0..3)
            .map(|b| {
                let o = &self.orientation[b];
                serde_json::json!({"visibility": BUCKETS[b], "n": o.errors_deg.len(), "ade_deg": nan_null(o.ade()),
                    "acc5": nan_null(o.acc(5.0)), "acc15": nan_null(o.acc(15.0)), "acc30": nan_null(o.acc(30.0)),
                    "flips": o.flips(), "ade_unflipped_deg": nan_null(o.ade_unflipped())})
            })
            .collect();
        let located: Vec<serde_json::Value> = (0..3)
            .map(|b| {
                let [med, m, yaw, a5, a15] = pose_stats(&self.poses[b]);
                serde_json::json!({"visibility": BUCKETS[b], "matched": self.matched[b], "located": self.poses[b].len(),
                    "position_median_m": nan_null(med), "position_mean_m": nan_null(m), "yaw_mean_deg": nan_null(yaw),
                    "yaw_acc5": nan_null(a5), "yaw_acc15": nan_null(a15)})
            })
            .collect();
        serde_json::json!({"detector": det, "keypoints": kp, "orientation": or, "located": located,
            "relabeling": {"changed_frames": self.relabelled, "moved_frames": self.moved,
                "flipped_frames": self.flipped, "dropped_frames": self.dropped, "box_decided_frames": self.box_decided,
                "err_with_m": nan_null(mean(&self.relabel_err)),
                "err_without_m": nan_null(mean(&self.plain_err))},
            "placed_by_pose": {"visible_within_0.1_box": self.placed[0], "visible_farther": self.placed[1],
                "hidden_within_0.1_box": self.placed[2], "elsewhere": self.placed[3]}})
    }
}

/// Median of `v` (NaN when empty).
fn median(v: &[f64]) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    let mut v = v.to_vec();
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    }
}

/// The located-pose numbers of one bucket: position median and mean (m), yaw mean (deg),
/// and the shares within 5° and 15°.
fn pose_stats(poses: &[[f64; 2]]) -> [f64; 5] {
    let d: Vec<f64> = poses.iter().map(|p| p[0]).collect();
    let yaw = OrientationErrors { errors_deg: poses.iter().map(|p| p[1]).collect() };
    [median(&d), mean(&d), yaw.ade(), yaw.acc(5.0), yaw.acc(15.0)]
}

fn pose_row(name: &str, matched: usize, poses: &[[f64; 2]]) -> String {
    let [med, m, yaw, a5, a15] = pose_stats(poses);
    format!(
        "{:<10} {:>8} {:>8} {:>12.3} {:>10.3} {:>9.2} {:>7.3} {:>7.3}",
        name,
        matched,
        poses.len(),
        med,
        m,
        yaw,
        a5,
        a15
    )
}

fn nan_null(x: f64) -> serde_json::Value {
    if x.is_finite() {
        serde_json::json!(x)
    } else {
        serde_json::Value::Null
    }
}

/// The localisation sequence of one condition built from the networks' output, for
/// [`super::run_sequence`]: HPPS and Xiao get the same network keypoints.
pub fn sequence_from_net(condition: Condition, truths: &[Pose2], visible: &[usize], nets: &[NetFrame]) -> Sequence {
    let frames = truths
        .iter()
        .zip(visible)
        .zip(nets)
        .map(|((t, v), n)| {
            // The keypoints the position used: a joint the pipeline placed by its pose (on
            // another's peak, or guided by the pose) is no observation for either method.
            let (kps, orientation) = match &n.target {
                Some(tr) => {
                    let placed = |id: usize| tr.relabel.as_ref().is_some_and(|r| r.placed_by_pose(id));
                    (tr.keypoints.iter().filter(|k| !placed(k.id)).copied().collect(), tr.orientation.clone())
                }
                None => (vec![], vec![]),
            };
            Frame {
                truth: *t,
                hpps_kps: kps.clone(),
                xiao_kps: kps,
                xiao_confused: false,
                orientation,
                visible: *v,
            }
        })
        .collect();
    Sequence { condition, frames, obstacles: vec![], occupied: None }
}

/// One frame of the progressive approach: the distance to the target and the robot-frame
/// position and yaw errors of the per-frame estimate and of the tracked (MMAF) one.
#[derive(Clone, Copy, Debug)]
pub struct ApproachRow {
    /// Distance from the robot base to the target trolley's centre, metres.
    pub distance: f64,
    /// Whether any target keypoint was visible (v = 2).
    pub visible: bool,
    /// Per-frame estimate's error (position m, |yaw| rad); `None` without a pose.
    pub raw: Option<(f64, f64)>,
    /// Tracked (MMAF) estimate's error (position m, |yaw| rad); `None` without a track.
    pub filtered: Option<(f64, f64)>,
}

/// Errors of a robot-frame pose against the truth: (position m, |yaw| rad).
pub fn pose_error(p: &Pose2, truth: &Pose2) -> (f64, f64) {
    ((p.x - truth.x).hypot(p.y - truth.y), angle_diff(p.theta, truth.theta).abs())
}

/// The approach table by thirds of the distance (far, middle, close).
pub fn format_approach(rows: &[ApproachRow]) -> String {
    let mut s = String::new();
    let _ = writeln!(
        s,
        "{:<22} {:>7} {:>9} {:>21} {:>21} {:>9}",
        "approach (distance)", "frames", "visible", "per frame m / deg", "MMAF m / deg", "pose %"
    );
    for (label, part) in approach_thirds(rows) {
        let raw: Vec<(f64, f64)> = part.iter().filter_map(|r| r.raw).collect();
        let fil: Vec<(f64, f64)> = part.iter().filter_map(|r| r.filtered).collect();
        let vis = part.iter().filter(|r| r.visible).count();
        let with = part.iter().filter(|r| r.visible && r.filtered.is_some()).count();
        let cell = |v: &[(f64, f64)]| {
            let p: Vec<f64> = v.iter().map(|x| x.0).collect();
            let y: Vec<f64> = v.iter().map(|x| x.1.to_degrees()).collect();
            format!("{:.3}±{:.3} / {:.1}", mean(&p), std(&p), mean(&y))
        };
        let _ = writeln!(
            s,
            "{:<22} {:>7} {:>9} {:>21} {:>21} {:>8.0}%",
            label,
            part.len(),
            vis,
            cell(&raw),
            cell(&fil),
            if vis == 0 { f64::NAN } else { 100.0 * with as f64 / vis as f64 }
        );
    }
    s
}

fn approach_thirds(rows: &[ApproachRow]) -> Vec<(String, Vec<ApproachRow>)> {
    let n = rows.len();
    let mut out = vec![];
    for (i, name) in ["far third", "middle third", "closest third"].iter().enumerate() {
        let part: Vec<ApproachRow> = rows[i * n / 3..(i + 1) * n / 3].to_vec();
        if part.is_empty() {
            continue;
        }
        let (lo, hi) = part.iter().fold((f64::INFINITY, 0.0f64), |a, r| (a.0.min(r.distance), a.1.max(r.distance)));
        out.push((format!("{name} {lo:.1}-{hi:.1} m"), part));
    }
    let all = rows.to_vec();
    if !all.is_empty() {
        out.push(("all".to_string(), all));
    }
    out
}

/// The approach table as JSON, same parts as [`format_approach`] (NaN as `null`).
pub fn approach_json(rows: &[ApproachRow]) -> serde_json::Value {
    let parts: Vec<serde_json::Value> = approach_thirds(rows)
        .into_iter()
        .map(|(label, part)| {
            let f = |g: &dyn Fn(&ApproachRow) -> Option<(f64, f64)>, k: usize| {
                let v: Vec<f64> =
                    part.iter().filter_map(g).map(|x| if k == 0 { x.0 } else { x.1.to_degrees() }).collect();
                nan_null(mean(&v))
            };
            let vis = part.iter().filter(|r| r.visible).count();
            let with = part.iter().filter(|r| r.visible && r.filtered.is_some()).count();
            serde_json::json!({"part": label, "frames": part.len(), "visible": vis, "with_pose": with,
                "raw_pos_m": f(&|r| r.raw, 0), "raw_yaw_deg": f(&|r| r.raw, 1),
                "mmaf_pos_m": f(&|r| r.filtered, 0), "mmaf_yaw_deg": f(&|r| r.filtered, 1)})
        })
        .collect();
    serde_json::json!(parts)
}

/// One entry per approach frame (distance, per-frame and filtered errors), so that a bad third
/// in [`approach_json`] can be traced to the frames that made it.
pub fn approach_frames_json(rows: &[ApproachRow]) -> serde_json::Value {
    let err = |e: Option<(f64, f64)>, k: usize| e.map(|x| if k == 0 { x.0 } else { x.1.to_degrees() });
    let frames: Vec<serde_json::Value> = rows
        .iter()
        .enumerate()
        .map(|(k, r)| {
            serde_json::json!({"frame": k, "distance_m": r.distance, "visible": r.visible,
                "raw_pos_m": err(r.raw, 0), "raw_yaw_deg": err(r.raw, 1),
                "mmaf_pos_m": err(r.filtered, 0), "mmaf_yaw_deg": err(r.filtered, 1)})
        })
        .collect();
    serde_json::json!(frames)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ap_is_yolov5s_ceiling_for_perfect_detections_and_drops_with_a_false_positive() {
        let cfg = SynthConfig::default();
        let scene = condition_scene(Condition::OccupiedTrolley, 3);
        let tf = render_condition_frame(&cfg, &scene, 0, 0.4, 10.0);
        let labels = &tf.rendered.labels;
        let dets: Vec<NetDetection> = labels
            .trolleys
            .iter()
            .filter(|t| t.labelled)
            .filter_map(|t| t.bbox_visible.map(|b| NetDetection { class: t.occupied as usize, conf: 0.9, bbox: b }))
            .collect();
        assert_eq!(dets.len(), 2, "one idle and one occupied trolley in view");
        let mut t = DetectionTally::default();
        t.add(labels, &dets);
        // 0.995: YOLOv5's integration closes the envelope at (1, 0).
        assert!((t.map50(0) - 0.995).abs() < 1e-12 && (t.map50_95(1) - 0.995).abs() < 1e-12);
        let mut wrong = dets.clone();
        wrong.push(NetDetection { class: 0, conf: 0.95, bbox: [0.0, 0.0, 20.0, 20.0] });
        let mut t2 = DetectionTally::default();
        t2.add(labels, &wrong);
        assert!(t2.map50(0) < 0.6, "{}", t2.map50(0));
        // The evaluated trolley is the idle one.
        assert!(!tf.target_label().occupied);
    }

    #[test]
    fn ap_matches_evaluate_py_on_a_curve_that_stops_short_of_full_recall() {
        // Four trolleys; detections by confidence: TP, FP, TP, TP, FP (recall 0.75 at most).
        // 0.698 is `tools/train/evaluate.py`'s `average_precision` on the same flags (numpy
        // interp + trapezoid); COCO's step sampling would give 0.629.
        let mut t = DetectionTally::default();
        t.gt[0] = 4;
        let flags = [(0.9, true), (0.8, false), (0.7, true), (0.6, true), (0.5, false)];
        t.dets[0] = flags.iter().map(|&(c, tp)| (c, [tp; 10])).collect();
        assert!((t.ap(0, 0) - 0.698).abs() < 1e-12, "{}", t.ap(0, 0));
        assert!(t.ap(1, 0).is_nan(), "no labelled trolley of class 1");
    }

    #[test]
    fn keypoint_criteria_count_hits() {
        let cfg = SynthConfig::default();
        let scene = condition_scene(Condition::NoOcclusion, 4);
        let tf = render_condition_frame(&cfg, &scene, 0, 0.4, 10.0);
        let t = tf.target_label();
        let kps: Vec<KeypointObs> =
            t.keypoints.iter().enumerate().map(|(j, k)| KeypointObs::new(j, k.u + 5.0, k.v, 1.0)).collect();
        let vis = t.keypoints.iter().filter(|k| k.visibility == 2).count();
        assert!(vis >= 3, "{vis} visible keypoints");
        let net = NetFrame {
            detections: vec![],
            target: Some(NetTrolley { keypoints: kps, ..Default::default() }),
        };
        let mut tally = PerceptionTally::default();
        tally.add(&tf, &net);
        let b = bucket(t.visible_fraction);
        assert_eq!(tally.keypoints[b].n, vis);
        assert_eq!(tally.keypoints[b].within_6px, vis, "5 px off passes the 6 px L1 criterion");
        let far: Vec<KeypointObs> =
            t.keypoints.iter().enumerate().map(|(j, k)| KeypointObs::new(j, k.u + 4.0, k.v + 4.0, 1.0)).collect();
        let mut tally = PerceptionTally::default();
        tally.add(
            &tf,
            &NetFrame {
                detections: vec![],
                target: Some(NetTrolley { keypoints: far, ..Default::default() }),
            },
        );
        assert_eq!(tally.keypoints[b].within_6px, 0, "4 + 4 px off fails it");
    }

    #[test]
    fn flips_are_counted_apart_from_the_ade_of_the_rest() {
        let o = OrientationErrors { errors_deg: vec![1.0, 3.0, 176.0, 2.0, 91.0, 90.0] };
        assert_eq!(o.flips(), 2, "over 90 degrees only");
        assert!((o.ade_unflipped() - 24.0).abs() < 1e-12, "{}", o.ade_unflipped());
        assert!((o.ade() - 60.5).abs() < 1e-12);
        assert!(OrientationErrors::default().ade_unflipped().is_nan());
    }
}
