//! Luggage-trolley geometry built to the [`TrolleyModel`]: wheels whose contact points
//! are the model's wheel keypoints, a push bar whose end centres are the handle
//! keypoints, and the body filling the model's length × width × height box. Built in
//! the trolley frame (origin on the ground at the footprint centre, +x to the front,
//! handle at −x), then placed by the trolley pose.
use super::mesh::{Mesh, Pattern};
use super::rng::Rng;
use glam::Vec3;
use hpps::trolley::TrolleyModel;

/// Look of one trolley (colours, panels); geometry comes from the model.
#[derive(Clone, Copy, Debug)]
pub struct TrolleyStyle {
    /// Frame and basket colour (RGB, 0–1).
    pub frame: Vec3,
    /// Push-bar grip colour.
    pub grip: Vec3,
    /// Wheel colour.
    pub wheel: Vec3,
    /// Wire-grille deck (see-through) instead of a striped solid one.
    pub grille_deck: bool,
    /// Colour of an advertising panel on the front, if it has one.
    pub ad_panel: Option<Vec3>,
}

impl TrolleyStyle {
    /// A random look: frame, grip and panel colours from common airport trolleys.
    pub(crate) fn random(rng: &mut Rng) -> Self {
        let frames = [
            Vec3::new(0.74, 0.75, 0.77),
            Vec3::new(0.66, 0.67, 0.70),
            Vec3::new(0.80, 0.80, 0.80),
            Vec3::new(0.25, 0.27, 0.30),
            Vec3::new(0.18, 0.30, 0.55),
        ];
        let grips = [
            Vec3::new(0.70, 0.08, 0.08),
            Vec3::new(0.10, 0.20, 0.60),
            Vec3::new(0.12, 0.12, 0.12),
            Vec3::new(0.85, 0.65, 0.05),
            Vec3::new(0.35, 0.35, 0.38),
        ];
        let ads = [
            Vec3::new(0.85, 0.15, 0.15),
            Vec3::new(0.10, 0.35, 0.75),
            Vec3::new(0.95, 0.75, 0.10),
            Vec3::new(0.15, 0.55, 0.25),
            Vec3::new(0.92, 0.92, 0.92),
        ];
        let frame = *rng.pick(&frames) * rng.range(0.92, 1.06);
        TrolleyStyle {
            frame,
            grip: *rng.pick(&grips),
            wheel: Vec3::splat(rng.range(0.06, 0.16)),
            grille_deck: rng.chance(0.6),
            ad_panel: if rng.chance(0.55) { Some(*rng.pick(&ads)) } else { None },
        }
    }
}

fn kp(model: &TrolleyModel, name: &str, fallback: Vec3) -> Vec3 {
    model.keypoints.iter().find(|k| k.name == name).map(|k| k.position().as_vec3()).unwrap_or(fallback)
}

/// Height of the chassis rails; the deck plate lies 1 cm above them.
const DECK_Z: f32 = 0.17;

/// The chassis rails' half-track and rear and front ends, from the wheel contacts and the
/// body's half-sizes; the deck plate spans the rails from 3 cm ahead of the rear end, 1 cm above
/// them (`TrolleyModel::deck` of the default model is this plate).
fn chassis(fl: Vec3, rl: Vec3, rr: Vec3, hy: f32, hx: f32) -> (f32, f32, f32) {
    ((rl.y.abs().max(fl.y.abs()) - 0.01).min(hy - 0.02), rl.x.min(rr.x), hx - 0.03)
}

/// Builds the trolley mesh in its own frame.
pub fn trolley_mesh(model: &TrolleyModel, style: &TrolleyStyle) -> Mesh {
    let hx = model.body.length as f32 / 2.0;
    let hy = model.body.width as f32 / 2.0;
    let h = model.body.height as f32;
    let fl = kp(model, "front_left_wheel", Vec3::new(hx - 0.06, hy - 0.05, 0.0));
    let fr = kp(model, "front_right_wheel", Vec3::new(hx - 0.06, -(hy - 0.05), 0.0));
    let rl = kp(model, "rear_left_wheel", Vec3::new(-(hx - 0.08), hy - 0.03, 0.0));
    let rr = kp(model, "rear_right_wheel", Vec3::new(-(hx - 0.08), -(hy - 0.03), 0.0));
    let hl = kp(model, "handle_left", Vec3::new(-hx, hy, h));
    let hr = kp(model, "handle_right", Vec3::new(-hx, -hy, h));

    let mut m = Mesh::new();
    let f = style.frame;
    let deck_z = DECK_Z;
    let tube = 0.014f32;

    // Wheels touch the ground at the wheel keypoints; forks hold them to the chassis.
    for (c, r) in [(fl, 0.065f32), (fr, 0.065), (rl, 0.09), (rr, 0.09)] {
        let centre = Vec3::new(c.x, c.y, c.z + r);
        m.wheel(centre, Vec3::Y, r, 0.035, style.wheel);
        m.tube(centre, centre + Vec3::Y * 0.03, r * 0.45, 6, f * 0.8);
        for s in [-1.0f32, 1.0] {
            let y = c.y + s * 0.024;
            m.cuboid(
                Vec3::new(c.x - 0.018, y - 0.003, centre.z),
                Vec3::new(c.x + 0.018, y + 0.003, deck_z),
                f * 0.9,
                Pattern::Solid,
            );
        }
    }

    // Chassis: side rails and cross members at deck height.
    let (rail_y, x_rear, x_front) = chassis(fl, rl, rr, hy, hx);
    for s in [-1.0f32, 1.0] {
        m.tube(Vec3::new(x_rear, s * rail_y, deck_z), Vec3::new(x_front, s * rail_y, deck_z), tube, 6, f);
    }
    for x in [x_rear, x_front] {
        m.tube(Vec3::new(x, -rail_y, deck_z), Vec3::new(x, rail_y, deck_z), tube, 6, f);
    }
    // Deck (luggage platform).
    let deck = [
        Vec3::new(x_rear + 0.03, -rail_y, deck_z + 0.01),
        Vec3::new(x_front, -rail_y, deck_z + 0.01),
        Vec3::new(x_front, rail_y, deck_z + 0.01),
        Vec3::new(x_rear + 0.03, rail_y, deck_z + 0.01),
    ];
    let deck_pat = if style.grille_deck {
        Pattern::Grille { pitch: 0.045, wire: 0.005 }
    } else {
        Pattern::Stripes { pitch: 0.03, tone: 0.85 }
    };
    m.quad(deck, f * 0.85, deck_pat);
    // Nose: tilted luggage stop at the front.
    let nose_top = 0.40f32;
    for s in [-1.0f32, 1.0] {
        m.tube(Vec3::new(x_front, s * rail_y, deck_z), Vec3::new(hx - 0.01, s * rail_y, nose_top), tube, 6, f);
    }
    m.tube(Vec3::new(hx - 0.01, -rail_y, nose_top), Vec3::new(hx - 0.01, rail_y, nose_top), tube, 6, f);
    m.quad(
        [
            Vec3::new(x_front, -rail_y, deck_z),
            Vec3::new(x_front, rail_y, deck_z),
            Vec3::new(hx - 0.01, rail_y, nose_top),
            Vec3::new(hx - 0.01, -rail_y, nose_top),
        ],
        f,
        Pattern::Grille { pitch: 0.05, wire: 0.004 },
    );

    // Uprights from the rear of the chassis up to just inside the handle ends.
    let top_l = Vec3::new(hl.x + 0.02, hl.y - hl.y.signum() * 0.03, hl.z - 0.03);
    let top_r = Vec3::new(hr.x + 0.02, hr.y - hr.y.signum() * 0.03, hr.z - 0.03);
    let bot_l = Vec3::new(x_rear + 0.02, rail_y, deck_z);
    let bot_r = Vec3::new(x_rear + 0.02, -rail_y, deck_z);
    m.tube(bot_l, top_l, 0.016, 8, f);
    m.tube(bot_r, top_r, 0.016, 8, f);
    let on = |a: Vec3, b: Vec3, z: f32| a + (b - a) * ((z - a.z) / (b.z - a.z));
    // Backrest grille between the uprights, with a cross tube at its top.
    let (z0, z1) = (deck_z + 0.05, 0.78f32);
    let back = [on(bot_r, top_r, z0), on(bot_l, top_l, z0), on(bot_l, top_l, z1), on(bot_r, top_r, z1)];
    m.quad(back, f * 0.9, Pattern::Grille { pitch: 0.05, wire: 0.004 });
    m.tube(back[3], back[2], tube, 6, f);
    m.tube(back[0], back[1], tube, 6, f);

    // Upper basket in front of the uprights.
    let (bz0, bz1) = (0.76f32, 0.90f32);
    let bx0 = on(bot_l, top_l, bz0).x + 0.015;
    let bx1 = bx0 + 0.30;
    let by = rail_y - 0.02;
    let g = Pattern::Grille { pitch: 0.035, wire: 0.0035 };
    m.quad(
        [Vec3::new(bx0, -by, bz0), Vec3::new(bx1, -by, bz0), Vec3::new(bx1, by, bz0), Vec3::new(bx0, by, bz0)],
        f,
        g,
    );
    for s in [-1.0f32, 1.0] {
        m.quad(
            [
                Vec3::new(bx0, s * by, bz0),
                Vec3::new(bx1, s * by, bz0),
                Vec3::new(bx1, s * by, bz1),
                Vec3::new(bx0, s * by, bz1),
            ],
            f,
            g,
        );
        m.tube(Vec3::new(bx0, s * by, bz1), Vec3::new(bx1, s * by, bz1), 0.008, 5, f);
    }
    let front = [Vec3::new(bx1, -by, bz0), Vec3::new(bx1, by, bz0), Vec3::new(bx1, by, bz1), Vec3::new(bx1, -by, bz1)];
    match style.ad_panel {
        Some(c) => m.quad(front, c, Pattern::Solid),
        None => m.quad(front, f, g),
    }
    m.tube(Vec3::new(bx1, -by, bz1), Vec3::new(bx1, by, bz1), 0.008, 5, f);

    // Push bar: its end centres are exactly the handle keypoints. A brake bar below it.
    m.tube(hr, hl, 0.02, 10, style.grip);
    let d = Vec3::new(0.03, 0.0, -0.07);
    m.tube(hr + d + Vec3::Y * 0.05, hl + d - Vec3::Y * 0.05, 0.01, 6, f);
    m
}

/// Suitcases and bags for an occupied trolley, in the trolley frame.
pub(crate) fn luggage_mesh(model: &TrolleyModel, rng: &mut Rng) -> Mesh {
    let hx = model.body.length as f32 / 2.0;
    let hy = model.body.width as f32 / 2.0;
    let colours = [
        Vec3::new(0.08, 0.08, 0.09),
        Vec3::new(0.10, 0.14, 0.30),
        Vec3::new(0.60, 0.10, 0.12),
        Vec3::new(0.70, 0.71, 0.73),
        Vec3::new(0.15, 0.35, 0.20),
        Vec3::new(0.40, 0.20, 0.45),
        Vec3::new(0.55, 0.40, 0.25),
    ];
    let mut m = Mesh::new();
    let n = rng.int(1, 3);
    let mut x = -hx + 0.12;
    let mut stack_top = 0.19f32;
    let mut stack_x = (x, x);
    for i in 0..n {
        let c = *rng.pick(&colours);
        let pat = if rng.chance(0.5) { Pattern::Stripes { pitch: 0.04, tone: 0.8 } } else { Pattern::Solid };
        let (dx, wy, hz) = (rng.range(0.18, 0.28), rng.range(0.34, 0.46).min(2.0 * hy - 0.06), rng.range(0.40, 0.70));
        if i == 0 || (rng.chance(0.5) && x + dx < hx - 0.02) {
            // Upright suitcase on the deck, the first against the backrest.
            let y0 = rng.range(-hy + 0.03, hy - 0.03 - wy);
            m.cuboid(Vec3::new(x, y0, 0.19), Vec3::new(x + dx, y0 + wy, 0.19 + hz), c, pat);
            let top = Vec3::new(x + dx * 0.5, y0 + wy * 0.5, 0.19 + hz + 0.015);
            m.tube(top - Vec3::Y * 0.07, top + Vec3::Y * 0.07, 0.012, 5, Vec3::splat(0.1));
            if i == 0 {
                stack_top = 0.19 + hz;
                stack_x = (x, x + dx);
            }
            x += dx + 0.02;
        } else {
            // A flat case lying on top of the first one.
            let (lx, lh) = (rng.range(0.35, 0.55), rng.range(0.14, 0.24));
            let x0 = stack_x.0.min(stack_x.1 - lx * 0.5);
            m.cuboid(Vec3::new(x0, -wy / 2.0, stack_top), Vec3::new(x0 + lx, wy / 2.0, stack_top + lh), c, pat);
            stack_top += lh;
        }
    }
    if rng.chance(0.5) {
        // A soft bag in the upper basket.
        let c = *rng.pick(&colours);
        m.ellipsoid(Vec3::new(-hx + 0.25, 0.0, 0.95), Vec3::new(0.13, 0.17, 0.11), 10, c, Pattern::Solid);
    }
    m
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_default_models_deck_is_the_rendered_plate() {
        let m = TrolleyModel::default();
        let d = m.deck.expect("the default model has a deck");
        let w = |name: &str| kp(&m, name, Vec3::ZERO);
        let (hx, hy) = (m.body.length as f32 / 2.0, m.body.width as f32 / 2.0);
        let (rail_y, x_rear, x_front) =
            chassis(w("front_left_wheel"), w("rear_left_wheel"), w("rear_right_wheel"), hy, hx);
        let plate = [DECK_Z + 0.01, x_rear + 0.03, x_front, rail_y];
        let model = [d.height, d.x[0], d.x[1], d.half_width];
        for (p, q) in plate.iter().zip(model) {
            assert!((f64::from(*p) - q).abs() < 1e-6, "rendered plate {plate:?}, model's deck {model:?}");
        }
    }
}
