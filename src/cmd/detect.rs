//! `hpps detect IMAGE|FOLDER|PATTERN...`: YOLOv5 on image files. Letterbox on the GPU,
//! forward, NMS on the host, boxes in original pixels; prints every detection and optionally
//! writes JSON, an annotated PNG and a YOLO label file per image.
//!
//! Inputs: image files, folders (their png, jpg, jpeg, bmp and gif files) and patterns with `*`
//! and `?` in the file name (`frames/*.png`), each expanded in sorted order. The detector is
//! `--detector`, else the bundled `models/weights/detector.safetensors`; the input size is
//! `--size`, else the `imgsz` the weights record, else 640.
use super::{CliResult, DeviceArgs, Progress};
use crate::annotate::{self, CliError};
use hpps::output::OutputPlan;
use hpps_models::nms::NmsConfig;
use hpps_models::yolov5::{ImageDetections, Yolov5};
use hpps_models::Network;
use hpps_runtime::Weights;
use std::path::{Path, PathBuf};

/// The detector `hpps detect`, `demo` and `track` load when none is named.
pub const BUNDLED_DETECTOR: &str = "models/weights/detector.safetensors";

/// `hpps detect` options.
#[derive(clap::Args)]
pub struct Args {
    /// Images, folders of images, or patterns with `*`/`?` in the file name (quote them), each
    /// expanded in sorted order. Formats: PNG, JPEG, BMP, GIF.
    #[arg(required = true, value_name = "IMAGE|FOLDER|PATTERN")]
    pub images: Vec<PathBuf>,
    /// YOLOv5 weights (safetensors with the official names, see tools/export)
    /// [default: models/weights/detector.safetensors, the bundled detector].
    #[arg(long, visible_alias = "weights")]
    pub detector: Option<PathBuf>,
    /// Write the detections as JSON here (one object per image under `images`).
    #[arg(long)]
    pub json: Option<PathBuf>,
    /// Write an annotated PNG here (with several images: OUT_<index>.png).
    #[arg(long)]
    pub annotate: Option<PathBuf>,
    /// Write YOLO labels into this folder (created if missing): `<stem>.txt` per image, one line
    /// `class cx cy w h` per detection, normalised to [0, 1].
    #[arg(long, value_name = "DIR")]
    pub labels: Option<PathBuf>,
    /// With --labels: append each detection's confidence to its line.
    #[arg(long, requires = "labels")]
    pub save_conf: bool,
    /// Keep only these classes: names or indices, comma-separated (e.g. idle_trolley,1).
    #[arg(long, value_delimiter = ',', value_name = "CLASS,...")]
    pub classes: Vec<String>,
    /// Network input size WxH (width x height) or N for a square, multiples of 32
    /// [default: the `imgsz` the weights record, else 640].
    #[arg(long)]
    pub size: Option<String>,
    /// Confidence threshold (objectness and obj x class score).
    #[arg(long, default_value_t = 0.25)]
    pub conf: f32,
    /// IoU threshold of NMS.
    #[arg(long, default_value_t = 0.45)]
    pub iou: f32,
    /// Most boxes kept per image.
    #[arg(long, default_value_t = 300)]
    pub max_det: usize,
    /// NMS across classes.
    #[arg(long)]
    pub agnostic: bool,
    /// Images per forward pass.
    #[arg(long, default_value_t = 8)]
    pub batch: usize,
    /// Overwrite existing output files.
    #[arg(long)]
    pub force: bool,
    /// The adapter, precision and autotune options.
    #[command(flatten)]
    pub device: DeviceArgs,
}

impl Default for Args {
    fn default() -> Self {
        Args {
            images: vec![],
            detector: None,
            json: None,
            annotate: None,
            labels: None,
            save_conf: false,
            classes: vec![],
            size: None,
            conf: 0.25,
            iou: 0.45,
            max_det: 300,
            agnostic: false,
            batch: 8,
            force: false,
            device: DeviceArgs::default(),
        }
    }
}

/// `640` or `640x384` (width x height, as [`super::parse_wxh`] reads it), each a positive
/// multiple of 32.
pub fn parse_size(s: &str) -> Result<(usize, usize), CliError> {
    let (w, h) = super::parse_wxh("--size", s).map_err(CliError)?;
    if w % 32 != 0 || h % 32 != 0 {
        return Err(CliError(format!(
            "--size `{s}`: width and height must be positive multiples of 32 (the largest stride)"
        )));
    }
    Ok((w, h))
}

/// The input size: `--size`, else the weights' `imgsz` metadata, else 640.
fn input_size(size: Option<&str>, weights: &Weights) -> Result<(usize, usize), CliError> {
    if let Some(s) = size {
        return parse_size(s);
    }
    match weights.metadata().get("imgsz") {
        Some(m) => parse_size(m.trim()).map_err(|e| {
            CliError(format!("{}: metadata `imgsz` is not a usable size ({e}); pass --size", weights.path().display()))
        }),
        None => Ok((640, 640)),
    }
}

/// True when `name` matches `pattern`, where `*` is any run of characters and `?` any one.
pub fn wildcard_match(pattern: &str, name: &str) -> bool {
    let (p, n): (Vec<char>, Vec<char>) = (pattern.chars().collect(), name.chars().collect());
    let (mut i, mut j) = (0, 0);
    // The last `*` seen and the name position it was tried at, to backtrack to.
    let mut star: Option<(usize, usize)> = None;
    while j < n.len() {
        if i < p.len() && (p[i] == '?' || p[i] == n[j]) {
            i += 1;
            j += 1;
        } else if i < p.len() && p[i] == '*' {
            star = Some((i, j));
            i += 1;
        } else if let Some((si, sj)) = star {
            i = si + 1;
            j = sj + 1;
            star = Some((si, sj + 1));
        } else {
            return false;
        }
    }
    p[i..].iter().all(|&c| c == '*')
}

fn is_image(p: &Path) -> bool {
    matches!(
        p.extension().and_then(|e| e.to_str()).map(|e| e.to_ascii_lowercase()).as_deref(),
        Some("png" | "jpg" | "jpeg" | "bmp" | "gif")
    )
}

/// The image files the arguments name: a file as it is, a folder's images, a pattern's
/// matches (wildcards in the file name only), each folder or pattern in sorted order.
pub fn expand_images(args: &[PathBuf]) -> Result<Vec<PathBuf>, CliError> {
    let list = |dir: &Path| -> Result<Vec<PathBuf>, CliError> {
        let rd = std::fs::read_dir(dir).map_err(|e| CliError(format!("{}: cannot read folder: {e}", dir.display())))?;
        Ok(rd.filter_map(|e| e.ok().map(|e| e.path())).filter(|p| p.is_file()).collect())
    };
    let mut out = vec![];
    for a in args {
        let name = a.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
        if a.is_dir() {
            let mut v: Vec<PathBuf> = list(a)?.into_iter().filter(|p| is_image(p)).collect();
            if v.is_empty() {
                return Err(CliError(format!("{}: no png, jpg, bmp or gif images in this folder", a.display())));
            }
            v.sort();
            out.extend(v);
        } else if a.to_string_lossy().contains(['*', '?']) && !a.exists() {
            let dir = match a.parent() {
                Some(p) if !p.as_os_str().is_empty() => p,
                _ => Path::new("."),
            };
            if dir.to_string_lossy().contains(['*', '?']) {
                return Err(CliError(format!(
                    "`{}`: wildcards (* and ?) work in the file name only, not in folder names",
                    a.display()
                )));
            }
            // `*.png` names files of the working folder as `a.png`, not `./a.png`.
            let bare = a.parent().is_none_or(|d| d.as_os_str().is_empty());
            let mut v: Vec<PathBuf> = list(dir)?
                .into_iter()
                .filter_map(|p| {
                    let n = p.file_name()?.to_owned();
                    wildcard_match(&name, &n.to_string_lossy()).then(|| if bare { PathBuf::from(n) } else { p })
                })
                .collect();
            if v.is_empty() {
                return Err(CliError(format!("`{}` matches no file", a.display())));
            }
            v.sort();
            out.extend(v);
        } else {
            out.push(a.clone());
        }
    }
    Ok(out)
}

/// `--classes` as class indices, each a name of the detector's or an index below their count.
fn resolve_classes(wanted: &[String], names: &[String]) -> Result<Option<Vec<usize>>, CliError> {
    if wanted.is_empty() {
        return Ok(None);
    }
    let known = || names.iter().enumerate().map(|(i, n)| format!("{i} {n}")).collect::<Vec<_>>().join(", ");
    let mut v = vec![];
    for w in wanted.iter().map(|w| w.trim()) {
        let k = match w.parse::<usize>() {
            Ok(i) if i < names.len() => i,
            Ok(i) => {
                return Err(CliError(format!(
                    "--classes: class index {i} is out of range; this detector has {}",
                    known()
                )))
            }
            Err(_) => names
                .iter()
                .position(|n| n == w)
                .ok_or_else(|| CliError(format!("--classes: unknown class `{w}`; this detector has {}", known())))?,
        };
        if !v.contains(&k) {
            v.push(k);
        }
    }
    Ok(Some(v))
}

/// The YOLO label file of one image: `class cx cy w h [conf]` per box, normalised to the image.
fn yolo_labels(r: &ImageDetections, width: u32, height: u32, save_conf: bool) -> String {
    let (w, h) = (width as f32, height as f32);
    let mut s = String::new();
    for d in &r.detections {
        let (x0, x1) = (d.x0.clamp(0.0, w), d.x1.clamp(0.0, w));
        let (y0, y1) = (d.y0.clamp(0.0, h), d.y1.clamp(0.0, h));
        let v = [0.5 * (x0 + x1) / w, 0.5 * (y0 + y1) / h, (x1 - x0) / w, (y1 - y0) / h].map(|v| v.clamp(0.0, 1.0));
        s.push_str(&format!("{} {:.6} {:.6} {:.6} {:.6}", d.class, v[0], v[1], v[2], v[3]));
        if save_conf {
            s.push_str(&format!(" {:.6}", d.conf));
        }
        s.push('\n');
    }
    s
}

/// `--labels DIR`: `<stem>.txt` per image; two images of one stem would write one file.
fn label_paths(dir: &Path, images: &[PathBuf]) -> Result<Vec<PathBuf>, CliError> {
    let mut seen: std::collections::HashMap<String, &PathBuf> = Default::default();
    let mut v = vec![];
    for p in images {
        let stem = p.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default();
        if stem.is_empty() {
            return Err(CliError(format!("{}: no file name to name its label file after", p.display())));
        }
        if let Some(first) = seen.insert(stem.clone(), p) {
            return Err(CliError(format!(
                "--labels: {} and {} would both write {stem}.txt; detect them in separate runs",
                first.display(),
                p.display()
            )));
        }
        v.push(dir.join(format!("{stem}.txt")));
    }
    Ok(v)
}

// The JSON document; f32 fields serialise in their shortest form (0.25, not 0.25000000372).
#[derive(serde::Serialize)]
struct JsonDetection<'a> {
    class: usize,
    name: &'a str,
    confidence: f32,
    /// x0, y0, x1, y1 in original image pixels.
    r#box: [f32; 4],
}

#[derive(serde::Serialize)]
struct JsonImage<'a> {
    image: String,
    width: u32,
    height: u32,
    detections: Vec<JsonDetection<'a>>,
}

#[derive(serde::Serialize)]
struct JsonDoc<'a> {
    detector: String,
    input_size: [usize; 2],
    conf: f32,
    iou: f32,
    max_det: usize,
    agnostic: bool,
    classes: &'a [String],
    /// `--classes`, as indices; absent when every class is kept.
    #[serde(skip_serializing_if = "Option::is_none")]
    kept_classes: Option<Vec<usize>>,
    images: Vec<JsonImage<'a>>,
}

fn annotate_path(out: &Path, index: usize, count: usize) -> PathBuf {
    if count == 1 {
        return out.to_path_buf();
    }
    let stem = out.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_else(|| "detect".into());
    out.with_file_name(format!("{stem}_{index}.png"))
}

fn draw(img: &mut image::RgbaImage, r: &ImageDetections, names: &[String]) {
    let side = img.width().min(img.height()) as f32;
    let thick = (side / 320.0).round().max(1.0) as i64 + 1;
    let scale = (side / 480.0).round().max(1.0) as i64;
    for d in &r.detections {
        let c = annotate::palette(d.class);
        annotate::rect(img, d.x0, d.y0, d.x1, d.y1, thick, c);
        let label = format!("{} {:.2}", names.get(d.class).map(String::as_str).unwrap_or("?"), d.conf);
        let ty = if d.y0 >= 9.0 * scale as f32 { d.y0 - 9.0 * scale as f32 } else { d.y0 + thick as f32 + 1.0 };
        annotate::text(img, d.x0 + thick as f32, ty, &label, scale, c);
    }
}

/// Runs `hpps detect`.
pub fn run(a: Args) -> CliResult {
    if a.batch == 0 {
        return Err(CliError("--batch must be at least 1".into()).into());
    }
    if let Some(s) = &a.size {
        parse_size(s)?;
    }
    let cfg = NmsConfig {
        conf: a.conf,
        iou: a.iou,
        max_det: a.max_det,
        agnostic: a.agnostic,
        ..NmsConfig::default()
    };
    cfg.check()?;
    let images = expand_images(&a.images)?;
    let detector = a.detector.clone().unwrap_or_else(|| PathBuf::from(BUNDLED_DETECTOR));
    // Check every output and input before the slow part.
    let mut plan = OutputPlan::new(a.force).input("--detector", &detector);
    for p in &images {
        plan = plan.input("an input image", p);
    }
    if let Some(j) = &a.json {
        plan = plan.output("--json", j)?;
    }
    if let Some(out) = &a.annotate {
        for i in 0..images.len() {
            plan = plan.output("--annotate", &annotate_path(out, i, images.len()))?;
        }
    }
    let labels = match &a.labels {
        Some(dir) => {
            if dir.exists() && !dir.is_dir() {
                return Err(CliError(format!("--labels {}: exists and is not a folder", dir.display())).into());
            }
            let paths = label_paths(dir, &images)?;
            if dir.is_dir() {
                for p in &paths {
                    plan = plan.output("--labels", p)?;
                }
            }
            Some((dir, paths))
        }
        None => None,
    };
    // Every picture's header, so a bad file is reported before the GPU opens.
    for p in &images {
        annotate::dimensions(p)?;
    }

    if a.detector.is_none() && !detector.exists() {
        return Err(CliError(format!(
            "no --detector given and the bundled detector {BUNDLED_DETECTOR} is not here \
             (run from the repository root, or pass --detector)"
        ))
        .into());
    }
    let weights = Weights::open(&detector)?;
    let (width, height) = input_size(a.size.as_deref(), &weights)?;
    let keep = match a.classes.is_empty() {
        true => None,
        false => resolve_classes(&a.classes, &hpps_models::yolov5::load::load(&weights)?.names)?,
    };
    let gpu = a.device.open()?;
    let mut net = Yolov5::new(&gpu, &weights)?;
    eprintln!("{}", net.describe());
    let names = net.names().to_vec();
    if let Some((dir, _)) = &labels {
        std::fs::create_dir_all(dir).map_err(|e| CliError(format!("--labels {}: {e}", dir.display())))?;
    }

    let t = std::time::Instant::now();
    let mut progress = Progress::new("detect", images.len() > 1);
    let mut json_images = vec![];
    let mut done = 0;
    for files in images.chunks(a.batch) {
        let pictures: Vec<image::RgbaImage> = files.iter().map(|p| annotate::load_rgba(p)).collect::<Result<_, _>>()?;
        let inputs: Vec<hpps_runtime::Image> = pictures.iter().map(annotate::to_runtime).collect::<Result<_, _>>()?;
        let refs: Vec<&hpps_runtime::Image> = inputs.iter().collect();
        let list = || files.iter().map(|p| p.display().to_string()).collect::<Vec<_>>().join(", ");
        let mut results = net.detect(&refs, width, height, &cfg).map_err(|e| CliError(format!("{}: {e}", list())))?;
        if let Some(keep) = &keep {
            for r in &mut results {
                r.detections.retain(|d| keep.contains(&d.class));
            }
        }
        for (k, ((r, path), img)) in results.iter().zip(files).zip(&pictures).enumerate() {
            let i = done + k;
            println!("{} ({}x{}): {} detection(s)", path.display(), img.width(), img.height(), r.detections.len());
            let mut dets = vec![];
            for d in &r.detections {
                let name = names.get(d.class).map(String::as_str).unwrap_or("?");
                println!("  {name:<20} {:.3}  [{:.1}, {:.1}, {:.1}, {:.1}]", d.conf, d.x0, d.y0, d.x1, d.y1);
                dets.push(JsonDetection {
                    class: d.class,
                    name,
                    confidence: d.conf,
                    r#box: [d.x0, d.y0, d.x1, d.y1],
                });
            }
            json_images.push(JsonImage {
                image: path.display().to_string(),
                width: img.width(),
                height: img.height(),
                detections: dets,
            });
            if let Some(out) = &a.annotate {
                let mut canvas = img.clone();
                draw(&mut canvas, r, &names);
                let p = annotate_path(out, i, images.len());
                annotate::save_png(&canvas, &p, a.force)?;
                println!("  wrote {}", p.display());
            }
            if let Some((_, paths)) = &labels {
                let text = yolo_labels(r, img.width(), img.height(), a.save_conf);
                hpps::output::write_bytes(&paths[i], text.as_bytes(), a.force)?;
            }
        }
        done += files.len();
        progress.update(done, images.len());
    }
    eprintln!(
        "{} image(s) at {width}x{height} in {:.3} s (first call includes compiling the network)",
        images.len(),
        t.elapsed().as_secs_f64()
    );
    if let Some((dir, paths)) = &labels {
        println!("wrote {} label file(s) to {}", paths.len(), dir.display());
    }
    if let Some(j) = &a.json {
        let doc = JsonDoc {
            detector: detector.display().to_string(),
            input_size: [width, height],
            conf: a.conf,
            iou: a.iou,
            max_det: a.max_det,
            agnostic: a.agnostic,
            classes: &names,
            kept_classes: keep,
            images: json_images,
        };
        hpps::output::write_bytes(j, (serde_json::to_string_pretty(&doc)? + "\n").as_bytes(), a.force)?;
        println!("wrote {}", j.display());
    }
    Ok(())
}
