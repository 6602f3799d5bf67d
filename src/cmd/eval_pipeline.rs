//! `hpps eval-pipeline`: the paper's evaluation from pixels. The three localisation conditions
//! (no occlusion, static obstacles, an occupied trolley in front; a trolley on a loop before a
//! static camera) and the progressive approach are rendered as image sequences, detection,
//! keypoints and orientation run on the GPU runtime for every frame, and it prints the
//! paper's table (HPPS per frame, HPPS + MMAF, Xiao's EPnP fed the same network keypoints),
//! keypoint accuracy and orientation error per visibility bucket, the detector's mAP per class
//! and the approach by distance. Scoring lives in `hpps_sim::eval::pipeline`.
use super::{CliResult, DeviceArgs, Progress};
use crate::annotate;
use crate::perception::{IdleTrolley, NetworkArgs, Perception};
use hpps::geometry::{locate, GeometryParams};
use hpps::tracker::Tracker;
use hpps::Pose2;
use hpps_models::nms::Detection;
use hpps_models::nms::NmsConfig;
use hpps_sim::eval::pipeline::{
    approach_frames_json, approach_json, condition_scene, format_approach, iou, pose_error, render_approach_frame,
    render_condition_frame, sequence_from_net, ApproachRow, NetDetection, NetFrame, NetTrolley, PerceptionTally,
    TruthFrame,
};
use hpps_sim::eval::scene::Condition;
use hpps_sim::eval::{format_report, prepare_out_dir, run_sequence, write_plots, EvalConfig};
use hpps_sim::synth::approach::{ApproachSequence, OdometryNoise};
use hpps_sim::synth::SynthConfig;
use std::path::PathBuf;
use std::time::Instant;

/// `hpps eval-pipeline` options.
#[derive(clap::Args)]
pub struct Args {
    /// Frames per localisation condition (10 Hz, the trolley at 0.4 m/s on the loop).
    #[arg(long, default_value_t = 30)]
    pub frames: usize,
    /// Frames of the progressive approach (0: skip it).
    #[arg(long, default_value_t = 30)]
    pub approach_frames: usize,
    /// Seed of the rendered scenes (use seeds never used for training).
    #[arg(long, default_value_t = 101)]
    pub seed: u64,
    /// Render every n-th frame of the loop only (the MMAF still sees 10 Hz time stamps).
    #[arg(long, default_value_t = 1)]
    pub stride: usize,
    /// Folder for the plots and `pipeline.json` (created; a non-empty one needs --force).
    #[arg(long, default_value = "out/eval-pipeline")]
    pub out: PathBuf,
    /// Replace existing outputs.
    #[arg(long)]
    pub force: bool,
    /// Print the results as one JSON object instead of the tables.
    #[arg(long)]
    pub json: bool,
    /// Sensor noise of the renders (0 to 0.2).
    #[arg(long, default_value_t = 0.015)]
    pub noise: f32,
    /// The networks to load.
    #[command(flatten)]
    pub nets: NetworkArgs,
    /// The adapter, precision and autotune options.
    #[command(flatten)]
    pub device: DeviceArgs,
}

/// Detections in the form the scoring takes, for the detector's AP.
pub(crate) fn net_detections(dets: &[Detection]) -> Vec<NetDetection> {
    dets.iter()
        .map(|d| NetDetection {
            class: d.class,
            conf: d.conf as f64,
            bbox: [d.x0 as f64, d.y0 as f64, d.x1 as f64, d.y1 as f64],
        })
        .collect()
}

/// The detected box of an idle trolley, `[x0, y0, x1, y1]` pixels.
pub(crate) fn idle_box(t: &IdleTrolley) -> [f64; 4] {
    [t.detection.x0 as f64, t.detection.y0 as f64, t.detection.x1 as f64, t.detection.y1 as f64]
}

/// What the pipeline gave for one idle trolley, in the form the scoring takes.
pub(crate) fn net_trolley(p: &Perception, t: &IdleTrolley) -> NetTrolley {
    let keypoints = t.keypoint_obs();
    let net_keypoints = keypoints.clone();
    let orientation: Vec<f64> = t.orientation_bins.iter().map(|&x| x as f64).collect();
    let pose = t.estimate.as_ref().map(|e| e.pose);
    let plain = GeometryParams { relabel: false, ..p.geometry };
    let pose_plain = t
        .orientation
        .as_ref()
        .and_then(|o| locate(&p.setup, &p.model, &keypoints, &o.yaw_input(), &plain).estimate)
        .map(|e| e.pose);
    // The keypoints as the geometry labelled them (what the accuracy is scored on).
    let (keypoints, relabel) = match t.estimate.as_ref() {
        Some(e) if p.geometry.relabel => (t.labelled.clone(), Some(e.relabel.clone())),
        _ => (keypoints, None),
    };
    // The orientation network's own yaw (a relabeling flip is counted separately).
    let yaw = t.orientation.map(|o| o.yaw);
    NetTrolley {
        keypoints,
        net_keypoints,
        orientation,
        yaw,
        pose,
        pose_plain,
        relabel,
    }
}

/// The networks' output on one rendered frame, matched to the evaluated trolley.
fn run_frame(p: &mut Perception, tf: &TruthFrame) -> Result<(NetFrame, Vec<Pose2>), Box<dyn std::error::Error>> {
    let rgba = annotate::to_runtime(&image::DynamicImage::ImageRgb8(tf.rendered.image.clone()).to_rgba8())?;
    // The AP as YOLOv5's val.py takes it: every detection from confidence 0.001, same forward pass.
    let (fr, all) = p.frame_and_detections(&rgba, &NmsConfig::AP)?;
    let poses: Vec<Pose2> = fr.idle.iter().filter_map(|t| t.estimate.as_ref().map(|e| e.pose)).collect();
    let target = tf.target_label().bbox_visible.and_then(|b| {
        fr.idle
            .iter()
            .map(|t| (t, iou(&idle_box(t), &b)))
            .filter(|(_, v)| *v >= 0.3)
            .max_by(|a, b| a.1.total_cmp(&b.1))
            .map(|(t, _)| net_trolley(p, t))
    });
    let detections = net_detections(&all);
    Ok((NetFrame { detections, target }, poses))
}

/// Runs `hpps eval-pipeline`.
pub fn run(a: Args) -> CliResult {
    if a.frames == 0 || a.frames > 100_000 {
        return Err(format!("--frames must be in 1..=100000, got {}", a.frames).into());
    }
    if a.stride == 0 {
        return Err("--stride must be at least 1".into());
    }
    if !(0.0..=0.2).contains(&a.noise) {
        return Err(format!("--noise must be between 0 and 0.2, got {}", a.noise).into());
    }
    prepare_out_dir(&a.out, a.force)?;
    let t0 = Instant::now();
    let synth = SynthConfig { noise: a.noise, ..SynthConfig::default() };
    synth.validate()?;
    let mut cfg = EvalConfig::default();
    cfg.sequence.setup = synth.setup;
    cfg.sequence.model = synth.model.clone();
    cfg.sequence.seed = a.seed;
    cfg.sequence.frames = a.frames;
    let (speed, fps) = (cfg.sequence.speed, cfg.sequence.fps);
    // The MMAF sees the rendered frames' true time stamps.
    cfg.sequence.fps = fps / a.stride as f64;
    let gpu = a.device.open()?;
    let mut p = a.nets.load(&gpu, synth.setup, synth.model.clone(), NmsConfig::default())?;
    let mut tally = PerceptionTally::default();
    let mut results = vec![];
    let mut frames_run = 0usize;
    let total = Condition::ALL.len() * a.frames + if a.approach_frames >= 2 { a.approach_frames } else { 0 };
    let mut progress = Progress::new("eval-pipeline", true);
    for c in Condition::ALL {
        let base = condition_scene(c, a.seed);
        let (mut truths, mut visible, mut nets) = (vec![], vec![], vec![]);
        for i in 0..a.frames {
            let k = i * a.stride;
            let tf = render_condition_frame(&synth, &base, k, speed, fps);
            let t_frame = Instant::now();
            let (net, _) = run_frame(&mut p, &tf)?;
            tally.add(&tf, &net);
            let t = tf.target_label();
            truths.push(t.pose_base);
            visible.push(t.keypoints.iter().filter(|k| k.visibility == 2).count());
            nets.push(net);
            if frames_run == 0 {
                super::note_software_cost(&gpu, "the first frame", t_frame.elapsed().as_secs_f64());
            }
            frames_run += 1;
            progress.update(frames_run, total);
        }
        let mut r = run_sequence(sequence_from_net(c, &truths, &visible, &nets), &cfg);
        r.sequence.occupied = None;
        results.push(r);
    }
    let mut rows = vec![];
    if a.approach_frames >= 2 {
        let seq = ApproachSequence::new(&synth, a.approach_frames, a.seed)?;
        let odo = seq.odometry(&OdometryNoise::default(), a.seed);
        // The tracker the pipeline was loaded with (`--min-range` included).
        let params = p.tracker_params();
        let mut tracker = Tracker::new(params);
        for k in 0..seq.len() {
            let tf = render_approach_frame(&synth, &seq, k);
            let (net, poses) = run_frame(&mut p, &tf)?;
            tally.add(&tf, &net);
            frames_run += 1;
            progress.update(frames_run, total);
            // Never fall back to the true pose: that would flatter the filtered error.
            let odom = hpps::odometry::pose_at(&odo, k as f64 * seq.dt)
                .ok_or_else(|| format!("approach frame {k}: no odometry at {:.2} s", k as f64 * seq.dt))?;
            tracker.update(odom, &poses);
            let t = tf.target_label();
            rows.push(ApproachRow {
                distance: t.pose_base.x.hypot(t.pose_base.y),
                visible: t.keypoints.iter().any(|k| k.visibility == 2),
                raw: net.target.as_ref().and_then(|n| n.pose).map(|q| pose_error(&q, &t.pose_base)),
                filtered: tracker.target_in_robot_frame(odom).map(|q| pose_error(&q, &t.pose_base)),
            });
        }
    }
    progress.update(total, total);
    let names = p.names.clone();
    let secs = t0.elapsed().as_secs_f64();
    let table = super::eval_localization::table_json(&results);
    let json = serde_json::json!({
        "seed": a.seed, "frames_per_condition": a.frames, "stride": a.stride, "approach_frames": a.approach_frames,
        "weights": {"detector": a.nets.detector, "keypoints": a.nets.keypoints, "orientation": a.nets.orientation_path()},
        "localization": table, "perception": tally.to_json(&names), "approach": approach_json(&rows),
        "approach_per_frame": approach_frames_json(&rows),
        "frames_run": frames_run, "seconds": secs,
    });
    let jpath = a.out.join("pipeline.json");
    hpps::error::write_text(&jpath, &serde_json::to_string_pretty(&json)?, true)?;
    let plots = write_plots(&results, &a.out, true)?;
    if a.json {
        println!("{json}");
        return Ok(());
    }
    println!(
        "eval-pipeline: seed {}, {} frames per condition (stride {}), {} approach frames; networks {} / {}",
        a.seed,
        a.frames,
        a.stride,
        a.approach_frames,
        a.nets.detector.display(),
        a.nets.keypoints.display()
    );
    println!();
    let report = format_report(&results, &cfg);
    for line in report.lines() {
        if line.starts_with("Noise model:") {
            println!(
                "Inputs: the networks on rendered frames (sensor noise {}), every {} frame(s) of the loop; Xiao gets \
                 the same network keypoints as HPPS.",
                a.noise, a.stride
            );
        } else {
            println!("{}", line.replace("at 10 Hz", &format!("at {:.1} Hz", cfg.sequence.fps)));
        }
    }
    println!();
    print!("{}", tally.format(&names, "frames"));
    if !rows.is_empty() {
        println!();
        print!("{}", format_approach(&rows));
    }
    println!();
    for pth in plots.iter().chain(std::iter::once(&jpath)) {
        println!("wrote {}", pth.display());
    }
    println!("{frames_run} frames in {secs:.1} s ({:.0} ms per frame)", secs * 1e3 / frames_run.max(1) as f64);
    Ok(())
}
