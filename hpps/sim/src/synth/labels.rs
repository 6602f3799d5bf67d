//! Ground truth for every trolley, read off the id and depth buffers: the visible-pixel
//! box, the full (unoccluded) box and pixel count from a render of the trolley alone,
//! keypoints projected with the project's `CameraSetup` and their visibility, pose,
//! and the paper's categories.
use super::raster::Frame;
use super::scene::{trolley_id, Object, SynthConfig, TrolleyPlacement};
use super::view::View;
use glam::DVec3;
use hpps::geometry::{yaw_from_robot, YawFrame};
use hpps::pose::Pose2;
use serde::{Deserialize, Serialize};

/// Keypoint visibility, COCO style. 0: outside the image or behind the camera.
pub const KP_OUTSIDE: u8 = 0;
/// 1: inside the image but hidden, by another object or by the trolley itself.
pub const KP_OCCLUDED: u8 = 1;
/// 2: visible.
pub const KP_VISIBLE: u8 = 2;

/// The paper's visibility levels (Tab. "trolley-detection"): < 40 %, 40–80 %, > 80 %.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum VisibilityLevel {
    /// Less than 40 % visible.
    #[serde(rename = "lt40")]
    Low,
    /// 40 % to 80 % visible.
    #[serde(rename = "40to80")]
    Medium,
    /// More than 80 % visible.
    #[serde(rename = "gt80")]
    High,
}

impl VisibilityLevel {
    /// The level of a visible fraction in [0, 1] (0.4 and 0.8 themselves are `Medium`).
    pub fn of(fraction: f64) -> Self {
        if fraction < 0.4 {
            VisibilityLevel::Low
        } else if fraction <= 0.8 {
            VisibilityLevel::Medium
        } else {
            VisibilityLevel::High
        }
    }
}

/// One projected model keypoint. `u, v` are image coordinates (pixel centres at
/// integers) even when the point is outside the image; `depth` is optical-axis z.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct KeypointLabel {
    /// Keypoint name, as in the trolley model.
    pub name: String,
    /// Column, pixels (pixel-centre convention).
    pub u: f64,
    /// Row, pixels (pixel-centre convention).
    pub v: f64,
    /// Distance along the optical axis, metres (≤ 0 behind the camera).
    pub depth: f64,
    /// 0 outside the image or behind the camera, 1 occluded, 2 visible.
    pub visibility: u8,
}

/// Everything known about one trolley in one image.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TrolleyLabel {
    /// Index into the scene's trolleys (stable across the frames of a sequence).
    pub index: usize,
    /// Whether it carries luggage.
    pub occupied: bool,
    /// Pose in the robot base frame (REP-103): what HPPS estimates.
    pub pose_base: Pose2,
    /// Pose in the world frame.
    pub pose_world: Pose2,
    /// Yaw relative to the horizontal viewing ray from the camera to the trolley centre
    /// (`geometry::YawFrame::ViewingRay`): the appearance angle an image-only
    /// orientation network can see.
    pub yaw_relative: f64,
    /// Trolley centre (on the ground) in the camera optical frame, metres.
    pub centre_cam: [f64; 3],
    /// The model keypoints, in the model's order.
    pub keypoints: Vec<KeypointLabel>,
    /// Tight box `[x_min, y_min, x_max, y_max]` around the visible pixels of the
    /// trolley and, when occupied, its luggage (pixel
    /// edges, so inside [−0.5, W − 0.5] × [−0.5, H − 0.5]); `None` if none visible.
    pub bbox_visible: Option<[f64; 4]>,
    /// Tight box around the pixels the trolley covers when drawn alone, not clipped
    /// to the image; `None` if it projects to no pixel at all.
    pub bbox_full: Option<[f64; 4]>,
    /// Pixels showing the trolley (luggage included) in the image.
    pub visible_pixels: u64,
    /// Pixels it covers drawn alone, counting those beyond the image border.
    pub full_pixels: u64,
    /// visible_pixels / full_pixels (0 when full_pixels is 0): occlusion and truncation.
    pub visible_fraction: f64,
    /// Level of `visible_fraction`.
    pub visibility_level: VisibilityLevel,
    /// Whether it is big and visible enough to be a detection target (in YOLO labels).
    pub labelled: bool,
}

/// Ground truth of one rendered image.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ImageLabels {
    /// Image width, pixels.
    pub width: u32,
    /// Image height, pixels.
    pub height: u32,
    /// Robot base pose in the world frame.
    pub robot_pose: Pose2,
    /// Every trolley of the scene, labelled for detection or not.
    pub trolleys: Vec<TrolleyLabel>,
    /// Labelled trolleys (the paper's count categories).
    pub trolley_count: usize,
    /// Labelled idle trolleys.
    pub idle_count: usize,
    /// Labelled occupied trolleys.
    pub occupied_count: usize,
}

/// Visible fraction from which a trolley counts as "not occluded" in the paper's
/// count and classification rows.
pub const UNOCCLUDED: f64 = 0.95;

impl ImageLabels {
    /// The rows of the paper's detection table (Tab. "trolley-detection") this image
    /// belongs to, over its labelled trolleys:
    /// `visibility_gt80` / `visibility_40to80` / `visibility_lt40` (a single idle trolley),
    /// `count_1` / `count_2` / `count_3` (only idle trolleys, none occluded),
    /// `class_idle` / `class_occupied` (a single trolley, not occluded), and `complex`
    /// (several trolleys, both states, at least one idle one 40–80 % visible).
    pub fn paper_categories(&self) -> Vec<&'static str> {
        let t: Vec<&TrolleyLabel> = self.trolleys.iter().filter(|t| t.labelled).collect();
        let mut out = Vec::new();
        if t.len() == 1 && !t[0].occupied {
            out.push(match t[0].visibility_level {
                VisibilityLevel::High => "visibility_gt80",
                VisibilityLevel::Medium => "visibility_40to80",
                VisibilityLevel::Low => "visibility_lt40",
            });
        }
        if (1..=3).contains(&t.len()) && t.iter().all(|x| !x.occupied && x.visible_fraction >= UNOCCLUDED) {
            out.push(["count_1", "count_2", "count_3"][t.len() - 1]);
        }
        if t.len() == 1 && t[0].visible_fraction >= UNOCCLUDED {
            out.push(if t[0].occupied { "class_occupied" } else { "class_idle" });
        }
        let mixed = t.iter().any(|x| x.occupied) && t.iter().any(|x| !x.occupied);
        if t.len() >= 2 && mixed && t.iter().any(|x| !x.occupied && x.visibility_level == VisibilityLevel::Medium) {
            out.push("complex");
        }
        out
    }
}

fn pixel_box(frame: &Frame, id: u16) -> (u64, Option<[f64; 4]>) {
    let (mut n, mut x0, mut y0, mut x1, mut y1) = (0u64, i32::MAX, i32::MAX, i32::MIN, i32::MIN);
    for y in 0..frame.h as i32 {
        let row = y as usize * frame.w as usize;
        for x in 0..frame.w as i32 {
            if frame.id[row + x as usize] == id {
                n += 1;
                x0 = x0.min(x);
                x1 = x1.max(x);
                y0 = y0.min(y);
                y1 = y1.max(y);
            }
        }
    }
    if n == 0 {
        return (0, None);
    }
    let (ox, oy) = (frame.x0 as f64, frame.y0 as f64);
    (n, Some([x0 as f64 + ox - 0.5, y0 as f64 + oy - 0.5, x1 as f64 + ox + 0.5, y1 as f64 + oy + 0.5]))
}

/// Depth tolerance for "nothing in front of this keypoint": the keypoint sits on a
/// tube or wheel surface a few centimetres behind the first surface hit.
pub fn depth_tolerance(depth: f64) -> f64 {
    0.08 + 0.01 * depth
}

/// Visibility of a keypoint at image coordinate `px` and depth `d` against the scene
/// buffers: visible when a pixel of this trolley at (or behind) the keypoint's depth
/// lies within one pixel of it.
pub fn keypoint_visibility(frame: &Frame, id: u16, px: [f64; 2], d: f64, inside: bool) -> u8 {
    if !inside {
        return KP_OUTSIDE;
    }
    let (ci, cj) = (px[0].round() as i32, px[1].round() as i32);
    for j in cj - 1..=cj + 1 {
        for i in ci - 1..=ci + 1 {
            if let Some(idx) = frame.index(i, j) {
                if frame.id[idx] == id && f64::from(frame.depth[idx]) >= d - depth_tolerance(d) {
                    return KP_VISIBLE;
                }
            }
        }
    }
    KP_OCCLUDED
}

/// Labels for trolley `index` (placed as `placement`), given the full scene render.
pub fn trolley_label(
    cfg: &SynthConfig,
    view: &View,
    robot: &Pose2,
    frame: &Frame,
    object: &Object,
    index: usize,
    placement: &TrolleyPlacement,
) -> TrolleyLabel {
    let (pose_world, occupied) = (placement.pose, placement.occupied);
    let cam = &cfg.setup.camera;
    let id = trolley_id(index);
    let pose_base = robot.inverse().compose(&pose_world);
    let mut keypoints = Vec::with_capacity(cfg.model.len());
    for (k, mk) in cfg.model.keypoints.iter().enumerate() {
        let p_base = cfg.model.point_at(k, &pose_base).unwrap_or(DVec3::ZERO);
        let pc = cfg.setup.mount.base_to_cam(p_base);
        let (u, v, inside) = match cam.project(pc) {
            Some(px) => (px.x, px.y, cam.contains(px)),
            None => (f64::NAN, f64::NAN, false),
        };
        let visibility = keypoint_visibility(frame, id, [u, v], pc.z, inside);
        let (u, v) = if u.is_finite() { (u, v) } else { (0.0, 0.0) };
        keypoints.push(KeypointLabel { name: mk.name.clone(), u, v, depth: pc.z, visibility });
    }
    let (visible_pixels, bbox_visible) = pixel_box(frame, id);
    let (full_pixels, bbox_full) = full_coverage(view, object, id);
    let visible_fraction = if full_pixels > 0 { (visible_pixels as f64 / full_pixels as f64).min(1.0) } else { 0.0 };
    let c = cfg.setup.mount.base_to_cam(DVec3::new(pose_base.x, pose_base.y, 0.0));
    let labelled = visible_pixels >= cfg.min_visible_pixels
        && bbox_visible.map(|b| b[2] - b[0] >= 4.0 && b[3] - b[1] >= 4.0).unwrap_or(false);
    TrolleyLabel {
        index,
        occupied,
        pose_base,
        pose_world,
        yaw_relative: yaw_from_robot(&cfg.setup, pose_base.theta, YawFrame::ViewingRay, [pose_base.x, pose_base.y]),
        centre_cam: [c.x, c.y, c.z],
        keypoints,
        bbox_visible,
        bbox_full,
        visible_pixels,
        full_pixels,
        visible_fraction,
        visibility_level: VisibilityLevel::of(visible_fraction),
        labelled,
    }
}

/// Renders the trolley alone into a window around its projection (which may extend
/// past the image, up to one image size on each side) and counts its pixels.
fn full_coverage(view: &View, object: &Object, id: u16) -> (u64, Option<[f64; 4]>) {
    let (w, h) = (view.width as f64, view.height as f64);
    let (mut x0, mut y0, mut x1, mut y1) = (f64::MAX, f64::MAX, f64::MIN, f64::MIN);
    for t in &object.mesh.tris {
        for p in t.p {
            if let Some((uv, z)) = view.project(p.as_dvec3()) {
                if z > 0.05 {
                    x0 = x0.min(uv[0]);
                    x1 = x1.max(uv[0]);
                    y0 = y0.min(uv[1]);
                    y1 = y1.max(uv[1]);
                }
            }
        }
    }
    if x0 > x1 {
        return (0, None);
    }
    let xa = (x0.floor() - 1.0).max(-w) as i32;
    let xb = (x1.ceil() + 1.0).min(2.0 * w) as i32;
    let ya = (y0.floor() - 1.0).max(-h) as i32;
    let yb = (y1.ceil() + 1.0).min(2.0 * h) as i32;
    if xa >= xb || ya >= yb {
        return (0, None);
    }
    let mut f = Frame::new(xa, ya, (xb - xa) as u32, (yb - ya) as u32);
    f.draw(&view.fast(), &object.mesh, id, &super::raster::Light::default());
    pixel_box(&f, id)
}
