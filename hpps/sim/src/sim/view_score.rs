//! How well the networks saw the target in each camera view of a closed-loop
//! approach, by range: the view itself against the truth at capture, before any
//! filtering. It shows from which range a set of weights can be trusted (what
//! `--min-range` should be) without reading the docking table backwards.
use super::report::quantile;
use crate::eval::pipeline::FLIP_DEG;
use hpps::pose::{angle_diff, Pose2};

/// A located pose farther than this from the truth is another object, not the target.
pub const MATCH_RADIUS: f64 = 1.0;

/// Range bands of the table, m: [edge k, edge k+1).
pub const BANDS: [f64; 6] = [0.0, 1.0, 1.5, 2.5, 4.0, f64::INFINITY];

/// One delivered camera view scored against the true target pose at capture.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ViewScore {
    /// True distance from the robot base to the target's centre, m.
    pub range: f64,
    /// Centre error (m) and absolute yaw error (rad) of the located idle trolley
    /// nearest the truth; `None` when none lay within [`MATCH_RADIUS`].
    pub error: Option<(f64, f64)>,
}

impl ViewScore {
    /// Scores the idle trolleys located in one view (robot frame) against the
    /// truth (robot frame).
    pub fn new(truth: &Pose2, located: &[Pose2]) -> ViewScore {
        let best = located
            .iter()
            .map(|q| (q.distance(truth), angle_diff(q.theta, truth.theta).abs()))
            .min_by(|a, b| a.0.total_cmp(&b.0));
        ViewScore {
            range: truth.x.hypot(truth.y),
            error: best.filter(|e| e.0 < MATCH_RADIUS),
        }
    }
}

/// One row of the by-range table.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct RangeRow {
    /// Band edges, m.
    pub from_m: f64,
    /// Upper edge (infinite for the last band).
    pub to_m: f64,
    /// Views whose true range falls in the band.
    pub views: usize,
    /// Share of them with the target located within [`MATCH_RADIUS`].
    pub located: f64,
    /// Median centre error of the located ones, m (NaN when none).
    pub centre_median_m: f64,
    /// Median yaw error of the located ones, degrees.
    pub yaw_median_deg: f64,
    /// Share of the located ones turned by more than 90° (front and rear swapped).
    pub flipped: f64,
}

/// The views grouped by [`BANDS`]; empty bands are left out.
pub fn by_range(views: &[ViewScore]) -> Vec<RangeRow> {
    BANDS
        .windows(2)
        .filter_map(|b| {
            let inside: Vec<&ViewScore> = views.iter().filter(|v| v.range >= b[0] && v.range < b[1]).collect();
            if inside.is_empty() {
                return None;
            }
            let errs: Vec<(f64, f64)> = inside.iter().filter_map(|v| v.error).collect();
            let centre: Vec<f64> = errs.iter().map(|e| e.0).collect();
            let yaw: Vec<f64> = errs.iter().map(|e| e.1.to_degrees()).collect();
            let flipped = yaw.iter().filter(|y| **y > FLIP_DEG).count();
            Some(RangeRow {
                from_m: b[0],
                to_m: b[1],
                views: inside.len(),
                located: errs.len() as f64 / inside.len() as f64,
                centre_median_m: quantile(&centre, 0.5),
                yaw_median_deg: quantile(&yaw, 0.5),
                flipped: if errs.is_empty() { f64::NAN } else { flipped as f64 / errs.len() as f64 },
            })
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::PI;

    #[test]
    fn scores_the_nearest_located_pose_and_ignores_other_objects() {
        let truth = Pose2::new(3.0, 4.0, 0.2);
        let s = ViewScore::new(&truth, &[Pose2::new(6.0, 4.0, 0.2), Pose2::new(3.1, 4.0, 0.2 + PI)]);
        assert!((s.range - 5.0).abs() < 1e-12);
        let (c, y) = s.error.unwrap();
        assert!((c - 0.1).abs() < 1e-12 && (y - PI).abs() < 1e-12);
        assert_eq!(ViewScore::new(&truth, &[Pose2::new(6.0, 4.0, 0.2)]).error, None, "3 m off is not the target");
        assert_eq!(ViewScore::new(&truth, &[]).error, None);
    }

    #[test]
    fn groups_views_by_range_band() {
        let v = |range: f64, e: Option<(f64, f64)>| ViewScore { range, error: e };
        let rows = by_range(&[
            v(0.9, Some((0.5, PI))),
            v(0.95, None),
            v(3.0, Some((0.02, 0.01))),
            v(3.5, Some((0.04, 0.03))),
            v(3.9, Some((0.06, 2.0))),
        ]);
        assert_eq!(rows.len(), 2, "empty bands are left out");
        assert_eq!((rows[0].from_m, rows[0].to_m, rows[0].views), (0.0, 1.0, 2));
        assert_eq!((rows[0].located, rows[0].centre_median_m, rows[0].flipped), (0.5, 0.5, 1.0));
        assert_eq!((rows[1].from_m, rows[1].views, rows[1].centre_median_m), (2.5, 3, 0.04));
        assert!((rows[1].flipped - 1.0 / 3.0).abs() < 1e-12);
        assert!((rows[1].yaw_median_deg - 0.03f64.to_degrees()).abs() < 1e-9);
    }
}
