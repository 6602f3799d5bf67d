//! The prior trolley model 𝓜 = {𝓨_i = (x_i, y_i, ζ_i)}: keypoints relative to the
//! trolley centre on the ground, and the body size.
//!
//! **Trolley frame and yaw.** Origin: centre of the body's footprint, on the
//! ground. +x points from the handle to the front (the nose/luggage-plate end),
//! so the handle is at the rear (−x); +y is the trolley's left when standing
//! behind it at the handle; +z is up. The trolley's yaw θ is the angle of its +x
//! axis in the robot (or world) frame, counter-clockwise. So θ = 0 means the
//! trolley points away from a robot that faces it, handle towards the robot; θ = π
//! means its front faces the robot.
//!
//! **Default keypoints** (indices are the keypoint network's channel order):
//! 0 front-left wheel contact, 1 front-right wheel contact, 2 rear-left wheel
//! contact, 3 rear-right wheel contact (all on the ground, ζ = 0), 4 left handle
//! end, 5 right handle end (top of the handle, ζ = 1.01 m). The layout follows a
//! standard nesting airport luggage trolley of the paper's body size
//! (0.79 m × 0.525 m × 1.01 m): four castor contacts slightly inside the footprint
//! and the push-bar ends at the top rear corners. The positions are approximate
//! (not measured on a specific product); load a measured model from TOML for a
//! real fleet. The points are not coplanar, which EPnP needs.
use crate::error::{check_finite, read_text, write_text, Error, Result};
use glam::DVec3;
use serde::{Deserialize, Serialize};
use std::path::Path;

/// One model keypoint 𝓨_i in the trolley frame.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ModelKeypoint {
    /// Human-readable name, e.g. `front_left_wheel`.
    pub name: String,
    /// Forward offset from the centre (towards the front), metres.
    pub x: f64,
    /// Left offset from the centre, metres.
    pub y: f64,
    /// ζ: height above the ground, metres.
    pub zeta: f64,
}

impl ModelKeypoint {
    /// A keypoint at (x, y, ζ) metres in the trolley frame.
    pub fn new(name: &str, x: f64, y: f64, zeta: f64) -> Self {
        ModelKeypoint { name: name.to_string(), x, y, zeta }
    }
    /// As a 3-vector (x, y, ζ) in the trolley frame.
    pub fn position(&self) -> DVec3 {
        DVec3::new(self.x, self.y, self.zeta)
    }
}

/// Body size of the trolley, metres: `length` along its x axis, `width` along y,
/// `height` along z.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BodySize {
    /// Along the trolley's x axis (handle to front), metres.
    pub length: f64,
    /// Along the trolley's y axis, metres.
    pub width: f64,
    /// Along z, metres.
    pub height: f64,
}

/// The trolley prior model: body size and keypoints (index = keypoint id).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrolleyModel {
    /// Size of the body.
    pub body: BodySize,
    /// The keypoints; the index is the keypoint id (the network's channel order).
    pub keypoints: Vec<ModelKeypoint>,
}

impl Default for TrolleyModel {
    fn default() -> Self {
        Self::airport_default()
    }
}

impl TrolleyModel {
    /// The paper's body size, 0.79 m × 0.525 m × 1.01 m.
    pub const PAPER_BODY: BodySize = BodySize { length: 0.79, width: 0.525, height: 1.01 };

    /// The default 6-keypoint model (see the module docs for the layout).
    pub fn airport_default() -> Self {
        // Castor contacts 6–8 cm inside the footprint corners; push-bar ends at the
        // top rear corners of the body (x = −length/2, y = ±width/2, ζ = height).
        TrolleyModel {
            body: Self::PAPER_BODY,
            keypoints: vec![
                ModelKeypoint::new("front_left_wheel", 0.335, 0.2125, 0.0),
                ModelKeypoint::new("front_right_wheel", 0.335, -0.2125, 0.0),
                ModelKeypoint::new("rear_left_wheel", -0.315, 0.2325, 0.0),
                ModelKeypoint::new("rear_right_wheel", -0.315, -0.2325, 0.0),
                ModelKeypoint::new("handle_left", -0.395, 0.2625, 1.01),
                ModelKeypoint::new("handle_right", -0.395, -0.2625, 1.01),
            ],
        }
    }

    /// Number of keypoints.
    pub fn len(&self) -> usize {
        self.keypoints.len()
    }

    /// Whether the model has no keypoints (never true for a validated model).
    pub fn is_empty(&self) -> bool {
        self.keypoints.is_empty()
    }

    /// Checks sizes are positive and keypoints finite; at least one keypoint.
    pub fn validate(&self) -> Result<()> {
        for (f, v) in
            [("body.length", self.body.length), ("body.width", self.body.width), ("body.height", self.body.height)]
        {
            check_finite(f, v)?;
            if v <= 0.0 {
                return Err(Error::invalid(f, format!("must be > 0 m, got {v}")));
            }
        }
        if self.keypoints.is_empty() {
            return Err(Error::invalid("keypoints", "the model needs at least one keypoint"));
        }
        for (i, k) in self.keypoints.iter().enumerate() {
            if k.name.trim().is_empty() {
                return Err(Error::invalid(format!("keypoints[{i}].name"), "must not be empty"));
            }
            if let Some(j) = self.keypoints[..i].iter().position(|o| o.name == k.name) {
                return Err(Error::invalid(
                    format!("keypoints[{i}].name"),
                    format!("`{}` is also the name of keypoints[{j}]; every keypoint needs its own name", k.name),
                ));
            }
            for (f, v) in [("x", k.x), ("y", k.y), ("zeta", k.zeta)] {
                check_finite(&format!("keypoints[{i}].{f}"), v)?;
            }
            if k.zeta < 0.0 {
                return Err(Error::invalid(
                    format!("keypoints[{i}].zeta"),
                    format!("height must be ≥ 0 (on or above the ground), got {}", k.zeta),
                ));
            }
        }
        Ok(())
    }

    /// Keypoint `i` in the trolley frame.
    pub fn point(&self, i: usize) -> Option<DVec3> {
        self.keypoints.get(i).map(|k| k.position())
    }

    /// Keypoint `i` placed by a trolley pose (x, y, θ) in some ground frame:
    /// (x, y, 0) + R_z(θ)·𝓨_i.
    pub fn point_at(&self, i: usize, pose: &crate::pose::Pose2) -> Option<DVec3> {
        let k = self.keypoints.get(i)?;
        let [x, y] = pose.transform_point([k.x, k.y]);
        Some(DVec3::new(x, y, k.zeta))
    }

    /// Parses TOML text; `path` is only used in messages.
    pub fn from_toml_str(text: &str, path: &Path) -> Result<Self> {
        let m: TrolleyModel =
            toml::from_str(text).map_err(|e| Error::Parse { path: path.to_path_buf(), msg: e.to_string() })?;
        m.validate().map_err(|e| Error::Parse { path: path.to_path_buf(), msg: e.to_string() })?;
        Ok(m)
    }

    /// Loads and validates a trolley TOML file (`[body]` plus `[[keypoints]]` tables).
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
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn default_model_is_valid_and_inside_body() {
        let m = TrolleyModel::default();
        m.validate().unwrap();
        assert_eq!(m.len(), 6);
        for k in &m.keypoints {
            assert!(k.x.abs() <= m.body.length / 2.0 + 1e-12);
            assert!(k.y.abs() <= m.body.width / 2.0 + 1e-12);
            assert!(k.zeta <= m.body.height + 1e-12);
        }
        // Handle at the rear, front wheels at the front.
        assert!(m.keypoints[4].x < 0.0 && m.keypoints[0].x > 0.0);
    }

    #[test]
    fn toml_roundtrip_and_field_errors() {
        let m = TrolleyModel::default();
        let text = m.to_toml_string();
        let back = TrolleyModel::from_toml_str(&text, Path::new("t.toml")).unwrap();
        assert_eq!(m, back);
        let bad = text.replacen("zeta = 1.01", "zeta = -1.0", 1);
        let err = TrolleyModel::from_toml_str(&bad, Path::new("t.toml")).unwrap_err().to_string();
        assert!(err.contains("keypoints[4].zeta"), "{err}");
    }
}
