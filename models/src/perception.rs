//! The HPPS perception pipeline as a library: build it from weights and a camera, then call
//! [`Perception::process`] once per frame with the robot's odometry pose and the frame's
//! timestamp; it returns every tracked idle trolley with its filtered pose, full (x, y, θ)
//! covariance, stamp and track id. [`hpps::planner::ApproachPlanner`] turns the target's pose
//! and the people around into a (v, ω) command.
//!
//! ```no_run
//! use hpps::{CameraSetup, Pose2, TrolleyModel};
//! use hpps_models::perception::{Perception, PerceptionConfig};
//! use hpps_runtime::{Gpu, Image};
//! use std::sync::Arc;
//!
//! let gpu = Arc::new(Gpu::new(Default::default())?);
//! let camera = CameraSetup::load(std::path::Path::new("configs/camera.toml"))?;
//! let mut perception = Perception::new(&gpu, camera, TrolleyModel::default(), &PerceptionConfig::default())?;
//! # let (rgba, width, height) = (vec![0u8; 640 * 480 * 4], 640, 480);
//! let frame = Image::new(width, height, rgba)?;
//! for t in perception.process(&frame, Pose2::new(0.0, 0.0, 0.0), 0.0)? {
//!     println!("track {} at ({:.2}, {:.2}) in odom, σx {:.2} m", t.track, t.pose.x, t.pose.y, t.covariance[0][0].sqrt());
//! }
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```
//!
//! Per frame: YOLOv5 on the GPU, keypoints and orientation for the best idle boxes as one GPU
//! batch, the ground-plane geometry on the CPU (poses in the robot frame, REP-105
//! `base_footprint`), then the multi-trolley tracker and its per-track MMAF in the odometry
//! frame (`odom`). [`Perception::frame`] gives the single-frame results without tracking.
use crate::keypoints::{CropHeatmaps, Keypoint, PoseEstimator};
use crate::nms::{Detection, NmsConfig};
use crate::yolov5::Yolov5;
use hpps::filter::{rotate_covariance, Cov3};
use hpps::geometry::{locate_labelled, GeometryParams, KeypointObs, TrolleyEstimate};
use hpps::orientation::{decode_standard, OrientationEstimate};
use hpps::relabel::{resolve_peaks, Relabeling, View};
use hpps::ros::{PoseWithCovarianceStamped, BASE_FOOTPRINT, ODOM};
use hpps::tracker::{Tracker, TrackerParams};
use hpps::{CameraSetup, Pose2, TrolleyModel};
use hpps_runtime::{Gpu, Image, Weights};
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Instant;

/// How far (heatmap cells, either axis) from where the located pose puts a joint its map's
/// response is looked for ([`Relabeling::guided`]).
pub const GUIDE_CELLS: usize = 2;

/// Idle trolleys per frame that get keypoints and orientation (one GPU batch).
pub const MAX_IDLE: usize = 4;

/// One idle trolley of a frame.
pub struct IdleTrolley {
    /// Its detection box, class and confidence (original pixels).
    pub detection: Detection,
    /// The keypoints decoded in its box (original pixels): each joint's strongest peak.
    pub keypoints: Vec<Keypoint>,
    /// The keypoints as the geometry labelled them from the heatmap peaks
    /// ([`hpps::relabel::resolve_peaks`]; the decoded ones when relabeling is off): what the
    /// estimate used, and the joints it placed by the pose without using them
    /// ([`Relabeling::placed_by_pose`]).
    pub labelled: Vec<KeypointObs>,
    /// The decoded orientation distribution, when the network has an orientation head.
    pub orientation: Option<OrientationEstimate>,
    /// The orientation network's bins (softmax), for evaluation and logging.
    pub orientation_bins: Vec<f32>,
    /// Robot-frame pose, when at least one keypoint passed the geometry's guards.
    pub estimate: Option<TrolleyEstimate>,
}

impl IdleTrolley {
    /// The keypoints as the geometry takes them (joint index, pixel, confidence).
    pub fn keypoint_obs(&self) -> Vec<KeypointObs> {
        keypoint_obs(&self.keypoints)
    }
}

fn keypoint_obs(kps: &[Keypoint]) -> Vec<KeypointObs> {
    kps.iter().enumerate().map(|(j, k)| KeypointObs::new(j, k.x as f64, k.y as f64, k.conf as f64)).collect()
}

/// Everything one frame gave, before tracking.
pub struct FrameResult {
    /// All detections, sorted by confidence.
    pub detections: Vec<Detection>,
    /// The best idle trolleys (at most [`MAX_IDLE`]) with keypoints, orientation and pose.
    pub idle: Vec<IdleTrolley>,
    /// Detector time, ms.
    pub detect_ms: f64,
    /// Keypoint and orientation time, ms.
    pub pose_ms: f64,
    /// Geometry time, ms.
    pub geometry_ms: f64,
}

/// One tracked trolley after a frame: what a robot acts on.
#[derive(Clone, Debug, PartialEq)]
pub struct TrackedTrolley {
    /// Track id, stable across frames while the trolley is tracked.
    pub track: u32,
    /// Whether the track has enough hits to be trusted (and chosen as target).
    pub confirmed: bool,
    /// Whether this is the trolley the robot is approaching (the nearest confirmed one,
    /// kept while it lives).
    pub target: bool,
    /// The frame's timestamp, seconds.
    pub stamp: f64,
    /// Filtered pose in the odometry frame (`odom`).
    pub pose: Pose2,
    /// Row-major covariance of (x, y, θ) of `pose`, `odom` frame.
    pub covariance: Cov3,
    /// The same pose in the robot frame at this frame (`base_footprint`).
    pub pose_base: Pose2,
    /// Its covariance in the robot frame.
    pub covariance_base: Cov3,
    /// Matched detections so far.
    pub hits: usize,
}

impl TrackedTrolley {
    /// As a `geometry_msgs/PoseWithCovarianceStamped` in `odom`.
    pub fn to_ros_odom(&self) -> PoseWithCovarianceStamped {
        PoseWithCovarianceStamped::planar(&self.pose, &self.covariance, self.stamp, ODOM)
    }
    /// As a `geometry_msgs/PoseWithCovarianceStamped` in `base_footprint`.
    pub fn to_ros_base(&self) -> PoseWithCovarianceStamped {
        PoseWithCovarianceStamped::planar(&self.pose_base, &self.covariance_base, self.stamp, BASE_FOOTPRINT)
    }
}

/// Which networks to load and how to run them. The default is the bundled weights in
/// `models/weights/` (paths relative to the working directory) at the detector's own input size.
#[derive(Clone, Debug)]
pub struct PerceptionConfig {
    /// YOLOv5 detector weights.
    pub detector: PathBuf,
    /// Keypoint HRNet (or a MEBOW-style network that also gives the orientation).
    pub keypoints: PathBuf,
    /// Separate orientation network, if the keypoint network has no orientation head.
    pub orientation: Option<PathBuf>,
    /// Detector input size, pixels (square, multiple of 32); `None`: the `imgsz` the
    /// detector's weights record, else 320. A detector run at another size than it was trained
    /// at loses much of its accuracy.
    pub size: Option<usize>,
    /// Detector thresholds.
    pub nms: NmsConfig,
    /// Tracker and per-track filter settings.
    pub tracker: TrackerParams,
}

impl Default for PerceptionConfig {
    fn default() -> Self {
        let orientation = PathBuf::from("models/weights/orientation.safetensors");
        PerceptionConfig {
            detector: "models/weights/detector.safetensors".into(),
            keypoints: "models/weights/keypoints.safetensors".into(),
            orientation: orientation.exists().then_some(orientation),
            size: None,
            nms: NmsConfig::default(),
            tracker: TrackerParams::default(),
        }
    }
}

/// The loaded pipeline: three networks compiled on one GPU, the camera, the trolley model,
/// the geometry settings and the tracker.
pub struct Perception {
    detector: Yolov5,
    poser: PoseEstimator,
    /// The detector's class names.
    pub names: Vec<String>,
    idle_class: usize,
    /// Detector input size, pixels.
    pub size: usize,
    /// Detector thresholds.
    pub nms: NmsConfig,
    /// Camera intrinsics and mount.
    pub setup: CameraSetup,
    /// Trolley keypoint model.
    pub model: TrolleyModel,
    /// Geometry thresholds and noise levels.
    pub geometry: GeometryParams,
    tracker: Tracker,
    last_stamp: Option<f64>,
}

/// Why perception could not be loaded or run.
#[derive(Debug, thiserror::Error)]
pub enum PerceptionError {
    /// The runtime or a network failed (device, weights, shapes).
    #[error(transparent)]
    Runtime(#[from] hpps_runtime::Error),
    /// The inputs do not make a usable pipeline (a missing file, a network without a head).
    #[error("{0}")]
    Setup(String),
}

fn open(path: &Path, what: &str) -> Result<Weights, PerceptionError> {
    if !path.exists() {
        return Err(PerceptionError::Setup(format!(
            "{what} weights not found at {}: run from the repository root, or pass the file (see models/weights/README.md)",
            path.display()
        )));
    }
    Ok(Weights::open(path)?)
}

impl Perception {
    /// Loads the networks named in `config` (a keypoint HRNet plus an orientation network, or
    /// one MEBOW-style network giving both when `config.orientation` is None) and compiles and
    /// warms up everything for up to `MAX_IDLE` crops, so the first frame runs at steady-state
    /// speed.
    pub fn new(
        gpu: &Arc<Gpu>,
        setup: CameraSetup,
        model: TrolleyModel,
        config: &PerceptionConfig,
    ) -> Result<Perception, PerceptionError> {
        let det_w = open(&config.detector, "detector")?;
        let kp_w = open(&config.keypoints, "keypoint")?;
        let or_w = config.orientation.as_deref().map(|p| open(p, "orientation")).transpose()?;
        let size = match config.size {
            Some(n) => n,
            None => match det_w.metadata().get("imgsz") {
                Some(m) => m.trim().parse::<usize>().map_err(|_| {
                    PerceptionError::Setup(format!(
                        "{}: metadata `imgsz` = {m:?} is not one square size; give the detector input size",
                        config.detector.display()
                    ))
                })?,
                None => 320,
            },
        };
        let mut detector = Yolov5::new(gpu, &det_w)?;
        let poser = PoseEstimator::new(gpu, &kp_w, or_w.as_ref())?;
        if poser.bins().is_none() {
            return Err(PerceptionError::Setup(format!(
                "{} has no orientation head and no --orientation network was given; HPPS needs the yaw",
                config.keypoints.display()
            )));
        }
        if poser.joints() != model.len() {
            return Err(PerceptionError::Setup(format!(
                "{} predicts {} keypoints but the trolley model has {} ({}); the model's keypoints must be the \
                 network's joints, in order",
                config.keypoints.display(),
                poser.joints(),
                model.len(),
                model.keypoints.iter().map(|k| k.name.as_str()).collect::<Vec<_>>().join(", ")
            )));
        }
        let names = detector.names().to_vec();
        let idle_class = names.iter().position(|n| n.contains("idle")).unwrap_or(0);
        let warm = Image::new(8, 8, vec![128; 256])?;
        detector.detect(&[&warm], size, size, &config.nms)?;
        let mut p = Perception {
            detector,
            poser,
            names,
            idle_class,
            size,
            nms: config.nms,
            setup,
            model,
            geometry: GeometryParams::default(),
            tracker: Tracker::new(config.tracker),
            last_stamp: None,
        };
        for n in 1..=MAX_IDLE {
            p.poser.prepare(n)?;
        }
        Ok(p)
    }

    /// One frame taken at `stamp` seconds with the robot at `odometry` (its `base_footprint`
    /// pose in `odom`): detection, keypoints, orientation and geometry, then tracking. Returns
    /// every live track. Stamps must not decrease.
    pub fn process(
        &mut self,
        img: &Image,
        odometry: Pose2,
        stamp: f64,
    ) -> Result<Vec<TrackedTrolley>, PerceptionError> {
        Ok(self.process_frame(img, odometry, stamp)?.1)
    }

    /// As [`Perception::process`], also returning the frame's own results (detections,
    /// keypoints, timings).
    pub fn process_frame(
        &mut self,
        img: &Image,
        odometry: Pose2,
        stamp: f64,
    ) -> Result<(FrameResult, Vec<TrackedTrolley>), PerceptionError> {
        if !stamp.is_finite() {
            return Err(PerceptionError::Setup(format!("timestamp {stamp} is not a finite number")));
        }
        if let Some(last) = self.last_stamp.filter(|&l| stamp < l) {
            return Err(PerceptionError::Setup(format!("timestamp {stamp} s is before the previous frame's {last} s")));
        }
        if !(odometry.x.is_finite() && odometry.y.is_finite() && odometry.theta.is_finite()) {
            return Err(PerceptionError::Setup(format!("odometry pose {odometry:?} is not finite")));
        }
        self.last_stamp = Some(stamp);
        let fr = self.frame(img)?;
        let dets: Vec<(Pose2, Cov3)> =
            fr.idle.iter().filter_map(|t| t.estimate.as_ref().map(|e| (e.pose, e.covariance()))).collect();
        self.tracker.update_with_covariance(odometry, &dets, |_| true);
        let params = self.tracker_params();
        let target = self.tracker.target().map(|t| t.id);
        let tracks = self
            .tracker
            .tracks()
            .iter()
            .map(|t| {
                let covariance = t.covariance.unwrap_or([
                    [f64::INFINITY, 0.0, 0.0],
                    [0.0, f64::INFINITY, 0.0],
                    [0.0, 0.0, f64::INFINITY],
                ]);
                TrackedTrolley {
                    track: t.id,
                    confirmed: t.confirmed(&params),
                    target: Some(t.id) == target,
                    stamp,
                    pose: t.pose,
                    covariance,
                    pose_base: odometry.between(&t.pose),
                    covariance_base: rotate_covariance(&covariance, -odometry.theta),
                    hits: t.hits,
                }
            })
            .collect();
        Ok((fr, tracks))
    }

    /// The tracker's settings.
    pub fn tracker_params(&self) -> TrackerParams {
        self.tracker.params()
    }

    /// Forgets the current target (e.g. once it is collected); the next frame picks the
    /// nearest remaining confirmed trolley.
    pub fn release_target(&mut self) {
        self.tracker.release_target()
    }

    /// The joints neither observed nor shared that the located `pose` (robot base frame) puts
    /// on the crop where their own map responds with at least `min_conf` within
    /// [`GUIDE_CELLS`] of it ([`Relabeling::guided`]). A net that feeds both handle maps from
    /// one channel gives the brighter handle the only peak; the other shows as a shoulder of
    /// the same map, which no local-maximum search finds.
    fn guided_joints(
        &self,
        pose: &Pose2,
        observed: &[KeypointObs],
        shared: &[KeypointObs],
        maps: &CropHeatmaps,
    ) -> Vec<KeypointObs> {
        (0..self.model.len())
            .filter(|&j| observed.iter().chain(shared).all(|k| k.id != j))
            .filter_map(|j| {
                let at = self.setup.project_base(self.model.point_at(j, pose)?)?;
                let ([u, v], s) = maps.strongest_near(j, at.x, at.y, GUIDE_CELLS)?;
                (s as f64 >= self.geometry.min_conf).then(|| KeypointObs::new(j, u, v, s as f64))
            })
            .collect()
    }

    /// The detector's input size in use, pixels (square).
    pub fn detector_size(&self) -> usize {
        self.size
    }

    /// [`Perception::frame`], and from the same forward pass the detections under another NMS
    /// (an evaluation's AP wants every detection from confidence 0.001, the pipeline only those
    /// it acts on), sorted by confidence.
    pub fn frame_and_detections(
        &mut self,
        img: &Image,
        nms: &NmsConfig,
    ) -> Result<(FrameResult, Vec<Detection>), PerceptionError> {
        let t0 = Instant::now();
        let cfgs = [self.nms, *nms];
        let mut per_cfg = self.detector.detect_each(&[img], self.size, self.size, &cfgs)?.remove(0);
        let other = per_cfg.remove(1).detections;
        let detect_ms = t0.elapsed().as_secs_f64() * 1e3;
        Ok((self.frame_from(img, per_cfg.remove(0).detections, detect_ms)?, other))
    }

    /// Detection, keypoints, orientation and geometry of one frame, without tracking.
    pub fn frame(&mut self, img: &Image) -> Result<FrameResult, PerceptionError> {
        let t0 = Instant::now();
        let detections = self.detector.detect(&[img], self.size, self.size, &self.nms)?.remove(0).detections;
        let detect_ms = t0.elapsed().as_secs_f64() * 1e3;
        self.frame_from(img, detections, detect_ms)
    }

    /// The stages after the detector, on its `detections` of `img`.
    fn frame_from(
        &mut self,
        img: &Image,
        detections: Vec<Detection>,
        detect_ms: f64,
    ) -> Result<FrameResult, PerceptionError> {
        // Detections come sorted by confidence; the keypoint stage takes the best idle ones.
        let idle_dets: Vec<Detection> =
            detections.iter().filter(|d| d.class == self.idle_class).take(MAX_IDLE).cloned().collect();
        let t1 = Instant::now();
        let boxes: Vec<[f32; 4]> = idle_dets.iter().map(|d| [d.x0, d.y0, d.x1, d.y1]).collect();
        let poses = if boxes.is_empty() { vec![] } else { self.poser.estimate(img, &boxes)? };
        let pose_ms = t1.elapsed().as_secs_f64() * 1e3;
        let t2 = Instant::now();
        let idle = idle_dets
            .into_iter()
            .zip(poses)
            .map(|(detection, p)| {
                let orientation = p.orientation.as_ref().and_then(|probs| {
                    let probs: Vec<f64> = probs.iter().map(|&x| x as f64).collect();
                    decode_standard(&probs).ok()
                });
                let mut labelled = keypoint_obs(&p.keypoints);
                let estimate = orientation.as_ref().and_then(|o| {
                    let (mut yaw, mut relabel) = (o.yaw_input(), Relabeling::default());
                    if self.geometry.relabel {
                        // The whole picture, not the crop: the crop is cut from the visible box, and
                        // a reading that puts joints outside it but in the picture claims parts of
                        // the trolley the detector did not see (`hpps::relabel` module doc).
                        let d = &detection;
                        let view = View {
                            picture: [0.0, 0.0, img.width as f64, img.height as f64],
                            detected: Some(([d.x0, d.y0, d.x1, d.y1].map(f64::from), d.conf as f64)),
                        };
                        (labelled, yaw, relabel) =
                            resolve_peaks(&self.setup, &self.model, &p.peaks, view, &yaw, &self.geometry);
                    }
                    let mut e = locate_labelled(&self.setup, &self.model, &labelled, &yaw, &self.geometry).estimate?;
                    if self.geometry.relabel {
                        relabel.guided = self.guided_joints(&e.pose, &labelled, &relabel.shared, &p.heatmaps);
                    }
                    // Joints placed by the pose are reported, not counted again for the position.
                    labelled.extend(relabel.shared.iter().chain(&relabel.guided).copied());
                    labelled.sort_by_key(|k| k.id);
                    e.relabel = relabel;
                    Some(e)
                });
                let orientation_bins = p.orientation.unwrap_or_default();
                IdleTrolley {
                    detection,
                    keypoints: p.keypoints,
                    labelled,
                    orientation,
                    orientation_bins,
                    estimate,
                }
            })
            .collect();
        let geometry_ms = t2.elapsed().as_secs_f64() * 1e3;
        Ok(FrameResult { detections, idle, detect_ms, pose_ms, geometry_ms })
    }
}
