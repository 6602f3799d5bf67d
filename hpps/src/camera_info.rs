//! ROS `sensor_msgs/CameraInfo` calibration files: the YAML that ROS `camera_calibration`
//! writes and `camera_info_manager` reads (`image_width`, `image_height`, `camera_name`,
//! `camera_matrix`, `distortion_model`, `distortion_coefficients`, `rectification_matrix`,
//! `projection_matrix`, each matrix as `{rows, cols, data}`), so a robot's existing
//! calibration can be used as it is. Parsed by hand (block or flow style, data lists wrapped
//! over several lines), with errors that name the file, the line and the key.
//!
//! HPPS's camera is a pinhole without distortion ([`Camera`]). The conversion
//! ([`CameraInfo::to_camera`]) therefore either takes K (`camera_matrix`) and refuses any
//! non-zero distortion coefficient, or, for rectified images (`image_rect` from
//! `image_proc`), takes the left 3×3 of P (`projection_matrix`) and ignores D.
//!
//! A CameraInfo has no mount (camera height, pitch, …), so the user's file stays the camera
//! TOML ([`CameraSetup`](crate::CameraSetup)), which may name a CameraInfo instead of
//! listing fx, fy, cx, cy, width and height:
//!
//! ```toml
//! [camera]
//! ros_camera_info = "camera_info.yaml"   # relative to this TOML file
//! # use = "projection_matrix"            # rectified frames only: intrinsics from P, D ignored
//!
//! [mount]
//! height = 0.55
//! pitch = 0.1
//! ```
use crate::camera::Camera;
use crate::error::{Error, Result};
use crate::yaml::{self, err, Entry, Value};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// Which matrix of a CameraInfo gives the pinhole intrinsics (the `use` key of the camera TOML).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum IntrinsicsFrom {
    /// K, the intrinsics of the raw (distorted) image; refused unless every distortion
    /// coefficient is zero, since HPPS does not undistort.
    #[default]
    CameraMatrix,
    /// The left 3×3 of P, the intrinsics of the rectified image (`image_rect`); D is ignored.
    /// Valid only when HPPS is fed rectified frames. Tx and Ty (non-zero for the second
    /// camera of a stereo pair) are ignored: the intrinsics are those of this camera's own
    /// rectified frame, and the `[mount]` must describe that frame (rectification rotates it
    /// by R from the physical camera; R is the identity for a monocular camera).
    ProjectionMatrix,
}

/// A parsed `sensor_msgs/CameraInfo` YAML file: the message's calibration fields as written.
#[derive(Clone, Debug, PartialEq)]
pub struct CameraInfo {
    /// `image_width`, pixels.
    pub width: u32,
    /// `image_height`, pixels.
    pub height: u32,
    /// `camera_name` (empty when absent).
    pub camera_name: String,
    /// `camera_matrix` K, row-major 3×3.
    pub k: [f64; 9],
    /// `distortion_model` (`plumb_bob`, `rational_polynomial`, `equidistant`, …; empty when absent).
    pub distortion_model: String,
    /// `distortion_coefficients` D (empty when absent).
    pub d: Vec<f64>,
    /// `rectification_matrix` R, row-major 3×3, if given.
    pub r: Option<[f64; 9]>,
    /// `projection_matrix` P, row-major 3×4, if given.
    pub p: Option<[f64; 12]>,
    /// The file, and the lines of the keys, for messages.
    path: PathBuf,
    lines: Lines,
}

#[derive(Clone, Debug, Default, PartialEq)]
struct Lines {
    k: usize,
    d: usize,
    p: usize,
}

/// Where a message about a refused distortion tells the user to go.
const RECTIFIED_HINT: &str = "hpps does not undistort: feed it rectified frames (the `image_rect` topic of \
     `image_proc`) and give the intrinsics of the rectified image, the left 3×3 of P: write \
     `use = \"projection_matrix\"` next to `ros_camera_info` in the camera TOML \
     (CameraInfo::to_camera(IntrinsicsFrom::ProjectionMatrix) in code)";

/// Largest CameraInfo file read, bytes (a real one is under 2 KB).
pub const MAX_CAMERA_INFO_BYTES: u64 = 1 << 20;

fn number(path: &Path, line: usize, key: &str, s: &str) -> Result<f64> {
    let v: f64 = s.parse().map_err(|_| err(path, line, format!("`{key}` is not a number: `{s}`")))?;
    if !v.is_finite() {
        return Err(err(path, line, format!("`{key}` must be finite, got `{s}`")));
    }
    Ok(v)
}

fn scalar<'a>(path: &Path, e: &'a Entry) -> Result<&'a str> {
    match &e.value {
        Value::Scalar(s) => Ok(s),
        _ => Err(err(path, e.line, format!("`{}` must be a single value", e.key))),
    }
}

fn size(path: &Path, line: usize, key: &str, s: &str) -> Result<u32> {
    match s.parse::<u32>() {
        Ok(v) if v > 0 => Ok(v),
        _ => Err(err(path, line, format!("`{key}` must be a positive whole number, got `{s}`"))),
    }
}

/// A `{rows, cols, data}` matrix: checks its size against `want` (`None` = any) and returns
/// the data row-major.
fn matrix(path: &Path, e: &Entry, want_rows: Option<usize>, want_cols: Option<usize>) -> Result<Vec<f64>> {
    let Value::Map(m) = &e.value else {
        return Err(err(path, e.line, format!("`{}` must be a mapping with `rows`, `cols` and `data`", e.key)));
    };
    let get =
        |k: &str| m.iter().find(|x| x.key == k).ok_or_else(|| err(path, e.line, format!("`{}` has no `{k}`", e.key)));
    let dim = |k: &str| -> Result<(usize, usize)> {
        let x = get(k)?;
        let s = scalar(path, x)?;
        let v = s
            .parse::<usize>()
            .map_err(|_| err(path, x.line, format!("`{}.{k}` must be a whole number, got `{s}`", e.key)))?;
        Ok((v, x.line))
    };
    let (rows, rl) = dim("rows")?;
    let (cols, cl) = dim("cols")?;
    for (name, got, want, line) in [("rows", rows, want_rows, rl), ("cols", cols, want_cols, cl)] {
        if let Some(w) = want {
            if got != w {
                return Err(err(path, line, format!("`{}` must have {name}: {w}, got {got}", e.key)));
            }
        }
    }
    let data = get("data")?;
    let Value::List(items) = &data.value else {
        return Err(err(path, data.line, format!("`{}.data` must be a list `[..]`", e.key)));
    };
    if items.len() != rows * cols {
        return Err(err(
            path,
            data.line,
            format!("`{}.data` has {} numbers, {rows}×{cols} needs {}", e.key, items.len(), rows * cols),
        ));
    }
    items.iter().enumerate().map(|(i, (s, line))| number(path, *line, &format!("{}.data[{i}]", e.key), s)).collect()
}

impl CameraInfo {
    /// Parses CameraInfo YAML text; `path` is only used in messages. Checks the shapes (K and
    /// R 3×3, P 3×4, D one row) and that every entry is a finite number, but not the values:
    /// [`CameraInfo::to_camera`] does. Unknown keys are ignored, as `camera_info_manager` does.
    pub fn parse(text: &str, path: &Path) -> Result<Self> {
        let doc = yaml::parse(text, path)?;
        let missing = |k: &str| Error::Parse {
            path: path.to_path_buf(),
            msg: format!("missing key `{k}` (not a ROS CameraInfo calibration?)"),
        };
        let find = |k: &str| doc.iter().find(|e| e.key == k);
        let req = |k: &str| find(k).ok_or_else(|| missing(k));
        let w = req("image_width")?;
        let h = req("image_height")?;
        let k = req("camera_matrix")?;
        let mut info = CameraInfo {
            width: size(path, w.line, "image_width", scalar(path, w)?)?,
            height: size(path, h.line, "image_height", scalar(path, h)?)?,
            camera_name: match find("camera_name") {
                Some(e) => scalar(path, e)?.to_string(),
                None => String::new(),
            },
            k: matrix(path, k, Some(3), Some(3))?.try_into().expect("3×3 checked"),
            distortion_model: match find("distortion_model") {
                Some(e) => scalar(path, e)?.to_string(),
                None => String::new(),
            },
            d: Vec::new(),
            r: None,
            p: None,
            path: path.to_path_buf(),
            lines: Lines { k: k.line, ..Lines::default() },
        };
        if let Some(e) = find("distortion_coefficients") {
            info.d = matrix(path, e, Some(1), None)?;
            info.lines.d = e.line;
        }
        if let Some(e) = find("rectification_matrix") {
            info.r = Some(matrix(path, e, Some(3), Some(3))?.try_into().expect("3×3 checked"));
        }
        if let Some(e) = find("projection_matrix") {
            info.p = Some(matrix(path, e, Some(3), Some(4))?.try_into().expect("3×4 checked"));
            info.lines.p = e.line;
        }
        Ok(info)
    }

    /// Reads and parses a CameraInfo file (at most [`MAX_CAMERA_INFO_BYTES`]).
    pub fn load(path: &Path) -> Result<Self> {
        use std::io::Read;
        let io = |source| Error::Io { path: path.to_path_buf(), source };
        let mut text = String::new();
        std::fs::File::open(path).map_err(io)?.take(MAX_CAMERA_INFO_BYTES + 1).read_to_string(&mut text).map_err(io)?;
        if text.len() as u64 > MAX_CAMERA_INFO_BYTES {
            return Err(Error::Parse {
                path: path.to_path_buf(),
                msg: format!("larger than {} KiB: not a CameraInfo calibration", MAX_CAMERA_INFO_BYTES >> 10),
            });
        }
        Self::parse(&text, path)
    }

    /// The pinhole camera these calibration values describe, its intrinsics from K or P
    /// (see [`IntrinsicsFrom`]). Refuses skew, a matrix that is not a pinhole's
    /// (`[[fx, 0, cx], [0, fy, cy], [0, 0, 1]]`), and, from K, any non-zero distortion
    /// coefficient.
    pub fn to_camera(&self, from: IntrinsicsFrom) -> Result<Camera> {
        let path = &self.path;
        // Zero up to rounding in the last printed digit of a large value.
        let zero = |v: f64, scale: f64| v.abs() <= 1e-9 * scale.abs().max(1.0);
        let pinhole = |key: &str, line: usize, m: [[f64; 4]; 3]| -> Result<(f64, f64, f64, f64)> {
            let [[fx, s, cx, _], [a, fy, cy, _], [b, c, one, _]] = m;
            if m.iter().flatten().all(|&v| v == 0.0) {
                return Err(err(
                    path,
                    line,
                    format!("`{key}` is all zeros: the camera is not calibrated (ROS publishes zeros then)"),
                ));
            }
            if !zero(s, fx) {
                return Err(err(
                    path,
                    line,
                    format!("`{key}` has skew {s} (row 0, column 1); hpps's pinhole model has none"),
                ));
            }
            if !zero(a, fy) || !zero(b, 1.0) || !zero(c, 1.0) || !zero(one - 1.0, 1.0) {
                return Err(err(
                    path,
                    line,
                    format!(
                        "`{key}` is not a pinhole matrix [[fx, 0, cx], [0, fy, cy], [0, 0, 1]]: rows 1-2 are \
                         [{a}, {fy}, {cy}], [{b}, {c}, {one}]"
                    ),
                ));
            }
            Ok((fx, fy, cx, cy))
        };
        let (fx, fy, cx, cy) = match from {
            IntrinsicsFrom::CameraMatrix => {
                let k = self.k;
                let intr = pinhole(
                    "camera_matrix",
                    self.lines.k,
                    [[k[0], k[1], k[2], 0.0], [k[3], k[4], k[5], 0.0], [k[6], k[7], k[8], 0.0]],
                )?;
                if self.d.iter().any(|&v| v != 0.0) {
                    let model =
                        if self.distortion_model.is_empty() { "unnamed" } else { self.distortion_model.as_str() };
                    return Err(err(
                        path,
                        self.lines.d,
                        format!(
                            "`distortion_coefficients` are not all zero ({model}: {:?}), so K describes a \
                             distorted image; {RECTIFIED_HINT}",
                            self.d
                        ),
                    ));
                }
                intr
            }
            IntrinsicsFrom::ProjectionMatrix => {
                let Some(p) = self.p else {
                    return Err(Error::Parse {
                        path: path.clone(),
                        msg: "no `projection_matrix`, which `use = \"projection_matrix\"` needs".into(),
                    });
                };
                let (fx, fy, cx, cy) = pinhole(
                    "projection_matrix",
                    self.lines.p,
                    [[p[0], p[1], p[2], p[3]], [p[4], p[5], p[6], p[7]], [p[8], p[9], p[10], p[11]]],
                )?;
                if !zero(p[11], 1.0) {
                    return Err(err(
                        path,
                        self.lines.p,
                        format!("`projection_matrix` row 2 must be [0, 0, 1, 0], its last entry is {}", p[11]),
                    ));
                }
                (fx, fy, cx, cy)
            }
        };
        let cam = Camera { fx, fy, cx, cy, width: self.width, height: self.height };
        cam.validate().map_err(|e| Error::Parse { path: path.clone(), msg: e.to_string() })?;
        Ok(cam)
    }
}

impl Camera {
    /// The camera of a ROS `sensor_msgs/CameraInfo` YAML calibration (`path` only names it
    /// in messages), from K: refused if any distortion coefficient is non-zero, since HPPS
    /// does not undistort. For rectified frames use
    /// `CameraInfo::parse(text, path)?.to_camera(IntrinsicsFrom::ProjectionMatrix)`.
    pub fn from_camera_info(text: &str, path: &Path) -> Result<Camera> {
        CameraInfo::parse(text, path)?.to_camera(IntrinsicsFrom::CameraMatrix)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// What ROS `camera_calibration` writes (flow-style data lists).
    const FLOW: &str = "image_width: 640
image_height: 480
camera_name: head_camera
camera_matrix:
  rows: 3
  cols: 3
  data: [607.3, 0, 320.6, 0, 607.6, 241.2, 0, 0, 1]
distortion_model: plumb_bob
distortion_coefficients:
  rows: 1
  cols: 5
  data: [0, 0, 0, 0, 0]
rectification_matrix:
  rows: 3
  cols: 3
  data: [1, 0, 0, 0, 1, 0, 0, 0, 1]
projection_matrix:
  rows: 3
  cols: 4
  data: [600.1, 0, 321.0, 0, 0, 601.2, 240.5, 0, 0, 0, 1, 0]
";

    fn p() -> &'static Path {
        Path::new("calib.yaml")
    }

    #[test]
    fn flow_style_gives_k() {
        let c = Camera::from_camera_info(FLOW, p()).unwrap();
        assert_eq!(c, Camera::d435_640x480());
        let info = CameraInfo::parse(FLOW, p()).unwrap();
        assert_eq!(info.camera_name, "head_camera");
        assert_eq!(info.distortion_model, "plumb_bob");
        assert_eq!(info.d, vec![0.0; 5]);
        let c = info.to_camera(IntrinsicsFrom::ProjectionMatrix).unwrap();
        assert_eq!((c.fx, c.fy, c.cx, c.cy, c.width), (600.1, 601.2, 321.0, 240.5, 640));
    }

    #[test]
    fn block_style_wrapped_lists_and_inline_maps() {
        // Block lists (indented or not), a data list wrapped over lines, and a flow mapping.
        let t = "---
image_width: 640   # pixels
image_height: 480
camera_matrix:
  rows: 3
  cols: 3
  data:
  - 607.3
  - 0.
  - 320.6
  - 0
  - 607.6
  - 241.2
  - 0
  - 0
  - 1
distortion_model: \"plumb_bob\"
distortion_coefficients:
  rows: 1
  cols: 5
  data:
    - 0.0
    - 0.0
    - 0.0
    - 0.0
    - 0.0
projection_matrix: {rows: 3, cols: 4,
   data: [ 607.3, 0., 320.6, 0., 0., 607.6,
           241.2, 0., 0., 0., 1., 0. ]}
";
        let info = CameraInfo::parse(t, p()).unwrap();
        assert_eq!(info.to_camera(IntrinsicsFrom::CameraMatrix).unwrap(), Camera::d435_640x480());
        assert_eq!(info.to_camera(IntrinsicsFrom::ProjectionMatrix).unwrap(), Camera::d435_640x480());
        assert!(info.r.is_none());
    }

    #[test]
    fn distortion_is_refused_with_the_way_out() {
        let t = FLOW.replace("data: [0, 0, 0, 0, 0]", "data: [-0.05, 0.07, 0.001, 0, 0]");
        let e = Camera::from_camera_info(&t, p()).unwrap_err().to_string();
        assert!(e.contains("calib.yaml") && e.contains("line 9") && e.contains("distortion_coefficients"), "{e}");
        assert!(e.contains("does not undistort") && e.contains("image_rect"), "{e}");
        assert!(e.contains("use = \"projection_matrix\""), "{e}");
        // The rectified image's intrinsics are still usable.
        let c = CameraInfo::parse(&t, p()).unwrap().to_camera(IntrinsicsFrom::ProjectionMatrix).unwrap();
        assert_eq!(c.fx, 600.1);
    }

    #[test]
    fn skew_and_non_pinhole_matrices_are_refused() {
        let t = FLOW.replace("[607.3, 0, 320.6,", "[607.3, 0.5, 320.6,");
        let e = Camera::from_camera_info(&t, p()).unwrap_err().to_string();
        assert!(e.contains("line 4") && e.contains("skew"), "{e}");
        let t = FLOW.replace("[607.3, 0, 320.6, 0, 607.6, 241.2, 0, 0, 1]", "[0, 0, 0, 0, 0, 0, 0, 0, 0]");
        let e = Camera::from_camera_info(&t, p()).unwrap_err().to_string();
        assert!(e.contains("line 4") && e.contains("not calibrated"), "{e}");
        let t = FLOW.replace("0, 0, 1]", "0, 0, 2]");
        let e = Camera::from_camera_info(&t, p()).unwrap_err().to_string();
        assert!(e.contains("not a pinhole matrix"), "{e}");
        let t = FLOW.replace("1, 0]", "1, 5]");
        let e = CameraInfo::parse(&t, p()).unwrap().to_camera(IntrinsicsFrom::ProjectionMatrix).unwrap_err();
        assert!(e.to_string().contains("row 2 must be [0, 0, 1, 0]"), "{e}");
        // Tx of a stereo pair's second camera is allowed (and ignored).
        let t = FLOW.replace("[600.1, 0, 321.0, 0,", "[600.1, 0, 321.0, -36.0,");
        assert!(CameraInfo::parse(&t, p()).unwrap().to_camera(IntrinsicsFrom::ProjectionMatrix).is_ok());
        let no_p = FLOW.split("projection_matrix").next().unwrap();
        let e = CameraInfo::parse(no_p, p()).unwrap().to_camera(IntrinsicsFrom::ProjectionMatrix).unwrap_err();
        assert!(e.to_string().contains("no `projection_matrix`"), "{e}");
    }

    #[test]
    fn wrong_sizes_and_values_name_the_line_and_key() {
        let cases = [
            (
                FLOW.replace("  rows: 3\n  cols: 3\n  data: [607.3", "  rows: 2\n  cols: 3\n  data: [607.3"),
                "line 5",
                "rows: 3",
            ),
            (FLOW.replace("0, 607.6, 241.2,", "0, 607.6,"), "line 7", "has 8 numbers"),
            (FLOW.replace("607.6", "six"), "line 7", "`camera_matrix.data[4]` is not a number: `six`"),
            (FLOW.replace("607.6", ".nan"), "line 7", "camera_matrix.data[4]"),
            (FLOW.replace("image_width: 640", "image_width: -640"), "line 1", "image_width"),
            (FLOW.replace("  rows: 3\n  cols: 4", "  rows: 4\n  cols: 3"), "line 18", "projection_matrix"),
            (FLOW.replace("camera_name: head_camera\n", "camera_name: [a]\n"), "line 3", "single value"),
            (FLOW.replace("  data: [0, 0, 0, 0, 0]", "  data: [0, 0, 0, 0, 0"), "line 12", "not closed"),
            (FLOW.replace("image_height: 480", "image_width: 480"), "line 2", "duplicate key"),
            (
                FLOW.replace(
                    "rectification_matrix:\n  rows: 3\n  cols: 3\n  data: [1, 0, 0, 0, 1, 0, 0, 0, 1]\n",
                    "rectification_matrix: identity\n",
                ),
                "line 13",
                "mapping",
            ),
            (FLOW.replace("camera_matrix:\n", "camera_matrix: 3\n"), "line 5", "already has its value"),
            (FLOW.replace("image_height: 480\n", "image_height: 480\n\t x: 1\n"), "line 3", "tab"),
        ];
        for (t, line, what) in cases {
            let e = Camera::from_camera_info(&t, p()).unwrap_err().to_string();
            assert!(
                e.starts_with("calib.yaml: ") && e.contains(line) && e.contains(what),
                "{e}\n(want {line}, {what})"
            );
        }
        // Data wrapped over lines: the bad number's own line.
        let t = FLOW.replace(
            "data: [607.3, 0, 320.6, 0, 607.6, 241.2, 0, 0, 1]",
            "data: [607.3, 0, 320.6,\n    0, 607.6, x,\n    0, 0, 1]",
        );
        let e = Camera::from_camera_info(&t, p()).unwrap_err().to_string();
        assert!(e.contains("line 8") && e.contains("data[5]"), "{e}");
        let e = Camera::from_camera_info("image_width: 640\n", p()).unwrap_err().to_string();
        assert!(e.contains("missing key `image_height`"), "{e}");
    }
}
