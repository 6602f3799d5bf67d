//! Resolving the trolley's symmetric keypoint labels with geometry. The trolley is nearly
//! mirror-symmetric, so a keypoint net can swap (or a swap-invariant net leaves unassigned)
//! the left and right joint of each pair, and the orientation net can point front for rear.
//! Each keypoint gives its own centre estimate; a wrong labelling makes them disagree. Among
//! the relabelings (each mirror pair swapped or not) × (yaw or yaw + π), [`resolve`] keeps the
//! one whose per-keypoint centres agree best with each other and with the orientation
//! (a flip costs (π/σ)², so a sharp orientation peak is not overturned), then drops keypoints
//! whose centre is an outlier.
use crate::camera::CameraSetup;
use crate::geometry::{screen_keypoints, yaw_to_robot, GeometryParams, KeypointObs, YawInput};
use crate::pose::wrap_angle;
use crate::trolley::TrolleyModel;
use glam::DVec3;
use std::f64::consts::PI;

/// Spread (m) of the per-keypoint centres that costs as much as a 1σ orientation disagreement.
pub const CENTRE_SIGMA: f64 = 0.08;
/// A keypoint whose centre is farther than this from the others' (m) is dropped.
pub const OUTLIER_DIST: f64 = 0.3;

/// What [`resolve`] chose.
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Relabeling {
    /// Mirror pairs (model ids) whose labels were swapped.
    pub swapped: Vec<(usize, usize)>,
    /// Whether the yaw was turned by π.
    pub flipped: bool,
    /// Model ids (after relabeling) dropped as outliers.
    pub dropped: Vec<usize>,
    /// Weighted RMS distance of the per-keypoint centres from their mean, chosen labelling (m).
    pub spread: f64,
}

impl Relabeling {
    /// Whether the answer differs from the network's own labels and yaw.
    pub fn changed(&self) -> bool {
        !self.swapped.is_empty() || self.flipped || !self.dropped.is_empty()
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

/// Weighted centre spread of ground points `pts` (model id, base-frame point, weight) for the
/// trolley yaw `theta`: (mean centre, weighted mean squared distance, per-point centres).
fn centres(model: &TrolleyModel, pts: &[(usize, DVec3, f64)], theta: f64) -> ([f64; 2], f64, Vec<[f64; 2]>) {
    let (s, c) = theta.sin_cos();
    let cs: Vec<[f64; 2]> = pts
        .iter()
        .map(|&(id, x, _)| {
            let y = &model.keypoints[id];
            [x.x - (c * y.x - s * y.y), x.y - (s * y.x + c * y.y)]
        })
        .collect();
    let w: f64 = pts.iter().map(|p| p.2).sum();
    let m = [
        cs.iter().zip(pts).map(|(q, p)| p.2 * q[0]).sum::<f64>() / w,
        cs.iter().zip(pts).map(|(q, p)| p.2 * q[1]).sum::<f64>() / w,
    ];
    let var = cs.iter().zip(pts).map(|(q, p)| p.2 * ((q[0] - m[0]).powi(2) + (q[1] - m[1]).powi(2))).sum::<f64>() / w;
    (m, var, cs)
}

/// Chooses the labelling and yaw; returns the relabelled keypoints (outliers removed), the
/// yaw input to use and what was done. Keypoints that fail the geometry's own guards are
/// passed on unchanged, so `locate` still reports why.
pub fn resolve(
    setup: &CameraSetup,
    model: &TrolleyModel,
    kps: &[KeypointObs],
    yaw: &YawInput,
    p: &GeometryParams,
) -> (Vec<KeypointObs>, YawInput, Relabeling) {
    let none = Relabeling {
        swapped: vec![],
        flipped: false,
        dropped: vec![],
        spread: 0.0,
    };
    let outcomes = screen_keypoints(setup, model, kps, p);
    let good: Vec<(usize, usize, DVec3, f64)> = outcomes
        .iter()
        .enumerate()
        .filter_map(|(i, o)| o.result.ok().map(|x| (i, o.id, x, kps[i].conf.max(1e-3))))
        .collect();
    if good.len() < 2 || !yaw.yaw.is_finite() {
        return (kps.to_vec(), *yaw, none);
    }
    let pairs = mirror_pairs(model);
    let swap_id = |id: usize, mask: usize| -> usize {
        for (b, &(a, c)) in pairs.iter().enumerate() {
            if mask >> b & 1 == 1 {
                if id == a {
                    return c;
                }
                if id == c {
                    return a;
                }
            }
        }
        id
    };
    let w: f64 = good.iter().map(|g| g.3).sum();
    let centroid =
        [good.iter().map(|g| g.3 * g.2.x).sum::<f64>() / w, good.iter().map(|g| g.3 * g.2.y).sum::<f64>() / w];
    let theta0 = yaw_to_robot(setup, yaw, centroid);
    let sigma = yaw.sigma.max(1e-3);
    let mut best: Option<(f64, usize, bool)> = None;
    for mask in 0..(1usize << pairs.len()) {
        // A swap needs at least one keypoint of that pair, or it is the same hypothesis.
        let relevant = pairs
            .iter()
            .enumerate()
            .all(|(b, &(a, c))| mask >> b & 1 == 0 || good.iter().any(|g| g.1 == a || g.1 == c));
        if !relevant {
            continue;
        }
        let ids: Vec<usize> = good.iter().map(|g| swap_id(g.1, mask)).collect();
        let mut seen = vec![false; model.len()];
        if ids.iter().any(|&i| std::mem::replace(&mut seen[i], true)) {
            continue; // two keypoints on one label
        }
        let pts: Vec<(usize, DVec3, f64)> = good.iter().zip(&ids).map(|(g, &id)| (id, g.2, g.3)).collect();
        for flip in [false, true] {
            let th = wrap_angle(theta0 + if flip { PI } else { 0.0 });
            let (_, var, _) = centres(model, &pts, th);
            let cost = var / (CENTRE_SIGMA * CENTRE_SIGMA)
                + if flip { (PI / sigma).powi(2) } else { 0.0 }
                + 1e-9 * mask.count_ones() as f64;
            if best.is_none_or(|b| cost < b.0) {
                best = Some((cost, mask, flip));
            }
        }
    }
    let Some((_, mask, flip)) = best else { return (kps.to_vec(), *yaw, none) };
    let theta = wrap_angle(theta0 + if flip { PI } else { 0.0 });
    let mut pts: Vec<(usize, usize, DVec3, f64)> = good.iter().map(|g| (g.0, swap_id(g.1, mask), g.2, g.3)).collect();
    // Outliers: a keypoint whose centre is far from the mean of the others.
    let mut dropped = vec![];
    while pts.len() >= 3 {
        let simple: Vec<(usize, DVec3, f64)> = pts.iter().map(|q| (q.1, q.2, q.3)).collect();
        let (_, _, cs) = centres(model, &simple, theta);
        let mut worst: Option<(usize, f64)> = None;
        for i in 0..pts.len() {
            let (mut mx, mut my, mut ww) = (0.0, 0.0, 0.0);
            for (j, q) in pts.iter().enumerate() {
                if j != i {
                    mx += q.3 * cs[j][0];
                    my += q.3 * cs[j][1];
                    ww += q.3;
                }
            }
            let d = (cs[i][0] - mx / ww).hypot(cs[i][1] - my / ww);
            if worst.is_none_or(|b| d > b.1) {
                worst = Some((i, d));
            }
        }
        match worst {
            Some((i, d)) if d > OUTLIER_DIST => dropped.push(pts.remove(i).1),
            _ => break,
        }
    }
    let simple: Vec<(usize, DVec3, f64)> = pts.iter().map(|q| (q.1, q.2, q.3)).collect();
    let (_, var, _) = centres(model, &simple, theta);
    let kept: std::collections::HashMap<usize, usize> = pts.iter().map(|q| (q.0, q.1)).collect();
    let screened_out: Vec<usize> = (0..kps.len()).filter(|i| !good.iter().any(|g| g.0 == *i)).collect();
    let mut out: Vec<KeypointObs> = vec![];
    for (i, k) in kps.iter().enumerate() {
        if let Some(&id) = kept.get(&i) {
            out.push(KeypointObs { id, ..*k });
        } else if screened_out.contains(&i) {
            out.push(*k);
        }
    }
    let swapped: Vec<(usize, usize)> =
        pairs.iter().enumerate().filter(|(b, _)| mask >> b & 1 == 1).map(|(_, p)| *p).collect();
    let yaw_out = YawInput {
        yaw: wrap_angle(yaw.yaw + if flip { PI } else { 0.0 }),
        ..*yaw
    };
    (out, yaw_out, Relabeling { swapped, flipped: flip, dropped, spread: var.sqrt() })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::{locate, project_trolley, YawFrame};
    use crate::pose::{angle_diff, Pose2};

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
        assert_eq!(r.swapped, vec![(0, 1), (4, 5)]);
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
}
