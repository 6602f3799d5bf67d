//! `hpps keypoints IMAGE --box x0,y0,x1,y1 --keypoints W [--orientation W2]`: keypoints
//! (with confidences) and the orientation of each box, all boxes as one GPU batch, printed
//! and optionally drawn on the picture. W is an HRNet or MEBOW file; with a MEBOW W and no
//! W2, one network gives both; W2 is a separate orientation network (MEBOW file).
use super::{CliResult, DeviceArgs};
use crate::annotate;
use hpps::orientation::{decode, Refine};
use hpps::output::OutputPlan;
use hpps_models::keypoints::{crop_for_box, Pose, PoseEstimator};
use hpps_runtime::Weights;
use image::Rgba;
use std::path::PathBuf;

/// `hpps keypoints` options.
#[derive(clap::Args)]
pub struct Args {
    /// The picture (PNG, JPEG, BMP, GIF).
    pub image: PathBuf,
    /// A detection box in image pixels, x0,y0,x1,y1 (repeat for several boxes).
    #[arg(long = "box", value_name = "X0,Y0,X1,Y1", required = true)]
    pub boxes: Vec<String>,
    /// Keypoint network weights (HRNet, or MEBOW for keypoints and orientation together).
    #[arg(long)]
    pub keypoints: PathBuf,
    /// A separate orientation network (MEBOW weights).
    #[arg(long)]
    pub orientation: Option<PathBuf>,
    /// Network input size WxH (width x height), or N for a square crop.
    #[arg(long, default_value = "192x256")]
    pub input_size: String,
    /// Draw the boxes, keypoints and orientation arrows into this PNG.
    #[arg(long, value_name = "OUT.png")]
    pub annotate: Option<PathBuf>,
    /// Overwrite the --annotate file if it exists.
    #[arg(long)]
    pub force: bool,
    /// Print JSON instead of text.
    #[arg(long)]
    pub json: bool,
    /// The adapter, precision and autotune options.
    #[command(flatten)]
    pub device: DeviceArgs,
}

fn parse_box(s: &str, i: usize) -> Result<[f32; 4], String> {
    let v: Vec<&str> = s.split(',').map(str::trim).collect();
    if v.len() != 4 {
        return Err(format!("--box #{}: `{s}` must be four numbers x0,y0,x1,y1", i + 1));
    }
    let mut b = [0f32; 4];
    for (k, t) in v.iter().enumerate() {
        b[k] = t.parse().map_err(|_| format!("--box #{}: `{t}` is not a number", i + 1))?;
    }
    Ok(b)
}

fn parse_size(s: &str) -> Result<(u32, u32), String> {
    let (w, h) = super::parse_wxh("--input-size", s)?;
    let fit = |v: usize| u32::try_from(v).map_err(|_| format!("--input-size `{s}`: {v} is too large"));
    Ok((fit(w)?, fit(h)?))
}

fn check_box(b: [f32; 4], i: usize, w: u32, h: u32, aspect: f32) -> Result<(), String> {
    crop_for_box(b, w, h, aspect).map_err(|e| format!("--box #{}: {e}", i + 1))?;
    if b[0] < 0.0 || b[1] < 0.0 || b[2] > w as f32 || b[3] > h as f32 {
        return Err(format!(
            "--box #{}: ({}, {}, {}, {}) lies partly outside the {w}x{h} image",
            i + 1,
            b[0],
            b[1],
            b[2],
            b[3]
        ));
    }
    Ok(())
}

/// Runs `hpps keypoints`.
pub fn run(a: Args) -> CliResult {
    if let Some(out) = &a.annotate {
        let mut plan = OutputPlan::new(a.force).input("the image", &a.image).input("--keypoints", &a.keypoints);
        if let Some(o) = &a.orientation {
            plan = plan.input("--orientation", o);
        }
        plan.output("--annotate", out)?;
    }
    let img = annotate::load_rgba(&a.image)?;
    let (iw, ih) = (img.width(), img.height());
    let (cw, ch) = parse_size(&a.input_size)?;
    let boxes = a.boxes.iter().enumerate().map(|(i, s)| parse_box(s, i)).collect::<Result<Vec<_>, _>>()?;
    for (i, b) in boxes.iter().enumerate() {
        check_box(*b, i, iw, ih, cw as f32 / ch.max(1) as f32)?;
    }
    let kw = Weights::open(&a.keypoints)?;
    let ow = a.orientation.as_ref().map(Weights::open).transpose()?;
    let gpu = a.device.open()?;
    let mut est = PoseEstimator::new(&gpu, &kw, ow.as_ref())?.with_crop_size(cw, ch)?;
    eprintln!("{}", est.describe());
    let t0 = std::time::Instant::now();
    est.prepare(boxes.len())?;
    eprintln!("compiled for {} crop(s) in {:.1} ms", boxes.len(), t0.elapsed().as_secs_f64() * 1e3);
    let t0 = std::time::Instant::now();
    let poses = est.estimate(&annotate::to_runtime(&img)?, &boxes)?;
    eprintln!(
        "{} box(es) in {:.1} ms (crops, network, decode on the GPU)",
        poses.len(),
        t0.elapsed().as_secs_f64() * 1e3
    );
    let yaws = poses.iter().map(|p| orientation_of(p)).collect::<Result<Vec<_>, _>>()?;
    if a.json {
        print_json(&boxes, &poses, &yaws)?;
    } else {
        print_text(&boxes, &poses, &yaws);
    }
    if let Some(out) = &a.annotate {
        let mut canvas = img.clone();
        draw(&mut canvas, &boxes, &poses, &yaws);
        annotate::save_png(&canvas, out, a.force)?;
        eprintln!("wrote {}", out.display());
    }
    Ok(())
}

/// Orientation of one box: (argmax bin, its probability, bin degrees, refined yaw degrees).
#[derive(Clone, Copy)]
struct Yaw {
    bin: usize,
    prob: f64,
    bins: usize,
    refined_deg: f64,
}

fn orientation_of(p: &Pose) -> Result<Option<Yaw>, Box<dyn std::error::Error>> {
    let Some(o) = &p.orientation else { return Ok(None) };
    let probs: Vec<f64> = o.iter().map(|&v| v as f64).collect();
    let peak = decode(&probs, Refine::Argmax)?;
    let refined = decode(&probs, Refine::LogParabola)?;
    Ok(Some(Yaw {
        bin: peak.peak_bin,
        prob: peak.peak_prob,
        bins: probs.len(),
        refined_deg: refined.yaw.to_degrees().rem_euclid(360.0),
    }))
}

fn print_text(boxes: &[[f32; 4]], poses: &[Pose], yaws: &[Option<Yaw>]) {
    for (i, ((b, p), y)) in boxes.iter().zip(poses).zip(yaws).enumerate() {
        println!(
            "box {i} ({}, {}, {}, {}): centre ({:.2}, {:.2}), scale ({:.4}, {:.4})",
            b[0], b[1], b[2], b[3], p.crop.center[0], p.crop.center[1], p.crop.scale[0], p.crop.scale[1]
        );
        for (j, k) in p.keypoints.iter().enumerate() {
            println!("  joint {j:2}: x {:8.2}  y {:8.2}  conf {:.4}", k.x, k.y, k.conf);
        }
        if let Some(y) = y {
            let w = 360.0 / y.bins as f64;
            println!(
                "  orientation: bin {} of {} ({:.1} deg), p = {:.4}; log-parabola refined {:.2} deg",
                y.bin,
                y.bins,
                y.bin as f64 * w,
                y.prob,
                y.refined_deg
            );
        }
    }
}

fn print_json(boxes: &[[f32; 4]], poses: &[Pose], yaws: &[Option<Yaw>]) -> Result<(), serde_json::Error> {
    let list: Vec<serde_json::Value> = boxes
        .iter()
        .zip(poses)
        .zip(yaws)
        .map(|((b, p), y)| {
            let kps: Vec<serde_json::Value> = p
                .keypoints
                .iter()
                .enumerate()
                .map(|(j, k)| serde_json::json!({"id": j, "u": k.x, "v": k.y, "conf": k.conf}))
                .collect();
            let mut v = serde_json::json!({
                "box": b, "center": p.crop.center, "scale": p.crop.scale, "keypoints": kps,
            });
            if let (Some(y), Some(o)) = (y, &p.orientation) {
                v["orientation_bin"] = y.bin.into();
                v["orientation_prob"] = y.prob.into();
                v["orientation_deg"] = (y.bin as f64 * 360.0 / y.bins as f64).into();
                v["orientation_refined_deg"] = y.refined_deg.into();
                v["orientation"] = serde_json::json!(o);
            }
            v
        })
        .collect();
    println!("{}", serde_json::to_string_pretty(&list)?);
    Ok(())
}

/// Boxes, joints (numbered discs in the palette colours, brighter = more confident), and
/// an arrow for the yaw seen from above: 0 deg points up (away from the camera), angles
/// grow counter-clockwise.
fn draw(img: &mut image::RgbaImage, boxes: &[[f32; 4]], poses: &[Pose], yaws: &[Option<Yaw>]) {
    let white = Rgba([255, 255, 255, 255]);
    let scale = ((img.width().min(img.height()) / 400).max(1)) as i64;
    for (i, ((b, p), y)) in boxes.iter().zip(poses).zip(yaws).enumerate() {
        annotate::rect(img, b[0], b[1], b[2], b[3], scale, annotate::palette(i));
        let r = (b[2] - b[0]).min(b[3] - b[1]) * 0.03 + 2.0;
        for (j, k) in p.keypoints.iter().enumerate() {
            if k.conf <= 0.0 {
                continue;
            }
            annotate::disc(img, k.x, k.y, r + 1.0, Rgba([0, 0, 0, 255]));
            annotate::disc(img, k.x, k.y, r, annotate::palette(j + 1));
            annotate::text(img, k.x + r + 2.0, k.y - r, &format!("{j}"), scale, white);
        }
        if let Some(y) = y {
            let (cx, cy) = ((b[0] + b[2]) * 0.5, (b[1] + b[3]) * 0.5);
            let len = (b[2] - b[0]).min(b[3] - b[1]) * 0.4;
            let a = y.refined_deg.to_radians() as f32;
            let (dx, dy) = (-a.sin(), -a.cos());
            let (ex, ey) = (cx + dx * len, cy + dy * len);
            let c = Rgba([255, 220, 0, 255]);
            annotate::line(img, cx, cy, ex, ey, 2 * scale, c);
            for side in [-1.0f32, 1.0] {
                let (hx, hy) = (-dx * 0.866 - side * dy * 0.5, -dy * 0.866 + side * dx * 0.5);
                annotate::line(img, ex, ey, ex + hx * len * 0.25, ey + hy * len * 0.25, 2 * scale, c);
            }
            annotate::disc(img, cx, cy, 3.0, c);
            let label = format!("{:.0} deg p={:.2}", y.bin as f64 * 360.0 / y.bins as f64, y.prob);
            annotate::text(img, b[0] + 2.0, b[1] + 2.0, &label, scale, c);
        }
    }
}
