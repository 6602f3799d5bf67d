//! Timestamped odometry and frame stamps, as JSON lines, matched by time.
//!
//! `odometry.jsonl`: one line per sample, the robot's `base_footprint` pose in `odom`
//! (REP-105), stamps in seconds and strictly increasing:
//!
//! ```json
//! {"stamp": 12.40, "x": 1.25, "y": -0.30, "theta": 0.05}
//! ```
//!
//! `stamps.jsonl` (beside the frames): one line per frame, `{"frame": "000012.png", "stamp": 12.43}`.
//! [`OdometryLog::at`] interpolates the pose at a frame's stamp (linear in x, y; along the
//! shorter arc in θ); a stamp outside the log's time range is an error, not an extrapolation.
use crate::error::{read_text, Error, Result};
use crate::pose::{angle_diff, wrap_angle, Pose2};
use std::collections::HashMap;
use std::path::{Path, PathBuf};

/// A parsed odometry log, sorted by stamp.
#[derive(Clone, Debug, PartialEq)]
pub struct OdometryLog {
    path: PathBuf,
    samples: Vec<(f64, Pose2)>,
}

fn number(v: &serde_json::Value, key: &str, path: &Path, line: usize) -> Result<f64> {
    let err = |msg: String| Error::Parse { path: path.to_path_buf(), msg: format!("line {line}: {msg}") };
    match v.get(key) {
        None => Err(err(format!("missing `{key}`"))),
        Some(x) => match x.as_f64() {
            Some(f) if f.is_finite() => Ok(f),
            Some(f) => Err(err(format!("`{key}` must be finite, got {f}"))),
            None => Err(err(format!("`{key}` must be a number, got {x}"))),
        },
    }
}

fn lines(text: &str) -> impl Iterator<Item = (usize, &str)> {
    text.lines().enumerate().map(|(i, l)| (i + 1, l.trim())).filter(|(_, l)| !l.is_empty())
}

fn object(line: &str, path: &Path, n: usize) -> Result<serde_json::Value> {
    let v: serde_json::Value = serde_json::from_str(line).map_err(|e| Error::Parse {
        path: path.to_path_buf(),
        msg: format!("line {n}: not JSON: {e}"),
    })?;
    if !v.is_object() {
        return Err(Error::Parse {
            path: path.to_path_buf(),
            msg: format!("line {n}: expected a JSON object"),
        });
    }
    Ok(v)
}

impl OdometryLog {
    /// Parses JSON-lines text; `path` is used in messages.
    pub fn parse(text: &str, path: &Path) -> Result<Self> {
        let mut samples: Vec<(f64, Pose2)> = vec![];
        for (n, line) in lines(text) {
            let v = object(line, path, n)?;
            let stamp = number(&v, "stamp", path, n)?;
            let pose = Pose2::new(number(&v, "x", path, n)?, number(&v, "y", path, n)?, number(&v, "theta", path, n)?);
            if let Some(&(prev, _)) = samples.last() {
                if stamp <= prev {
                    return Err(Error::Parse {
                        path: path.to_path_buf(),
                        msg: format!("line {n}: stamp {stamp} is not after the previous sample's {prev}"),
                    });
                }
            }
            samples.push((stamp, pose));
        }
        if samples.is_empty() {
            return Err(Error::Parse { path: path.to_path_buf(), msg: "no odometry samples".into() });
        }
        Ok(OdometryLog { path: path.to_path_buf(), samples })
    }

    /// Loads `odometry.jsonl`.
    pub fn load(path: &Path) -> Result<Self> {
        Self::parse(&read_text(path)?, path)
    }

    /// The time range covered, seconds.
    pub fn range(&self) -> (f64, f64) {
        (self.samples[0].0, self.samples[self.samples.len() - 1].0)
    }

    /// The pose at `stamp`, interpolated between the samples around it; `what` (e.g. the
    /// frame's file name) is named when the stamp is outside the log.
    pub fn at(&self, stamp: f64, what: &str) -> Result<Pose2> {
        let (t0, t1) = self.range();
        if !(stamp >= t0 && stamp <= t1) {
            return Err(Error::invalid(
                what,
                format!("stamp {stamp} s is outside the odometry in {} ({t0} .. {t1} s)", self.path.display()),
            ));
        }
        let k = self.samples.partition_point(|s| s.0 <= stamp);
        if k == self.samples.len() {
            return Ok(self.samples[k - 1].1);
        }
        let ((ta, a), (tb, b)) = (self.samples[k - 1], self.samples[k]);
        let f = (stamp - ta) / (tb - ta);
        Ok(Pose2::new(
            a.x + f * (b.x - a.x),
            a.y + f * (b.y - a.y),
            wrap_angle(a.theta + f * angle_diff(b.theta, a.theta)),
        ))
    }
}

/// Frame stamps from `stamps.jsonl`: file name → seconds.
#[derive(Clone, Debug, PartialEq)]
pub struct FrameStamps {
    path: PathBuf,
    stamps: HashMap<String, f64>,
}

impl FrameStamps {
    /// Parses JSON-lines text; `path` is used in messages.
    pub fn parse(text: &str, path: &Path) -> Result<Self> {
        let mut stamps = HashMap::new();
        for (n, line) in lines(text) {
            let v = object(line, path, n)?;
            let frame = v.get("frame").and_then(|f| f.as_str()).ok_or_else(|| Error::Parse {
                path: path.to_path_buf(),
                msg: format!("line {n}: missing string `frame`"),
            })?;
            let stamp = number(&v, "stamp", path, n)?;
            if stamps.insert(frame.to_string(), stamp).is_some() {
                return Err(Error::Parse {
                    path: path.to_path_buf(),
                    msg: format!("line {n}: `{frame}` appears twice"),
                });
            }
        }
        Ok(FrameStamps { path: path.to_path_buf(), stamps })
    }

    /// Loads `stamps.jsonl`.
    pub fn load(path: &Path) -> Result<Self> {
        Self::parse(&read_text(path)?, path)
    }

    /// The stamp of `frame` (a file name), or an error naming it.
    pub fn get(&self, frame: &str) -> Result<f64> {
        self.stamps
            .get(frame)
            .copied()
            .ok_or_else(|| Error::invalid(frame, format!("no stamp for this frame in {}", self.path.display())))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn interpolates_by_time_and_refuses_outside() {
        let text = "{\"stamp\": 1.0, \"x\": 0, \"y\": 0, \"theta\": 3.0}\n\n{\"stamp\": 2.0, \"x\": 1, \"y\": 2, \"theta\": -3.0}\n";
        let log = OdometryLog::parse(text, Path::new("odo.jsonl")).unwrap();
        let p = log.at(1.25, "f.png").unwrap();
        assert!((p.x - 0.25).abs() < 1e-12 && (p.y - 0.5).abs() < 1e-12);
        // Across ±π the short way: 3.0 → −3.0 passes through π.
        let mid = log.at(1.5, "f.png").unwrap();
        assert!((mid.theta.abs() - std::f64::consts::PI).abs() < 1e-9, "{}", mid.theta);
        let e = log.at(2.5, "000042.png").unwrap_err().to_string();
        assert!(e.contains("000042.png") && e.contains("outside the odometry"), "{e}");
        let bad = OdometryLog::parse("{\"stamp\": 1, \"x\": 0, \"y\": 0, \"theta\": \"a\"}", Path::new("o"));
        assert!(bad.unwrap_err().to_string().contains("`theta` must be a number"));
        let back = OdometryLog::parse(&text.replace("2.0", "0.5"), Path::new("o")).unwrap_err().to_string();
        assert!(back.contains("line 3") && back.contains("not after"), "{back}");
        let s = FrameStamps::parse("{\"frame\": \"a.png\", \"stamp\": 1.5}", Path::new("s")).unwrap();
        assert_eq!(s.get("a.png").unwrap(), 1.5);
        assert!(s.get("b.png").unwrap_err().to_string().contains("b.png"));
    }
}
