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

/// The luggage deck: a plate over the chassis, `height` above the ground, spanning `x` (rear
/// and front ends) along the trolley's x axis and ±`half_width` along y, metres. A joint below
/// it that the camera sees through it is mostly hidden: on the rendered trolleys (40 % with a
/// solid deck, 60 % a grille) 27 % of such wheels are visible, against 83 % of the others, one
/// trolley per image.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Deck {
    /// Height of the plate above the ground, metres.
    pub height: f64,
    /// Rear and front ends along the trolley's x axis, metres.
    pub x: [f64; 2],
    /// Half its width along y, metres.
    pub half_width: f64,
}

/// The trolley prior model: body size and keypoints (index = keypoint id), and the deck if
/// known.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrolleyModel {
    /// Size of the body.
    pub body: BodySize,
    /// The keypoints; the index is the keypoint id (the network's channel order).
    pub keypoints: Vec<ModelKeypoint>,
    /// The luggage deck, which hides the wheels beyond it close up; a model without one
    /// (a TOML file without `[deck]`) counts every joint in view as seen.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub deck: Option<Deck>,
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
            // The rendered trolley's (hpps-sim `trolley_mesh`): from 3 cm ahead of the rear
            // wheels to 3 cm short of the front, 1 cm inside the rear wheels' track.
            deck: Some(Deck { height: 0.18, x: [-0.285, 0.365], half_width: 0.2225 }),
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
        if let Some(d) = &self.deck {
            for (f, v) in [
                ("deck.height", d.height),
                ("deck.x[0]", d.x[0]),
                ("deck.x[1]", d.x[1]),
                ("deck.half_width", d.half_width),
            ] {
                check_finite(f, v)?;
            }
            if d.height <= 0.0 || d.height >= self.body.height {
                return Err(Error::invalid(
                    "deck.height",
                    format!(
                        "must be above the ground and below the body's top ({} m), got {}",
                        self.body.height, d.height
                    ),
                ));
            }
            if d.x[0] >= d.x[1] {
                return Err(Error::invalid("deck.x", format!("the rear end must be behind the front, got {:?}", d.x)));
            }
            if d.half_width <= 0.0 {
                return Err(Error::invalid("deck.half_width", format!("must be > 0 m, got {}", d.half_width)));
            }
        }
        Ok(())
    }

    /// Whether the deck of the trolley at `pose` lies between the camera at `camera` and
    /// `point` (both in the pose's ground frame): the point is below the deck, the camera above
    /// it, and the line between them crosses the deck's plane inside the deck.
    pub fn behind_deck(&self, pose: &crate::pose::Pose2, camera: DVec3, point: DVec3) -> bool {
        let Some(d) = &self.deck else { return false };
        if !(point.z < d.height && camera.z > d.height) {
            return false;
        }
        let t = (camera.z - d.height) / (camera.z - point.z);
        let at = camera + (point - camera) * t;
        let [x, y] = pose.inverse_transform_point([at.x, at.y]);
        x >= d.x[0] && x <= d.x[1] && y.abs() <= d.half_width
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

    #[test]
    fn a_model_without_a_deck_reads_as_before_and_a_bad_deck_is_named() {
        let m = TrolleyModel::default();
        let text = m.to_toml_string();
        let start = text.find("[deck]").expect("the default model writes its deck");
        let old = TrolleyModel::from_toml_str(&text[..start], Path::new("t.toml")).unwrap();
        assert_eq!(old.deck, None);
        assert_eq!(old.keypoints, m.keypoints);
        for (from, to, field) in [
            ("height = 0.18", "height = 1.5", "deck.height"),
            ("half_width = 0.2225", "half_width = 0.0", "deck.half_width"),
            ("-0.285", "0.5", "deck.x"),
        ] {
            let bad = format!("{}{}", &text[..start], text[start..].replacen(from, to, 1));
            let err = TrolleyModel::from_toml_str(&bad, Path::new("t.toml")).unwrap_err().to_string();
            assert!(err.contains(field), "{field}: {err}");
        }
    }

    #[test]
    fn the_far_wheels_are_behind_the_deck_close_up_and_clear_from_afar() {
        use crate::pose::Pose2;
        let m = TrolleyModel::default();
        let camera = DVec3::new(0.0, 0.0, 0.55);
        // Seen along its axis, front towards the camera: the rear wheels are the far ones.
        for (range, hidden) in [(1.2, true), (4.0, false)] {
            let pose = Pose2::new(range, 0.0, std::f64::consts::PI);
            let at = |i: usize| m.point_at(i, &pose).unwrap();
            assert_eq!(m.behind_deck(&pose, camera, at(2)), hidden, "rear wheel at {range} m");
            assert!(!m.behind_deck(&pose, camera, at(0)), "the near wheel at {range} m");
            assert!(!m.behind_deck(&pose, camera, at(4)), "the handle is above the deck");
        }
        let bare = TrolleyModel { deck: None, ..m.clone() };
        let pose = Pose2::new(1.2, 0.0, std::f64::consts::PI);
        assert!(!bare.behind_deck(&pose, camera, bare.point_at(2, &pose).unwrap()));
    }
}
