//! Risk-aware motion planning toward the trolley's grasp pose: a time-indexed
//! Risk-RRT over unicycle controls, Multi-Risk-RRT's heuristic sub-trees and
//! Gaussian-mixture sampling on top, ROS `map_server` maps, the grasp-pose goal
//! and a Kanayama tracker. See `../shared/reference/robotics.md` §2 for the
//! algorithms and what their papers leave open; the choices made here are
//! documented on [`PlannerParams`] and [`MultiParams`].
pub mod goal;
pub mod kinematics;
pub mod map;
pub mod map_yaml;
pub mod params;
pub mod risk;
pub mod rrt;
pub mod subtrees;
pub mod tracker;
pub mod tree;

pub use goal::{grasp_pose, trolley_obstacle};
pub use kinematics::{control_window, propagate, RobotLimits};
pub use map::{Cell, OccupancyMap};
pub use params::{MultiParams, PlannerKind, PlannerParams};
pub use risk::{BoxObstacle, PedestrianTrack, RiskField, RiskParams, SceneRisk};
pub use crate::rng::Rng;
pub use rrt::{Plan, PlanStatus, Planner, RobotState, TrajPoint};
pub use tracker::{track, TrackerGains};
