//! Pinhole camera and its mounting on the robot.
//!
//! Conventions (used everywhere in this crate):
//! - **Pixels**: pixel centres sit at integer coordinates, like OpenCV: the
//!   top-left pixel's centre is (u, v) = (0, 0), u grows right, v grows down, and
//!   the image covers [−0.5, W − 0.5] × [−0.5, H − 0.5].
//! - **Camera (optical) frame**: x right, y down, z forward along the optical axis.
//! - **Robot base frame** (ROS REP-103): origin on the ground below the robot's
//!   reference point, x forward, y left, z up; yaw counter-clockwise seen from above.
//!
//! No lens distortion is modelled: undistort keypoints before using them.
use crate::error::{check_finite, read_text, write_text, Error, Result};
use glam::{DMat3, DVec2, DVec3};
use serde::{Deserialize, Serialize};
use std::path::Path;

/// Pinhole intrinsics K = [[fx, 0, cx], [0, fy, cy], [0, 0, 1]] and the image size.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Camera {
    pub fx: f64,
    pub fy: f64,
    pub cx: f64,
    pub cy: f64,
    pub width: u32,
    pub height: u32,
}

impl Camera {
    /// A RealSense-D435-like colour camera at 640 × 480 (fx ≈ fy ≈ 607 px). A test
    /// and example fixture only: real intrinsics are calibrated per unit.
    pub fn d435_640x480() -> Self {
        Camera {
            fx: 607.3,
            fy: 607.6,
            cx: 320.6,
            cy: 241.2,
            width: 640,
            height: 480,
        }
    }

    /// Checks the values are usable (positive focal lengths and size, finite centre).
    pub fn validate(&self) -> Result<()> {
        for (f, v) in [("camera.fx", self.fx), ("camera.fy", self.fy)] {
            check_finite(f, v)?;
            if v <= 0.0 {
                return Err(Error::invalid(f, format!("focal length must be > 0, got {v}")));
            }
        }
        check_finite("camera.cx", self.cx)?;
        check_finite("camera.cy", self.cy)?;
        if self.width == 0 || self.height == 0 {
            return Err(Error::invalid("camera.width/height", "image size must be non-zero"));
        }
        Ok(())
    }

    /// The intrinsic matrix K.
    pub fn k(&self) -> DMat3 {
        DMat3::from_cols(
            DVec3::new(self.fx, 0.0, 0.0),
            DVec3::new(0.0, self.fy, 0.0),
            DVec3::new(self.cx, self.cy, 1.0),
        )
    }

    /// Projects a camera-frame point to pixels; `None` when it is not in front of
    /// the camera (z ≤ 1e-9). The pixel may lie outside the image: see [`Camera::contains`].
    pub fn project(&self, p: DVec3) -> Option<DVec2> {
        if p.z.is_nan() || p.z <= 1e-9 {
            return None;
        }
        Some(DVec2::new(self.fx * p.x / p.z + self.cx, self.fy * p.y / p.z + self.cy))
    }

    /// The viewing ray ρ = K⁻¹·[u, v, 1]ᵀ in the camera frame (z component 1, not normalised).
    pub fn unproject(&self, px: DVec2) -> DVec3 {
        DVec3::new((px.x - self.cx) / self.fx, (px.y - self.cy) / self.fy, 1.0)
    }

    /// Whether a pixel lies inside the image area [−0.5, W − 0.5] × [−0.5, H − 0.5].
    pub fn contains(&self, px: DVec2) -> bool {
        px.x >= -0.5 && px.y >= -0.5 && px.x <= self.width as f64 - 0.5 && px.y <= self.height as f64 - 0.5
    }
}

/// Where the camera sits on the robot.
///
/// The camera centre is at (`x`, `y`, `height`) in the robot base frame, so
/// `height` is λ, the camera's distance above the (flat) ground. Its attitude is
/// yaw about base z, then `pitch` about the (yawed) left axis, **positive looking
/// down**, then `roll` about the optical axis direction (right-handed about the
/// forward axis). All angles in radians. With all angles zero the optical axis
/// points along base +x and image "down" is base −z.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CameraMount {
    /// λ: height of the optical centre above the ground, metres (> 0).
    pub height: f64,
    /// Down-tilt of the optical axis, radians (positive = looking down).
    #[serde(default)]
    pub pitch: f64,
    /// Rotation about the forward axis, radians.
    #[serde(default)]
    pub roll: f64,
    /// Heading of the optical axis relative to robot +x, radians (CCW).
    #[serde(default)]
    pub yaw: f64,
    /// Forward offset of the camera from the base origin, metres.
    #[serde(default)]
    pub x: f64,
    /// Left offset of the camera from the base origin, metres.
    #[serde(default)]
    pub y: f64,
}

/// Rotation taking optical-frame axes (x right, y down, z forward) to a level,
/// forward-looking body frame (x forward, y left, z up).
fn optical_to_body() -> DMat3 {
    // Columns: where the camera's x, y, z axes point in the body frame.
    DMat3::from_cols(DVec3::new(0.0, -1.0, 0.0), DVec3::new(0.0, 0.0, -1.0), DVec3::new(1.0, 0.0, 0.0))
}

impl CameraMount {
    /// A level-ish mount: camera `height` m above the ground, looking `pitch` rad down.
    pub fn new(height: f64, pitch: f64) -> Self {
        CameraMount { height, pitch, roll: 0.0, yaw: 0.0, x: 0.0, y: 0.0 }
    }

    /// Checks the values are finite and the height positive.
    pub fn validate(&self) -> Result<()> {
        for (f, v) in [
            ("mount.height", self.height),
            ("mount.pitch", self.pitch),
            ("mount.roll", self.roll),
            ("mount.yaw", self.yaw),
            ("mount.x", self.x),
            ("mount.y", self.y),
        ] {
            check_finite(f, v)?;
        }
        if self.height <= 0.0 {
            return Err(Error::invalid("mount.height", format!("must be > 0 m, got {}", self.height)));
        }
        Ok(())
    }

    /// Rotation R_base←cam (camera-frame vectors to robot-base vectors).
    pub fn rotation_cam_to_base(&self) -> DMat3 {
        DMat3::from_rotation_z(self.yaw)
            * DMat3::from_rotation_y(self.pitch)
            * DMat3::from_rotation_x(self.roll)
            * optical_to_body()
    }

    /// Camera centre in the robot base frame.
    pub fn position(&self) -> DVec3 {
        DVec3::new(self.x, self.y, self.height)
    }

    /// Maps a camera-frame point to the robot base frame.
    pub fn cam_to_base(&self, p_cam: DVec3) -> DVec3 {
        self.rotation_cam_to_base() * p_cam + self.position()
    }

    /// Maps a robot-base point to the camera frame.
    pub fn base_to_cam(&self, p_base: DVec3) -> DVec3 {
        self.rotation_cam_to_base().transpose() * (p_base - self.position())
    }

    /// N: the unit ground normal expressed in the camera frame, pointing **up**
    /// (away from the floor). Ground points X (camera frame) satisfy N·X = −λ; a
    /// point at height ζ satisfies N·X = ζ − λ (the paper writes −Nᵀ·Y + λ = 0 with
    /// the opposite sign of N).
    pub fn ground_normal_cam(&self) -> DVec3 {
        self.rotation_cam_to_base().transpose() * DVec3::Z
    }
}

/// A camera file: intrinsics plus mount, as stored in `camera.toml`:
///
/// ```toml
/// [camera]
/// fx = 607.3
/// fy = 607.6
/// cx = 320.6
/// cy = 241.2
/// width = 640
/// height = 480
///
/// [mount]
/// height = 0.55   # λ, metres
/// pitch = 0.10    # radians, positive looks down
/// ```
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CameraSetup {
    pub camera: Camera,
    pub mount: CameraMount,
}

impl CameraSetup {
    /// The example rig used by the evaluation and tests: a D435-like camera 0.55 m
    /// above the floor, pitched 0.10 rad down.
    pub fn example() -> Self {
        CameraSetup {
            camera: Camera::d435_640x480(),
            mount: CameraMount::new(0.55, 0.10),
        }
    }

    /// Validates both parts.
    pub fn validate(&self) -> Result<()> {
        self.camera.validate()?;
        self.mount.validate()
    }

    /// Parses TOML text; `path` is only used in messages.
    pub fn from_toml_str(text: &str, path: &Path) -> Result<Self> {
        let s: CameraSetup =
            toml::from_str(text).map_err(|e| Error::Parse { path: path.to_path_buf(), msg: e.to_string() })?;
        s.validate().map_err(|e| Error::Parse { path: path.to_path_buf(), msg: e.to_string() })?;
        Ok(s)
    }

    /// Loads and validates a camera TOML file.
    pub fn load(path: &Path) -> Result<Self> {
        Self::from_toml_str(&read_text(path)?, path)
    }

    /// Serialises to TOML text.
    pub fn to_toml_string(&self) -> String {
        toml::to_string_pretty(self).unwrap_or_default()
    }

    /// Saves as TOML; refuses to replace an existing file unless `force`.
    pub fn save(&self, path: &Path, force: bool) -> Result<()> {
        write_text(path, &self.to_toml_string(), force)
    }

    /// Projects a robot-base point to pixels (`None` if behind the camera).
    pub fn project_base(&self, p_base: DVec3) -> Option<DVec2> {
        self.camera.project(self.mount.base_to_cam(p_base))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn level_camera_axes() {
        let m = CameraMount::new(1.0, 0.0);
        // A point 5 m straight ahead at camera height projects to the principal point.
        let p = m.base_to_cam(DVec3::new(5.0, 0.0, 1.0));
        assert!((p - DVec3::new(0.0, 0.0, 5.0)).length() < 1e-12);
        // A point to the left is at negative camera x; a point below is at positive camera y.
        assert!(m.base_to_cam(DVec3::new(5.0, 1.0, 1.0)).x < 0.0);
        assert!(m.base_to_cam(DVec3::new(5.0, 0.0, 0.0)).y > 0.0);
        assert!((m.ground_normal_cam() - DVec3::new(0.0, -1.0, 0.0)).length() < 1e-12);
    }

    #[test]
    fn pitch_down_moves_horizon_up() {
        let cam = Camera::d435_640x480();
        let m = CameraMount::new(1.0, 0.2);
        let far = cam.project(m.base_to_cam(DVec3::new(1000.0, 0.0, 1.0))).unwrap();
        assert!(far.y < cam.cy, "horizon should be above the centre when pitched down");
        let n = m.ground_normal_cam();
        let g = m.base_to_cam(DVec3::new(3.0, 0.5, 0.0));
        assert!((n.dot(g) + 1.0).abs() < 1e-12, "ground points satisfy N·X = −λ");
    }

    #[test]
    fn project_unproject_roundtrip() {
        let cam = Camera::d435_640x480();
        let p = DVec3::new(0.3, -0.2, 4.0);
        let px = cam.project(p).unwrap();
        let ray = cam.unproject(px);
        assert!((ray * 4.0 - p).length() < 1e-12);
        assert!(cam.project(DVec3::new(0.0, 0.0, -1.0)).is_none());
        let m = CameraMount {
            height: 0.7,
            pitch: 0.1,
            roll: 0.05,
            yaw: -0.2,
            x: 0.3,
            y: -0.1,
        };
        let b = DVec3::new(2.0, 0.4, 0.3);
        assert!((m.cam_to_base(m.base_to_cam(b)) - b).length() < 1e-12);
    }

    #[test]
    fn toml_roundtrip_and_errors() {
        let s = CameraSetup::example();
        let text = s.to_toml_string();
        let back = CameraSetup::from_toml_str(&text, Path::new("cam.toml")).unwrap();
        assert_eq!(s, back);
        let bad = text.replace("fx = 607.3", "fx = -1.0");
        let err = CameraSetup::from_toml_str(&bad, Path::new("cam.toml")).unwrap_err().to_string();
        assert!(err.contains("cam.toml") && err.contains("camera.fx"), "{err}");
    }
}
