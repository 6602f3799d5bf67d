//! One planning step of the approach as a robot's control loop calls it: the filtered trolley
//! pose and the people around in, a (v, ω) command out. It wraps the pieces the demo and the
//! simulator use (grasp pose, trolley box obstacles, Multi-Risk-RRT, Kanayama tracking) so a
//! robot integrator does not have to assemble them.
use super::goal::{grasp_pose, trolley_obstacle};
use super::kanayama::TrackerGains;
use super::kinematics::RobotLimits;
use super::map::OccupancyMap;
use super::navigator::Navigator;
use super::params::{PlannerKind, PlannerParams};
use super::risk::{PedestrianTrack, RiskParams, SceneRisk};
use super::rrt::{PlanStatus, RobotState};
use crate::error::Result;
use crate::pose::Pose2;
use crate::ros::Twist;
use crate::trolley::TrolleyModel;

/// What one step decided.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Command {
    /// The command, `linear.x` = v, `angular.z` = ω, in the robot frame.
    pub twist: Twist,
    /// Outcome of the planning cycle (brake, reached, ...).
    pub status: PlanStatus,
    /// The grasp pose planned toward, in the odometry frame.
    pub goal: Pose2,
}

/// Multi-Risk-RRT toward the grasp pose of a trolley, with the robot's last command as its
/// velocity state. All poses are in one fixed frame (odometry, REP-105 `odom`).
pub struct ApproachPlanner {
    nav: Navigator,
    map: OccupancyMap,
    limits: RobotLimits,
    model: TrolleyModel,
    /// Pedestrian risk settings.
    pub risk: RiskParams,
    /// Distance from the trolley's handle end to the grasp pose, metres.
    pub standoff: f64,
    last: (f64, f64),
}

impl ApproachPlanner {
    /// A planner over `map` (static obstacles, odometry frame) for `model` trolleys; `seed`
    /// makes the plan reproducible.
    pub fn new(map: OccupancyMap, model: TrolleyModel, limits: RobotLimits, seed: u64) -> Result<Self> {
        Ok(ApproachPlanner {
            nav: Navigator::new(
                PlannerKind::MultiRiskRrt,
                PlannerParams::default(),
                limits,
                TrackerGains::default(),
                seed,
            )?,
            map,
            limits,
            model,
            risk: RiskParams::default(),
            standoff: 0.45,
            last: (0.0, 0.0),
        })
    }

    /// A planner over an obstacle-free square floor of side `2 * half_size` metres centred on
    /// the odometry origin (0.1 m cells), for robots without a map.
    pub fn open_floor(half_size: f64, model: TrolleyModel, seed: u64) -> Result<Self> {
        let res = 0.1;
        let n = ((2.0 * half_size / res).ceil() as usize).max(2);
        let map = OccupancyMap::from_fn(n, n, res, [-half_size, -half_size], |_, _| false);
        Self::new(map, model, RobotLimits::default(), seed)
    }

    /// The robot's limits.
    pub fn limits(&self) -> &RobotLimits {
        &self.limits
    }

    /// One control period of `dt` seconds at time `stamp`: plan from the robot at `robot`
    /// toward the grasp pose of `target`, around `other_trolleys` (box obstacles) and
    /// `pedestrians` (predicted at constant velocity from `stamp`), and track the plan.
    /// Without a safe trajectory the command brakes.
    pub fn step(
        &mut self,
        robot: &Pose2,
        stamp: f64,
        dt: f64,
        target: &Pose2,
        other_trolleys: &[Pose2],
        pedestrians: &[PedestrianTrack],
    ) -> Command {
        let goal = grasp_pose(target, &self.model, self.standoff);
        let mut boxes = vec![trolley_obstacle(target, &self.model)];
        boxes.extend(other_trolleys.iter().map(|p| trolley_obstacle(p, &self.model)));
        let risk = SceneRisk {
            map: &self.map,
            boxes,
            pedestrians: pedestrians.to_vec(),
            now: stamp,
            robot_radius: self.limits.radius(),
            params: self.risk,
        };
        let (v0, w0) = self.last;
        let state = RobotState { pose: *robot, v: v0, w: w0, t: stamp };
        let status = self.nav.plan(goal, &state, &risk).status;
        // Without a committed trajectory the controller brakes.
        let (v, w) = self.nav.control(robot, v0, w0, stamp, dt);
        self.last = (v, w);
        Command { twist: Twist::unicycle(v, w), status, goal }
    }
}
