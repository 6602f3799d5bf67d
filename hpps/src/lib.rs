//! HPPS CPU layer: everything after the networks. Geometry, orientation decoding,
//! the Modified Moving Average Filter, the EPnP baseline, the planner and the
//! simulators. This crate has no GPU dependency by design, so it can run and be
//! tested on any robot computer.
//!
//! Frame conventions are documented in [`camera`] (pixels, camera frame, robot
//! base frame) and [`trolley`] (trolley frame and yaw).
//!
//! Perception path: keypoints ([`geometry::KeypointObs`]) and the orientation bins
//! ([`orientation::decode`]) give a pose in the robot frame ([`geometry::locate`]);
//! [`filter::WorldFilter`] / [`tracker::Tracker`] refine it over time in the odometry
//! frame. [`epnp::solve_epnp`] is Xiao's baseline. [`eval`] reproduces the paper's
//! localisation table; [`kpfile`] is the `hpps locate` input. [`plot`] writes PNG
//! figures, [`rng`] is a small seeded PRNG.
pub mod camera;
pub mod epnp;
pub mod error;
pub mod eval;
pub mod filter;
pub mod font;
pub mod geometry;
pub mod kpfile;
pub mod linalg;
pub mod orientation;
pub mod planner;
pub mod plot;
pub mod pose;
pub mod rng;
pub mod sim;
pub mod synth;
pub mod tracker;
pub mod trolley;

pub use camera::{Camera, CameraMount, CameraSetup};
pub use error::{Error, Result};
pub use pose::Pose2;
pub use trolley::TrolleyModel;
