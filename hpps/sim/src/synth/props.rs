//! Occluders and clutter: people as articulated tubes and ellipsoids with clothing
//! colours, pillars, and queue-barrier posts. Each is built in its own frame
//! (origin on the ground, facing +x) and placed by a yaw and position.
use super::mesh::{Mesh, Pattern};
use super::rng::Rng;
use glam::{Mat3, Vec3};

/// Parameters of one person; `phase` sets the walking pose (0 = standing).
#[derive(Clone, Copy, Debug)]
pub struct PersonStyle {
    /// Body height, metres.
    pub height: f32,
    /// Width scale of the body (1 = average).
    pub girth: f32,
    /// Shirt or jacket colour (RGB, 0–1).
    pub top: Vec3,
    /// Trousers colour.
    pub bottom: Vec3,
    /// Skin colour.
    pub skin: Vec3,
    /// Hair colour.
    pub hair: Vec3,
    /// Leg swing amplitude, radians (0 = standing still).
    pub stride: f32,
    /// Gait phase, radians; advance it with time to animate a walk.
    pub phase: f32,
    /// Backpack colour, if it wears one.
    pub backpack: Option<Vec3>,
}

impl PersonStyle {
    /// A random person: height, build, clothing and skin colours, walking or standing.
    pub(crate) fn random(rng: &mut Rng) -> Self {
        let tops = [
            Vec3::new(0.70, 0.10, 0.10),
            Vec3::new(0.10, 0.20, 0.50),
            Vec3::new(0.90, 0.90, 0.88),
            Vec3::new(0.12, 0.12, 0.13),
            Vec3::new(0.20, 0.45, 0.25),
            Vec3::new(0.85, 0.60, 0.15),
            Vec3::new(0.55, 0.55, 0.58),
            Vec3::new(0.45, 0.25, 0.50),
        ];
        let bottoms = [
            Vec3::new(0.10, 0.12, 0.25),
            Vec3::new(0.12, 0.12, 0.12),
            Vec3::new(0.45, 0.38, 0.28),
            Vec3::new(0.30, 0.32, 0.35),
        ];
        let skins = [
            Vec3::new(0.95, 0.78, 0.65),
            Vec3::new(0.80, 0.60, 0.45),
            Vec3::new(0.55, 0.38, 0.26),
            Vec3::new(0.35, 0.24, 0.17),
        ];
        let hairs = [
            Vec3::new(0.05, 0.04, 0.03),
            Vec3::new(0.30, 0.20, 0.10),
            Vec3::new(0.75, 0.65, 0.45),
            Vec3::new(0.55, 0.55, 0.55),
        ];
        PersonStyle {
            height: rng.range(1.55, 1.95),
            girth: rng.range(0.9, 1.2),
            top: *rng.pick(&tops) * rng.range(0.85, 1.1),
            bottom: *rng.pick(&bottoms),
            skin: *rng.pick(&skins),
            hair: *rng.pick(&hairs),
            stride: if rng.chance(0.5) { rng.range(0.2, 0.45) } else { 0.0 },
            phase: rng.range(0.0, std::f32::consts::TAU),
            backpack: if rng.chance(0.3) { Some(*rng.pick(&tops) * 0.7) } else { None },
        }
    }
}

/// A person standing at the origin facing +x.
pub fn person_mesh(s: &PersonStyle) -> Mesh {
    let h = s.height;
    let g = s.girth;
    let mut m = Mesh::new();
    let hip_z = 0.52 * h;
    let swing = s.stride * s.phase.sin();
    for side in [-1.0f32, 1.0] {
        let a = swing * side;
        let hip = Vec3::new(0.0, side * 0.09 * g, hip_z);
        let leg = 0.48 * h;
        let knee = hip + Vec3::new(a.sin(), 0.0, -a.cos()) * (leg * 0.5);
        let bend = if a * side < 0.0 { 0.25 * s.stride } else { 0.0 };
        let ankle = knee + Vec3::new((a - bend).sin(), 0.0, -(a - bend).cos()) * (leg * 0.5);
        let ankle = Vec3::new(ankle.x, ankle.y, ankle.z.max(0.07));
        m.tube(hip, knee, 0.075 * g, 8, s.bottom);
        m.tube(knee, ankle, 0.06 * g, 8, s.bottom);
        m.cuboid(
            Vec3::new(ankle.x - 0.05, ankle.y - 0.05, 0.0),
            Vec3::new(ankle.x + 0.2, ankle.y + 0.05, 0.08),
            Vec3::splat(0.1),
            Pattern::Solid,
        );
        // Arms swing against the legs.
        let sh = Vec3::new(0.0, side * 0.2 * g, 0.81 * h);
        let b = -a * 0.8;
        let elbow = sh + Vec3::new(b.sin(), side * 0.03, -b.cos()) * (0.18 * h);
        let hand = elbow + Vec3::new((b + 0.25).sin(), 0.0, -(b + 0.25).cos()) * (0.17 * h);
        m.tube(sh, elbow, 0.05 * g, 8, s.top);
        m.tube(elbow, hand, 0.04, 6, s.skin);
    }
    m.ellipsoid(Vec3::new(0.0, 0.0, 0.55 * h), Vec3::new(0.12 * g, 0.17 * g, 0.07 * h), 10, s.bottom, Pattern::Solid);
    m.ellipsoid(Vec3::new(0.0, 0.0, 0.69 * h), Vec3::new(0.12 * g, 0.20 * g, 0.15 * h), 12, s.top, Pattern::Solid);
    m.tube(Vec3::new(0.0, 0.0, 0.82 * h), Vec3::new(0.0, 0.0, 0.88 * h), 0.05, 8, s.skin);
    m.ellipsoid(Vec3::new(0.01, 0.0, 0.93 * h), Vec3::new(0.10, 0.085, 0.115), 10, s.skin, Pattern::Solid);
    m.ellipsoid(Vec3::new(-0.015, 0.0, 0.955 * h), Vec3::new(0.10, 0.09, 0.1), 10, s.hair, Pattern::Solid);
    if let Some(c) = s.backpack {
        m.cuboid(
            Vec3::new(-0.30 * g, -0.15, 0.58 * h),
            Vec3::new(-0.1 * g, 0.15, 0.80 * h),
            c,
            Pattern::Stripes { pitch: 0.08, tone: 0.85 },
        );
    }
    m
}

/// A pillar: square or round, floor to ceiling, with a dark skirting band.
pub(crate) fn pillar_mesh(rng: &mut Rng, ceiling: f32) -> Mesh {
    let mut m = Mesh::new();
    let colours = [
        Vec3::new(0.85, 0.84, 0.80),
        Vec3::new(0.62, 0.64, 0.66),
        Vec3::new(0.75, 0.70, 0.62),
        Vec3::new(0.35, 0.38, 0.42),
    ];
    let c = *rng.pick(&colours);
    if rng.chance(0.5) {
        let r = rng.range(0.25, 0.5);
        m.cuboid(Vec3::new(-r, -r, 0.0), Vec3::new(r, r, ceiling), c, Pattern::Stripes { pitch: 0.6, tone: 0.95 });
        m.cuboid(Vec3::new(-r - 0.01, -r - 0.01, 0.0), Vec3::new(r + 0.01, r + 0.01, 0.12), c * 0.4, Pattern::Solid);
        if rng.chance(0.5) {
            // A sign band at eye height.
            let sign = Vec3::new(0.95, 0.8, 0.1) * rng.range(0.7, 1.0);
            m.cuboid(Vec3::new(-r - 0.02, -r - 0.02, 2.2), Vec3::new(r + 0.02, r + 0.02, 2.6), sign, Pattern::Solid);
        }
    } else {
        let r = rng.range(0.2, 0.45);
        m.tube(Vec3::ZERO, Vec3::new(0.0, 0.0, ceiling), r, 20, c);
        m.tube(Vec3::ZERO, Vec3::new(0.0, 0.0, 0.12), r + 0.01, 20, c * 0.4);
    }
    m
}

/// A queue-barrier post with a retractable belt towards +x of length `belt`.
pub fn barrier_mesh(belt: f32, belt_colour: Vec3) -> Mesh {
    let mut m = Mesh::new();
    let metal = Vec3::new(0.7, 0.7, 0.72);
    for x in [0.0f32, belt] {
        m.tube(Vec3::new(x, 0.0, 0.0), Vec3::new(x, 0.0, 0.02), 0.17, 14, metal * 0.6);
        m.tube(Vec3::new(x, 0.0, 0.0), Vec3::new(x, 0.0, 0.95), 0.03, 10, metal);
    }
    m.cuboid(Vec3::new(0.0, -0.004, 0.86), Vec3::new(belt, 0.004, 0.91), belt_colour, Pattern::Solid);
    m
}

/// Places a mesh built facing +x at ground position (x, y) with heading `yaw`.
pub fn place(mut m: Mesh, x: f32, y: f32, yaw: f32) -> Mesh {
    m.transform(Mat3::from_rotation_z(yaw), Vec3::new(x, y, 0.0));
    m
}
