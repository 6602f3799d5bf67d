//! Straight-line reachability and seeded determinism of both planners.
mod planner_support;
use hpps::planner::*;
use hpps::pose::Pose2;
use planner_support::*;

#[test]
fn straight_line_goal_is_reached_on_a_straight_path() {
    let map = open_map(12.0, 6.0);
    for kind in [PlannerKind::RiskRrt, PlannerKind::MultiRiskRrt] {
        let risk = scene(&map, vec![]);
        let goal = Pose2::new(9.0, 3.0, 0.0);
        let mut p = Planner::new(kind, PlannerParams::default(), RobotLimits::default(), 3).unwrap();
        p.set_goal(goal);
        let states = drive_ideal(&mut p, &risk, Pose2::new(1.0, 3.0, 0.0), 200);
        let last = states.last().unwrap();
        assert!(p.at_goal(&last.pose), "{kind:?} ended at {:?}", last.pose);
        let max_dev = states.iter().map(|s| (s.pose.y - 3.0).abs()).fold(0.0, f64::max);
        assert!(max_dev < 0.35, "{kind:?} strayed {max_dev} m from the straight line");
        // 8 m at ≤ 0.8 m/s: at least 10 s, and it should not dawdle either.
        let t = last.t - states[0].t;
        assert!((10.0..20.0).contains(&t), "{kind:?} took {t} s");
    }
}

#[test]
fn same_seed_gives_the_same_plan() {
    let map = open_map(12.0, 6.0);
    let peds = vec![PedestrianTrack { x: 5.0, y: 1.0, vx: 0.0, vy: 0.8, radius: 0.25 }];
    let risk = scene(&map, peds);
    let start = RobotState { pose: Pose2::new(1.0, 3.0, 0.0), v: 0.0, w: 0.0, t: 0.0 };
    for kind in [PlannerKind::RiskRrt, PlannerKind::MultiRiskRrt] {
        let run = |seed| {
            let mut p = Planner::new(kind, PlannerParams::default(), RobotLimits::default(), seed).unwrap();
            p.set_goal(Pose2::new(10.0, 3.0, 0.0));
            let plan = p.plan(&start, &risk);
            let tree: Vec<(f64, f64, f64)> = p.tree().nodes.iter().map(|n| (n.pose.x, n.pose.y, n.t)).collect();
            (plan.trajectory, tree)
        };
        let (a, ta) = run(11);
        let (b, tb) = run(11);
        let (_, tc) = run(12);
        assert_eq!(a, b, "{kind:?}: same seed, different trajectory");
        assert_eq!(ta, tb);
        assert_ne!(ta, tc, "{kind:?}: the seed has no effect");
    }
}

/// A robot already inside a crossing person's reach may back off or wait but
/// never plans a step that brings it closer to them (the static-margin waiver
/// once covered people too).
#[test]
fn never_plans_closer_to_a_person_already_too_close() {
    let map = open_map(20.0, 10.0);
    let ped = PedestrianTrack { x: 5.6, y: 5.2, vx: 0.0, vy: -0.5, radius: 0.25 };
    let risk = scene(&map, vec![ped]);
    for kind in [PlannerKind::RiskRrt, PlannerKind::MultiRiskRrt] {
        for seed in 0..3 {
            let mut p = Planner::new(kind, PlannerParams::default(), RobotLimits::default(), seed).unwrap();
            p.set_goal(Pose2::new(12.0, 5.0, 0.0));
            let start = RobotState { pose: Pose2::new(5.0, 5.0, 0.0), v: 0.2, w: 0.0, t: 0.0 };
            let plan = p.plan(&start, &risk);
            let gap = |q: &Pose2, t: f64| (q.x - ped.x - ped.vx * t).hypot(q.y - ped.y - ped.vy * t);
            let g0 = gap(&start.pose, 0.0);
            for tp in plan.trajectory.iter().skip(1) {
                let reach = RobotLimits::default().radius() + ped.radius + RiskParams::default().ped_margin;
                assert!(
                    gap(&tp.pose, tp.t) >= g0.min(reach) - 1e-9,
                    "{kind:?} seed {seed}: {tp:?} (start gap {g0:.2})"
                );
            }
        }
    }
}

#[test]
fn a_robot_that_stopped_off_the_goal_it_planned_to_is_not_left_standing_there() {
    // The closed loop's stall: tracking ends the robot 9 cm beside the goal its tree reached.
    // The tree, re-rooted on its own node (still "on track"), believed the robot was there
    // and planned to stand. The planner must start again from where the robot is.
    let map = open_map(12.0, 6.0);
    for kind in [PlannerKind::RiskRrt, PlannerKind::MultiRiskRrt] {
        let risk = scene(&map, vec![]);
        let goal = Pose2::new(6.0, 3.0, 0.0);
        let params = PlannerParams { goal_tol: 0.05, goal_tol_theta: 0.04, ..Default::default() };
        let mut p = Planner::new(kind, params, RobotLimits::default(), 5).unwrap();
        p.set_goal(goal);
        let mut s = RobotState { pose: Pose2::new(4.5, 3.0, 0.0), v: 0.0, w: 0.0, t: 0.0 };
        // Where the tracking error puts the robot: beside the goal, 4° off its heading.
        let off = |q: Pose2| Pose2::new(q.x - 0.03, q.y + 0.085, q.theta - 0.07);
        let mut displaced = false;
        let mut reached = false;
        for _ in 0..200 {
            let plan = p.plan(&s, &risk);
            match plan.status {
                PlanStatus::Reached => {
                    reached = true;
                    break;
                }
                PlanStatus::Following => {
                    let n = plan.trajectory[1];
                    let mut next = RobotState { pose: n.pose, v: n.v, w: n.w, t: n.t };
                    // The step that ends the plan at the goal ends beside it instead, at rest.
                    if !displaced && p.at_goal(&n.pose) {
                        displaced = true;
                        next = RobotState { pose: off(n.pose), v: 0.0, w: 0.0, t: n.t };
                    } else if displaced && plan.trajectory[0].pose.distance(&s.pose) > 1e-9 {
                        // Planning from its own belief, the robot stays where it really is.
                        next = RobotState { pose: s.pose, v: 0.0, w: 0.0, t: n.t };
                    }
                    s = next;
                }
                _ => s = RobotState { t: s.t + p.params().dt, v: 0.0, w: 0.0, ..s },
            }
        }
        assert!(displaced, "{kind:?}: the plan never reached the goal");
        assert!(reached && p.at_goal(&s.pose), "{kind:?} left standing at {:?} (goal {goal:?})", s.pose);
    }
}

/// Both planners driven from `start` to `goal` (ideal tracking, at most 150 cycles); each must
/// end at the goal. Their states, Risk-RRT's first.
fn both_reach(risk: &SceneRisk, params: &PlannerParams, start: Pose2, goal: Pose2) -> Vec<Vec<RobotState>> {
    [PlannerKind::RiskRrt, PlannerKind::MultiRiskRrt]
        .into_iter()
        .map(|kind| {
            let mut p = Planner::new(kind, params.clone(), RobotLimits::default(), 7).unwrap();
            p.set_goal(goal);
            let states = drive_ideal(&mut p, risk, start, 150);
            let last = states.last().unwrap();
            assert!(p.at_goal(&last.pose), "{kind:?} stood at {:?} (goal {goal:?})", last.pose);
            states
        })
        .collect()
}

#[test]
fn a_robot_that_overshot_into_an_obstacles_margin_turns_round_and_backs_out_to_the_goal() {
    // The closed loop's other stall: the robot ended 10 cm past the grasp pose, inside the
    // trolley's margin (risk over the threshold), facing the trolley, with the goal behind
    // it. It cannot reverse, so it must turn on the spot, drive back and turn again; each
    // turning step keeps the risk it starts with, and the planner used to refuse all but the
    // first of them.
    let map = open_map(12.0, 6.0);
    let params = PlannerParams { goal_tol: 0.05, goal_tol_theta: 0.04, ..Default::default() };
    let th = params.threshold;
    let mut risk = scene(&map, vec![]);
    risk.boxes = vec![BoxObstacle::new(Pose2::new(7.0, 3.0, 0.0), 0.55, 0.35)];
    // 2 cm inside the margin, where the risk first exceeds the threshold on the way in.
    let edge = (0..300).map(|k| 5.0 + 0.005 * k as f64).find(|&x| risk.risk(x, 3.0, 0.0) > th).unwrap();
    let x = edge + 0.02;
    assert!(risk.risk(x, 3.0, 0.0) > th && risk.clearance(x, 3.0) > 0.0, "inside the margin, not touching");
    let goal = Pose2::new(x - 0.1, 3.0, 0.0);
    assert!(risk.risk(goal.x, goal.y, 0.0) <= th, "the goal itself is free");
    both_reach(&risk, &params, Pose2::new(x, 3.0, 0.0), goal);
}

#[test]
fn a_robot_the_trolley_estimate_moved_onto_turns_on_the_spot_and_leaves() {
    // Doorway-counterflow 180012: the robot stopped past its goal and the trolley estimate then
    // came 0.11 m closer, so its disc overlapped the room kept round the estimate for its
    // error, though not the trolley. Turning on the spot counted as contact, it cannot
    // reverse, and it stood there from 60 s to the time limit.
    let map = open_map(12.0, 6.0);
    let trolley = BoxObstacle::new(Pose2::new(7.0, 3.0, 0.0), 0.395, 0.2625).padded(0.1);
    let r = RobotLimits::default().radius();
    // The disc 3 cm into the margin, 7 cm clear of the trolley; the goal 0.2 m behind.
    let x = 7.0 - trolley.half_length - trolley.margin - r + 0.03;
    let mut risk = scene(&map, vec![]);
    risk.boxes = vec![trolley];
    assert!(risk.static_risk(x, 3.0) >= 1.0 && !risk.contact(x, 3.0), "in the margin, clear of the trolley");
    for states in both_reach(&risk, &PlannerParams::default(), Pose2::new(x, 3.0, -0.2), Pose2::new(x - 0.2, 3.0, 0.0))
    {
        let closest = states.iter().map(|s| trolley.core_distance(s.pose.x, s.pose.y)).fold(f64::INFINITY, f64::min);
        assert!(closest > r, "came {closest:.3} m from the trolley");
    }
}
