//! MMAF: wrap-around of θ, outlier rejection, fallback, and the world-frame filter
//! with odometry; the multi-trolley tracker.
use hpps::filter::{Mmaf, MmafParams, WorldFilter};
use hpps::pose::{angle_diff, Pose2};
use hpps::rng::Rng;
use hpps::tracker::{Tracker, TrackerParams};
use std::f64::consts::PI;

#[test]
fn theta_wraps_without_jump() {
    let mut f = Mmaf::new(MmafParams { window: 8, z_threshold: 2.0, ..MmafParams::default() });
    let mut out = Pose2::default();
    // Angles straddling ±π: naive averaging would give ~0.
    for i in 0..8 {
        let th = if i % 2 == 0 { PI - 0.02 } else { -PI + 0.02 };
        out = f.push(Pose2::new(1.0, 2.0, th));
    }
    assert!(angle_diff(out.theta, PI).abs() < 1e-9, "got {}", out.theta);
    // And around 0/2π.
    let mut f = Mmaf::new(MmafParams { window: 8, z_threshold: 2.0, ..MmafParams::default() });
    for th in [0.03, 2.0 * PI - 0.03, 0.01, -0.01] {
        out = f.push(Pose2::new(0.0, 0.0, th));
    }
    assert!(angle_diff(out.theta, 0.0).abs() < 1e-9, "got {}", out.theta);
    assert_eq!(f.last_inliers(), 4);
}

#[test]
fn rejects_outliers_in_every_component() {
    for comp in 0..3 {
        let mut f = Mmaf::new(MmafParams { window: 10, z_threshold: 2.0, ..MmafParams::default() });
        let mut rng = Rng::new(comp as u64);
        for _ in 0..9 {
            f.push(Pose2::new(3.0 + 0.01 * rng.normal(), -1.0 + 0.01 * rng.normal(), 0.5 + 0.01 * rng.normal()));
        }
        let mut bad = Pose2::new(3.0, -1.0, 0.5);
        match comp {
            0 => bad.x += 2.0,
            1 => bad.y -= 2.0,
            _ => bad.theta += PI, // a front/back flip
        }
        let out = f.push(bad);
        // The outlier is out; a few good samples beyond 2σ may be dropped too.
        assert!((6..=9).contains(&f.last_inliers()), "component {comp}: {}", f.last_inliers());
        assert!((out.x - 3.0).abs() < 0.02 && (out.y + 1.0).abs() < 0.02, "{out:?}");
        assert!(angle_diff(out.theta, 0.5).abs() < 0.02, "{out:?}");
    }
}

#[test]
fn window_slides_and_single_sample_is_returned() {
    let mut f = Mmaf::new(MmafParams { window: 3, z_threshold: 1.0, ..MmafParams::default() });
    let first = f.push(Pose2::new(5.0, 5.0, 1.0));
    assert_eq!(first, Pose2::new(5.0, 5.0, 1.0));
    for _ in 0..3 {
        f.push(Pose2::new(1.0, 1.0, 0.0));
    }
    assert_eq!(f.len(), 3);
    assert_eq!(f.estimate().unwrap(), Pose2::new(1.0, 1.0, 0.0), "old sample left the window");
}

#[test]
fn falls_back_to_latest_when_no_inlier() {
    // With Θz below every |z| (two distinct points: both z = 1), nothing is an inlier.
    let mut f = Mmaf::new(MmafParams { window: 2, z_threshold: 0.5, ..MmafParams::default() });
    f.push(Pose2::new(0.0, 0.0, 0.0));
    let out = f.push(Pose2::new(1.0, 1.0, 0.2));
    assert_eq!(f.last_inliers(), 0);
    assert_eq!(out, Pose2::new(1.0, 1.0, 0.2));
}

#[test]
fn world_frame_filter_follows_odometry() {
    // A static trolley; the robot drives toward it while turning. Observations in
    // the robot frame change every step, the world estimate must not.
    let trolley_world = Pose2::new(6.0, 1.0, 2.5);
    let mut wf = WorldFilter::new(MmafParams { window: 6, z_threshold: 2.0, ..MmafParams::default() });
    let mut robot = Pose2::new(0.0, 0.0, 0.1);
    let mut rng = Rng::new(9);
    let mut last_robot_frame = None;
    for step in 0..40 {
        robot = robot.compose(&Pose2::new(0.1, 0.0, 0.01));
        let mut obs = robot.between(&trolley_world);
        obs.x += 0.02 * rng.normal();
        obs.y += 0.02 * rng.normal();
        obs.theta += 0.02 * rng.normal();
        let w = wf.push(obs, robot);
        if step > 5 {
            assert!(w.distance(&trolley_world) < 0.05, "step {step}: {w:?}");
            assert!(angle_diff(w.theta, trolley_world.theta).abs() < 0.05);
        }
        last_robot_frame = wf.in_robot_frame(robot);
    }
    let rf = last_robot_frame.unwrap();
    let truth = robot.between(&trolley_world);
    assert!(rf.distance(&truth) < 0.05 && angle_diff(rf.theta, truth.theta).abs() < 0.05);
}

#[test]
fn tracker_associates_creates_loses_and_picks_target() {
    let params = TrackerParams { gate: 0.6, min_hits: 3, max_misses: 4, ..Default::default() };
    let mut tr = Tracker::new(params);
    let near = Pose2::new(3.0, 0.5, 0.0);
    let far = Pose2::new(6.0, -1.0, 1.0);
    let robot = Pose2::IDENTITY;
    let mut rng = Rng::new(1);
    let jitter = |p: &Pose2, rng: &mut Rng| Pose2::new(p.x + 0.03 * rng.normal(), p.y + 0.03 * rng.normal(), p.theta);
    for _ in 0..5 {
        let dets = [jitter(&far, &mut rng), jitter(&near, &mut rng)];
        tr.update(robot, &dets);
    }
    assert_eq!(tr.tracks().len(), 2, "one track per trolley");
    let target = tr.target().expect("a confirmed target");
    assert!(target.pose.distance(&near) < 0.1, "the nearest trolley is the target");
    let target_id = target.id;
    // A single false detection makes a tentative track that dies on its first misses.
    tr.update(robot, &[near, far, Pose2::new(4.5, 2.0, 0.0)]);
    assert_eq!(tr.tracks().len(), 3);
    tr.update(robot, &[near, far]);
    tr.update(robot, &[near, far]);
    assert_eq!(tr.tracks().len(), 2);
    assert_eq!(tr.target().unwrap().id, target_id, "target is kept");
    // The near trolley leaves (collected by someone): after max_misses it is lost
    // and the far one becomes the target.
    for _ in 0..6 {
        tr.update(robot, &[far]);
    }
    assert_eq!(tr.tracks().len(), 1);
    assert!(tr.target().unwrap().pose.distance(&far) < 0.1);
    // Out-of-view tracks are not charged misses.
    for _ in 0..10 {
        tr.update_with_visibility(robot, &[], |_| false);
    }
    assert_eq!(tr.tracks().len(), 1);
    // Robot frame output.
    let robot2 = Pose2::new(1.0, 0.0, PI / 2.0);
    let rel = tr.target_in_robot_frame(robot2).unwrap();
    assert!(rel.distance(&robot2.between(&far)) < 0.1);
}

#[test]
fn a_trolley_seen_from_the_first_frame_is_the_target_at_once_a_late_one_after_min_hits() {
    let params = TrackerParams { min_hits: 3, ..Default::default() };
    let trolley = Pose2::new(5.0, 0.5, 0.2);
    let mut tr = Tracker::new(params);
    tr.update(Pose2::IDENTITY, &[trolley]);
    assert!(tr.target().is_some_and(|t| t.pose.distance(&trolley) < 1e-9), "matched in every frame so far");
    // A tracker that saw nothing at first waits for min_hits, as any tracker after its start.
    let mut late = Tracker::new(params);
    late.update(Pose2::IDENTITY, &[]);
    for k in 1..=3 {
        late.update(Pose2::IDENTITY, &[trolley]);
        assert_eq!(late.target().is_some(), k >= 3, "hit {k}");
    }
    // A second trolley appearing later is not eligible before min_hits either.
    let other = Pose2::new(3.0, -1.0, 0.0);
    tr.release_target();
    tr.update(Pose2::IDENTITY, &[other]);
    assert!(tr.target().is_none(), "one hit in the tracker's second frame");
}

#[test]
fn a_target_started_on_wrong_views_passes_to_the_track_that_sees_the_trolley() {
    // Seed 102 of `hpps eval-pipeline` with the round-4 detector: the first views from 7.5 m put
    // the trolley 0.45 m aside, a duplicate box kept that track fed one frame more, and the right
    // views then made a second track beside it while the first stayed the target, missed, for
    // max_misses frames.
    let params = TrackerParams::default();
    let trolley = Pose2::new(7.0, 1.0, 0.4);
    let aside = Pose2::new(7.0, 0.55, 0.4);
    let mut tr = Tracker::new(params);
    for _ in 0..3 {
        tr.update(Pose2::IDENTITY, &[aside]);
    }
    tr.update(Pose2::IDENTITY, &[Pose2::new(7.05, 0.6, 0.4), trolley]);
    assert!(tr.target().unwrap().pose.distance(&aside) < 0.1, "the wrong track is still fed");
    tr.update(Pose2::IDENTITY, &[trolley]);
    let t = tr.target().expect("a target");
    assert!(t.pose.distance(&trolley) < 1e-6, "the target follows the views: {:?}", t.pose);
    assert_eq!(tr.tracks().len(), 1, "the two tracks were one trolley");
    // Two trolleys farther apart than the gate stay two tracks when one of them is missed.
    let other = Pose2::new(7.0, 1.0 + params.gate + 0.05, 0.4);
    tr.update(Pose2::IDENTITY, &[trolley, other]);
    tr.update(Pose2::IDENTITY, &[trolley, other]);
    tr.update(Pose2::IDENTITY, &[trolley, other]);
    tr.update(Pose2::IDENTITY, &[trolley]);
    assert_eq!(tr.tracks().len(), 2);
}

#[test]
fn a_start_up_target_on_a_flipped_first_view_passes_to_the_track_of_the_right_views() {
    // eval-pipeline seed 108: the first view from 7.5 m is flipped and its centre 0.65 m off,
    // the second is half-way (so it joins that track, whose tie keeps the first heading),
    // and the right views from the third on are beyond the gate of that estimate.
    let mut tr = Tracker::new(TrackerParams::default());
    let trolley = Pose2::new(7.0, 1.0, 0.4);
    tr.update(Pose2::IDENTITY, &[Pose2::new(6.4, 0.75, 0.4 + std::f64::consts::PI)]);
    tr.update(Pose2::IDENTITY, &[Pose2::new(6.75, 0.9, 0.9)]);
    tr.update(Pose2::IDENTITY, &[trolley]);
    let t = tr.target().expect("a target");
    assert!(t.pose.distance(&trolley) < 1e-9, "the flipped start-up track kept the target: {:?}", t.pose);
    tr.update(Pose2::IDENTITY, &[trolley]);
    assert!(tr.target().is_some_and(|t| t.pose.distance(&trolley) < 1e-9));
    // A confirmed target is kept through a miss, as before.
    for _ in 0..3 {
        tr.update(Pose2::IDENTITY, &[trolley]);
    }
    let id = tr.target().map(|t| t.id);
    tr.update(Pose2::IDENTITY, &[Pose2::new(7.0, 2.5, 0.4)]);
    assert_eq!(tr.target().map(|t| t.id), id);
}

#[test]
fn max_age_drops_stale_observations() {
    let mut f = Mmaf::new(MmafParams { window: 5, z_threshold: 2.0, ..MmafParams::default() }).with_max_age(0.5);
    for i in 0..5 {
        f.push_at(i as f64 * 0.1, Pose2::new(1.0, 0.0, 0.0));
    }
    // Seen again 2 s later, 3 m away: the old samples are gone, not averaged in.
    let out = f.push_at(2.5, Pose2::new(4.0, 0.0, 0.0));
    assert_eq!(f.len(), 1);
    assert_eq!(out, Pose2::new(4.0, 0.0, 0.0));
}

#[test]
fn a_front_rear_flip_does_not_pass_until_it_is_the_majority() {
    let mut f = Mmaf::new(MmafParams { window: 5, z_threshold: 1.5, ..MmafParams::default() });
    let ok = |t: f64| Pose2::new(3.0, 0.1, 0.5 + t);
    f.push(ok(0.0));
    f.push(ok(0.01));
    // The net reads the handle end as the front: θ + π, and a centre off by the relabeling.
    let flipped = Pose2::new(3.2, 0.1, 0.5 + std::f64::consts::PI);
    let out = f.push(flipped);
    assert!(angle_diff(out.theta, 0.505).abs() < 0.02, "flip passed: {out:?}");
    assert!((out.x - 3.0).abs() < 1e-9);
    // Even one flip against one good observation: the older heading stands.
    let mut g = Mmaf::new(MmafParams { window: 5, z_threshold: 1.5, ..MmafParams::default() });
    g.push(ok(0.0));
    assert!(angle_diff(g.push(flipped).theta, 0.5).abs() < 1e-9);
    // A real, persistent reversal takes over once it is the majority.
    let mut out = flipped;
    for _ in 0..3 {
        out = f.push(flipped);
    }
    assert!(angle_diff(out.theta, flipped.theta).abs() < 1e-9, "{out:?}");
}

/// The robot drives straight at a trolley; `bad(step, range)` views are off by 0.6 m and
/// turned by π, as the bundled networks' close-up views are.
fn approach(wf: &mut WorldFilter, trolley: Pose2, bad: impl Fn(usize, f64) -> bool) -> Vec<Pose2> {
    let mut out = vec![];
    for step in 0..36 {
        let robot = Pose2::new(0.18 * step as f64, 0.0, 0.0);
        let mut obs = robot.between(&trolley);
        if bad(step, obs.x.hypot(obs.y)) {
            obs = Pose2::new(obs.x - 0.6, obs.y, obs.theta + PI);
        }
        out.push(wf.push(obs, robot));
    }
    out
}

#[test]
fn close_views_do_not_move_an_estimate_made_from_afar() {
    let trolley = Pose2::new(6.8, 0.3, 0.4);
    let p = MmafParams::default();
    // Every view under 2.4 m is wrong.
    let mut wf = WorldFilter::new(p);
    let est = approach(&mut wf, trolley, |_, r| r < 2.4);
    assert!(wf.held_close() > 0);
    for (i, e) in est.iter().enumerate() {
        assert!(e.distance(&trolley) < 1e-9 && angle_diff(e.theta, trolley.theta).abs() < 1e-9, "step {i}: {e:?}");
    }
    // Admitting every view, the close ones take over the window.
    let mut all = WorldFilter::new(MmafParams { min_range: 0.0, ..p });
    let last = *approach(&mut all, trolley, |_, r| r < 2.4).last().unwrap();
    assert_eq!(all.held_close(), 0);
    assert!(angle_diff(last.theta, trolley.theta).abs() > 3.0, "{last:?}");
    // A wrong first impression from afar is still outvoted by later far views.
    let mut wf = WorldFilter::new(p);
    let est = approach(&mut wf, trolley, |step, _| step < 3);
    assert!(angle_diff(est[2].theta, trolley.theta).abs() > 3.0);
    assert!(angle_diff(est[12].theta, trolley.theta).abs() < 1e-9, "{:?}", est[12]);
}

#[test]
fn with_only_close_views_the_filter_uses_them() {
    let trolley = Pose2::new(1.5, -0.2, 2.0);
    let mut wf = WorldFilter::new(MmafParams::default());
    for k in 0..5 {
        let robot = Pose2::new(0.0, 0.02 * k as f64, 0.0);
        let obs = robot.between(&Pose2::new(trolley.x + 0.01 * k as f64, trolley.y, trolley.theta));
        wf.push(obs, robot);
    }
    assert_eq!(wf.held_close(), 0);
    // The mean of all five (weighted by range, which differs by under 3 % here).
    assert!((wf.world().unwrap().x - (trolley.x + 0.02)).abs() < 2e-3, "the mean of all five");
}

#[test]
fn the_tracker_keeps_a_far_estimate_through_close_views_and_counts_them_as_hits() {
    let trolley = Pose2::new(3.5, 0.2, -1.0);
    let mut tr = Tracker::new(TrackerParams::default());
    for step in 0..16 {
        let robot = Pose2::new(0.15 * step as f64, 0.0, 0.0);
        let mut obs = robot.between(&trolley);
        let close = obs.x.hypot(obs.y) < MmafParams::DEFAULT.min_range;
        if close {
            obs = Pose2::new(obs.x - 0.3, obs.y, obs.theta + PI);
        }
        tr.update(robot, &[obs]);
        let t = &tr.tracks()[0];
        assert_eq!(tr.tracks().len(), 1);
        assert!(
            t.pose.distance(&trolley) < 1e-9 && angle_diff(t.pose.theta, trolley.theta).abs() < 1e-9,
            "step {step} (close {close}): {:?}",
            t.pose
        );
        assert_eq!(t.hits, step + 1, "a view that is not admitted still counts as a hit");
    }
}

#[test]
fn filter_settings_without_the_range_read_its_default() {
    let p: MmafParams = toml::from_str("window = 7\nz_threshold = 1.0").unwrap();
    assert_eq!(p, MmafParams { window: 7, z_threshold: 1.0, ..MmafParams::DEFAULT });
    assert_eq!(MmafParams::default().min_range, 1.5);
    assert_eq!(MmafParams::default().range_power, 4.0);
    assert_eq!((p.gate_min, p.gate_per_metre, p.gate_reset), (0.25, 0.1, 3));
}

#[test]
fn a_view_outside_the_gate_is_set_aside_until_enough_in_a_row_restart_the_window() {
    // Far views scatter ±0.2 m across the trolley; then a close view puts it 0.4 m off
    // (heavily weighted and within the scatter's z-score, it would drag the mean); then three
    // agree on a place 0.7 m away: the estimate was wrong.
    let trolley = Pose2::new(6.0, 0.5, 0.3);
    let robot = |x: f64| Pose2::new(x, 0.0, 0.0);
    let far = |wf: &mut WorldFilter| {
        let mut e = Pose2::default();
        for k in 0..4 {
            let seen = Pose2::new(trolley.x, trolley.y + if k % 2 == 0 { 0.2 } else { -0.2 }, trolley.theta);
            e = wf.push(robot(0.5 * k as f64).between(&seen), robot(0.5 * k as f64));
        }
        e
    };
    let off = Pose2::new(trolley.x, trolley.y - 0.4, trolley.theta);
    let mut wf = WorldFilter::new(MmafParams::default());
    let e0 = far(&mut wf);
    let e = wf.push(robot(4.0).between(&off), robot(4.0));
    assert!(e.distance(&e0) < 1e-12, "set aside: {e:?} vs {e0:?}");
    assert_eq!(wf.mmaf().gated(), 1);
    // A view within the gate ends the run of set-aside views.
    wf.push(robot(4.1).between(&trolley), robot(4.1));
    let e1 = wf.world().unwrap();
    let moved = Pose2::new(trolley.x + 0.7, trolley.y, trolley.theta);
    for k in 0..2 {
        let e = wf.push(robot(4.2).between(&moved), robot(4.2));
        assert!(e.distance(&e1) < 1e-12, "view {k} set aside: {e:?}");
    }
    let e = wf.push(robot(4.2).between(&moved), robot(4.2));
    assert!(e.distance(&moved) < 1e-9, "three in a row restart the window: {e:?}");
    assert_eq!(wf.mmaf().gated(), 4);
    // With the gate off, the close view is averaged in and drags the estimate.
    let mut open = WorldFilter::new(MmafParams { gate_min: f64::INFINITY, ..MmafParams::default() });
    let e0 = far(&mut open);
    assert!(open.push(robot(4.0).between(&off), robot(4.0)).distance(&e0) > 0.2);
}

/// A default world filter given `views` exact views of `trolley`, from a robot facing +x at
/// x = 0, 0.3, 0.6, … m.
fn seen_from_afar(trolley: Pose2, views: usize) -> WorldFilter {
    let mut wf = WorldFilter::new(MmafParams::default());
    for k in 0..views {
        let robot = Pose2::new(0.3 * k as f64, 0.0, 0.0);
        wf.push(robot.between(&trolley), robot);
    }
    wf
}

#[test]
fn views_set_aside_that_scatter_do_not_restart_the_window() {
    // A good estimate from afar, then views each 0.4–1 m off in its own direction (a trolley
    // that was hidden and came back cut by the image edge): no restart, however many.
    let trolley = Pose2::new(6.0, 0.5, 0.3);
    let robot = |x: f64| Pose2::new(x, 0.0, 0.0);
    let mut wf = seen_from_afar(trolley, 4);
    let offs = [(1.0, 0.2), (-0.1, 0.45), (0.3, -0.5), (-0.45, -0.1), (0.6, 0.4)];
    for (k, (dx, dy)) in offs.into_iter().enumerate() {
        let wrong = Pose2::new(trolley.x + dx, trolley.y + dy, trolley.theta);
        let e = wf.push(robot(3.0).between(&wrong), robot(3.0));
        assert!(e.distance(&trolley) < 1e-9, "view {k}: {e:?}");
    }
    assert_eq!(wf.mmaf().gated(), offs.len());
}

#[test]
fn the_world_filter_weights_a_view_from_half_the_range_sixteen_times() {
    // The robot at the origin facing +x sees the trolley from 6 m, drives 3 m closer and
    // sees it again; the two views disagree by 0.17 m along the depth.
    let views = |p: MmafParams| {
        let mut f = WorldFilter::new(p);
        f.push(Pose2::new(6.17, 0.0, 0.1), Pose2::new(0.0, 0.0, 0.0));
        f.push(Pose2::new(3.0, 0.0, 0.2), Pose2::new(3.0, 0.0, 0.0))
    };
    // A loose z-threshold keeps both views inliers, to see the weights alone.
    let loose = MmafParams { z_threshold: 10.0, ..MmafParams::DEFAULT };
    let got = views(loose);
    let (w_far, w_near) = (6.17f64.powi(-4), 3.0f64.powi(-4));
    assert!((got.x - (w_far * 6.17 + w_near * 6.0) / (w_far + w_near)).abs() < 1e-12, "{got:?}");
    assert!((got.theta - 0.15).abs() < 1e-9, "the heading is not weighted by range: {got:?}");
    let plain = views(MmafParams { range_power: 0.0, ..MmafParams::DEFAULT });
    assert!((plain.x - 6.085).abs() < 1e-12, "the paper's plain mean: {plain:?}");
    // With the default Θz the weighted statistics make a view with a seventeenth of the
    // weight an outlier (its z is √(ω_near/ω_far) ≈ 4.2 whatever the distance): the near view.
    let strict = views(MmafParams::DEFAULT);
    assert!((strict.x - 6.0).abs() < 1e-12 && (strict.theta - 0.2).abs() < 1e-12, "{strict:?}");
    // Under 1 m the weight stops growing, and the raw MMAF (no range) weighs every view alike.
    let p = MmafParams::DEFAULT;
    assert_eq!((p.weight(0.3), p.weight(1.0), p.weight(2.0)), (1.0, 1.0, 1.0 / 16.0));
    let mut m = Mmaf::new(p);
    m.push(Pose2::new(1.0, 0.0, 0.0));
    assert!((m.push(Pose2::new(2.0, 0.0, 0.0)).x - 1.5).abs() < 1e-12);
}

#[test]
fn close_views_that_agree_outvote_a_window_of_far_views_sharing_a_bias() {
    // Seven views from 6–7 m put the trolley 0.12 m off along the depth (the far views'
    // error in `hpps sim-approach` is mostly such a shared bias); then two from 2–2.5 m
    // see it where it is. With unweighted z-scores the close views were the outliers of
    // the window and the estimate stayed 0.1 m off.
    let trolley = Pose2::new(7.0, 0.3, 0.5);
    let mut wf = WorldFilter::new(MmafParams::DEFAULT);
    for k in 0..7 {
        let robot = Pose2::new(0.15 * k as f64, 0.0, 0.0);
        let seen = Pose2::new(trolley.x + 0.12 + 0.01 * (k % 3) as f64, trolley.y, trolley.theta + 0.01);
        wf.push(robot.between(&seen), robot);
    }
    assert!(wf.world().unwrap().distance(&trolley) > 0.1);
    let mut est = Pose2::default();
    for (x, dy) in [(4.5, 0.01), (5.0, -0.01)] {
        let robot = Pose2::new(x, 0.0, 0.0);
        est = wf.push(robot.between(&Pose2::new(trolley.x, trolley.y + dy, trolley.theta)), robot);
    }
    assert_eq!(wf.mmaf().gated(), 0, "within the gate");
    assert!(est.distance(&trolley) < 0.015, "{est:?}");
    // The paper's plain statistics, for contrast: the close views are the outliers.
    let mut plain = Mmaf::new(MmafParams { range_power: 0.0, ..MmafParams::DEFAULT });
    for k in 0..7 {
        plain.push(Pose2::new(trolley.x + 0.12 + 0.01 * (k % 3) as f64, trolley.y, trolley.theta));
    }
    plain.push(Pose2::new(trolley.x, trolley.y + 0.01, trolley.theta));
    let e = plain.push(Pose2::new(trolley.x, trolley.y - 0.01, trolley.theta));
    assert!(e.distance(&trolley) > 0.1 && plain.last_inliers() == 7, "{e:?}, {} inliers", plain.last_inliers());
}

#[test]
fn views_set_aside_that_agree_on_a_place_but_not_on_front_and_rear_do_not_restart_the_window() {
    // sim-approach seed 7001 (static obstacles): a person at the trolley hid its far half and
    // three views put it 0.6–0.7 m too far, the first of them flipped. They agreed on a place
    // and restarted a right window. A flip is another reading, not the same one: no restart,
    // and the next right view is admitted.
    let trolley = Pose2::new(6.75, 0.3, 0.35);
    let robot = |x: f64| Pose2::new(x, 0.0, 0.0);
    let mut wf = seen_from_afar(trolley, 6);
    let wrong = [(0.72, 0.07, PI), (0.64, 0.19, 0.0), (0.59, 0.25, 0.05)];
    for (k, (dx, dy, dth)) in wrong.into_iter().enumerate() {
        let at = 2.0 + 0.5 * k as f64;
        let seen = Pose2::new(trolley.x + dx, trolley.y + dy, trolley.theta + dth);
        let e = wf.push(robot(at).between(&seen), robot(at));
        assert!(e.distance(&trolley) < 1e-9, "view {k} set aside: {e:?}");
    }
    assert_eq!(wf.mmaf().gated(), 3);
    let e = wf.push(robot(4.9).between(&trolley), robot(4.9));
    assert!(e.distance(&trolley) < 1e-9, "{e:?}");
    assert_eq!(wf.mmaf().gated(), 3, "the right view is admitted");
    // The same three views with one heading restart the window (the control).
    let mut wf = seen_from_afar(trolley, 6);
    let mut e = Pose2::default();
    for (k, (dx, dy, _)) in wrong.into_iter().enumerate() {
        let at = 2.0 + 0.5 * k as f64;
        let seen = Pose2::new(trolley.x + dx, trolley.y + dy, trolley.theta);
        e = wf.push(robot(at).between(&seen), robot(at));
    }
    assert!(e.distance(&trolley) > 0.5, "restarted: {e:?}");
}
