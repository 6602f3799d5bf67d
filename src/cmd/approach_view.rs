//! Drawing one closed-loop approach step: the annotated camera frame beside a
//! top-down view (map, tree, planned path, pedestrians with their predicted
//! risk, estimated vs true trolley, robot). Shared by `demo` and `sim-approach`.
use crate::annotate;
use hpps::planner::Cell;
use hpps::Pose2;
use hpps_models::perception::FrameResult;
use hpps_sim::sim::approach_loop::ApproachLoop;
use image::{Rgba, RgbaImage};

const GREY: Rgba<u8> = Rgba([110, 110, 110, 255]);

/// The networks' output drawn on the camera image.
pub fn annotate_camera(pic: &mut RgbaImage, fr: &FrameResult, names: &[String], line: &str) {
    for d in &fr.detections {
        let c = annotate::palette(d.class);
        annotate::rect(pic, d.x0, d.y0, d.x1, d.y1, 2, c);
        let name = names.get(d.class).map(String::as_str).unwrap_or("?");
        annotate::text(pic, d.x0, (d.y0 - 10.0).max(0.0), &format!("{name} {:.2}", d.conf), 1, c);
    }
    // The keypoints as the geometry labelled them (those placed by the pose included), one colour per joint.
    for t in &fr.idle {
        for kp in &t.labelled {
            if kp.conf > 0.2 {
                annotate::disc(pic, kp.u as f32, kp.v as f32, 3.0, annotate::palette(kp.id + 2));
            }
        }
    }
    annotate::text(pic, 6.0, 6.0, line, 2, Rgba([255, 255, 255, 255]));
}

/// A `size`×`size` top-down view of the world around the robot and the trolley.
pub fn top_down(lp: &ApproachLoop, size: u32) -> RgbaImage {
    let mut img = RgbaImage::from_pixel(size, size, Rgba([250, 250, 250, 255]));
    // Frame the start, the robot and the trolley with a margin.
    let pts = [lp.pose, lp.target_truth, Pose2::new(0.0, 0.0, 0.0)];
    let (mut x0, mut x1, mut y0, mut y1) = (f64::MAX, f64::MIN, f64::MAX, f64::MIN);
    for p in &pts {
        (x0, x1, y0, y1) = (x0.min(p.x), x1.max(p.x), y0.min(p.y), y1.max(p.y));
    }
    let span = (x1 - x0).max(y1 - y0) + 4.0;
    let (cx, cy) = (0.5 * (x0 + x1), 0.5 * (y0 + y1));
    let s = size as f64 / span;
    let to_px = |x: f64, y: f64| -> (f32, f32) {
        (((x - cx) * s + 0.5 * size as f64) as f32, ((cy - y) * s + 0.5 * size as f64) as f32)
    };
    let m = &lp.map;
    for py in 0..size {
        for px in 0..size {
            let x = cx + (px as f64 - 0.5 * size as f64) / s;
            let y = cy - (py as f64 - 0.5 * size as f64) / s;
            if m.cell(x, y) != Cell::Free {
                img.put_pixel(px, py, Rgba([200, 200, 200, 255]));
            }
        }
    }
    // Odometry-frame things are drawn in the world frame (the drift undone).
    let to_world = lp.odom.compose(&lp.pose.inverse()).inverse();
    let w = |p: &Pose2| to_world.compose(p);
    let tree = lp.nav.planner.tree();
    for n in tree.nodes.iter().skip(1) {
        let (a, b) = (w(&tree.nodes[n.parent as usize].pose), w(&n.pose));
        let (p, q) = (to_px(a.x, a.y), to_px(b.x, b.y));
        annotate::line(&mut img, p.0, p.1, q.0, q.1, 1, Rgba([170, 200, 235, 255]));
    }
    let traj = lp.nav.trajectory();
    for pair in traj.windows(2) {
        let (a, b) = (w(&pair[0].pose), w(&pair[1].pose));
        let (p, q) = (to_px(a.x, a.y), to_px(b.x, b.y));
        annotate::line(&mut img, p.0, p.1, q.0, q.1, 2, Rgba([30, 160, 60, 255]));
    }
    let reach = lp.cfg.limits.radius() + lp.cfg.risk.ped_margin;
    for p in &lp.peds {
        // Where the person will be over the next 3 s (constant velocity), and the disc
        // within which the planner counts a collision as certain.
        let (a, b) = (to_px(p.p[0], p.p[1]), to_px(p.p[0] + 3.0 * p.v[0], p.p[1] + 3.0 * p.v[1]));
        annotate::line(&mut img, a.0, a.1, b.0, b.1, 1, Rgba([240, 150, 150, 255]));
        ring(&mut img, a, ((p.radius + reach) * s) as f32, Rgba([240, 120, 120, 255]));
        annotate::disc(&mut img, a.0, a.1, (p.radius * s) as f32, Rgba([200, 40, 40, 255]));
    }
    let model = &lp.synth.model;
    let hl = 0.5 * model.body.length;
    let hw = 0.5 * model.body.width;
    for b in &lp.known_boxes {
        outline(&mut img, &b.pose, b.half_length, b.half_width, &to_px, GREY);
    }
    outline(&mut img, &lp.target_truth, hl, hw, &to_px, Rgba([0, 0, 0, 255]));
    if let Some(e) = lp.estimate_world() {
        outline(&mut img, &e, hl, hw, &to_px, Rgba([255, 140, 0, 255]));
    }
    let g = lp.grasp_truth;
    arrow(&mut img, &g, 0.4, &to_px, Rgba([214, 39, 40, 255]));
    let lim = lp.cfg.limits;
    outline(&mut img, &lp.pose, 0.5 * lim.length, 0.5 * lim.width, &to_px, Rgba([31, 119, 180, 255]));
    arrow(&mut img, &lp.pose, 0.5, &to_px, Rgba([31, 119, 180, 255]));
    annotate::text(
        &mut img,
        6.0,
        6.0,
        &format!("t {:.1} s  v {:.2} m/s  {}", lp.t, lp.v, lp.outcome.name()),
        1,
        Rgba([0, 0, 0, 255]),
    );
    annotate::text(
        &mut img,
        6.0,
        size as f32 - 14.0,
        "black: true trolley  orange: estimate  green: plan  red: people",
        1,
        Rgba([0, 0, 0, 255]),
    );
    img
}

fn ring(img: &mut RgbaImage, c: (f32, f32), r: f32, col: Rgba<u8>) {
    let n = 48;
    for k in 0..n {
        let (a, b) = (k as f32 / n as f32 * std::f32::consts::TAU, (k + 1) as f32 / n as f32 * std::f32::consts::TAU);
        annotate::line(img, c.0 + r * a.cos(), c.1 + r * a.sin(), c.0 + r * b.cos(), c.1 + r * b.sin(), 1, col);
    }
}

fn outline(img: &mut RgbaImage, p: &Pose2, hl: f64, hw: f64, to_px: &dyn Fn(f64, f64) -> (f32, f32), c: Rgba<u8>) {
    let cs = [[hl, hw], [-hl, hw], [-hl, -hw], [hl, -hw], [hl, hw]];
    for k in 0..4 {
        let [ax, ay] = p.transform_point(cs[k]);
        let [bx, by] = p.transform_point(cs[k + 1]);
        let (a, b) = (to_px(ax, ay), to_px(bx, by));
        annotate::line(img, a.0, a.1, b.0, b.1, 2, c);
    }
}

fn arrow(img: &mut RgbaImage, p: &Pose2, len: f64, to_px: &dyn Fn(f64, f64) -> (f32, f32), c: Rgba<u8>) {
    let a = to_px(p.x, p.y);
    let b = to_px(p.x + len * p.theta.cos(), p.y + len * p.theta.sin());
    annotate::line(img, a.0, a.1, b.0, b.1, 2, c);
}

/// Camera frame and top-down view side by side (the view as tall as the frame).
pub fn side_by_side(camera: &RgbaImage, view: &RgbaImage) -> RgbaImage {
    let h = camera.height().max(view.height());
    let mut out = RgbaImage::from_pixel(camera.width() + view.width(), h, Rgba([255, 255, 255, 255]));
    image::imageops::replace(&mut out, camera, 0, 0);
    image::imageops::replace(&mut out, view, camera.width() as i64, 0);
    out
}
