//! Helpers shared by the planner_* integration tests.
#![allow(dead_code)]
use hpps::planner::*;
use hpps::pose::Pose2;

/// An obstacle-free map (the border is a wall) of `w × h` metres at 5 cm.
pub fn open_map(w: f64, h: f64) -> OccupancyMap {
    OccupancyMap::from_fn((w / 0.05) as usize, (h / 0.05) as usize, 0.05, [0.0, 0.0], |_, _| false)
}

/// A risk scene on `map` with pedestrians observed at t = 0.
pub fn scene(map: &OccupancyMap, pedestrians: Vec<PedestrianTrack>) -> SceneRisk<'_> {
    SceneRisk {
        map,
        boxes: vec![],
        pedestrians,
        now: 0.0,
        robot_radius: RobotLimits::default().radius(),
        params: RiskParams::default(),
    }
}

/// Plans and executes the first step of each plan exactly (ideal tracking)
/// until the goal is reached or `cycles` run out; returns the visited states.
pub fn drive_ideal(p: &mut Planner, risk: &dyn RiskField, start: Pose2, cycles: usize) -> Vec<RobotState> {
    let dt = p.params().dt;
    let mut s = RobotState { pose: start, v: 0.0, w: 0.0, t: 0.0 };
    let mut out = vec![s];
    for _ in 0..cycles {
        let plan = p.plan(&s, risk);
        match plan.status {
            PlanStatus::Reached | PlanStatus::Unreachable | PlanStatus::NoGoal => break,
            PlanStatus::Following => {
                let n = plan.trajectory[1];
                s = RobotState { pose: n.pose, v: n.v, w: n.w, t: n.t };
            }
            PlanStatus::NoSafeTrajectory => {
                s = RobotState { t: s.t + dt, v: 0.0, w: 0.0, ..s };
            }
        }
        out.push(s);
    }
    out
}
