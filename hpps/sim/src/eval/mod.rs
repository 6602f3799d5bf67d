//! The localisation evaluation behind `hpps eval-localization`: runs HPPS (keypoint
//! geometry + orientation bins, raw and with the MMAF) and Xiao's EPnP baseline on
//! the synthetic sequences of [`scene`], and reports the paper's table (mean ± std
//! of |x|, |y|, |θ| errors) plus the share of frames with a pose, and plots.
pub mod pipeline;
pub mod progressive;
pub mod scene;

use crate::epnp::solve_epnp;
use crate::plot::{save_grid, Figure, Style};
use glam::{DVec2, DVec3};
use hpps::error::{Error, Result};
use hpps::filter::{Mmaf, MmafParams};
use hpps::geometry::{locate, GeometryParams, KeypointObs};
use hpps::orientation::decode_standard;
use hpps::pose::{angle_diff, Pose2};
use scene::{generate, Condition, Sequence, SequenceConfig};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// Evaluation settings.
#[derive(Clone, Debug)]
pub struct EvalConfig {
    /// The synthetic sequences: camera, trolley model, motion and noise.
    pub sequence: SequenceConfig,
    /// HPPS geometry settings (minimum keypoint confidence included, shared with EPnP).
    pub geometry: GeometryParams,
    /// Window and outlier threshold of the MMAF variant.
    pub mmaf: MmafParams,
    /// Observations older than this (seconds) leave the MMAF window.
    pub mmaf_max_age: f64,
}

impl Default for EvalConfig {
    fn default() -> Self {
        EvalConfig {
            sequence: SequenceConfig::default(),
            geometry: GeometryParams::default(),
            mmaf: MmafParams { window: 5, z_threshold: 1.5, ..MmafParams::default() },
            mmaf_max_age: 0.6,
        }
    }
}

/// Per-frame poses of one method (`None`: no pose that frame).
#[derive(Clone, Debug)]
pub struct MethodRun {
    /// Method label, as in the table and plot legends.
    pub name: &'static str,
    /// One entry per frame of the sequence, in the robot base frame.
    pub poses: Vec<Option<Pose2>>,
}

/// Error statistics of one method on one sequence.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Stats {
    /// Mean and standard deviation of |x|, |y| (m) and |θ| (rad) errors over frames with a pose.
    pub mean: [f64; 3],
    /// Population standard deviation of the same errors, same units.
    pub std: [f64; 3],
    /// Frames where the method gave a pose.
    pub with_pose: usize,
    /// Frames in the sequence.
    pub frames: usize,
}

impl Stats {
    /// Share of frames with a pose, in [0, 1] (0 for an empty sequence).
    pub fn share(&self) -> f64 {
        if self.frames == 0 {
            0.0
        } else {
            self.with_pose as f64 / self.frames as f64
        }
    }
}

/// Results for one condition.
#[derive(Clone, Debug)]
pub struct ConditionResult {
    /// The sequence the methods ran on, ground truth included.
    pub sequence: Sequence,
    /// Xiao (EPnP), raw HPPS and HPPS + MMAF, in that order.
    pub methods: Vec<MethodRun>,
    /// Frames with at least one truly visible target keypoint (before detector dropout).
    pub frames_with_visible: usize,
    /// Frames where the detector reported at least one target keypoint.
    pub frames_with_detection: usize,
    /// Of those, frames where raw HPPS gave a pose.
    pub hpps_pose_when_detected: usize,
}

/// Runs the three methods on one sequence.
pub fn run_sequence(seq: Sequence, cfg: &EvalConfig) -> ConditionResult {
    let setup = &cfg.sequence.setup;
    let model = &cfg.sequence.model;
    let world: Vec<DVec3> = model.keypoints.iter().map(|k| k.position()).collect();
    let mut raw = vec![];
    let mut filt = vec![];
    let mut xiao = vec![];
    let mut mmaf = Mmaf::new(cfg.mmaf).with_max_age(cfg.mmaf_max_age);
    let dt = 1.0 / cfg.sequence.fps;
    let (mut with_vis, mut with_det, mut hpps_when_det) = (0, 0, 0);
    for (i, f) in seq.frames.iter().enumerate() {
        // HPPS: orientation bins → yaw, keypoints → position.
        let pose = decode_standard(&f.orientation)
            .ok()
            .and_then(|o| locate(setup, model, &f.hpps_kps, &o.yaw_input(), &cfg.geometry).estimate)
            .map(|e| e.pose);
        with_vis += (f.visible > 0) as usize;
        if !f.hpps_kps.is_empty() {
            with_det += 1;
            hpps_when_det += pose.is_some() as usize;
        }
        raw.push(pose);
        filt.push(pose.map(|p| mmaf.push_at(i as f64 * dt, p)));
        // Xiao: EPnP on the confident keypoints, ≥ 4 or no pose.
        let kps: Vec<&KeypointObs> = dedup_confident(&f.xiao_kps, cfg.geometry.min_conf);
        let w: Vec<DVec3> = kps.iter().filter_map(|k| world.get(k.id).copied()).collect();
        let px: Vec<DVec2> = kps.iter().filter(|k| k.id < world.len()).map(|k| k.pixel()).collect();
        xiao.push(solve_epnp(&w, &px, &setup.camera).map(|p| p.to_base(setup).0));
    }
    ConditionResult {
        sequence: seq,
        methods: vec![
            MethodRun { name: "Xiao (EPnP)", poses: xiao },
            MethodRun { name: "HPPS", poses: raw },
            MethodRun { name: "HPPS + MMAF", poses: filt },
        ],
        frames_with_visible: with_vis,
        frames_with_detection: with_det,
        hpps_pose_when_detected: hpps_when_det,
    }
}

/// Keeps the most confident keypoint per id, above `min_conf`.
fn dedup_confident(kps: &[KeypointObs], min_conf: f64) -> Vec<&KeypointObs> {
    let mut out: Vec<&KeypointObs> = vec![];
    for k in kps.iter().filter(|k| k.conf >= min_conf && k.u.is_finite() && k.v.is_finite()) {
        match out.iter_mut().find(|o| o.id == k.id) {
            Some(o) if o.conf < k.conf => *o = k,
            Some(_) => {}
            None => out.push(k),
        }
    }
    out
}

/// Error statistics of `run` against the sequence's ground truth.
pub fn stats(seq: &Sequence, run: &MethodRun) -> Stats {
    let errs: Vec<[f64; 3]> = seq
        .frames
        .iter()
        .zip(&run.poses)
        .filter_map(|(f, p)| {
            p.map(|p| [(p.x - f.truth.x).abs(), (p.y - f.truth.y).abs(), angle_diff(p.theta, f.truth.theta).abs()])
        })
        .collect();
    let n = errs.len();
    let mut mean = [0.0; 3];
    let mut std = [0.0; 3];
    if n > 0 {
        for k in 0..3 {
            mean[k] = errs.iter().map(|e| e[k]).sum::<f64>() / n as f64;
            std[k] = (errs.iter().map(|e| (e[k] - mean[k]).powi(2)).sum::<f64>() / n as f64).sqrt();
        }
    }
    Stats { mean, std, with_pose: n, frames: seq.frames.len() }
}

/// Runs every condition.
pub fn run_all(cfg: &EvalConfig) -> Vec<ConditionResult> {
    Condition::ALL.iter().map(|c| run_sequence(generate(*c, &cfg.sequence), cfg)).collect()
}

/// The printed report: setup, noise model and the table.
pub fn format_report(results: &[ConditionResult], cfg: &EvalConfig) -> String {
    let mut s = String::new();
    let sc = &cfg.sequence;
    let m = &sc.setup;
    let _ = writeln!(
        s,
        "Setup: static camera fx={:.1} fy={:.1} cx={:.1} cy={:.1} {}x{}, height {:.2} m, pitch {:.2} rad; \
         trolley {}x{}x{} m, {} keypoints; {} frames at {:.0} Hz per condition, trolley on a 2.5 m x 1.3 m loop \
         (range 2-7 m) at {:.2} m/s; seed {}.",
        m.camera.fx,
        m.camera.fy,
        m.camera.cx,
        m.camera.cy,
        m.camera.width,
        m.camera.height,
        m.mount.height,
        m.mount.pitch,
        sc.model.body.length,
        sc.model.body.width,
        sc.model.body.height,
        sc.model.len(),
        sc.frames,
        sc.fps,
        sc.speed,
        sc.seed
    );
    let _ = writeln!(s, "Noise model: {}.", sc.noise.describe());
    let _ = writeln!(
        s,
        "Methods: Xiao = EPnP + Gauss-Newton on >= 4 keypoints (conf >= {:.1}); HPPS = per-keypoint ground-plane \
         geometry + 360-bin orientation (circular mean over the peak ± 10°) with symmetric relabeling, one keypoint suffices; MMAF window {}, z threshold {:.1}, max age {:.1} s.",
        cfg.geometry.min_conf, cfg.mmaf.window, cfg.mmaf.z_threshold, cfg.mmaf_max_age
    );
    let _ = writeln!(s);
    let _ = writeln!(
        s,
        "{:<32} {:<12} {:>17} {:>17} {:>17} {:>18}",
        "Condition", "Method", "|x| error (m)", "|y| error (m)", "|theta| (rad)", "frames with pose"
    );
    for r in results {
        for (i, run) in r.methods.iter().enumerate() {
            let st = stats(&r.sequence, run);
            let cell = |k: usize| {
                if st.with_pose == 0 {
                    "-".to_string()
                } else {
                    format!("{:.4} ± {:.4}", st.mean[k], st.std[k])
                }
            };
            let _ = writeln!(
                s,
                "{:<32} {:<12} {:>17} {:>17} {:>17} {:>9.1}% ({}/{})",
                if i == 0 { r.sequence.condition.label() } else { "" },
                run.name,
                cell(0),
                cell(1),
                cell(2),
                st.share() * 100.0,
                st.with_pose,
                st.frames
            );
        }
        let confused = r.sequence.frames.iter().filter(|f| f.xiao_confused).count();
        let _ = writeln!(
            s,
            "{:<32} frames with >= 1 target keypoint visible: {}, detected: {}; HPPS pose in {} of the latter{}",
            "",
            r.frames_with_visible,
            r.frames_with_detection,
            r.hpps_pose_when_detected,
            if confused > 0 { format!("; Xiao on the occupied trolley in {confused} frames") } else { String::new() }
        );
    }
    s
}

/// Writes one four-panel PNG per condition (x, y, θ against frame, and the
/// trajectory seen from above, like the paper's figures) into `dir`. Refuses to
/// overwrite existing files unless `force`.
pub fn write_plots(results: &[ConditionResult], dir: &Path, force: bool) -> Result<Vec<PathBuf>> {
    let mut paths = vec![];
    for r in results {
        let frames = &r.sequence.frames;
        let gt_color = Some([0, 0, 0]);
        let colors = [[214, 39, 40], [31, 119, 180], [44, 160, 44]];
        // θ unwrapped along the truth so the curves don't jump at ±180°.
        let mut unwrapped = Vec::with_capacity(frames.len());
        for (i, f) in frames.iter().enumerate() {
            let t = if i == 0 {
                f.truth.theta
            } else {
                unwrapped[i - 1] + angle_diff(f.truth.theta, frames[i - 1].truth.theta)
            };
            unwrapped.push(t);
        }
        let mut fx = Figure::new(format!("{}: x", r.sequence.condition.label())).x_label("frame").y_label("x (m)");
        let mut fy = Figure::new(format!("{}: y", r.sequence.condition.label())).x_label("frame").y_label("y (m)");
        let mut ft =
            Figure::new(format!("{}: theta", r.sequence.condition.label())).x_label("frame").y_label("theta (deg)");
        let mut fxy = Figure::new(format!("{}: trajectory", r.sequence.condition.label()))
            .x_label("right of the camera (m) = -y")
            .y_label("x (m)")
            .equal_aspect(true);
        fx.add("ground truth", frames.iter().enumerate().map(|(i, f)| (i as f64, f.truth.x)), Style::Line, gt_color);
        fy.add("ground truth", frames.iter().enumerate().map(|(i, f)| (i as f64, f.truth.y)), Style::Line, gt_color);
        ft.add(
            "ground truth",
            unwrapped.iter().enumerate().map(|(i, t)| (i as f64, t.to_degrees())),
            Style::Line,
            gt_color,
        );
        // Trajectory with the robot's view: x up, y to the left (plotted as −y to the right).
        fxy.add("ground truth", frames.iter().map(|f| (-f.truth.y, f.truth.x)), Style::Line, gt_color);
        for (run, c) in r.methods.iter().zip(colors) {
            if run.name == "HPPS" {
                continue; // the raw HPPS curve is in the table; the plots show the filtered one
            }
            let style = if run.name.starts_with("Xiao") { Style::Scatter } else { Style::Line };
            let nan = (f64::NAN, f64::NAN);
            let pts = |g: &dyn Fn(usize, &Pose2) -> (f64, f64)| -> Vec<(f64, f64)> {
                run.poses.iter().enumerate().map(|(i, p)| p.as_ref().map(|p| g(i, p)).unwrap_or(nan)).collect()
            };
            fx.add(run.name, pts(&|i, p| (i as f64, p.x)), style, Some(c));
            fy.add(run.name, pts(&|i, p| (i as f64, p.y)), style, Some(c));
            ft.add(
                run.name,
                pts(&|i, p| (i as f64, (unwrapped[i] + angle_diff(p.theta, frames[i].truth.theta)).to_degrees())),
                style,
                Some(c),
            );
            fxy.add(run.name, pts(&|_, p| (-p.y, p.x)), style, Some(c));
        }
        let mut outline = vec![];
        for o in &r.sequence.obstacles {
            outline.extend(o.outline().into_iter().map(|(x, y)| (-y, x)));
            outline.push((f64::NAN, f64::NAN));
        }
        if !outline.is_empty() {
            fxy.add("obstacles", outline, Style::Line, Some([150, 150, 150]));
        }
        fxy.add("camera", vec![(0.0, 0.0)], Style::Scatter, Some([148, 103, 189]));
        let path = dir.join(format!("{}.png", r.sequence.condition.slug()));
        save_grid(&[fx, fy, ft, fxy], 2, 640, 420, &path, force)?;
        paths.push(path);
    }
    Ok(paths)
}

/// Creates the output folder; refuses an existing non-empty one unless `force`.
pub fn prepare_out_dir(dir: &Path, force: bool) -> Result<()> {
    if dir.exists() {
        let non_empty =
            std::fs::read_dir(dir).map_err(|source| Error::Io { path: dir.to_path_buf(), source })?.next().is_some();
        if non_empty && !force {
            return Err(Error::Io {
                path: dir.to_path_buf(),
                source: std::io::Error::new(
                    std::io::ErrorKind::AlreadyExists,
                    "output folder exists and is not empty; refusing to overwrite (use --force)",
                ),
            });
        }
        return Ok(());
    }
    std::fs::create_dir_all(dir).map_err(|source| Error::Io { path: dir.to_path_buf(), source })
}
