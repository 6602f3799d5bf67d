//! The ROS `map_server` YAML subset (`image`, `resolution`, `origin`, `negate`,
//! `occupied_thresh`, `free_thresh`, optional `mode`), parsed by hand with
//! line-numbered errors instead of pulling in a (deprecated) YAML crate.
use super::map::Cell;
use crate::error::{Error, Result};
use crate::yaml::{self, err, Value};
use std::path::Path;

/// How pixel values become occupancy, the `mode` key of map_server's YAML.
///
/// ROS gives `scale` and `raw` maps intermediate costs (0–100); HPPS's cells are trinary
/// ([`Cell`]), so in every mode a value between `free_thresh` and `occupied_thresh` becomes
/// unknown, which the planner treats as an obstacle: a "maybe occupied" region is never
/// driven through. `scale` is accepted for that reason rather than refused (refusing it would
/// only make users edit their files to `trinary`, with the same cells but for the alpha rule).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum MapMode {
    /// The default: p = (255 − v) / 255 of each pixel's luminance v (v / 255 with `negate`);
    /// p > `occupied_thresh` is occupied, p < `free_thresh` free, the rest unknown.
    #[default]
    Trinary,
    /// As trinary, but a fully transparent pixel (alpha 0, in an image with alpha) is
    /// unknown whatever its colour (as ROS 2's map_server does); intermediate costs, which
    /// ROS keeps as 1–99, collapse to unknown.
    Scale,
    /// The pixel value v (255 − v with `negate`) is the occupancy in percent: 0..=100 are
    /// thresholded as v / 100, anything above 100 (map_saver writes 255) is unknown.
    Raw,
}

/// The metadata of one map, as written by `map_saver`.
#[derive(Clone, Debug, PartialEq)]
pub struct MapYaml {
    /// Image path as written in the file (relative paths are relative to the YAML file).
    pub image: String,
    /// Metres per pixel.
    pub resolution: f64,
    /// World pose (x, y, yaw) of the lower-left pixel.
    pub origin: [f64; 3],
    /// Whether white means occupied.
    pub negate: bool,
    /// Occupancy probability above which a cell is occupied (default 0.65).
    pub occupied_thresh: f64,
    /// Occupancy probability below which a cell is free (default 0.196).
    pub free_thresh: f64,
    /// How pixel values become occupancy.
    pub mode: MapMode,
}

impl MapYaml {
    /// Parses the YAML text; `path` is only used in messages. `origin` may be a flow list
    /// (`[x, y, yaw]`) or a block list (`origin:` then `- x` lines).
    pub fn parse(text: &str, path: &Path) -> Result<Self> {
        let mut image = None;
        let mut resolution = None;
        let mut origin = None;
        let mut negate = false;
        let mut occ = None;
        let mut free = None;
        let mut mode = MapMode::Trinary;
        let known = ["image", "resolution", "occupied_thresh", "free_thresh", "negate", "mode", "origin"];
        for e in yaml::parse(text, path)? {
            let ln = e.line;
            let key = e.key.as_str();
            if !known.contains(&key) {
                continue; // Unknown keys are ignored, as map_server does.
            }
            if key == "origin" {
                let Value::List(items) = &e.value else {
                    return Err(err(path, ln, "`origin` must be a list `[x, y, yaw]`"));
                };
                if items.len() != 3 {
                    return Err(err(path, ln, format!("`origin` needs 3 numbers, got {}", items.len())));
                }
                let mut o = [0.0; 3];
                for (k, (p, line)) in items.iter().enumerate() {
                    o[k] = p
                        .parse()
                        .ok()
                        .filter(|v: &f64| v.is_finite())
                        .ok_or_else(|| err(path, *line, format!("`origin[{k}]` is not a number: `{p}`")))?;
                }
                origin = Some(o);
                continue;
            }
            let Value::Scalar(val) = &e.value else {
                return Err(err(path, ln, format!("`{key}` must be a single value")));
            };
            let val = val.as_str();
            let num = |what: &str| -> Result<f64> {
                let v: f64 =
                    val.parse().map_err(|_| err(path, ln, format!("`{what}` must be a number, got `{val}`")))?;
                if !v.is_finite() {
                    return Err(err(path, ln, format!("`{what}` must be finite")));
                }
                Ok(v)
            };
            match key {
                "image" => image = Some(val.to_string()),
                "resolution" => resolution = Some(num("resolution")?),
                "occupied_thresh" => occ = Some(num("occupied_thresh")?),
                "free_thresh" => free = Some(num("free_thresh")?),
                "negate" => {
                    negate = match val {
                        "0" | "false" | "False" => false,
                        "1" | "true" | "True" => true,
                        _ => return Err(err(path, ln, format!("`negate` must be 0 or 1, got `{val}`"))),
                    }
                }
                _ => {
                    mode = match val {
                        "trinary" => MapMode::Trinary,
                        "scale" => MapMode::Scale,
                        "raw" => MapMode::Raw,
                        _ => {
                            return Err(err(
                                path,
                                ln,
                                format!("`mode: {val}` is not a map_server mode (trinary, scale or raw)"),
                            ))
                        }
                    }
                }
            }
        }
        let missing = |k: &str| Error::Parse { path: path.to_path_buf(), msg: format!("missing key `{k}`") };
        let y = MapYaml {
            image: image.ok_or_else(|| missing("image"))?,
            resolution: resolution.ok_or_else(|| missing("resolution"))?,
            origin: origin.ok_or_else(|| missing("origin"))?,
            negate,
            occupied_thresh: occ.unwrap_or(0.65),
            free_thresh: free.unwrap_or(0.196),
            mode,
        };
        let bad = |msg: String| Error::Parse { path: path.to_path_buf(), msg };
        if y.resolution <= 0.0 {
            return Err(bad(format!("`resolution` must be > 0, got {}", y.resolution)));
        }
        if !(0.0..=1.0).contains(&y.occupied_thresh)
            || !(0.0..=1.0).contains(&y.free_thresh)
            || y.free_thresh > y.occupied_thresh
        {
            return Err(bad("need 0 ≤ free_thresh ≤ occupied_thresh ≤ 1".into()));
        }
        if y.origin[2].abs() > 1e-9 {
            return Err(bad(format!("`origin` yaw {} is not supported (only axis-aligned maps)", y.origin[2])));
        }
        Ok(y)
    }

    /// The cell of one pixel under this file's `mode`, `negate` and thresholds: `luma` is its
    /// luminance, `alpha` its opacity (255 for an image without alpha).
    pub fn classify(&self, luma: u8, alpha: u8) -> Cell {
        let v = if self.negate { 255 - luma } else { luma };
        let p = match self.mode {
            MapMode::Scale if alpha == 0 => return Cell::Unknown,
            MapMode::Trinary | MapMode::Scale => (255 - v) as f64 / 255.0,
            MapMode::Raw if v > 100 => return Cell::Unknown,
            MapMode::Raw => v as f64 / 100.0,
        };
        if p > self.occupied_thresh {
            Cell::Occupied
        } else if p < self.free_thresh {
            Cell::Free
        } else {
            Cell::Unknown
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_map_saver_output_and_names_bad_lines() {
        let t = "image: hall.pgm  # the picture\nresolution: 0.050000\norigin: [-10.0, -5.5, 0.0]\nnegate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.196\n";
        let y = MapYaml::parse(t, Path::new("m.yaml")).unwrap();
        assert_eq!(y.image, "hall.pgm");
        assert_eq!(y.origin, [-10.0, -5.5, 0.0]);
        assert!(!y.negate);
        let e = MapYaml::parse("image: a.pgm\nresolution: abc\n", Path::new("m.yaml")).unwrap_err().to_string();
        assert!(e.contains("m.yaml") && e.contains("line 2") && e.contains("resolution"), "{e}");
        let e = MapYaml::parse("image: a.pgm\nresolution: 0.1\n", Path::new("m.yaml")).unwrap_err().to_string();
        assert!(e.contains("missing key `origin`"), "{e}");
    }

    #[test]
    fn origin_block_lists_and_modes() {
        let flow = MapYaml::parse("image: a.pgm\nresolution: 0.05\norigin: [-10.0, -5.5, 0.0]\n", Path::new("m.yaml"));
        for t in [
            "image: a.pgm\nresolution: 0.05\norigin:\n  - -10.0\n  - -5.5\n  - 0.0\n",
            "image: a.pgm\nresolution: 0.05\norigin:\n- -10.0\n- -5.5   # y\n- 0.0\nnegate: 0\n",
            "image: a.pgm\nresolution: 0.05\norigin: [-10.0,\n   -5.5, 0.0]\n",
        ] {
            assert_eq!(MapYaml::parse(t, Path::new("m.yaml")).unwrap(), *flow.as_ref().unwrap(), "{t}");
        }
        let e = MapYaml::parse("image: a.pgm\nresolution: 0.05\norigin:\n  - 1\n  - y\n  - 0\n", Path::new("m.yaml"));
        let e = e.unwrap_err().to_string();
        assert!(e.contains("line 5") && e.contains("origin[1]"), "{e}");
        let e = MapYaml::parse("image: a.pgm\nresolution: 0.05\norigin:\n  - 1\n  - 0\n", Path::new("m.yaml"));
        assert!(e.unwrap_err().to_string().contains("line 3: `origin` needs 3 numbers, got 2"));
        let e = MapYaml::parse("image: a.pgm\norigin: 1.0\n", Path::new("m.yaml")).unwrap_err().to_string();
        assert!(e.contains("line 2") && e.contains("must be a list"), "{e}");
        let base = "image: a.pgm\nresolution: 0.05\norigin: [0, 0, 0]\n";
        for (m, want) in [("trinary", MapMode::Trinary), ("scale", MapMode::Scale), ("raw", MapMode::Raw)] {
            assert_eq!(MapYaml::parse(&format!("{base}mode: {m}\n"), Path::new("m.yaml")).unwrap().mode, want);
        }
        assert_eq!(MapYaml::parse(base, Path::new("m.yaml")).unwrap().mode, MapMode::Trinary);
        let e = MapYaml::parse(&format!("{base}mode: bogus\n"), Path::new("m.yaml")).unwrap_err().to_string();
        assert!(e.contains("m.yaml") && e.contains("line 4") && e.contains("mode: bogus"), "{e}");
    }
}
