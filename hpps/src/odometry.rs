//! Time-stamped odometry and frame stamps, the files `hpps synth --approach` writes and
//! `hpps track` reads:
//!
//! * `odometry.jsonl`: one line per odometry sample, `{"stamp": s, "x": m, "y": m, "theta": rad}`,
//!   the robot base (base_footprint) pose in the `odom` frame, stamps increasing;
//! * `stamps.jsonl`: one line per frame, `{"frame": "000012.png", "stamp": s}`.
//!
//! A frame's robot pose is the odometry interpolated at the frame's stamp (linear in x, y,
//! shortest arc in theta), as a ROS user would look it up in tf.
use crate::error::{read_text, Error, Result};
use crate::pose::{angle_diff, wrap_angle, Pose2};
use std::path::Path;

/// One odometry sample: the robot pose in the `odom` frame at `stamp` seconds.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct OdometrySample {
    /// Time, seconds.
    pub stamp: f64,
    /// Robot base (`base_footprint`) pose in the `odom` frame.
    pub pose: Pose2,
}

/// One frame's stamp.
#[derive(Clone, Debug, PartialEq)]
pub struct FrameStamp {
    /// Image file name, e.g. `000012.png`.
    pub frame: String,
    /// Time the frame was taken, seconds.
    pub stamp: f64,
}

fn lines(path: &Path) -> Result<Vec<(usize, serde_json::Value)>> {
    let text = read_text(path)?;
    let mut out = vec![];
    for (i, line) in text.lines().enumerate() {
        if line.trim().is_empty() {
            continue;
        }
        let v: serde_json::Value = serde_json::from_str(line).map_err(|e| Error::Parse {
            path: path.to_path_buf(),
            msg: format!("line {}: not JSON: {e}", i + 1),
        })?;
        out.push((i + 1, v));
    }
    Ok(out)
}

fn number(path: &Path, line: usize, v: &serde_json::Value, key: &str) -> Result<f64> {
    let msg = match v.get(key) {
        None => format!("line {line}: missing number `{key}`"),
        Some(x) => match x.as_f64() {
            Some(f) if f.is_finite() => return Ok(f),
            _ => format!("line {line}: `{key}` must be a finite number, got {x}"),
        },
    };
    Err(Error::Parse { path: path.to_path_buf(), msg })
}

/// Reads `odometry.jsonl`; stamps must increase strictly.
pub fn read_odometry(path: &Path) -> Result<Vec<OdometrySample>> {
    let mut out: Vec<OdometrySample> = vec![];
    for (n, v) in lines(path)? {
        let s = OdometrySample {
            stamp: number(path, n, &v, "stamp")?,
            pose: Pose2::new(number(path, n, &v, "x")?, number(path, n, &v, "y")?, number(path, n, &v, "theta")?),
        };
        if let Some(p) = out.last() {
            if s.stamp <= p.stamp {
                return Err(Error::Parse {
                    path: path.to_path_buf(),
                    msg: format!("line {n}: stamp {} does not increase (previous {})", s.stamp, p.stamp),
                });
            }
        }
        out.push(s);
    }
    if out.is_empty() {
        return Err(Error::Parse { path: path.to_path_buf(), msg: "no odometry samples".into() });
    }
    Ok(out)
}

/// Reads `stamps.jsonl`.
pub fn read_stamps(path: &Path) -> Result<Vec<FrameStamp>> {
    let mut out = vec![];
    for (n, v) in lines(path)? {
        let frame = v.get("frame").and_then(|f| f.as_str()).ok_or_else(|| Error::Parse {
            path: path.to_path_buf(),
            msg: format!("line {n}: missing string `frame`"),
        })?;
        out.push(FrameStamp {
            frame: frame.to_string(),
            stamp: number(path, n, &v, "stamp")?,
        });
    }
    Ok(out)
}

/// The odometry pose at `stamp`: linear interpolation between the two samples around it
/// (theta along the shorter arc). `None` outside the samples' time span, so a frame is never
/// given a pose extrapolated from a gap in the log.
pub fn pose_at(samples: &[OdometrySample], stamp: f64) -> Option<Pose2> {
    let first = samples.first()?;
    let last = samples.last()?;
    if !(first.stamp..=last.stamp).contains(&stamp) {
        return None;
    }
    let i = samples.partition_point(|s| s.stamp <= stamp);
    if i == samples.len() {
        return Some(last.pose);
    }
    let (a, b) = (&samples[i - 1], &samples[i]);
    let t = (stamp - a.stamp) / (b.stamp - a.stamp);
    Some(Pose2::new(
        a.pose.x + t * (b.pose.x - a.pose.x),
        a.pose.y + t * (b.pose.y - a.pose.y),
        wrap_angle(a.pose.theta + t * angle_diff(b.pose.theta, a.pose.theta)),
    ))
}

/// JSON line of one odometry sample.
pub fn odometry_line(s: &OdometrySample) -> String {
    serde_json::json!({"stamp": s.stamp, "x": s.pose.x, "y": s.pose.y, "theta": s.pose.theta}).to_string()
}

/// JSON line of one frame stamp.
pub fn stamp_line(s: &FrameStamp) -> String {
    serde_json::json!({"frame": s.frame, "stamp": s.stamp}).to_string()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn interpolates_between_samples_and_refuses_outside() {
        let s = [
            OdometrySample { stamp: 1.0, pose: Pose2::new(0.0, 0.0, 3.0) },
            OdometrySample { stamp: 2.0, pose: Pose2::new(2.0, -1.0, -3.0) },
        ];
        let p = pose_at(&s, 1.5).unwrap();
        assert!((p.x - 1.0).abs() < 1e-12 && (p.y + 0.5).abs() < 1e-12);
        // 3 rad to −3 rad is 0.28 rad through ±π, not 6 rad through 0.
        assert!(angle_diff(p.theta, std::f64::consts::PI).abs() < 1e-12, "{}", p.theta);
        assert_eq!(pose_at(&s, 2.0).unwrap(), s[1].pose);
        assert_eq!(pose_at(&s, 1.0).unwrap(), s[0].pose);
        assert!(pose_at(&s, 0.99).is_none() && pose_at(&s, 2.01).is_none());
    }

    #[test]
    fn reads_what_it_writes_and_names_bad_lines() {
        let dir = std::env::temp_dir().join(format!("hpps-odometry-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let s = OdometrySample { stamp: 0.25, pose: Pose2::new(1.0, 2.0, 0.5) };
        let p = dir.join("odometry.jsonl");
        std::fs::write(&p, format!("{}\n{}\n", odometry_line(&s), odometry_line(&OdometrySample { stamp: 0.5, ..s })))
            .unwrap();
        assert_eq!(read_odometry(&p).unwrap()[0], s);
        std::fs::write(&p, format!("{}\n{}\n", odometry_line(&s), odometry_line(&s))).unwrap();
        let e = read_odometry(&p).unwrap_err().to_string();
        assert!(e.contains("line 2") && e.contains("does not increase"), "{e}");
        std::fs::write(&p, "{\"stamp\": 1, \"x\": 0}\n").unwrap();
        assert!(read_odometry(&p).unwrap_err().to_string().contains("`y`"));
        let q = dir.join("stamps.jsonl");
        let f = FrameStamp { frame: "000003.png".into(), stamp: 0.3 };
        std::fs::write(&q, stamp_line(&f) + "\n").unwrap();
        assert_eq!(read_stamps(&q).unwrap(), vec![f]);
        std::fs::remove_dir_all(&dir).ok();
    }
}
