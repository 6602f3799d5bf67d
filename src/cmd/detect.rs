//! `hpps detect IMAGE... --detector W.safetensors`: YOLOv5 on image files. Letterbox on the
//! GPU, forward, NMS on the host, boxes in original pixels; prints every detection and
//! optionally writes JSON and an annotated PNG per image.
use super::{CliResult, DeviceArgs};
use crate::annotate::{self, CliError};
use hpps::output::OutputPlan;
use hpps_models::nms::NmsConfig;
use hpps_models::yolov5::{ImageDetections, Yolov5};
use hpps_models::Network;
use hpps_runtime::Weights;
use std::path::{Path, PathBuf};

/// `hpps detect` options.
#[derive(clap::Args)]
pub struct Args {
    /// Images (any format the `image` crate reads: PNG, JPEG, BMP, GIF).
    #[arg(required = true)]
    pub images: Vec<PathBuf>,
    /// YOLOv5 weights (safetensors with the official names, see tools/export).
    #[arg(long)]
    pub detector: PathBuf,
    /// Write the detections as JSON here.
    #[arg(long)]
    pub json: Option<PathBuf>,
    /// Write an annotated PNG here (with several images: OUT_<index>.png).
    #[arg(long)]
    pub annotate: Option<PathBuf>,
    /// Network input size: N (square) or WxH, multiples of 32.
    #[arg(long, default_value = "640")]
    pub size: String,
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

/// `640` or `640x384` (width x height), each a positive multiple of 32.
pub fn parse_size(s: &str) -> Result<(usize, usize), CliError> {
    let bad = || CliError(format!("--size `{s}`: expected N or WxH, positive multiples of 32 (e.g. 640 or 640x384)"));
    let (w, h) = match s.split_once(['x', 'X']) {
        Some((w, h)) => (w.trim().parse().map_err(|_| bad())?, h.trim().parse().map_err(|_| bad())?),
        None => {
            let n: usize = s.trim().parse().map_err(|_| bad())?;
            (n, n)
        }
    };
    if w == 0 || h == 0 || w % 32 != 0 || h % 32 != 0 {
        return Err(CliError(format!(
            "--size `{s}`: width and height must be positive multiples of 32 (the largest stride)"
        )));
    }
    Ok((w, h))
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
    let (width, height) = parse_size(&a.size)?;
    if a.batch == 0 {
        return Err(CliError("--batch must be at least 1".into()).into());
    }
    let cfg = NmsConfig {
        conf: a.conf,
        iou: a.iou,
        max_det: a.max_det,
        agnostic: a.agnostic,
        ..NmsConfig::default()
    };
    cfg.check()?;
    // Check every output and input before the slow part.
    let mut plan = OutputPlan::new(a.force).input("--detector", &a.detector);
    for p in &a.images {
        plan = plan.input("an input image", p);
    }
    if let Some(j) = &a.json {
        plan = plan.output("--json", j)?;
    }
    if let Some(out) = &a.annotate {
        for i in 0..a.images.len() {
            plan = plan.output("--annotate", &annotate_path(out, i, a.images.len()))?;
        }
    }
    let pictures: Vec<image::RgbaImage> = a.images.iter().map(|p| annotate::load_rgba(p)).collect::<Result<_, _>>()?;
    let inputs: Vec<hpps_runtime::Image> = pictures.iter().map(annotate::to_runtime).collect::<Result<_, _>>()?;

    let gpu = a.device.open()?;
    let weights = Weights::open(&a.detector)?;
    let mut net = Yolov5::new(&gpu, &weights)?;
    eprintln!("{}", net.describe());
    let names = net.names().to_vec();

    let t = std::time::Instant::now();
    let mut results = Vec::with_capacity(inputs.len());
    for (chunk, files) in inputs.chunks(a.batch).zip(a.images.chunks(a.batch)) {
        let refs: Vec<&hpps_runtime::Image> = chunk.iter().collect();
        let names = || files.iter().map(|p| p.display().to_string()).collect::<Vec<_>>().join(", ");
        results.extend(net.detect(&refs, width, height, &cfg).map_err(|e| CliError(format!("{}: {e}", names())))?);
    }
    eprintln!(
        "{} image(s) at {width}x{height} in {:.3} s (first call includes compiling the network)",
        inputs.len(),
        t.elapsed().as_secs_f64()
    );

    let mut json_images = vec![];
    for (i, (r, path)) in results.iter().zip(&a.images).enumerate() {
        let img = &pictures[i];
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
            let p = annotate_path(out, i, a.images.len());
            annotate::save_png(&canvas, &p, a.force)?;
            println!("  wrote {}", p.display());
        }
    }
    if let Some(j) = &a.json {
        let doc = JsonDoc {
            detector: a.detector.display().to_string(),
            input_size: [width, height],
            conf: a.conf,
            iou: a.iou,
            max_det: a.max_det,
            agnostic: a.agnostic,
            classes: &names,
            images: json_images,
        };
        hpps::output::write_bytes(j, (serde_json::to_string_pretty(&doc)? + "\n").as_bytes(), a.force)?;
        println!("wrote {}", j.display());
    }
    Ok(())
}
