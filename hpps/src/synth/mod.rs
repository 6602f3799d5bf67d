//! Synthetic airport scenes with exact labels (issue 7): a small CPU software
//! rasteriser draws a procedural hall (tiled floor, walls, ceiling lights), luggage
//! trolleys built to the project's [`TrolleyModel`](crate::trolley::TrolleyModel),
//! luggage on occupied trolleys, and people, pillars and barriers as occluders, seen
//! through the robot's [`CameraSetup`](crate::camera::CameraSetup). Keypoint labels
//! are the model keypoints projected with that same camera, and visibility, boxes and
//! visible fractions are read off the renderer's id and depth buffers, so images and
//! geometry agree exactly. Everything is deterministic by seed.
//!
//! Entry points: [`Scene::random`] + [`render`] for one dataset image,
//! [`dataset::write_dataset`] for a YOLO + COCO dataset, and
//! [`approach::ApproachSequence`] for a robot approaching a trolley (the demo).
pub mod approach;
pub mod background;
pub mod dataset;
pub mod labels;
pub mod mesh;
pub mod progress;
pub mod props;
pub mod raster;
pub mod render;
pub mod rng;
pub mod scene;
pub mod trolley_mesh;
pub mod view;

pub use labels::{ImageLabels, KeypointLabel, TrolleyLabel, VisibilityLevel, KP_OCCLUDED, KP_OUTSIDE, KP_VISIBLE};
pub use render::{render, Rendered};
pub use scene::{trolley_id, Scene, SynthConfig};
pub use view::View;
