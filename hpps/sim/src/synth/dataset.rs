//! Writes a labelled dataset: PNG images, YOLO detection labels, one COCO-style
//! keypoint JSON, split lists and the camera/trolley files that made it.
//!
//! Layout of `DIR`:
//! - `images/NNNNNN.png`: the renders;
//! - `labels/NNNNNN.txt`: YOLO, one line `class cx cy w h` per labelled trolley,
//!   class 0 = idle, 1 = occupied, normalised to [0, 1] by the image size, box
//!   around the trolley's *visible* pixels (an empty file when none);
//! - `annotations.json`: COCO keypoints (categories 1 idle, 2 occupied, 6 keypoints
//!   `[x, y, v]`, v 0 outside / 1 occluded / 2 visible, x = y = 0 when v = 0) plus per
//!   trolley `bbox_full`, `visible_fraction`, `visibility_level`, `yaw`,
//!   `yaw_relative`, `pose_base`, `pose_world`, `centre_cam`; per image `environment`,
//!   `paper_categories` (the paper's detection-table rows), counts and `mount`;
//! - `train.txt`, `val.txt`, `test.txt`: image lists (80/10/10 by index), `data.yaml`;
//! - `camera.toml`, `trolley.toml`, `synth.json` (seed, count, conventions, summary);
//!   each COCO image also records its `mount` (it differs from `camera.toml` only
//!   with `mount_jitter`).
//!
//! Coordinates in the YOLO and COCO files use the usual pixel-*edge* convention of
//! those formats (the image spans [0, W] × [0, H]): they are the project's
//! pixel-centre coordinates plus 0.5.
use super::labels::{ImageLabels, KP_OUTSIDE};
use super::render::render;
use super::rng::Rng;
use super::scene::{Scene, SynthConfig};
use hpps::error::{Error, Result};
use hpps::pose::Pose2;
use serde_json::{json, Value};
use std::path::{Path, PathBuf};

/// Seed of the scene of image `index` in a dataset made with `seed`.
pub fn image_seed(seed: u64, index: usize) -> u64 {
    Rng::derive(seed, index as u64 + 1).next_u64()
}

/// Split of image `index`: 80 % train, 10 % val, 10 % test, interleaved.
pub fn split_of(index: usize) -> &'static str {
    match index % 10 {
        8 => "val",
        9 => "test",
        _ => "train",
    }
}

/// Counts per category, in the paper's terms, over the labelled trolleys.
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize)]
pub struct DatasetSummary {
    /// Images written.
    pub images: usize,
    /// Labelled trolleys over all images.
    pub trolleys: usize,
    /// Of those, idle ones.
    pub idle: usize,
    /// Of those, occupied ones.
    pub occupied: usize,
    /// Images with 0, 1, 2 and 3 labelled trolleys.
    pub images_by_count: [usize; 4],
    /// Labelled trolleys with visibility < 40 %, 40–80 %, > 80 %.
    pub by_visibility: [usize; 3],
    /// Keypoints of labelled trolleys outside / occluded / visible.
    pub keypoints_by_visibility: [usize; 3],
    /// Images per row of the paper's detection table (see `ImageLabels::paper_categories`).
    pub paper_categories: std::collections::BTreeMap<String, usize>,
    /// Images of outdoor scenes (the rest are indoor halls).
    pub outdoor_images: usize,
    /// Mean render time per image (rasterising and labelling, not PNG encoding), s.
    pub mean_render_s: f64,
}

/// Fails unless `out` is absent, an empty directory, or `force` is set.
pub fn check_output_dir(out: &Path, force: bool) -> Result<()> {
    if !out.exists() {
        return Ok(());
    }
    if !out.is_dir() {
        return Err(Error::invalid("--out", format!("{} exists and is not a directory", out.display())));
    }
    let mut entries = std::fs::read_dir(out).map_err(|source| Error::Io { path: out.to_path_buf(), source })?;
    if entries.next().is_some() && !force {
        return Err(Error::invalid(
            "--out",
            format!("{} is not empty; refusing to write into it (use --force to overwrite its files)", out.display()),
        ));
    }
    Ok(())
}

pub(crate) fn mkdir(p: &Path) -> Result<()> {
    std::fs::create_dir_all(p).map_err(|source| Error::Io { path: p.to_path_buf(), source })
}

// The folder was checked by `check_output_dir`; files are replaced atomically.
pub(crate) fn write(p: &Path, text: &str) -> Result<()> {
    hpps::output::write_bytes(p, text.as_bytes(), true)
}

pub(crate) fn save_png(img: &image::RgbImage, p: &Path) -> Result<()> {
    hpps::output::write_png(img, p, true)
}

/// YOLO label text for one image (see the module docs).
pub fn yolo_lines(labels: &ImageLabels) -> String {
    let (w, h) = (labels.width as f64, labels.height as f64);
    let mut s = String::new();
    for t in labels.trolleys.iter().filter(|t| t.labelled) {
        if let Some(b) = t.bbox_visible {
            let (x0, y0, x1, y1) = (b[0] + 0.5, b[1] + 0.5, b[2] + 0.5, b[3] + 0.5);
            let class = if t.occupied { 1 } else { 0 };
            s.push_str(&format!(
                "{class} {:.6} {:.6} {:.6} {:.6}\n",
                (x0 + x1) * 0.5 / w,
                (y0 + y1) * 0.5 / h,
                (x1 - x0) / w,
                (y1 - y0) / h
            ));
        }
    }
    s
}

fn coco_box(b: Option<[f64; 4]>) -> Value {
    match b {
        Some(b) => json!([b[0] + 0.5, b[1] + 0.5, b[2] - b[0], b[3] - b[1]]),
        None => Value::Null,
    }
}

/// COCO annotations for the labelled trolleys of one image, ids from `next_id`.
pub fn coco_annotations(labels: &ImageLabels, image_id: usize, next_id: &mut usize) -> Vec<Value> {
    let mut out = Vec::new();
    for t in labels.trolleys.iter().filter(|t| t.labelled) {
        let mut kps = Vec::new();
        let mut projected = Vec::new();
        for k in &t.keypoints {
            if k.visibility == KP_OUTSIDE {
                kps.extend([json!(0), json!(0), json!(0)]);
            } else {
                kps.extend([json!(k.u + 0.5), json!(k.v + 0.5), json!(k.visibility)]);
            }
            projected.push(json!([k.u + 0.5, k.v + 0.5, k.depth, k.visibility]));
        }
        let num = t.keypoints.iter().filter(|k| k.visibility != KP_OUTSIDE).count();
        out.push(json!({
            "id": *next_id,
            "image_id": image_id,
            "category_id": if t.occupied { 2 } else { 1 },
            "bbox": coco_box(t.bbox_visible),
            "area": t.visible_pixels,
            "iscrowd": 0,
            "keypoints": kps,
            "num_keypoints": num,
            "keypoints_projected": projected,
            "bbox_full": coco_box(t.bbox_full),
            "full_pixels": t.full_pixels,
            "visible_fraction": t.visible_fraction,
            "visibility_level": t.visibility_level,
            "occupied": t.occupied,
            "yaw": t.pose_base.theta,
            "yaw_deg": t.pose_base.theta.to_degrees().rem_euclid(360.0),
            "yaw_relative": t.yaw_relative,
            "pose_base": t.pose_base,
            "pose_world": t.pose_world,
            "centre_cam": t.centre_cam,
            "trolley_index": t.index,
        }));
        *next_id += 1;
    }
    out
}

/// The COCO category list with the model's keypoint names.
pub fn coco_categories(cfg: &SynthConfig) -> Value {
    let names: Vec<&str> = cfg.model.keypoints.iter().map(|k| k.name.as_str()).collect();
    // Wheels 0-1-3-2 form the footprint; the uprights join rear wheels to the handle.
    let skeleton =
        if names.len() == 6 { json!([[1, 2], [2, 4], [4, 3], [3, 1], [3, 5], [4, 6], [5, 6]]) } else { json!([]) };
    json!([
        {"id": 1, "name": "idle", "supercategory": "trolley", "keypoints": names, "skeleton": skeleton},
        {"id": 2, "name": "occupied", "supercategory": "trolley", "keypoints": names, "skeleton": skeleton},
    ])
}

/// Adds one image's labels to the running summary.
pub fn tally(sum: &mut DatasetSummary, labels: &ImageLabels) {
    sum.images += 1;
    sum.images_by_count[labels.trolley_count.min(3)] += 1;
    for t in labels.trolleys.iter().filter(|t| t.labelled) {
        sum.trolleys += 1;
        if t.occupied {
            sum.occupied += 1;
        } else {
            sum.idle += 1;
        }
        sum.by_visibility[match t.visibility_level {
            super::VisibilityLevel::Low => 0,
            super::VisibilityLevel::Medium => 1,
            super::VisibilityLevel::High => 2,
        }] += 1;
        for k in &t.keypoints {
            sum.keypoints_by_visibility[k.visibility.min(2) as usize] += 1;
        }
    }
}

/// Writes the camera and trolley model used, refusing nothing (the directory was checked).
pub(crate) fn write_setup(cfg: &SynthConfig, out: &Path) -> Result<()> {
    cfg.setup.save(&out.join("camera.toml"), true)?;
    cfg.model.save(&out.join("trolley.toml"), true)
}

/// Renders `count` random scenes from `seed` into `out` (see the module docs).
/// `progress(done, total)` is called after every image.
pub fn write_dataset(
    cfg: &SynthConfig,
    out: &Path,
    count: usize,
    seed: u64,
    force: bool,
    progress: &mut dyn FnMut(usize, usize),
) -> Result<DatasetSummary> {
    cfg.validate()?;
    check_output_dir(out, force)?;
    let (img_dir, lab_dir) = (out.join("images"), out.join("labels"));
    mkdir(&img_dir)?;
    mkdir(&lab_dir)?;
    write_setup(cfg, out)?;
    let mut images = Vec::with_capacity(count);
    let mut annotations = Vec::new();
    let mut splits: [Vec<String>; 3] = Default::default();
    let mut sum = DatasetSummary::default();
    let mut render_s = 0.0;
    let mut next_id = 1usize;
    for i in 0..count {
        let cfg_i = cfg.for_image(seed, i);
        let scene = Scene::random(&cfg_i, image_seed(seed, i));
        let t0 = std::time::Instant::now();
        let r = render(&cfg_i, &scene, &Pose2::IDENTITY);
        render_s += t0.elapsed().as_secs_f64();
        let name = format!("{i:06}");
        let file: PathBuf = img_dir.join(format!("{name}.png"));
        save_png(&r.image, &file)?;
        write(&lab_dir.join(format!("{name}.txt")), &yolo_lines(&r.labels))?;
        let split = split_of(i);
        splits[match split {
            "train" => 0,
            "val" => 1,
            _ => 2,
        }]
        .push(format!("./images/{name}.png"));
        images.push(json!({
            "id": i,
            "file_name": format!("images/{name}.png"),
            "width": r.labels.width,
            "height": r.labels.height,
            "split": split,
            "scene_seed": image_seed(seed, i),
            "environment": if scene.room.outdoor { "outdoor" } else { "indoor" },
            "mount": cfg_i.setup.mount,
            "trolley_count": r.labels.trolley_count,
            "idle_count": r.labels.idle_count,
            "occupied_count": r.labels.occupied_count,
            "paper_categories": r.labels.paper_categories(),
            "unlabelled_trolleys": r.labels.trolleys.iter().filter(|t| !t.labelled).count(),
        }));
        annotations.extend(coco_annotations(&r.labels, i, &mut next_id));
        tally(&mut sum, &r.labels);
        sum.outdoor_images += usize::from(scene.room.outdoor);
        for c in r.labels.paper_categories() {
            *sum.paper_categories.entry(c.to_string()).or_insert(0) += 1;
        }
        progress(i + 1, count);
    }
    sum.mean_render_s = if count > 0 { render_s / count as f64 } else { 0.0 };
    for (k, name) in ["train", "val", "test"].iter().enumerate() {
        let mut text = splits[k].join("\n");
        if !text.is_empty() {
            text.push('\n');
        }
        write(&out.join(format!("{name}.txt")), &text)?;
    }
    write(
        &out.join("data.yaml"),
        "# YOLO dataset: paths are relative to this file's directory.\npath: .\ntrain: train.txt\nval: val.txt\ntest: test.txt\nnames:\n  0: idle\n  1: occupied\n",
    )?;
    let coco = json!({
        "info": {
            "description": "HPPS synthetic airport scenes (hpps synth)",
            "seed": seed,
            "coordinates": "pixel-edge: image spans [0, W] x [0, H]; add -0.5 for the project's pixel-centre coordinates",
        },
        "licenses": [],
        "categories": coco_categories(cfg),
        "images": images,
        "annotations": annotations,
    });
    write(&out.join("annotations.json"), &serde_json::to_string(&coco).unwrap_or_default())?;
    let meta = json!({
        "generator": "hpps synth",
        "format_version": 1,
        "seed": seed,
        "count": count,
        "mount_jitter": cfg.mount_jitter,
        "close": cfg.close,
        "classes": {"0": "idle", "1": "occupied"},
        "summary": sum,
    });
    write(&out.join("synth.json"), &serde_json::to_string_pretty(&meta).unwrap_or_default())?;
    Ok(sum)
}
