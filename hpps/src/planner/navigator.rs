//! The plan→track cycle in one place: a planning cycle every `planner.dt`
//! updates the goal and the trajectory, and every control tick in between the
//! Kanayama law follows it (braking when there is none). The simulator, the
//! closed perception loop and the demo all drive the robot through this.
use super::kanayama::{track, TrackerGains};
use super::kinematics::RobotLimits;
use super::params::{PlannerKind, PlannerParams};
use super::risk::RiskField;
use super::rrt::{Plan, PlanStatus, Planner, RobotState, TrajPoint};
use crate::error::Result;
use crate::pose::Pose2;

/// A planner and the trajectory it last committed to.
pub struct Navigator {
    /// The planner run every planning cycle.
    pub planner: Planner,
    /// Gains of the Kanayama law that follows the trajectory between cycles.
    pub gains: TrackerGains,
    trajectory: Vec<TrajPoint>,
}

impl Navigator {
    /// A navigator with no trajectory yet; `seed` makes the plans reproducible.
    pub fn new(
        kind: PlannerKind,
        params: PlannerParams,
        limits: RobotLimits,
        gains: TrackerGains,
        seed: u64,
    ) -> Result<Self> {
        Ok(Navigator {
            planner: Planner::new(kind, params, limits, seed)?,
            gains,
            trajectory: vec![],
        })
    }

    /// One planning cycle toward `goal` from the measured state; the new
    /// trajectory replaces the old one (none when the planner finds nothing safe).
    pub fn plan(&mut self, goal: Pose2, state: &RobotState, risk: &dyn RiskField) -> Plan {
        self.planner.set_goal(goal);
        let plan = self.planner.plan(state, risk);
        match plan.status {
            PlanStatus::Following => self.trajectory.clone_from(&plan.trajectory),
            _ => self.trajectory.clear(),
        }
        plan
    }

    /// The committed trajectory (root first).
    pub fn trajectory(&self) -> &[TrajPoint] {
        &self.trajectory
    }

    /// One control tick of `dt` from the measured pose and twist at time `t`.
    pub fn control(&self, pose: &Pose2, v: f64, w: f64, t: f64, dt: f64) -> (f64, f64) {
        track(&self.trajectory, pose, v, w, t, dt, &self.gains, self.planner.limits())
    }
}
