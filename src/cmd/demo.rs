//! The main job (`cargo run --release` with no arguments): the whole HPPS on rendered
//! pixels. An approach sequence is rendered (an idle trolley partly hidden by people, an
//! occupied trolley beside it); every frame goes through the GPU runtime (YOLOv5 detection,
//! HRNet keypoints and the orientation network on the idle boxes), then the CPU layer
//! (ground-plane geometry, world-frame MMAF, Multi-Risk-RRT toward the grasp pose and the
//! tracking controller). It writes annotated frames, an animation and pose plots, and prints
//! a per-frame table of latency and pose error with a summary.
//!
//! The camera path is the sequence's scripted approach: the planner's command is computed
//! and reported every frame, but does not move the robot (the closed loop is `hpps sim-plan`).
//! People positions for the planner come from the scene (HPPS detects trolleys only).
use super::{CliResult, DeviceArgs};
use crate::annotate;
use crate::perception::NetworkArgs;
use hpps::filter::{MmafParams, WorldFilter};
use hpps::output::{self, OutputDir};
use hpps::planner::goal::{grasp_pose, trolley_obstacle};
use hpps::planner::kinematics::RobotLimits;
use hpps::planner::map::OccupancyMap;
use hpps::planner::params::{PlannerKind, PlannerParams};
use hpps::planner::risk::{PedestrianTrack, RiskParams, SceneRisk};
use hpps::planner::rrt::{PlanStatus, Planner, RobotState};
use hpps::planner::tracker::{track, TrackerGains};
use hpps::Pose2;
use hpps_models::nms::NmsConfig;
use hpps_sim::plot::{save_grid, Figure};
use hpps_sim::synth::approach::ApproachSequence;
use hpps_sim::synth::progress::Progress;
use hpps_sim::synth::scene::SynthConfig;
use image::{Rgba, RgbaImage};
use std::path::{Path, PathBuf};
use std::time::Instant;

#[derive(clap::Args)]
pub struct Args {
    /// Frames in the approach sequence.
    #[arg(long, default_value_t = 20)]
    pub frames: usize,
    /// Scene seed.
    #[arg(long, default_value_t = 7)]
    pub seed: u64,
    /// Output folder: new or empty, or a previous demo output (whose own files, listed in its
    /// manifest, are replaced; other files are kept; a folder the demo did not write is refused).
    #[arg(long, default_value = "out/demo")]
    pub out: PathBuf,
    #[command(flatten)]
    pub nets: NetworkArgs,
    /// Detection confidence threshold.
    #[arg(long, default_value_t = 0.25)]
    pub conf: f32,
    /// No progress bar.
    #[arg(long)]
    pub quiet: bool,
    #[command(flatten)]
    pub device: DeviceArgs,
}

impl Default for Args {
    fn default() -> Self {
        Args {
            frames: 20,
            seed: 7,
            out: PathBuf::from("out/demo"),
            nets: NetworkArgs::default(),
            conf: 0.25,
            quiet: false,
            device: DeviceArgs::default(),
        }
    }
}

pub fn run_default() -> CliResult {
    run(Args::default())
}

/// Owner line of the output folder's manifest.
const OWNER: &str = "hpps demo";

/// Every file a run of `frames` frames writes, relative to `--out`.
fn planned_files(frames: usize) -> Vec<String> {
    let mut v: Vec<String> = (0..frames).map(frame_file).collect();
    v.extend(["approach.gif", "pose.png", "demo.json"].map(String::from));
    v
}

fn frame_file(k: usize) -> String {
    format!("frames/{k:04}.png")
}

/// One frame's outcome for the target trolley.
struct FrameRow {
    detect_ms: f64,
    pose_ms: f64,
    cpu_ms: f64,
    detections: usize,
    raw: Option<Pose2>,
    filtered: Option<Pose2>,
    truth: Pose2,
    command: Option<(f64, f64)>,
    status: &'static str,
}

fn err_xy(a: &Pose2, b: &Pose2) -> f64 {
    ((a.x - b.x).powi(2) + (a.y - b.y).powi(2)).sqrt()
}

fn err_deg(a: &Pose2, b: &Pose2) -> f64 {
    hpps::pose::angle_diff(a.theta, b.theta).abs().to_degrees()
}

pub fn run(a: Args) -> CliResult {
    if a.frames < 2 {
        return Err("--frames must be at least 2".into());
    }
    OutputDir::check(&a.out, OWNER, &planned_files(a.frames))?;
    let gpu = a.device.open()?;
    let t_load = Instant::now();
    let cfg = SynthConfig::default();
    let nms = NmsConfig { conf: a.conf, ..NmsConfig::default() };
    let mut perception = a.nets.load(&gpu, cfg.setup, cfg.model.clone(), nms)?;
    eprintln!("models loaded and warmed in {:.1} s", t_load.elapsed().as_secs_f64());

    let mut out = OutputDir::prepare(&a.out, OWNER, &planned_files(a.frames))?;
    let seq = ApproachSequence::new(&cfg, a.frames, a.seed)?;
    let model = cfg.model.clone();

    // Planner over an open hall; trolleys are box obstacles, people predicted at constant velocity.
    let limits = RobotLimits::default();
    let mut planner = Planner::new(PlannerKind::MultiRiskRrt, PlannerParams::default(), limits, a.seed)?;
    let [x0, x1] = seq.scene.room.x_range;
    let [y0, y1] = seq.scene.room.y_range;
    let res = 0.1;
    let map = OccupancyMap::from_fn(
        ((x1 - x0) as f64 / res) as usize,
        ((y1 - y0) as f64 / res) as usize,
        res,
        [x0 as f64, y0 as f64],
        |_, _| false,
    );
    let mut filter = WorldFilter::new(MmafParams::default());
    let mut rows: Vec<FrameRow> = vec![];
    let mut gif_frames: Vec<image::Frame> = vec![];
    let mut progress = Progress::new("demo", !a.quiet);
    let (mut v, mut w) = (0.0, 0.0);
    for k in 0..seq.len() {
        progress.update(k, seq.len());
        let rendered = seq.render(&cfg, k);
        let robot = seq.robot_poses[k];
        let truth = rendered.labels.trolleys[seq.target].pose_world;
        let rgba: RgbaImage = image::DynamicImage::ImageRgb8(rendered.image).to_rgba8();
        let img = annotate::to_runtime(&rgba)?;

        let fr = perception.frame(&img)?;
        let t2 = Instant::now();
        let located: Vec<Pose2> = fr.idle.iter().filter_map(|t| t.estimate.as_ref().map(|e| e.pose)).collect();
        let prior = filter.world();
        let raw = located.iter().map(|p| robot.compose(p)).min_by(|p, q| {
            let d = |x: &Pose2| match prior {
                Some(f) => err_xy(x, &f),
                None => err_xy(x, &robot.compose(&Pose2::new(7.0, 0.0, 0.0))),
            };
            d(p).total_cmp(&d(q))
        });
        let filtered = match raw {
            Some(world) => Some(filter.push(robot.inverse().compose(&world), robot)),
            None => filter.world(),
        };

        // Plan toward the grasp pose of the filtered estimate.
        let (mut command, mut status) = (None, "no target");
        if let Some(f) = filtered {
            planner.set_goal(grasp_pose(&f, &model, 0.45));
            let scene = seq.scene_at(k);
            let pedestrians = scene
                .people
                .iter()
                .enumerate()
                .map(|(i, p)| {
                    let vel = match seq.walker {
                        Some((wi, vw)) if wi == i => vw,
                        _ => [0.0, 0.0],
                    };
                    PedestrianTrack {
                        x: p.x as f64,
                        y: p.y as f64,
                        vx: vel[0] as f64,
                        vy: vel[1] as f64,
                        radius: 0.3,
                    }
                })
                .collect();
            let mut boxes = vec![trolley_obstacle(&f, &model)];
            boxes.extend(
                located
                    .iter()
                    .map(|p| robot.compose(p))
                    .filter(|p| err_xy(p, &f) > 0.5)
                    .map(|p| trolley_obstacle(&p, &model)),
            );
            let risk = SceneRisk {
                map: &map,
                boxes,
                pedestrians,
                now: k as f64 * seq.dt,
                robot_radius: limits.radius(),
                params: RiskParams::default(),
            };
            let state = RobotState { pose: robot, v, w, t: k as f64 * seq.dt };
            let plan = planner.plan(&state, &risk);
            status = match plan.status {
                PlanStatus::Reached => "reached",
                PlanStatus::Following => "following",
                PlanStatus::NoSafeTrajectory => "brake",
                PlanStatus::Unreachable => "unreachable",
                PlanStatus::NoGoal => "no goal",
            };
            let (cv, cw) = if plan.status == PlanStatus::Following {
                track(&plan.trajectory, &robot, v, w, state.t, seq.dt, &TrackerGains::default(), &limits)
            } else {
                (0.0, 0.0)
            };
            v = cv;
            w = cw;
            command = Some((cv, cw));
        }
        let cpu_ms = fr.geometry_ms + t2.elapsed().as_secs_f64() * 1e3;

        // Annotate.
        let mut pic = rgba;
        for d in &fr.detections {
            let c = annotate::palette(d.class);
            annotate::rect(&mut pic, d.x0, d.y0, d.x1, d.y1, 2, c);
            let name = perception.names.get(d.class).map(String::as_str).unwrap_or("?");
            annotate::text(&mut pic, d.x0, (d.y0 - 10.0).max(0.0), &format!("{name} {:.2}", d.conf), 1, c);
        }
        for t in &fr.idle {
            for kp in &t.keypoints {
                if kp.conf > 0.2 {
                    annotate::disc(&mut pic, kp.x, kp.y, 3.0, Rgba([255, 255, 0, 255]));
                }
            }
        }
        let line = match filtered {
            Some(f) => format!("frame {k}: target error {:.2} m {:.0} deg", err_xy(&f, &truth), err_deg(&f, &truth)),
            None => format!("frame {k}: no target yet"),
        };
        annotate::text(&mut pic, 6.0, 6.0, &line, 2, Rgba([255, 255, 255, 255]));
        annotate::save_png(&pic, &out.file(&frame_file(k))?, true)?;
        let small =
            image::imageops::resize(&pic, pic.width() / 2, pic.height() / 2, image::imageops::FilterType::Triangle);
        gif_frames.push(image::Frame::from_parts(small, 0, 0, image::Delay::from_numer_denom_ms(300, 1)));

        rows.push(FrameRow {
            detect_ms: fr.detect_ms,
            pose_ms: fr.pose_ms,
            cpu_ms,
            detections: fr.detections.len(),
            raw,
            filtered,
            truth,
            command,
            status,
        });
    }
    progress.update(seq.len(), seq.len());

    write_gif(&out.file("approach.gif")?, gif_frames)?;
    write_plots(&out.file("pose.png")?, &rows)?;
    print_table(&rows, &gpu.summary.name);
    let summary = serde_json::json!({
        "adapter": gpu.summary.name, "frames": rows.len(), "seed": a.seed,
        "detector": a.nets.detector, "keypoints": a.nets.keypoints, "orientation": a.nets.orientation_path(),
        "frames_with_pose": rows.iter().filter(|r| r.filtered.is_some()).count(),
    });
    output::write_bytes(&out.file("demo.json")?, serde_json::to_string_pretty(&summary)?.as_bytes(), true)?;
    println!("wrote {}/frames/*.png, approach.gif, pose.png", a.out.display());
    Ok(())
}

fn write_gif(path: &Path, frames: Vec<image::Frame>) -> Result<(), Box<dyn std::error::Error>> {
    let mut file = output::AtomicFile::create(path, true)?;
    {
        let mut enc = image::codecs::gif::GifEncoder::new_with_speed(file.writer(), 20);
        enc.set_repeat(image::codecs::gif::Repeat::Infinite)?;
        enc.encode_frames(frames)?;
    }
    Ok(file.commit()?)
}

fn write_plots(path: &Path, rows: &[FrameRow]) -> Result<(), Box<dyn std::error::Error>> {
    let series = |f: &dyn Fn(&Pose2) -> f64, pick: &dyn Fn(&FrameRow) -> Option<Pose2>| -> Vec<(f64, f64)> {
        rows.iter().enumerate().map(|(k, r)| (k as f64, pick(r).map(|p| f(&p)).unwrap_or(f64::NAN))).collect()
    };
    let truth = |r: &FrameRow| Some(r.truth);
    let raw = |r: &FrameRow| r.raw;
    let filt = |r: &FrameRow| r.filtered;
    let fig = |title: &str, f: &dyn Fn(&Pose2) -> f64, unit: &str| {
        Figure::new(title)
            .x_label("frame")
            .y_label(unit)
            .line("truth", series(f, &truth))
            .scatter("HPPS raw", series(f, &raw))
            .line("HPPS + MMAF", series(f, &filt))
    };
    let figs = [
        fig("trolley x (world)", &|p| p.x, "m"),
        fig("trolley y (world)", &|p| p.y, "m"),
        fig("trolley yaw (world)", &|p| p.theta.to_degrees(), "deg"),
    ];
    save_grid(&figs, 3, 480, 320, path, true)?;
    Ok(())
}

fn print_table(rows: &[FrameRow], adapter: &str) {
    println!("\nHPPS demo on {adapter}");
    println!(
        "{:>5} {:>9} {:>9} {:>7} {:>5} {:>10} {:>10} {:>10} {:>16} {:>11}",
        "frame", "detect", "pose", "cpu", "dets", "raw err", "MMAF err", "MMAF yaw", "cmd v, w", "planner"
    );
    for (k, r) in rows.iter().enumerate() {
        let raw = r.raw.map(|p| format!("{:.3} m", err_xy(&p, &r.truth))).unwrap_or_else(|| "-".into());
        let (fe, fy) = match r.filtered {
            Some(p) => (format!("{:.3} m", err_xy(&p, &r.truth)), format!("{:.1} deg", err_deg(&p, &r.truth))),
            None => ("-".into(), "-".into()),
        };
        let cmd = r.command.map(|(v, w)| format!("{v:.2}, {w:.2}")).unwrap_or_else(|| "-".into());
        println!(
            "{k:>5} {:>6.0} ms {:>6.0} ms {:>4.1} ms {:>5} {raw:>10} {fe:>10} {fy:>10} {cmd:>16} {:>11}",
            r.detect_ms, r.pose_ms, r.cpu_ms, r.detections, r.status
        );
    }
    let n = rows.len() as f64;
    let mean = |f: &dyn Fn(&FrameRow) -> f64| rows.iter().map(f).sum::<f64>() / n;
    let with: Vec<&FrameRow> = rows.iter().filter(|r| r.filtered.is_some()).collect();
    let raw_n = rows.iter().filter(|r| r.raw.is_some()).count();
    println!(
        "\nsummary: {} frames, latency per frame {:.0} ms (detect {:.0}, keypoints+orientation {:.0}, CPU layer {:.1}); \
         target located in {raw_n}/{} frames",
        rows.len(),
        mean(&|r| r.detect_ms + r.pose_ms + r.cpu_ms),
        mean(&|r| r.detect_ms),
        mean(&|r| r.pose_ms),
        mean(&|r| r.cpu_ms),
        rows.len()
    );
    if !with.is_empty() {
        let m = with.len() as f64;
        let last = with[with.len() - 1];
        println!(
            "filtered pose error: mean {:.3} m / {:.1} deg over {} frames; last frame {:.3} m / {:.1} deg",
            with.iter().map(|r| err_xy(&r.filtered.unwrap_or(r.truth), &r.truth)).sum::<f64>() / m,
            with.iter().map(|r| err_deg(&r.filtered.unwrap_or(r.truth), &r.truth)).sum::<f64>() / m,
            with.len(),
            err_xy(&last.filtered.unwrap_or(last.truth), &last.truth),
            err_deg(&last.filtered.unwrap_or(last.truth), &last.truth),
        );
    }
}
