//! The range gate judges a view by the closer of its own range and the estimate's: a wrong
//! close-up view that puts the trolley farther off than it is must not pass as a far view.
use hpps::filter::{MmafParams, WorldFilter};
use hpps::pose::{angle_diff, Pose2};
use hpps::tracker::{Tracker, TrackerParams};
use std::f64::consts::PI;

/// The robot's views on a straight drive toward `trolley` until 1 m from it: under
/// `min_range` each view is 0.5 m too far and turned by π (as the approach loop's stand-in
/// for the networks), so from 1.0–1.5 m it reads as 1.5–2.0 m.
fn views(trolley: Pose2) -> Vec<(Pose2, Pose2, bool)> {
    (0..=50)
        .map(|k| {
            let robot = Pose2::new(trolley.x - 6.0 + 0.1 * k as f64, trolley.y, 0.0);
            let obs = robot.between(&trolley);
            let close = obs.x.hypot(obs.y) < MmafParams::DEFAULT.min_range;
            let seen = if close { Pose2::new(obs.x + 0.5, obs.y, obs.theta + PI) } else { obs };
            (robot, seen, close)
        })
        .collect()
}

#[test]
fn a_close_view_that_reads_far_does_not_move_the_world_filter() {
    let trolley = Pose2::new(7.0, 0.5, -0.3);
    let mut wf = WorldFilter::new(MmafParams::default());
    let vs = views(trolley);
    assert!(vs.iter().any(|(_, s, close)| *close && s.x.hypot(s.y) >= MmafParams::DEFAULT.min_range));
    for (k, (robot, seen, close)) in vs.into_iter().enumerate() {
        let e = wf.push(seen, robot);
        assert!(
            e.distance(&trolley) < 1e-6 && angle_diff(e.theta, trolley.theta).abs() < 1e-6,
            "view {k} (close {close}): {e:?}"
        );
    }
    assert_eq!(wf.held_close(), 5);
}

#[test]
fn a_close_view_that_reads_far_does_not_move_a_track() {
    let trolley = Pose2::new(7.0, 0.5, -0.3);
    let mut tr = Tracker::new(TrackerParams::default());
    for (k, (robot, seen, close)) in views(trolley).into_iter().enumerate() {
        tr.update(robot, &[seen]);
        assert_eq!(tr.tracks().len(), 1);
        let p = tr.tracks()[0].pose;
        assert!(
            p.distance(&trolley) < 1e-6 && angle_diff(p.theta, trolley.theta).abs() < 1e-6,
            "view {k} (close {close}): {p:?}"
        );
    }
}
