//! The plan→track cycle in one place: a planning cycle every `planner.dt`
//! updates the goal and the trajectory, and every control tick in between the
//! Kanayama law follows it (braking when there is none), under a guard that brakes
//! when the command itself would run into a pedestrian. The simulator, the closed
//! perception loop and the demo all drive the robot through this.
use super::kanayama::{track, TrackerGains};
use super::kinematics::{propagate, RobotLimits};
use super::params::{PlannerKind, PlannerParams};
use super::risk::{PedestrianTrack, RiskField};
use super::rrt::{Plan, PlanStatus, Planner, RobotState, TrajPoint};
use crate::error::Result;
use crate::pose::Pose2;

/// A planner, the trajectory it last committed to and the pedestrians the guard watches.
pub struct Navigator {
    /// The planner run every planning cycle.
    pub planner: Planner,
    /// Gains of the Kanayama law that follows the trajectory between cycles.
    pub gains: TrackerGains,
    trajectory: Vec<TrajPoint>,
    /// Latest pedestrian tracks and their observation time.
    watched: (Vec<PedestrianTrack>, f64),
    /// Control ticks on which the guard braked instead of the command.
    guard_stops: usize,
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
            watched: (vec![], 0.0),
            guard_stops: 0,
        })
    }

    /// One planning cycle toward `goal` from the measured state; the new
    /// trajectory replaces the old one (none when the planner finds nothing safe).
    /// The pedestrians behind `risk` become the guard's until newer ones come.
    pub fn plan(&mut self, goal: Pose2, state: &RobotState, risk: &dyn RiskField) -> Plan {
        let (peds, t) = risk.pedestrians();
        self.watch(peds.to_vec(), t);
        self.planner.set_goal(goal);
        let plan = self.planner.plan(state, risk);
        match plan.status {
            PlanStatus::Following => self.trajectory.clone_from(&plan.trajectory),
            _ => self.trajectory.clear(),
        }
        plan
    }

    /// Caps the linear speed of the plans and of the tracking ([`Planner::set_speed_cap`]).
    /// A lower cap also drops the committed trajectory, which was planned faster.
    pub fn set_speed_cap(&mut self, cap: Option<f64>) {
        if self.planner.set_speed_cap(cap) {
            self.trajectory.clear();
        }
    }

    /// Fresher pedestrian tracks (observed at `t`) for the guard, between planning cycles.
    pub fn watch(&mut self, pedestrians: Vec<PedestrianTrack>, t: f64) {
        self.watched = (pedestrians, t);
    }

    /// The committed trajectory (root first).
    pub fn trajectory(&self) -> &[TrajPoint] {
        &self.trajectory
    }

    /// How many control ticks the guard has braked on so far.
    pub fn guard_stops(&self) -> usize {
        self.guard_stops
    }

    /// One control tick of `dt` from the measured pose and twist at time `t`.
    pub fn control(&mut self, pose: &Pose2, v: f64, w: f64, t: f64, dt: f64) -> (f64, f64) {
        let lim = *self.planner.limits();
        let cmd = track(&self.trajectory, pose, v, w, t, dt, &self.gains, &lim);
        let (guard, margin) = (self.planner.params().guard, self.planner.params().guard_margin);
        if !guard || self.watched.0.is_empty() {
            return cmd;
        }
        let brake = lim.clamp_command(v, w, 0.0, 0.0, dt);
        // The smallest gap between the robot's disc and any pedestrian's while `first` is
        // applied for a tick and the robot then brakes to a stop.
        let gap = |first: (f64, f64)| {
            let (peds, t_obs) = (&self.watched.0, self.watched.1);
            let mut g = f64::INFINITY;
            for (tau, q) in stopping_path(pose, first, dt, &lim) {
                let ahead = (t + tau - t_obs).max(0.0);
                for ped in peds {
                    g = g.min(ped.gap_ahead(q[0], q[1], lim.radius(), ahead));
                }
            }
            g
        };
        // Brake when the command comes closer than the margin and braking keeps more room.
        // When a person closes in however the robot moves (braking leaves less room), the
        // planner's evasive motion is kept.
        let g_cmd = gap(cmd);
        if g_cmd < margin && gap(brake) > g_cmd {
            self.guard_stops += 1;
            return brake;
        }
        cmd
    }
}

/// The disc centre's path when `first` is applied for one tick and the robot then brakes
/// to a stop at its acceleration limits and stands: (time from now, position) at every tick
/// end, over the same horizon whatever `first` is, so two paths compare like for like.
fn stopping_path(pose: &Pose2, first: (f64, f64), dt: f64, lim: &RobotLimits) -> Vec<(f64, [f64; 2])> {
    let mut out = vec![(0.0, [pose.x, pose.y])];
    let (mut q, (mut v, mut w)) = (*pose, first);
    let mut tau = 0.0;
    // Bounded: from the fastest speed the robot stops within v_max / a_max.
    let ticks = 2 + (lim.v_max.max(-lim.v_min) / (lim.a_max * dt)).ceil() as usize;
    for _ in 0..ticks {
        q = propagate(&q, v, w, dt);
        tau += dt;
        out.push((tau, [q.x, q.y]));
        (v, w) = lim.clamp_command(v, w, 0.0, 0.0, dt);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::planner::{OccupancyMap, RiskParams, SceneRisk};

    fn navigator(guard: bool) -> Navigator {
        let params = PlannerParams { guard, ..PlannerParams::default() };
        Navigator::new(PlannerKind::MultiRiskRrt, params, RobotLimits::default(), TrackerGains::default(), 1).unwrap()
    }

    /// A straight trajectory along +x at 0.6 m/s from the origin.
    fn straight(nav: &mut Navigator) {
        nav.trajectory = (0..40)
            .map(|k| {
                let t = k as f64 * 0.1;
                TrajPoint { t, pose: Pose2::new(0.6 * t, 0.0, 0.0), v: 0.6, w: 0.0 }
            })
            .collect();
    }

    #[test]
    fn brakes_for_a_person_stepping_into_the_path_and_not_for_one_walking_away() {
        let pose = Pose2::new(0.0, 0.0, 0.0);
        // Someone stepping into the path 0.75 m ahead at 1 m/s: driving on for one more
        // tick leaves them less room than braking now (stopping takes 0.3 m from 0.6 m/s).
        let crossing = PedestrianTrack { x: 0.75, y: -0.7, vx: 0.0, vy: 1.0, radius: 0.25 };
        let mut nav = navigator(true);
        straight(&mut nav);
        nav.watch(vec![crossing], 0.0);
        let (v, _) = nav.control(&pose, 0.6, 0.0, 0.0, 0.1);
        assert!(v < 0.6 - 1e-9, "kept driving at {v} m/s into a crossing pedestrian");
        assert_eq!(nav.guard_stops(), 1);
        // Without the guard the same tick follows the trajectory.
        let mut off = navigator(false);
        straight(&mut off);
        off.watch(vec![crossing], 0.0);
        assert!(off.control(&pose, 0.6, 0.0, 0.0, 0.1).0 >= 0.6 - 1e-9);
        // Someone ahead walking away faster than the robot: no reason to stop.
        let leaving = PedestrianTrack { x: 1.5, y: 0.0, vx: 1.2, vy: 0.0, radius: 0.25 };
        let mut nav = navigator(true);
        straight(&mut nav);
        nav.watch(vec![leaving], 0.0);
        assert!(nav.control(&pose, 0.6, 0.0, 0.0, 0.1).0 >= 0.6 - 1e-9);
        assert_eq!(nav.guard_stops(), 0);
    }

    #[test]
    fn keeps_the_command_when_braking_cannot_avoid_the_person() {
        // A person running at the robot from behind: standing still is hit too, so the
        // planner's motion (here: driving away) is kept.
        let pose = Pose2::new(0.0, 0.0, 0.0);
        let chaser = PedestrianTrack { x: -1.5, y: 0.0, vx: 1.0, vy: 0.0, radius: 0.25 };
        let mut nav = navigator(true);
        straight(&mut nav);
        nav.watch(vec![chaser], 0.0);
        assert!(nav.control(&pose, 0.6, 0.0, 0.0, 0.1).0 >= 0.6 - 1e-9);
    }

    #[test]
    fn plan_hands_the_risk_fields_pedestrians_to_the_guard() {
        let map = OccupancyMap::from_fn(100, 100, 0.1, [0.0, 0.0], |_, _| false);
        let ped = PedestrianTrack { x: 6.0, y: 5.0, vx: 0.0, vy: 0.0, radius: 0.25 };
        let risk = SceneRisk {
            map: &map,
            boxes: vec![],
            pedestrians: vec![ped],
            now: 3.0,
            robot_radius: 0.3,
            params: RiskParams::default(),
        };
        let mut nav = navigator(true);
        let state = RobotState { pose: Pose2::new(2.0, 5.0, 0.0), v: 0.0, w: 0.0, t: 3.0 };
        nav.plan(Pose2::new(8.0, 5.0, 0.0), &state, &risk);
        assert_eq!(nav.watched, (vec![ped], 3.0));
    }
}
