//! Synthetic airport scenes with exact labels: a small CPU software
//! rasteriser draws a procedural hall (tiled floor, walls, ceiling lights), luggage
//! trolleys built to the project's [`TrolleyModel`](hpps::trolley::TrolleyModel),
//! luggage on occupied trolleys, and people, pillars and barriers as occluders, seen
//! through the robot's [`CameraSetup`](hpps::camera::CameraSetup). Keypoint labels
//! are the model keypoints projected with that same camera, and visibility, boxes and
//! visible fractions are read off the renderer's id and depth buffers, so images and
//! geometry agree exactly. Everything is deterministic by seed.
//!
//! Entry points: [`Scene::random`] + [`render()`] for one dataset image,
//! [`dataset::write_dataset`] for a YOLO + COCO dataset ([`load::load_dataset`] reads one back), and
//! [`approach::ApproachSequence`] for a robot approaching a trolley (the demo).
//!
//! Conventions: world and robot frames are REP-103 (z up); the robot base frame is the
//! world frame for dataset images (robot at the origin facing +x). [`TrolleyLabel`]
//! coordinates are the project's pixel-centre image coordinates (see
//! [`hpps::camera`]); the YOLO and COCO files add 0.5 (pixel-edge convention, see
//! [`dataset`]). Keypoint visibility: 0 outside the image, 1 hidden (by another
//! object or by the trolley itself), 2 visible, decided from the id and depth buffers.
//! An occupied trolley's luggage is part of it (box, pixels, visible fraction).
pub mod approach;
pub mod background;
pub mod dataset;
pub mod labels;
pub mod load;
pub mod mesh;
#[doc(hidden)]
pub mod progress;
pub mod props;
pub mod raster;
pub mod render;
pub(crate) mod rng;
pub mod scene;
pub mod trolley_mesh;
pub mod view;

pub use approach::ApproachSequence;
pub use dataset::{write_dataset, DatasetSummary};
pub use labels::{ImageLabels, KeypointLabel, TrolleyLabel, VisibilityLevel, KP_OCCLUDED, KP_OUTSIDE, KP_VISIBLE};
pub use render::{render, Rendered};
pub use scene::{trolley_id, Scene, SynthConfig};
pub use view::View;
