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
    /// Focal length along u, pixels.
    pub fx: f64,
    /// Focal length along v, pixels.
    pub fy: f64,
    /// Principal point, u (pixel centres at integer coordinates).
    pub cx: f64,
    /// Principal point, v.
    pub cy: f64,
    /// Image width, pixels.
    pub width: u32,
    /// Image height, pixels.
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
///
/// Instead of the six intrinsics, `[camera]` may name a ROS `sensor_msgs/CameraInfo` YAML
/// calibration (path relative to the TOML file; see [`crate::camera_info`]), since a
/// CameraInfo has no mount:
///
/// ```toml
/// [camera]
/// ros_camera_info = "camera_info.yaml"
/// use = "projection_matrix"   # optional, rectified frames only: P instead of K, D ignored
/// ```
///
/// Giving both forms is an error. [`CameraSetup::to_toml_string`] always writes the six
/// numbers, so a saved setup stands alone.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CameraSetup {
    /// Intrinsics and image size (`[camera]`).
    pub camera: Camera,
    /// Pose of the camera on the robot (`[mount]`).
    pub mount: CameraMount,
}

/// `[camera]` as written: the six intrinsics or a CameraInfo file (checked in
/// [`CameraSetup::from_toml_str`]).
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawCamera {
    fx: Option<f64>,
    fy: Option<f64>,
    cx: Option<f64>,
    cy: Option<f64>,
    width: Option<u32>,
    height: Option<u32>,
    ros_camera_info: Option<String>,
    #[serde(rename = "use")]
    intrinsics: Option<crate::camera_info::IntrinsicsFrom>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawSetup {
    camera: RawCamera,
    mount: CameraMount,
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

    /// Parses TOML text. `path` names the file in messages and, when `[camera]` has
    /// `ros_camera_info`, is where that relative path starts (the CameraInfo is read then).
    pub fn from_toml_str(text: &str, path: &Path) -> Result<Self> {
        let parse = |msg: String| Error::Parse { path: path.to_path_buf(), msg };
        let raw: RawSetup = toml::from_str(text).map_err(|e| parse(e.to_string()))?;
        let c = raw.camera;
        let inline = [
            ("fx", c.fx.is_some()),
            ("fy", c.fy.is_some()),
            ("cx", c.cx.is_some()),
            ("cy", c.cy.is_some()),
            ("width", c.width.is_some()),
            ("height", c.height.is_some()),
        ];
        let camera = match &c.ros_camera_info {
            Some(file) => {
                let given: Vec<&str> = inline.iter().filter(|(_, g)| *g).map(|(k, _)| *k).collect();
                if !given.is_empty() {
                    return Err(parse(format!(
                        "`[camera]` has both `ros_camera_info` and {}: give either the CameraInfo file or \
                         fx, fy, cx, cy, width and height, not both",
                        given.iter().map(|k| format!("`{k}`")).collect::<Vec<_>>().join(", ")
                    )));
                }
                let yaml = path.parent().unwrap_or(Path::new("")).join(file);
                crate::camera_info::CameraInfo::load(&yaml)
                    .and_then(|info| info.to_camera(c.intrinsics.unwrap_or_default()))
                    .map_err(|e| parse(format!("`camera.ros_camera_info`: {e}")))?
            }
            None => {
                if c.intrinsics.is_some() {
                    return Err(parse("`camera.use` only applies with `camera.ros_camera_info`".into()));
                }
                if let Some((k, _)) = inline.iter().find(|(_, g)| !*g) {
                    return Err(parse(format!(
                        "missing `camera.{k}` (give fx, fy, cx, cy, width and height, or \
                         `ros_camera_info = \"calib.yaml\"` to read a ROS CameraInfo)"
                    )));
                }
                Camera {
                    fx: c.fx.unwrap_or_default(),
                    fy: c.fy.unwrap_or_default(),
                    cx: c.cx.unwrap_or_default(),
                    cy: c.cy.unwrap_or_default(),
                    width: c.width.unwrap_or_default(),
                    height: c.height.unwrap_or_default(),
                }
            }
        };
        let s = CameraSetup { camera, mount: raw.mount };
        s.validate().map_err(|e| parse(e.to_string()))?;
        Ok(s)
    }

    /// Loads and validates a camera TOML file. A `.yaml`/`.yml` file (a ROS CameraInfo) is
    /// refused with the TOML to write around it, since a CameraInfo has no mount.
    pub fn load(path: &Path) -> Result<Self> {
        let ext = path.extension().and_then(|e| e.to_str()).unwrap_or("").to_ascii_lowercase();
        if ext == "yaml" || ext == "yml" {
            let name = path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
            return Err(Error::Parse {
                path: path.to_path_buf(),
                msg: format!(
                    "the camera file is TOML, not YAML: a ROS CameraInfo has the intrinsics but not \
                     where the camera sits on the robot. Write a camera.toml next to it:\n\n\
                     [camera]\nros_camera_info = \"{name}\"\n\n\
                     [mount]\nheight = 0.55   # optical centre above the ground, m\n\
                     pitch = 0.1     # down-tilt, rad (positive looks down)\n\n\
                     and pass that instead (configs/camera_ros.toml is an example)"
                ),
            });
        }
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

    fn configs() -> std::path::PathBuf {
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../configs")
    }

    #[test]
    fn camera_toml_may_name_a_ros_camera_info() {
        let ros = CameraSetup::load(&configs().join("camera_ros.toml")).unwrap();
        assert_eq!(ros, CameraSetup::load(&configs().join("camera.toml")).unwrap());
        // What is saved stands alone, with the six numbers.
        let back = CameraSetup::from_toml_str(&ros.to_toml_string(), Path::new("saved.toml")).unwrap();
        assert_eq!(back, ros);
        // The rectified intrinsics (P), through the TOML.
        let dir = std::env::temp_dir().join(format!("hpps-camera-ros-{}", std::process::id()));
        std::fs::create_dir_all(dir.join("calib")).unwrap();
        let info = std::fs::read_to_string(configs().join("camera_info.yaml")).unwrap();
        let distorted = info
            .replace("[0.000000, 0.000000, 0.000000, 0.000000, 0.000000]", "[-0.05, 0.07, 0.0, 0.0, 0.0]")
            .replace("[607.300000, 0.000000, 320.600000, 0.000000, 0.000000", "[590.0, 0.0, 322.0, 0.0, 0.0");
        std::fs::write(dir.join("calib/ost.yaml"), distorted).unwrap();
        let mount = "[mount]\nheight = 0.55\npitch = 0.1\n";
        let toml = |camera: &str| {
            let p = dir.join("cam.toml");
            std::fs::write(&p, format!("[camera]\n{camera}\n{mount}")).unwrap();
            CameraSetup::load(&p)
        };
        let e = toml("ros_camera_info = \"calib/ost.yaml\"").unwrap_err().to_string();
        assert!(e.contains("cam.toml") && e.contains("ros_camera_info") && e.contains("ost.yaml"), "{e}");
        assert!(e.contains("does not undistort") && e.contains("use = \"projection_matrix\""), "{e}");
        let s = toml("ros_camera_info = \"calib/ost.yaml\"\nuse = \"projection_matrix\"").unwrap();
        assert_eq!((s.camera.fx, s.camera.cx, s.camera.fy), (590.0, 322.0, 607.6));
        // Mixing both forms, `use` alone, a wrong `use`, a missing intrinsic.
        let e = toml("ros_camera_info = \"calib/ost.yaml\"\nfx = 600.0\nwidth = 640").unwrap_err().to_string();
        assert!(e.contains("both `ros_camera_info` and `fx`, `width`"), "{e}");
        let e = toml("fx = 1.0\nfy = 1.0\ncx = 1.0\ncy = 1.0\nwidth = 2\nheight = 2\nuse = \"camera_matrix\"");
        assert!(e.unwrap_err().to_string().contains("only applies with `camera.ros_camera_info`"));
        let e = toml("ros_camera_info = \"calib/ost.yaml\"\nuse = \"p\"").unwrap_err().to_string();
        assert!(e.contains("projection_matrix"), "{e}");
        let e = toml("fx = 1.0\nfy = 1.0\ncx = 1.0\nwidth = 2\nheight = 2").unwrap_err().to_string();
        assert!(e.contains("missing `camera.cy`") && e.contains("ros_camera_info"), "{e}");
        let e = toml("ros_camera_info = \"nowhere.yaml\"").unwrap_err().to_string();
        assert!(e.contains("nowhere.yaml"), "{e}");
        std::fs::remove_dir_all(&dir).ok();
    }

    #[test]
    fn a_yaml_camera_file_is_refused_with_the_toml_to_write() {
        let e = CameraSetup::load(&configs().join("camera_info.yaml")).unwrap_err().to_string();
        assert!(e.contains("camera_info.yaml") && e.contains("not YAML"), "{e}");
        assert!(e.contains("ros_camera_info = \"camera_info.yaml\"") && e.contains("[mount]"), "{e}");
    }
}
