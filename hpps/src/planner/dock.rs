//! The final approach as one manoeuvre: turn on the spot toward the goal, drive
//! to it, turn to the goal heading, within the robot's velocity and
//! acceleration limits. Near the goal every such move first raises the tree's
//! cost (the robot turns away from the goal heading, and it cannot reverse), so
//! the sampled tree alone can leave the robot standing a few decimetres short;
//! the planner offers this manoeuvre as one more branch of its tree.
use super::kinematics::{propagate, RobotLimits};
use super::rrt::RobotState;
use crate::pose::{angle_diff, Pose2};

/// Heading error (rad) above which the manoeuvre turns on the spot instead of driving.
const TURN_FIRST: f64 = 0.2;
/// Top speed (m/s) of the final approach.
const DOCK_SPEED: f64 = 0.4;

/// Twist that brings an error `e` to zero without overshoot under
/// acceleration `acc` in steps of `dt`, capped at `cap`.
fn approach_rate(e: f64, acc: f64, dt: f64, cap: f64) -> f64 {
    let m = (2.0 * acc * e.abs()).sqrt().min(e.abs() / dt).min(cap);
    m.copysign(e)
}

/// Controls, one per step `dt`, that take the robot from state `from` to the
/// `goal` within its tolerances `tol` (m, rad) and nearly at rest (at most one
/// step of deceleration left); `None` if that takes more than `max_steps`. The
/// manoeuvre aims at half the tolerances, so tracking errors still end inside
/// them. A robot that starts within `tol.0` of the goal position only turns: an
/// unfiltered goal estimate moves by centimetres from cycle to cycle, and facing
/// a point that close (often behind the robot) to drive to it can mean turning
/// round for a few centimetres.
pub fn dock_controls(
    from: &RobotState,
    goal: &Pose2,
    lim: &RobotLimits,
    dt: f64,
    max_steps: usize,
    tol: (f64, f64),
) -> Option<Vec<(f64, f64)>> {
    let (mut p, mut v, mut w) = (from.pose, from.v, from.w);
    let (aim, turn_only) = ((0.5 * tol.0, 0.5 * tol.1), from.pose.distance(goal) <= tol.0);
    let end = if turn_only { tol.0 } else { aim.0 };
    let mut out = vec![];
    for _ in 0..=max_steps {
        let d = p.distance(goal);
        let eg = angle_diff(goal.theta, p.theta);
        let at_rest = v.abs() <= lim.a_max * dt + 1e-9 && w.abs() <= lim.alpha_max * dt + 1e-9;
        if d <= end && eg.abs() <= aim.1 && at_rest && !out.is_empty() {
            return Some(out);
        }
        if out.len() == max_steps {
            break;
        }
        let (vd, wd) = if !turn_only && d > 0.5 * aim.0 {
            let eb = angle_diff((goal.y - p.y).atan2(goal.x - p.x), p.theta);
            let wd = approach_rate(eb, lim.alpha_max, dt, lim.w_max);
            // The reachable stop: v²/2a must fit in the distance left.
            let vd =
                if eb.abs() > TURN_FIRST { 0.0 } else { approach_rate(d, lim.a_max, dt, DOCK_SPEED.min(lim.v_max)) };
            (vd * eb.cos().max(0.0), wd)
        } else {
            (0.0, approach_rate(eg, lim.alpha_max, dt, lim.w_max))
        };
        (v, w) = lim.clamp_command(v, w, vd, wd, dt);
        p = propagate(&p, v, w, dt);
        out.push((v, w));
    }
    None
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reaches_goals_beside_and_behind_within_limits() {
        let lim = RobotLimits::default();
        let dt = 0.3;
        let goal = Pose2::new(5.0, 3.0, 0.0);
        let starts = [
            (Pose2::new(5.0, 3.25, 0.0), 0.0), // 0.25 m beside, right heading
            (Pose2::new(5.2, 3.0, 0.0), 0.0),  // just past it (cannot reverse)
            (Pose2::new(4.0, 2.5, 1.5), 0.3),  // moving, wrong heading
            (Pose2::new(5.05, 3.0, 2.5), 0.0), // on it, facing away
        ];
        for (start, v0) in starts {
            let c =
                dock_controls(&RobotState { pose: start, v: v0, w: 0.0, t: 0.0 }, &goal, &lim, dt, 40, (0.05, 0.05))
                    .expect("docks");
            let (mut p, mut v, mut w) = (start, v0, 0.0);
            for &(nv, nw) in &c {
                assert!(nv >= lim.v_min - 1e-12 && nv <= lim.v_max + 1e-12 && nw.abs() <= lim.w_max + 1e-12);
                assert!((nv - v).abs() <= lim.a_max * dt + 1e-9 && (nw - w).abs() <= lim.alpha_max * dt + 1e-9);
                p = propagate(&p, nv, nw, dt);
                (v, w) = (nv, nw);
            }
            assert!(p.distance(&goal) <= 0.05 && angle_diff(goal.theta, p.theta).abs() <= 0.05, "{start:?} → {p:?}");
        }
        // Within the position tolerance but facing across: it turns on the spot, no driving
        // back and forth to reach a point 4 cm beside it.
        let start = Pose2::new(5.0, 3.04, -1.6);
        let c = dock_controls(&RobotState { pose: start, v: 0.0, w: 0.0, t: 0.0 }, &goal, &lim, dt, 40, (0.05, 0.05))
            .expect("turns");
        assert!(c.iter().all(|&(v, _)| v == 0.0), "{c:?}");
        let end = c.iter().fold(start, |p, &(v, w)| propagate(&p, v, w, dt));
        assert!(angle_diff(goal.theta, end.theta).abs() <= 0.025 && end.distance(&start) < 1e-9, "{end:?}");
        // Too few steps: no manoeuvre.
        assert!(dock_controls(
            &RobotState { pose: Pose2::new(1.0, 3.0, 3.0), v: 0.0, w: 0.0, t: 0.0 },
            &goal,
            &lim,
            dt,
            5,
            (0.05, 0.05)
        )
        .is_none());
    }
}
