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
