//! Passive safety of a committed trajectory: the robot must be able to brake to a
//! stop from every point of it, not only from its end, without standing in the way
//! of a person walking at constant velocity. A cycle that finds nothing better
//! brakes wherever the robot then is (new tracks, a person stepping out).
mod planner_support;
use hpps::planner::*;
use hpps::pose::Pose2;
use planner_support::*;

/// Braking at full deceleration from `p`, then standing for `hold` seconds: the
/// smallest distance (m) between the robot's centre and the person's, who walks on
/// at constant velocity from `ped` observed at t = 0.
fn brake_gap(p: &TrajPoint, ped: &PedestrianTrack, lim: &RobotLimits, dt: f64, hold: f64) -> f64 {
    let (mut pose, mut v, mut w, mut t) = (p.pose, p.v, p.w, p.t);
    let gap = |pose: &Pose2, t: f64| (pose.x - ped.x - ped.vx * t).hypot(pose.y - ped.y - ped.vy * t);
    let mut g = gap(&pose, t);
    let mut standing = 0.0;
    while standing < hold {
        let nv = if v > 0.0 { (v - lim.a_max * dt).max(0.0) } else { (v + lim.a_max * dt).min(0.0) };
        let nw = if w > 0.0 { (w - lim.alpha_max * dt).max(0.0) } else { (w + lim.alpha_max * dt).min(0.0) };
        pose = propagate(&pose, 0.5 * (v + nv), 0.5 * (w + nw), dt);
        (v, w, t) = (nv, nw, t + dt);
        if v == 0.0 && w == 0.0 {
            standing += dt;
        }
        g = g.min(gap(&pose, t));
    }
    g
}

#[test]
fn every_point_of_a_committed_trajectory_is_a_safe_place_to_brake() {
    // The robot drives along y = 5 at full speed; a person who does not yield
    // walks up the lane x = 4.5 and crosses y = 5 at t = 7.5 s. Crossing the lane
    // first and stopping beyond it is safe at the end, but braking anywhere in the
    // lane (from t ≈ 3 s on) leaves the robot standing in the person's way.
    let map = open_map(20.0, 10.0);
    let ped = PedestrianTrack { x: 4.5, y: 5.0 - 7.5, vx: 0.0, vy: 1.0, radius: 0.25 };
    let risk = scene(&map, vec![ped]);
    let lim = RobotLimits::default();
    let contact = lim.radius() + ped.radius;
    for kind in [PlannerKind::RiskRrt, PlannerKind::MultiRiskRrt] {
        for seed in 0..4 {
            let mut p = Planner::new(kind, PlannerParams::default(), lim, seed).unwrap();
            p.set_goal(Pose2::new(14.0, 5.0, 0.0));
            let mut s = RobotState { pose: Pose2::new(1.0, 5.0, 0.0), v: 0.8, w: 0.0, t: 0.0 };
            let dt = p.params().dt;
            // Ideal tracking of the first step of every plan, for 4 s.
            for _ in 0..14 {
                let plan = p.plan(&s, &risk);
                if plan.status == PlanStatus::Following {
                    for q in &plan.trajectory[1..] {
                        let g = brake_gap(q, &ped, &lim, dt, 2.0);
                        assert!(
                            g > contact,
                            "{kind:?} seed {seed}: at t = {:.1} s the plan passes ({:.2}, {:.2}) at {:.2} m/s, \
                             where braking leaves {g:.2} m between centres (contact at {contact:.2})",
                            s.t,
                            q.pose.x,
                            q.pose.y,
                            q.v
                        );
                    }
                    let n = plan.trajectory[1];
                    s = RobotState { pose: n.pose, v: n.v, w: n.w, t: n.t };
                } else {
                    let (v, w) = lim.clamp_command(s.v, s.w, 0.0, 0.0, dt);
                    s = RobotState {
                        pose: propagate(&s.pose, 0.5 * (s.v + v), 0.5 * (s.w + w), dt),
                        v,
                        w,
                        t: s.t + dt,
                    };
                }
            }
        }
    }
}

#[test]
fn a_robot_in_a_persons_way_drives_out_of_it_rather_than_braking_there() {
    // The robot crosses a lane at 0.5 m/s, its rear still in it, when a person who
    // does not yield comes down the lane 0.9 m away. Braking now stops it 0.2 m on,
    // in the person's way; driving on clears the lane before they arrive. So close,
    // every move reads as risky as standing (the risk saturates), and before the
    // escape on predicted room the planner found no safe trajectory and braked.
    let map = open_map(20.0, 10.0);
    let lim = RobotLimits::default();
    let ped = PedestrianTrack { x: 4.85, y: 5.9, vx: 0.0, vy: -0.9, radius: 0.25 };
    let risk = scene(&map, vec![ped]);
    for seed in 0..4 {
        let mut p = Planner::new(PlannerKind::MultiRiskRrt, PlannerParams::default(), lim, seed).unwrap();
        p.set_goal(Pose2::new(14.0, 5.0, 0.0));
        let dt = p.params().dt;
        let mut s = RobotState { pose: Pose2::new(5.0, 5.0, 0.0), v: 0.5, w: 0.0, t: 0.0 };
        let mut closest = f64::INFINITY;
        // Ideal tracking of the first step of every plan (braking when there is none), 3 s.
        for _ in 0..10 {
            let plan = p.plan(&s, &risk);
            let next = if plan.status == PlanStatus::Following {
                let n = plan.trajectory[1];
                RobotState { pose: n.pose, v: n.v, w: n.w, t: n.t }
            } else {
                let (v, w) = lim.clamp_command(s.v, s.w, 0.0, 0.0, dt);
                RobotState {
                    pose: propagate(&s.pose, 0.5 * (s.v + v), 0.5 * (s.w + w), dt),
                    v,
                    w,
                    t: s.t + dt,
                }
            };
            // The true body against the person, sampled within the step.
            for k in 1..=10 {
                let f = k as f64 / 10.0;
                let tq = s.t + f * dt;
                let q = propagate(&s.pose, s.v + f * 0.5 * (next.v - s.v), s.w, f * dt);
                let body = BoxObstacle::new(q, 0.5 * lim.length, 0.5 * lim.width);
                closest = closest.min(body.distance(ped.x + ped.vx * tq, ped.y + ped.vy * tq) - ped.radius);
            }
            s = next;
        }
        assert!(
            closest > 0.0,
            "seed {seed}: the person walked into the robot ({closest:.3} m), which ended at x = {:.2}",
            s.pose.x
        );
    }
}
