//! The main job (`cargo run --release` with no arguments): the robot drives itself to
//! the trolley on what it sees. An airport scene is simulated (an idle trolley partly
//! hidden by people, an occupied trolley beside it, a pedestrian crossing, pillars);
//! at every perception step the camera image is rendered from the robot's current
//! pose and goes through the GPU runtime (YOLOv5 detection, HRNet keypoints and the
//! orientation network on the idle boxes), then the CPU layer (ground-plane geometry,
//! world-frame MMAF, grasp goal, Multi-Risk-RRT, Kanayama control) moves the robot
//! (`hpps_sim::sim::approach_loop`). Simulated time is decoupled from compute time;
//! `--latency` delays each result by the measured or a given time. It writes the
//! annotated camera frames beside a top-down view, an animation (streamed, one frame
//! in memory at a time), pose plots, and a summary: docked or not, final error at the
//! handle, time, path length, collisions, perception latency.
use super::approach_view::{annotate_camera, side_by_side, top_down};
use super::{CliResult, DeviceArgs};
use crate::annotate;
use crate::perception::NetworkArgs;
use hpps::output::{self, AtomicFile, OutputDir};
use hpps::planner::PlannerKind;
use hpps::Pose2;
use hpps_models::nms::NmsConfig;
use hpps_models::perception::{FrameResult, Perception};
use hpps_sim::eval::scene::Condition;
use hpps_sim::plot::{save_grid, Figure};
use hpps_sim::sim::approach_loop::{ApproachLoop, Latency, LoopConfig, LoopOutcome, Seen};
use hpps_sim::synth::progress::Progress;
use hpps_sim::synth::render::Rendered;
use hpps_sim::synth::scene::SynthConfig;
use image::RgbaImage;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// `hpps demo` options.
#[derive(clap::Args)]
pub struct Args {
    /// Stop after this many camera frames (0: run until the approach ends).
    #[arg(long, default_value_t = 0)]
    pub frames: usize,
    /// Scene seed.
    #[arg(long, default_value_t = 7)]
    pub seed: u64,
    /// Output folder: new or empty, or a previous demo output (whose own files, listed in its
    /// manifest, are replaced; other files are kept; a folder the demo did not write is refused).
    #[arg(long, default_value = "out/demo")]
    pub out: PathBuf,
    /// The slow band of the approach.
    #[command(flatten)]
    pub look: LookArgs,
    /// The networks to load.
    #[command(flatten)]
    pub nets: NetworkArgs,
    /// Detection confidence threshold.
    #[arg(long, default_value_t = 0.25)]
    pub conf: f32,
    /// Delay of each perception result in simulated time: `measured` (this device's
    /// compute time) or seconds.
    #[arg(long, default_value = "measured")]
    pub latency: String,
    /// Camera frames per second of simulated time.
    #[arg(long, default_value_t = 2.5)]
    pub perception_hz: f64,
    /// What hides the trolley: no_occlusion, static_obstacles (people) or occupied_trolley (people and an occupied trolley).
    #[arg(long, default_value = "occupied_trolley")]
    pub condition: String,
    /// No progress bar (there is none when stderr is not a terminal).
    #[arg(long)]
    pub quiet: bool,
    /// Print one JSON object per perception step on stdout (`"type": "frame"`) instead of the
    /// table, then the summary (`"type": "summary"`, as demo.json); other messages go to stderr.
    #[arg(long)]
    pub json: bool,
    /// The adapter, precision and autotune options.
    #[command(flatten)]
    pub device: DeviceArgs,
}

impl Default for Args {
    fn default() -> Self {
        Args {
            frames: 0,
            seed: 7,
            out: PathBuf::from("out/demo"),
            look: LookArgs::default(),
            nets: NetworkArgs::default(),
            conf: 0.25,
            latency: "measured".into(),
            perception_hz: 2.5,
            condition: "occupied_trolley".into(),
            quiet: false,
            json: false,
            device: DeviceArgs::default(),
        }
    }
}

/// `hpps` without a subcommand: the demo with its defaults.
pub fn run_default() -> CliResult {
    run(Args { device: DeviceArgs::from_env()?, ..Args::default() })
}

/// Owner line of the output folder's manifest.
const OWNER: &str = "hpps demo";

/// The files a run writes besides its frames, relative to `--out` (frames are checked as they are
/// written: a frame file the manifest does not list is never overwritten).
fn planned_files(frames: usize) -> Vec<String> {
    let mut v: Vec<String> = (0..frames).map(frame_file).collect();
    v.extend(["approach.gif", "pose.png", "demo.json"].map(String::from));
    v
}

fn frame_file(k: usize) -> String {
    format!("frames/{k:04}.png")
}

/// Progressive perception's slow band ([`LoopConfig::look_range`]).
#[derive(clap::Args, Clone, Copy, Debug)]
pub struct LookArgs {
    /// Within this distance (m) of the estimated trolley, down to `--min-range`, the robot
    /// drives no faster than `--look-speed`, so the camera gets more of its best views.
    #[arg(long, default_value_t = LoopConfig::default().look_range)]
    pub look_range: f64,
    /// Top speed (m/s) in the slow band; the robot's top speed (0.8) turns the band off.
    #[arg(long, default_value_t = LoopConfig::default().look_speed)]
    pub look_speed: f64,
}

impl Default for LookArgs {
    fn default() -> Self {
        let c = LoopConfig::default();
        LookArgs { look_range: c.look_range, look_speed: c.look_speed }
    }
}

impl LookArgs {
    /// A clear error for a range or speed that is not a usable number.
    pub fn validate(&self) -> Result<(), String> {
        if self.look_range.is_finite() && self.look_range >= 0.0 && self.look_speed.is_finite() && self.look_speed > 0.0
        {
            return Ok(());
        }
        Err(format!(
            "--look-range {} and --look-speed {} must be finite, the range at least 0 and the speed above 0",
            self.look_range, self.look_speed
        ))
    }
}

/// `--latency`: `measured` or seconds ≥ 0.
pub fn parse_latency(s: &str) -> Result<Latency, String> {
    if s == "measured" {
        return Ok(Latency::Measured);
    }
    match s.parse::<f64>() {
        Ok(v) if v.is_finite() && v >= 0.0 => Ok(Latency::Fixed(v)),
        _ => Err(format!("--latency: expected `measured` or seconds ≥ 0, got `{s}`")),
    }
}

/// `--condition` names, as in `eval-localization`.
pub fn parse_condition(s: &str) -> Result<Condition, String> {
    Condition::ALL
        .into_iter()
        .find(|c| c.slug() == s)
        .ok_or_else(|| format!("--condition: unknown `{s}` (no_occlusion, static_obstacles, occupied_trolley)"))
}

/// The GPU step of the loop: the networks on the rendered image; the idle
/// trolleys' poses in the robot frame and the compute time.
pub fn perceive(
    p: &mut Perception,
    r: &Rendered,
) -> Result<(Seen, FrameResult, RgbaImage), Box<dyn std::error::Error>> {
    let rgba = image::DynamicImage::ImageRgb8(r.image.clone()).to_rgba8();
    let img = annotate::to_runtime(&rgba)?;
    let t0 = Instant::now();
    let fr = p.frame(&img)?;
    let ms = t0.elapsed().as_secs_f64() * 1e3;
    let idle = fr.idle.iter().filter_map(|t| t.estimate.as_ref().map(|e| e.pose)).collect();
    Ok((Seen { idle, compute_ms: ms }, fr, rgba))
}

/// One row of the per-frame table and plots.
struct FrameRow {
    t: f64,
    ms: f64,
    detections: usize,
    estimate: Option<Pose2>,
    truth: Pose2,
    robot: Pose2,
    v: f64,
    w: f64,
    status: String,
}

/// Runs `hpps demo`.
pub fn run(a: Args) -> CliResult {
    let latency = parse_latency(&a.latency)?;
    let condition = parse_condition(&a.condition)?;
    if !(a.perception_hz.is_finite() && a.perception_hz > 0.0) {
        return Err("--perception-hz must be > 0".into());
    }
    let mmaf = a.nets.mmaf()?;
    a.look.validate()?;
    OutputDir::check(&a.out, OWNER, &planned_files(a.frames))?;
    let gpu = a.device.open()?;
    let t_load = Instant::now();
    let synth = SynthConfig::default();
    let nms = NmsConfig { conf: a.conf, ..NmsConfig::default() };
    let mut perception = a.nets.load(&gpu, synth.setup, synth.model.clone(), nms)?;
    eprintln!("models loaded and warmed in {:.1} s", t_load.elapsed().as_secs_f64());

    let mut out = OutputDir::prepare(&a.out, OWNER, &planned_files(a.frames))?;

    let cfg = LoopConfig {
        latency,
        perception_hz: a.perception_hz,
        mmaf,
        condition,
        kind: PlannerKind::MultiRiskRrt,
        look_range: a.look.look_range,
        look_speed: a.look.look_speed,
        ..LoopConfig::default()
    };
    let mut lp = ApproachLoop::new(&synth, cfg, a.seed)?;
    // Streamed one frame at a time into a temporary file, renamed into place at the end.
    let mut gif_file = AtomicFile::create(&out.file("approach.gif")?, true)?;
    let mut gif = image::codecs::gif::GifEncoder::new_with_speed(gif_file.writer(), 20);
    gif.set_repeat(image::codecs::gif::Repeat::Infinite)?;
    let mut progress = Progress::new("demo", !a.quiet);
    let mut rows: Vec<FrameRow> = vec![];
    let t_run = Instant::now();
    let names = perception.names.clone();
    while !lp.done() {
        if a.frames > 0 && lp.frames >= a.frames {
            break;
        }
        if let Some(r) = lp.camera_due() {
            let (seen, fr, mut pic) = perceive(&mut perception, &r)?;
            let ms = seen.compute_ms;
            if rows.is_empty() {
                super::note_software_cost(&gpu, "the first perception step", ms / 1e3);
            }
            lp.deliver(seen);
            let k = lp.frames - 1;
            let truth = lp.target_truth;
            let est = lp.estimate_world();
            let line = match est {
                Some(e) => format!(
                    "t {:.1} s: estimate off by {:.2} m {:.0} deg",
                    lp.t,
                    e.distance(&truth),
                    err_deg(&e, &truth)
                ),
                None => format!("t {:.1} s: no trolley estimate yet", lp.t),
            };
            annotate_camera(&mut pic, &fr, &names, &line);
            let view = top_down(&lp, pic.height());
            let both = side_by_side(&pic, &view);
            annotate::save_png(&both, &out.file(&frame_file(k))?, true)?;
            let small = image::imageops::resize(
                &both,
                both.width() / 2,
                both.height() / 2,
                image::imageops::FilterType::Triangle,
            );
            let delay = image::Delay::from_numer_denom_ms((1000.0 / a.perception_hz) as u32, 1);
            gif.encode_frame(image::Frame::from_parts(small, 0, 0, delay))?;
            let status = lp.last_plan.as_ref().map_or("waiting".to_string(), |p| format!("{:?}", p.status));
            rows.push(FrameRow {
                t: lp.t,
                ms,
                detections: fr.detections.len(),
                estimate: est,
                truth,
                robot: lp.pose,
                v: lp.v,
                w: lp.w,
                status,
            });
            if a.json {
                println!("{}", frame_json(k, rows.last().expect("just pushed")));
            }
            let frac = (lp.t / lp.cfg.time_limit).clamp(0.0, 1.0);
            progress.update((frac * 1000.0) as usize, 1000);
        }
        lp.tick();
    }
    progress.update(1000, 1000);
    drop(gif);
    gif_file.commit()?;
    write_plots(&out.file("pose.png")?, &rows)?;
    if !a.json {
        print_table(&rows, &gpu.summary.name);
    }
    let (ep, eh) = lp.final_error();
    let mean_ms = lp.latencies_ms.iter().sum::<f64>() / lp.latencies_ms.len().max(1) as f64;
    let ended = if lp.done() { lp.outcome } else { LoopOutcome::Running };
    let progressive = progressive_error(&rows);
    // With --json, stdout carries the JSON lines alone.
    let say = |line: String| if a.json { eprintln!("{line}") } else { println!("{line}") };
    say(format!(
        "\napproach: {} after {:.1} s simulated ({:.0} s wall), {:.1} m driven, final error at the handle {:.3} m / {:.1} deg, \
         {} camera frames (trolley located in {}, {} close views not admitted), perception latency {:.0} ms mean, closest pedestrian gap {:.2} m",
        ended.name(),
        lp.t,
        t_run.elapsed().as_secs_f64(),
        lp.path_length,
        ep,
        eh.to_degrees(),
        lp.frames,
        lp.frames_located,
        lp.filter.held_close(),
        mean_ms,
        lp.min_ped_gap
    ));
    if let Some((first, close_m, close_deg, n)) = progressive {
        say(format!(
            "trolley estimate: {first:.3} m off at its first frame, {close_m:.3} m / {close_deg:.1} deg on average over the closest third ({n} frames)"
        ));
    }
    let summary = serde_json::json!({
        "adapter": gpu.summary.name, "seed": a.seed, "condition": condition.slug(),
        "detector": a.nets.detector, "keypoints": a.nets.keypoints, "orientation": a.nets.orientation_path(),
        "outcome": ended.name(), "docked": ended == LoopOutcome::Docked,
        "final_position_error_m": ep, "final_heading_error_deg": eh.to_degrees(),
        "time_s": lp.t, "path_length_m": lp.path_length,
        "collision": matches!(ended, LoopOutcome::Collision | LoopOutcome::HitStanding),
        "frames": lp.frames, "frames_located": lp.frames_located, "held_close": lp.filter.held_close(),
        "perception_latency_ms_mean": mean_ms, "latency": a.latency, "min_range_m": a.nets.min_range, "perception_hz": a.perception_hz,
        "wall_s": t_run.elapsed().as_secs_f64(),
        "estimate_error_first_m": progressive.map(|p| p.0),
        "estimate_error_closest_third_m": progressive.map(|p| p.1),
        "estimate_yaw_error_closest_third_deg": progressive.map(|p| p.2),
    });
    output::write_bytes(&out.file("demo.json")?, serde_json::to_string_pretty(&summary)?.as_bytes(), true)?;
    if a.json {
        let mut last = summary.clone();
        last["type"] = "summary".into();
        println!("{last}");
    }
    say(format!("wrote {}/frames/*.png, approach.gif, pose.png, demo.json", a.out.display()));
    Ok(())
}

/// The filtered estimate's error at its first frame and, averaged, over the closest third
/// of the frames with an estimate (by the robot's distance to the trolley): whether
/// progressive perception sharpened it. `(first m, closest m, closest deg, frames)`.
fn progressive_error(rows: &[FrameRow]) -> Option<(f64, f64, f64, usize)> {
    let with: Vec<(f64, f64, f64)> = rows
        .iter()
        .filter_map(|r| r.estimate.map(|e| (r.robot.distance(&r.truth), e.distance(&r.truth), err_deg(&e, &r.truth))))
        .collect();
    let first = with.first()?.1;
    let mut by_range = with.clone();
    by_range.sort_by(|a, b| a.0.total_cmp(&b.0));
    let n = by_range.len().div_ceil(3);
    let close = &by_range[..n];
    let mean = |f: fn(&(f64, f64, f64)) -> f64| close.iter().map(f).sum::<f64>() / n as f64;
    Some((first, mean(|c| c.1), mean(|c| c.2), n))
}

fn err_deg(a: &Pose2, b: &Pose2) -> f64 {
    hpps::pose::angle_diff(a.theta, b.theta).abs().to_degrees()
}

fn write_plots(path: &Path, rows: &[FrameRow]) -> Result<(), Box<dyn std::error::Error>> {
    let series = |f: &dyn Fn(&Pose2) -> f64, pick: &dyn Fn(&FrameRow) -> Option<Pose2>| -> Vec<(f64, f64)> {
        rows.iter().map(|r| (r.t, pick(r).map(|p| f(&p)).unwrap_or(f64::NAN))).collect()
    };
    let truth = |r: &FrameRow| Some(r.truth);
    let est = |r: &FrameRow| r.estimate;
    let fig = |title: &str, f: &dyn Fn(&Pose2) -> f64, unit: &str| {
        Figure::new(title)
            .x_label("simulated time (s)")
            .y_label(unit)
            .line("truth", series(f, &truth))
            .line("HPPS + MMAF", series(f, &est))
    };
    let robot: Vec<(f64, f64)> = rows.iter().map(|r| (r.robot.x, r.robot.y)).collect();
    let figs = [
        fig("trolley x (world)", &|p| p.x, "m"),
        fig("trolley y (world)", &|p| p.y, "m"),
        fig("trolley yaw (world)", &|p| p.theta.to_degrees(), "deg"),
        Figure::new("robot path").x_label("x (m)").y_label("y (m)").equal_aspect(true).line("robot", robot),
    ];
    save_grid(&figs, 2, 480, 320, path, true)?;
    Ok(())
}

fn pose_json(p: &Pose2) -> serde_json::Value {
    serde_json::json!({"x": p.x, "y": p.y, "theta": p.theta})
}

/// One perception step as `--json` prints it: the row of the text table, with numbers.
fn frame_json(k: usize, r: &FrameRow) -> serde_json::Value {
    serde_json::json!({
        "type": "frame", "frame": k, "t_s": r.t, "compute_ms": r.ms, "detections": r.detections,
        "estimate": r.estimate.as_ref().map(pose_json), "truth": pose_json(&r.truth),
        "position_error_m": r.estimate.map(|p| p.distance(&r.truth)),
        "yaw_error_deg": r.estimate.map(|p| err_deg(&p, &r.truth)),
        "robot": pose_json(&r.robot), "v": r.v, "w": r.w, "planner": r.status,
    })
}

fn print_table(rows: &[FrameRow], adapter: &str) {
    println!("\nHPPS closed-loop approach on {adapter}");
    println!(
        "{:>5} {:>7} {:>9} {:>5} {:>10} {:>9} {:>13} {:>17}",
        "frame", "t (s)", "compute", "dets", "est err", "est yaw", "cmd v, w", "planner"
    );
    for (k, r) in rows.iter().enumerate() {
        let (e, y) = match r.estimate {
            Some(p) => (format!("{:.3} m", p.distance(&r.truth)), format!("{:.1} deg", err_deg(&p, &r.truth))),
            None => ("-".into(), "-".into()),
        };
        println!(
            "{k:>5} {:>7.1} {:>6.0} ms {:>5} {e:>10} {y:>9} {:>13} {:>17}",
            r.t,
            r.ms,
            r.detections,
            format!("{:.2}, {:.2}", r.v, r.w),
            r.status
        );
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn row(range: f64, err: Option<f64>) -> FrameRow {
        let truth = Pose2::new(range, 0.0, 0.0);
        FrameRow {
            t: 0.0,
            ms: 0.0,
            detections: 0,
            estimate: err.map(|e| Pose2::new(range + e, 0.0, 0.0)),
            truth,
            robot: Pose2::new(0.0, 0.0, 0.0),
            v: 0.0,
            w: 0.0,
            status: String::new(),
        }
    }

    #[test]
    fn progressive_error_averages_the_closest_third_of_the_estimated_frames() {
        let rows =
            [row(7.0, None), row(6.0, Some(0.6)), row(5.0, Some(0.3)), row(4.0, Some(0.1)), row(3.0, Some(0.03))];
        let (first, close, deg, n) = progressive_error(&rows).unwrap();
        assert!((first - 0.6).abs() < 1e-12 && n == 2, "4 frames with an estimate, the closest 2: {first} {n}");
        assert!((close - 0.065).abs() < 1e-12 && deg == 0.0, "{close}");
        assert!(progressive_error(&[row(5.0, None)]).is_none());
    }
}
