//! HPPS CPU layer: everything a robot runs after the networks. Geometry, orientation
//! decoding, the Modified Moving Average Filter, the tracker and the planner. This crate
//! has no GPU dependency and no offline tooling (renderer, simulator, evaluation live in
//! `hpps-sim`), so it builds and is tested on any robot computer.
//!
//! Frame conventions are documented in [`camera`] (pixels, camera frame, robot
//! base frame) and [`trolley`] (trolley frame and yaw); [`camera_info`] reads a ROS
//! `sensor_msgs/CameraInfo` calibration for the camera file.
//!
//! Perception path: keypoints ([`geometry::KeypointObs`]) and the orientation bins
//! ([`orientation::decode`]) give a pose in the robot frame ([`geometry::locate`]);
//! [`filter::WorldFilter`] / [`tracker::Tracker`] refine it over time in the odometry
//! frame. [`kpfile`] is the `hpps locate` input; [`rng`] is a small seeded PRNG; [`output`]
//! is how every command writes files (checked up front, atomic, never a user's file lost).
#![warn(missing_docs)]
pub mod camera;
pub mod camera_info;
pub mod error;
pub mod filter;
pub mod geometry;
pub mod kpfile;
pub mod odometry;
pub mod orientation;
pub mod output;
pub mod planner;
pub mod pose;
pub mod relabel;
#[doc(hidden)]
pub mod rng;
pub mod ros;
pub mod tracker;
pub mod trolley;
mod yaml;

pub use camera::{Camera, CameraMount, CameraSetup};
pub use camera_info::{CameraInfo, IntrinsicsFrom};
pub use error::{Error, Result};
pub use pose::Pose2;
pub use trolley::TrolleyModel;
