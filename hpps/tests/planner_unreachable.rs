//! An unreachable goal ends in a clear status at once, not a hang.
mod planner_support;
use hpps::planner::*;
use hpps::pose::Pose2;
use planner_support::*;

#[test]
fn goal_walled_in_or_inside_an_obstacle_is_reported_unreachable() {
    // A closed box around (8, 3): walls 0.2 m thick.
    let boxed = |x: f64, y: f64| {
        let inside_outer = (6.5..=9.5).contains(&x) && (1.5..=4.5).contains(&y);
        let inside_inner = (6.7..=9.3).contains(&x) && (1.7..=4.3).contains(&y);
        inside_outer && !inside_inner
    };
    let map = OccupancyMap::from_fn(240, 120, 0.05, [0.0, 0.0], boxed);
    let risk = scene(&map, vec![]);
    let s = RobotState { pose: Pose2::new(1.0, 3.0, 0.0), v: 0.0, w: 0.0, t: 0.0 };
    for kind in [PlannerKind::RiskRrt, PlannerKind::MultiRiskRrt] {
        for goal in [Pose2::new(8.0, 3.0, 0.0), Pose2::new(6.6, 3.0, 0.0), Pose2::new(50.0, 3.0, 0.0)] {
            let mut p = Planner::new(kind, PlannerParams::default(), RobotLimits::default(), 1).unwrap();
            p.set_goal(goal);
            let start = std::time::Instant::now();
            let plan = p.plan(&s, &risk);
            assert_eq!(plan.status, PlanStatus::Unreachable, "{kind:?} goal {goal:?}");
            assert!(plan.trajectory.is_empty());
            // A reachable goal on the same map is not rejected.
            p.set_goal(Pose2::new(4.0, 3.0, 0.0));
            assert_eq!(p.plan(&s, &risk).status, PlanStatus::Following);
            assert!(start.elapsed().as_secs() < 5, "took too long to decide");
        }
    }
    let mut p = Planner::new(PlannerKind::MultiRiskRrt, PlannerParams::default(), RobotLimits::default(), 1).unwrap();
    assert_eq!(p.plan(&s, &risk).status, PlanStatus::NoGoal);
}
