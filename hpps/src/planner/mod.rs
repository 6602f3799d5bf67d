//! Risk-aware motion planning toward the trolley's grasp pose: a time-indexed
//! Risk-RRT over unicycle controls, Multi-Risk-RRT's heuristic sub-trees and
//! Gaussian-mixture sampling on top, ROS `map_server` maps, the grasp-pose goal
//! and a Kanayama tracker. See `../shared/reference/robotics.md` §2 for the
//! algorithms; the choices made where the papers are silent are parameters on
//! [`PlannerParams`], [`MultiParams`] and [`RiskParams`]:
//!
//! - Risk-RRT picks the node to extend by its cost to the final goal (as the
//!   reference code does); Multi-Risk-RRT scores nodes against the sample.
//! - Costs are normalised by the root–goal distance (reference), not by each
//!   node's distance to the goal (paper).
//! - Sub-trees grow geometrically with straight collision-checked segments; a
//!   uniform sample within λ of the rooted tree extends it, within λ of a
//!   sub-tree joins it, otherwise seeds a new one. A random sub-tree that meets
//!   the rooted tree lends one heuristic sample and is deleted; the goal tree
//!   gives the heuristic path (root → meeting node → goal, shortened by
//!   shortcuts) and is then restarted (`refresh_goal_tree`).
//! - With a heuristic path, progress is measured along it, one segment at a
//!   time, so no node "sees" the goal through a wall.
//! - Added safety the papers do not have: a trajectory may only end where the
//!   robot can brake and then stand for `hold` seconds below the threshold;
//!   when standing still is itself unsafe the planner takes the path that stays
//!   safe longest; a robot already inside an obstacle margin may move if it does
//!   not get closer (static obstacles only: never into a pedestrian).
//! - Between planning cycles the [`Navigator`]'s guard brakes when the command would
//!   bring the robot within `guard_margin` of a predicted pedestrian and braking keeps
//!   more room: it checks the motion the controller really makes, not the plan.
//! - Toward a convex corner of the map (a wall's end, a pillar) the robot keeps a speed
//!   from which it is at rest before a person stepping out there and walking at it at
//!   `occlusion_walk_speed` (1.2 m/s) reaches it (with 0: stops before the corner).
//! - A robot that has stayed within 0.3 m for `recovery_after` seconds is stuck: until it
//!   has made a metre of progress it weighs moves by the people's share of their risk only
//!   (waiting never lowers the static risk of the way on) and goes by a navigation field
//!   around the walls ([`navfield`]) instead of the straight line or the heuristic path,
//!   which have local minima at walls.
//! - Within `dock_radius` of the goal the tree is offered one extra branch, a
//!   turn–drive–turn manoeuvre to the goal ([`dock`]), so the robot cannot
//!   stall just short of the grasp pose.
//! - `iterations` counts rooted-tree extensions per cycle, not wall-clock time,
//!   so a seed fully determines the plan.
pub mod approach;
pub mod dock;
pub mod goal;
pub mod kanayama;
pub mod kinematics;
pub mod map;
pub mod map_yaml;
pub mod navfield;
pub mod navigator;
pub mod params;
pub mod risk;
pub mod rrt;
pub mod subtrees;
pub mod tree;

pub use crate::rng::Rng;
pub use approach::{ApproachPlanner, Command};
pub use goal::{grasp_pose, trolley_obstacle};
pub use kanayama::{track, TrackerGains};
pub use kinematics::{control_window, propagate, RobotLimits};
pub use map::{Cell, OccupancyMap};
pub use navigator::Navigator;
pub use params::{MultiParams, PlannerKind, PlannerParams};
pub use risk::{BoxObstacle, PedestrianTrack, RiskField, RiskParams, SceneRisk};
pub use rrt::{Plan, PlanStatus, Planner, RobotState, TrajPoint};

/// Euclidean distance between two points of the plane.
pub fn dist(a: [f64; 2], b: [f64; 2]) -> f64 {
    (a[0] - b[0]).hypot(a[1] - b[1])
}
