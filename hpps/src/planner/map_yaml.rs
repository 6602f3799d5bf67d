//! The ROS `map_server` YAML subset (`image`, `resolution`, `origin`, `negate`,
//! `occupied_thresh`, `free_thresh`, optional `mode`), parsed by hand with
//! line-numbered errors instead of pulling in a (deprecated) YAML crate.
use crate::error::{Error, Result};
use std::path::Path;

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
    pub occupied_thresh: f64,
    pub free_thresh: f64,
    /// `trinary` (default) or `scale`; both are read as occupied/free/unknown.
    pub mode: String,
}

fn err(path: &Path, line: usize, msg: impl std::fmt::Display) -> Error {
    Error::Parse { path: path.to_path_buf(), msg: format!("line {line}: {msg}") }
}

fn unquote(s: &str) -> &str {
    let s = s.trim();
    if s.len() >= 2 && ((s.starts_with('"') && s.ends_with('"')) || (s.starts_with('\'') && s.ends_with('\''))) {
        &s[1..s.len() - 1]
    } else {
        s
    }
}

fn strip_comment(line: &str) -> &str {
    // A '#' starts a comment unless inside quotes.
    let mut in_q: Option<char> = None;
    for (i, ch) in line.char_indices() {
        match (ch, in_q) {
            ('"' | '\'', None) => in_q = Some(ch),
            (c, Some(q)) if c == q => in_q = None,
            ('#', None) => return &line[..i],
            _ => {}
        }
    }
    line
}

impl MapYaml {
    /// Parses the YAML text; `path` is only used in messages.
    pub fn parse(text: &str, path: &Path) -> Result<Self> {
        let mut image = None;
        let mut resolution = None;
        let mut origin = None;
        let mut negate = false;
        let mut occ = None;
        let mut free = None;
        let mut mode = "trinary".to_string();
        for (i, raw) in text.lines().enumerate() {
            let ln = i + 1;
            let line = strip_comment(raw).trim();
            if line.is_empty() || line == "---" {
                continue;
            }
            let Some((key, val)) = line.split_once(':') else {
                return Err(err(path, ln, format!("expected `key: value`, got `{line}`")));
            };
            let key = key.trim();
            let val = val.trim();
            let num = |what: &str| -> Result<f64> {
                let v: f64 = unquote(val)
                    .parse()
                    .map_err(|_| err(path, ln, format!("`{what}` must be a number, got `{val}`")))?;
                if !v.is_finite() {
                    return Err(err(path, ln, format!("`{what}` must be finite")));
                }
                Ok(v)
            };
            match key {
                "image" => image = Some(unquote(val).to_string()),
                "resolution" => resolution = Some(num("resolution")?),
                "occupied_thresh" => occ = Some(num("occupied_thresh")?),
                "free_thresh" => free = Some(num("free_thresh")?),
                "negate" => {
                    negate = match unquote(val) {
                        "0" | "false" | "False" => false,
                        "1" | "true" | "True" => true,
                        _ => return Err(err(path, ln, format!("`negate` must be 0 or 1, got `{val}`"))),
                    }
                }
                "mode" => mode = unquote(val).to_string(),
                "origin" => {
                    let inner = val
                        .strip_prefix('[')
                        .and_then(|s| s.strip_suffix(']'))
                        .ok_or_else(|| err(path, ln, "`origin` must be a list `[x, y, yaw]`"))?;
                    let parts: Vec<&str> = inner.split(',').map(str::trim).collect();
                    if parts.len() != 3 {
                        return Err(err(path, ln, format!("`origin` needs 3 numbers, got {}", parts.len())));
                    }
                    let mut o = [0.0; 3];
                    for (k, p) in parts.iter().enumerate() {
                        o[k] = p
                            .parse()
                            .ok()
                            .filter(|v: &f64| v.is_finite())
                            .ok_or_else(|| err(path, ln, format!("`origin[{k}]` is not a number: `{p}`")))?;
                    }
                    origin = Some(o);
                }
                _ => {} // Unknown keys are ignored, as map_server does.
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
        if y.mode != "trinary" && y.mode != "scale" {
            return Err(bad(format!("`mode: {}` is not supported (use trinary or scale)", y.mode)));
        }
        Ok(y)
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
}
