//! Draws a scene from a robot pose: room, then every object through the z-buffer,
//! then labels from the buffers, then sensor noise into an 8-bit RGB image.
use super::labels::{trolley_label, ImageLabels};
use super::raster::Frame;
use super::rng::Rng;
use super::scene::{ObjectKind, Scene, SynthConfig};
use super::view::View;
use hpps::pose::Pose2;
use image::RgbImage;

/// One rendered image with its buffers and ground truth.
pub struct Rendered {
    /// The 8-bit RGB image, sensor noise included.
    pub image: RgbImage,
    /// Object id per pixel (row-major); trolley `i` is `scene::trolley_id(i)`, 0 the room.
    pub ids: Vec<u16>,
    /// Optical-axis depth per pixel, metres.
    pub depth: Vec<f32>,
    /// Ground truth of every trolley in the image.
    pub labels: ImageLabels,
    /// The camera the image was drawn through.
    pub view: View,
}

/// Renders `scene` from the camera of a robot at `robot` (world frame).
pub fn render(cfg: &SynthConfig, scene: &Scene, robot: &Pose2) -> Rendered {
    let view = cfg.view(robot);
    let fast = view.fast();
    let (objects, blobs) = scene.build(&cfg.model);
    let mut room = scene.room.clone();
    room.blobs = blobs;
    let mut frame = Frame::new(0, 0, view.width, view.height);
    room.render(&view, &mut frame, &scene.light);
    for o in &objects {
        frame.draw(&fast, &o.mesh, o.id, &scene.light);
    }
    let mut trolleys = Vec::new();
    for o in &objects {
        if let ObjectKind::Trolley(i) = o.kind {
            let t = &scene.trolleys[i];
            trolleys.push(trolley_label(cfg, &view, robot, &frame, o, i, t));
        }
    }
    let labelled = trolleys.iter().filter(|t| t.labelled);
    let occupied_count = labelled.clone().filter(|t| t.occupied).count();
    let trolley_count = labelled.count();
    let labels = ImageLabels {
        width: view.width,
        height: view.height,
        robot_pose: *robot,
        trolleys,
        trolley_count,
        idle_count: trolley_count - occupied_count,
        occupied_count,
    };
    let colour =
        if cfg.supersample > 1 { supersampled(&view, cfg.supersample, &room, &objects, scene) } else { frame.color };
    let blur = 0.6 / cfg.supersample.max(1) as f32;
    let image = to_image(&colour, view.width as usize, view.height as usize, blur, cfg.noise, scene.noise_seed);
    Rendered { image, ids: frame.id, depth: frame.depth, labels, view }
}

/// Colour rendered at `n`× the resolution and box-filtered down: hi-res pixel centres
/// sit at (u + 0.5)·n − 0.5 for low-res image coordinate u.
fn supersampled(
    view: &View,
    n: u32,
    room: &super::background::Room,
    objects: &[super::scene::Object],
    scene: &Scene,
) -> Vec<glam::Vec3> {
    let nf = n as f64;
    let hi = View {
        fx: view.fx * nf,
        fy: view.fy * nf,
        cx: (view.cx + 0.5) * nf - 0.5,
        cy: (view.cy + 0.5) * nf - 0.5,
        width: view.width * n,
        height: view.height * n,
        ..*view
    };
    let mut f = Frame::new(0, 0, hi.width, hi.height);
    room.render(&hi, &mut f, &scene.light);
    let fast = hi.fast();
    for o in objects {
        f.draw(&fast, &o.mesh, o.id, &scene.light);
    }
    let (w, h, n) = (view.width as usize, view.height as usize, n as usize);
    let mut out = vec![glam::Vec3::ZERO; w * h];
    let scale = 1.0 / (n * n) as f32;
    for y in 0..h {
        for x in 0..w {
            let mut acc = glam::Vec3::ZERO;
            for j in 0..n {
                let row = (y * n + j) * w * n;
                for i in 0..n {
                    acc += f.color[row + x * n + i];
                }
            }
            out[y * w + x] = acc * scale;
        }
    }
    out
}

/// Softens edges like a real lens (a [1 2 1] blur mixed in at `blur_mix`, 60 % without
/// supersampling, which also tames the aliasing of thin grille wires), adds Gaussian sensor noise and a slight
/// vignette, and quantises to 8 bits.
fn to_image(c: &[glam::Vec3], w: usize, h: usize, blur_mix: f32, noise: f32, seed: u64) -> RgbImage {
    let mut rng = Rng::new(seed);
    let mut tmp = vec![glam::Vec3::ZERO; w * h];
    for y in 0..h {
        for x in 0..w {
            let (l, r) = (x.saturating_sub(1), (x + 1).min(w - 1));
            tmp[y * w + x] = (c[y * w + l] + c[y * w + x] * 2.0 + c[y * w + r]) * 0.25;
        }
    }
    let (cx, cy) = (w as f32 * 0.5, h as f32 * 0.5);
    let r2max = cx * cx + cy * cy;
    let mut img = RgbImage::new(w as u32, h as u32);
    for (x, y, px) in img.enumerate_pixels_mut() {
        let (x, y) = (x as usize, y as usize);
        let (u, d) = (y.saturating_sub(1), (y + 1).min(h - 1));
        let blur = (tmp[u * w + x] + tmp[y * w + x] * 2.0 + tmp[d * w + x]) * 0.25;
        let col = c[y * w + x].lerp(blur, blur_mix);
        let (dx, dy) = (x as f32 - cx, y as f32 - cy);
        let vig = 1.0 - 0.18 * (dx * dx + dy * dy) / r2max;
        let n = if noise > 0.0 { noise * rng.normal() } else { 0.0 };
        let q = |v: f32| ((v * vig + n) * 255.0).round().clamp(0.0, 255.0) as u8;
        *px = image::Rgb([q(col.x), q(col.y), q(col.z)]);
    }
    img
}
