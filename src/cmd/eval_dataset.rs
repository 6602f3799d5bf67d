//! `hpps eval-dataset DIR`: the runtime's perception scored on a labelled folder (`hpps synth
//! --count N` output, or one in the same format). Every image goes through the pipeline the
//! robot runs — detection, a crop from each detected idle box, keypoints, orientation, the
//! geometry's labelling and the pose — and every labelled idle trolley is scored against what
//! the detection matched to it gave: keypoint accuracy and orientation error by visibility, the
//! located pose's error, and the detector's mAP per class over all images (from a second
//! detector pass at confidence 0.001, as YOLOv5's `val.py` counts it).
//!
//! `tools/train/evaluate.py` scores the PyTorch networks on the same folders with crops from
//! the *true* boxes and each joint's own peak; this is what the system gets from pixels.
//! Scoring lives in `hpps_sim::eval::pipeline`.
use super::eval_pipeline::{idle_box, net_detections, net_trolley};
use super::{CliResult, DeviceArgs, Progress};
use crate::annotate;
use crate::perception::NetworkArgs;
use hpps::output::OutputPlan;
use hpps::pose::angle_diff;
use hpps_models::nms::NmsConfig;
use hpps_sim::eval::pipeline::{iou, pose_error, NetTrolley, PerceptionTally};
use hpps_sim::synth::load::load_dataset;
use hpps_sim::synth::TrolleyLabel;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// IoU from which a detection counts as the labelled trolley's (as in `eval-pipeline`).
const MATCH_IOU: f64 = 0.3;

/// `hpps eval-dataset` options.
#[derive(clap::Args)]
pub struct Args {
    /// The labelled folder: `annotations.json`, `camera.toml`, `trolley.toml` and the images
    /// (what `hpps synth --count N --out DIR` writes). Use a seed never used for training.
    pub data: PathBuf,
    /// Only this split of the folder's images (train, val or test) [default: all of them].
    #[arg(long)]
    pub split: Option<String>,
    /// Score the first N images only.
    #[arg(long)]
    pub limit: Option<usize>,
    /// Write the results as JSON to this file.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Replace an existing --out file.
    #[arg(long)]
    pub force: bool,
    /// Print the results as one JSON object instead of the tables.
    #[arg(long)]
    pub json: bool,
    /// The networks to load.
    #[command(flatten)]
    pub nets: NetworkArgs,
    /// The adapter, precision and autotune options.
    #[command(flatten)]
    pub device: DeviceArgs,
}

/// Pairs labelled boxes with detected ones one to one, best IoU first, from [`MATCH_IOU`]:
/// `result[i]` is the detection of label `i`.
fn match_boxes(labels: &[Option<[f64; 4]>], dets: &[[f64; 4]]) -> Vec<Option<usize>> {
    let mut pairs: Vec<(f64, usize, usize)> = vec![];
    for (i, l) in labels.iter().enumerate() {
        let Some(l) = l else { continue };
        for (j, d) in dets.iter().enumerate() {
            let v = iou(l, d);
            if v >= MATCH_IOU {
                pairs.push((v, i, j));
            }
        }
    }
    pairs.sort_by(|a, b| b.0.total_cmp(&a.0));
    let mut out = vec![None; labels.len()];
    let mut used = vec![false; dets.len()];
    for (_, i, j) in pairs {
        if out[i].is_none() && !used[j] {
            out[i] = Some(j);
            used[j] = true;
        }
    }
    out
}

/// One evaluated trolley for the JSON, so that the failures can be looked at one by one.
fn trolley_row(image: &Path, t: &TrolleyLabel, n: Option<&NetTrolley>) -> serde_json::Value {
    let deg = |a: f64, b: f64| angle_diff(a, b).abs().to_degrees();
    let located = n.and_then(|n| n.pose).map(|q| pose_error(&q, &t.pose_base));
    serde_json::json!({
        "image": image, "trolley": t.index, "visible_fraction": t.visible_fraction, "matched": n.is_some(),
        "net_yaw_error_deg": n.and_then(|n| n.yaw).map(|y| deg(y, t.yaw_relative)),
        "position_error_m": located.map(|e| e.0), "yaw_error_deg": located.map(|e| e.1.to_degrees()),
        "flipped_by_geometry": n.and_then(|n| n.relabel.as_ref()).map(|r| r.flipped),
        "keypoints": n.map(|n| keypoint_rows(t, n)),
    })
}

/// Each visible keypoint of `t` (v = 2): where the pipeline put it, if anywhere, and whether that
/// is within 0.1 × the full box's longer side, the accuracy criterion of the tables.
fn keypoint_rows(t: &TrolleyLabel, n: &NetTrolley) -> Vec<serde_json::Value> {
    let side = t.bbox_full.map(|f| (f[2] - f[0]).max(f[3] - f[1]));
    t.keypoints
        .iter()
        .enumerate()
        .filter(|(_, k)| k.visibility == 2)
        .map(|(j, k)| {
            let p = n.keypoints.iter().find(|p| p.id == j);
            let err = p.map(|p| (p.u - k.u).hypot(p.v - k.v));
            let by_pose = p.is_some() && n.relabel.as_ref().is_some_and(|r| r.placed_by_pose(j));
            serde_json::json!({"joint": j, "truth": [k.u, k.v], "found": p.map(|p| [p.u, p.v]),
                "error_px": err, "hit": err.zip(side).map(|(e, s)| e <= 0.1 * s), "placed_by_pose": by_pose})
        })
        .collect()
}

/// Runs `hpps eval-dataset`.
pub fn run(a: Args) -> CliResult {
    if let Some(s) = a.split.as_deref().filter(|s| !["train", "val", "test"].contains(s)) {
        return Err(format!("--split must be train, val or test, got `{s}`").into());
    }
    let mut data = load_dataset(&a.data, a.split.as_deref())?;
    if let Some(n) = a.limit {
        data.images.truncate(n);
    }
    if data.images.is_empty() {
        return Err(format!("{}: no images to score (split {:?})", a.data.display(), a.split).into());
    }
    let cam = data.setup.camera;
    if let Some(im) = data.images.iter().find(|im| (im.labels.width, im.labels.height) != (cam.width, cam.height)) {
        return Err(format!(
            "{}: {}x{}, but {} has a {}x{} camera",
            im.path.display(),
            im.labels.width,
            im.labels.height,
            a.data.join("camera.toml").display(),
            cam.width,
            cam.height
        )
        .into());
    }
    if let Some(o) = &a.out {
        let mut plan = OutputPlan::new(a.force);
        for f in ["annotations.json", "camera.toml", "trolley.toml"] {
            plan = plan.input(f, &a.data.join(f));
        }
        for im in &data.images {
            plan = plan.input("an image of the folder", &im.path);
        }
        plan.output("--out", o)?;
    }
    let t0 = Instant::now();
    let gpu = a.device.open()?;
    let mut p = a.nets.load(&gpu, data.setup, data.model.clone(), NmsConfig::default())?;
    let mut tally = PerceptionTally::default();
    let mut rows = vec![];
    let mut progress = Progress::new("eval-dataset", true);
    let n = data.images.len();
    for (i, im) in data.images.iter().enumerate() {
        let img = image::open(&im.path).map_err(|e| format!("{}: {e}", im.path.display()))?.to_rgba8();
        if (img.width(), img.height()) != (im.labels.width, im.labels.height) {
            return Err(format!(
                "{}: the image is {}x{}, annotations.json says {}x{}",
                im.path.display(),
                img.width(),
                img.height(),
                im.labels.width,
                im.labels.height
            )
            .into());
        }
        // The camera that took this image (it differs from camera.toml with mount jitter).
        p.setup.mount = im.mount;
        let t_frame = Instant::now();
        let rgba = annotate::to_runtime(&img)?;
        // The AP as YOLOv5's val and evaluate.py take it: every detection from confidence 0.001,
        // from the same forward pass.
        let (fr, all) = p.frame_and_detections(&rgba, &NmsConfig::AP)?;
        if i == 0 {
            super::note_software_cost(&gpu, "the first image", t_frame.elapsed().as_secs_f64());
        }
        tally.detection.add(&im.labels, &net_detections(&all));
        let idle: Vec<_> = im.labels.trolleys.iter().filter(|t| !t.occupied).collect();
        let boxes: Vec<[f64; 4]> = fr.idle.iter().map(idle_box).collect();
        let matched = match_boxes(&idle.iter().map(|t| t.bbox_visible).collect::<Vec<_>>(), &boxes);
        for (t, m) in idle.iter().zip(matched) {
            let net = m.map(|j| net_trolley(&p, &fr.idle[j]));
            tally.add_trolley(t, net.as_ref());
            rows.push(trolley_row(&im.path, t, net.as_ref()));
        }
        progress.update(i + 1, n);
    }
    let secs = t0.elapsed().as_secs_f64();
    let names = p.names.clone();
    let json = serde_json::json!({
        "data": a.data, "split": a.split, "images": n,
        "weights": {"detector": a.nets.detector, "keypoints": a.nets.keypoints, "orientation": a.nets.orientation_path()},
        "detector_size": p.detector_size(),
        "perception": tally.to_json(&names), "trolleys": rows, "seconds": secs,
    });
    if let Some(o) = &a.out {
        hpps::output::write_bytes(o, (serde_json::to_string_pretty(&json)? + "\n").as_bytes(), a.force)?;
    }
    if a.json {
        println!("{json}");
        return Ok(());
    }
    println!(
        "eval-dataset: {} ({} images{}); networks {} / {}, detector input {}",
        a.data.display(),
        n,
        a.split.as_deref().map(|s| format!(", split {s}")).unwrap_or_default(),
        a.nets.detector.display(),
        a.nets.keypoints.display(),
        p.detector_size()
    );
    println!();
    print!("{}", tally.format(&names, "trolleys"));
    println!();
    if let Some(o) = &a.out {
        println!("wrote {}", o.display());
    }
    println!("{n} images in {secs:.1} s ({:.0} ms per image)", secs * 1e3 / n as f64);
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn boxes_pair_one_to_one_best_overlap_first() {
        let a = [0.0, 0.0, 10.0, 10.0];
        let b = [1.0, 0.0, 11.0, 10.0];
        // Two labels over one detection: the closer label gets it, the other none.
        assert_eq!(match_boxes(&[Some(b), Some(a)], &[a]), vec![None, Some(0)]);
        // Crossed candidates resolve to the better pairs.
        assert_eq!(match_boxes(&[Some(a), Some(b)], &[b, a]), vec![Some(1), Some(0)]);
        // Under the IoU threshold, or no visible box: no match.
        assert_eq!(match_boxes(&[Some([50.0, 50.0, 60.0, 60.0]), None], &[a]), vec![None, None]);
    }
}
