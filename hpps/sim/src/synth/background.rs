//! The room the trolleys stand in: a tiled floor, walls with panels, windows and a
//! kick plate, and a ceiling with light panels, all procedural. It is ray-cast per
//! pixel (exact perspective, no texture swimming) before the meshes are rasterised,
//! and writes depth so that objects composite against it with the z-buffer.
use super::raster::{Frame, Light};
use super::rng::Rng;
use super::view::View;
use glam::{DVec3, Vec2, Vec3};

/// Contact shadow under an object: a soft ellipse on the floor.
#[derive(Clone, Copy, Debug)]
pub struct Blob {
    /// Centre on the floor (world x, y), metres.
    pub centre: Vec2,
    /// Half axes along the blob's own x and y, metres.
    pub half: Vec2,
    /// Heading of the blob's x axis, radians CCW from world +x.
    pub yaw: f32,
    /// Darkening at the centre, 0 (none) to 1 (black).
    pub strength: f32,
}

/// Procedural room: axis-aligned box `x_range × y_range × [0, ceiling]`, world frame.
#[derive(Clone, Debug)]
pub struct Room {
    /// Wall-to-wall extent along world x, metres.
    pub x_range: [f32; 2],
    /// Wall-to-wall extent along world y, metres.
    pub y_range: [f32; 2],
    /// Ceiling height (outdoors: facade height), metres.
    pub ceiling: f32,
    /// Floor tile size (outdoors: lane width), metres.
    pub tile: f32,
    /// Rotation of the tile grid, radians CCW.
    pub tile_rot: f32,
    /// One end of the floor colour range (RGB, 0–1); each tile blends `floor_a` and `floor_b`.
    pub floor_a: Vec3,
    /// The other end of the floor colour range.
    pub floor_b: Vec3,
    /// Grout line colour.
    pub grout: Vec3,
    /// Wall panel colour.
    pub wall: Vec3,
    /// Window colour (the sky seen through it).
    pub glass: Vec3,
    /// Height of the window band's lower edge, metres; the windows run up to 0.3 m below the ceiling.
    pub window_sill: f32,
    /// Width of the wall panels between seams, metres.
    pub panel: f32,
    /// Ceiling colour (outdoors: the zenith sky).
    pub ceiling_col: Vec3,
    /// Outdoors (kerbside, apron): asphalt with lane markings, building facades
    /// `ceiling` metres tall around, sky above, instead of a hall.
    pub outdoor: bool,
    /// Contact shadows on the floor, filled in per scene.
    pub blobs: Vec<Blob>,
}

impl Room {
    /// A random airport hall around the robot start position (origin).
    pub(crate) fn random(rng: &mut Rng) -> Room {
        let floors = [
            (Vec3::new(0.78, 0.76, 0.72), Vec3::new(0.70, 0.68, 0.64)), // beige stone
            (Vec3::new(0.62, 0.63, 0.65), Vec3::new(0.52, 0.53, 0.56)), // grey granite
            (Vec3::new(0.85, 0.85, 0.83), Vec3::new(0.74, 0.74, 0.73)), // polished white
            (Vec3::new(0.45, 0.42, 0.40), Vec3::new(0.55, 0.50, 0.46)), // dark terrazzo
            (Vec3::new(0.36, 0.40, 0.48), Vec3::new(0.30, 0.33, 0.40)), // blue carpet tiles
        ];
        let (fa, fb) = *rng.pick(&floors);
        let walls = [
            Vec3::new(0.86, 0.86, 0.84),
            Vec3::new(0.70, 0.72, 0.75),
            Vec3::new(0.80, 0.74, 0.64),
            Vec3::new(0.55, 0.58, 0.60),
        ];
        let jitter = |rng: &mut Rng, c: Vec3| c * rng.range(0.9, 1.1);
        let wall = *rng.pick(&walls);
        Room {
            x_range: [rng.range(-6.0, -2.0), rng.range(12.0, 25.0)],
            y_range: [rng.range(-12.0, -4.0), rng.range(4.0, 12.0)],
            ceiling: rng.range(3.2, 6.0),
            tile: *rng.pick(&[0.4, 0.5, 0.6, 0.8, 1.0]),
            tile_rot: if rng.chance(0.3) { rng.range(0.0, 1.57) } else { 0.0 },
            floor_a: jitter(rng, fa),
            floor_b: jitter(rng, fb),
            grout: fa * rng.range(0.55, 0.75),
            wall: jitter(rng, wall),
            glass: Vec3::new(0.45, 0.58, 0.70) * rng.range(0.8, 1.2),
            window_sill: rng.range(0.9, 2.8),
            panel: rng.range(1.0, 2.5),
            ceiling_col: Vec3::splat(rng.range(0.75, 0.92)),
            outdoor: false,
            blobs: Vec::new(),
        }
    }

    /// A random outdoor scene (the paper's dataset has indoor and outdoor images).
    pub(crate) fn random_outdoor(rng: &mut Rng) -> Room {
        let mut r = Room::random(rng);
        r.outdoor = true;
        r.x_range = [rng.range(-25.0, -10.0), rng.range(25.0, 45.0)];
        r.y_range = [rng.range(-30.0, -12.0), rng.range(12.0, 30.0)];
        r.ceiling = rng.range(8.0, 20.0);
        r.floor_a = Vec3::splat(rng.range(0.30, 0.45)) * Vec3::new(1.0, 1.0, 1.03);
        r.floor_b = r.floor_a * rng.range(0.85, 1.0);
        r.tile = rng.range(3.0, 4.0); // lane width
        r.window_sill = rng.range(0.8, 1.5);
        r.glass = Vec3::new(0.22, 0.27, 0.33) * rng.range(0.8, 1.3);
        r.ceiling_col = Vec3::new(0.55, 0.70, 0.92) * rng.range(0.85, 1.1); // zenith sky
        r
    }

    /// Fills every pixel of `frame` with the room surface seen through it.
    pub fn render(&self, view: &View, frame: &mut Frame, light: &Light) {
        let o = view.pos;
        for y in 0..frame.h {
            for x in 0..frame.w {
                let (u, v) = ((x as i32 + frame.x0) as f64, (y as i32 + frame.y0) as f64);
                let d = view.ray_dir(u, v);
                let (t, col) = self.shade(o, d, view.fx, light);
                let idx = (y * frame.w + x) as usize;
                frame.depth[idx] = t as f32;
                frame.color[idx] = col;
            }
        }
    }

    /// Depth of the first room surface along ray o + t d, and its colour.
    fn shade(&self, o: DVec3, d: DVec3, fx: f64, light: &Light) -> (f64, Vec3) {
        let mut best = (f64::INFINITY, 0u8);
        let mut consider = |t: f64, k: u8| {
            if t > 1e-6 && t < best.0 {
                best = (t, k);
            }
        };
        if d.z < 0.0 {
            consider(-o.z / d.z, 0);
        }
        if d.z > 0.0 {
            consider((self.ceiling as f64 - o.z) / d.z, 1);
        }
        for (k, r, oc, dc) in [(2u8, self.x_range, o.x, d.x), (3u8, self.y_range, o.y, d.y)] {
            if dc.abs() > 1e-12 {
                let lim = if dc > 0.0 { r[1] } else { r[0] } as f64;
                consider((lim - oc) / dc, k);
            }
        }
        let (t, k) = best;
        if !t.is_finite() {
            return (1e4, Vec3::ZERO);
        }
        let p = o + d * t;
        // Size of one pixel on the surface, for fading fine detail instead of aliasing.
        let foot = (t * d.length() / fx) as f32;
        let (p, foot) = (p.as_vec3(), foot.max(1e-4));
        if k == 1 && self.outdoor {
            // Sky: brighter towards the horizon; far away.
            let el = (d.z / d.length()).max(0.0) as f32;
            let sky = Vec3::new(0.86, 0.90, 0.95).lerp(self.ceiling_col, el.powf(0.6));
            return (1e4, sky * light.tint);
        }
        let col = match k {
            0 if self.outdoor => self.asphalt(p, foot, light),
            0 => self.floor(p, foot, light),
            1 => self.ceiling_at(p, foot),
            2 => self.wall_at(Vec2::new(p.y, p.z), foot, light),
            _ => self.wall_at(Vec2::new(p.x, p.z), foot, light),
        };
        (t, col * light.tint)
    }

    fn floor(&self, p: Vec3, foot: f32, light: &Light) -> Vec3 {
        let (s, c) = self.tile_rot.sin_cos();
        let q = Vec2::new(c * p.x + s * p.y, -s * p.x + c * p.y) / self.tile;
        let cell = q.floor();
        let h = hash2(cell.x as i32, cell.y as i32);
        let mut col = self.floor_a.lerp(self.floor_b, h);
        // Fine speckle (stone grain), faded once it is below pixel size.
        let grain = hash2((p.x * 97.0) as i32, (p.y * 97.0) as i32) - 0.5;
        col *= 1.0 + grain * 0.10 * (0.01 / foot).min(1.0);
        // Grout lines, 6 mm wide, averaged over the pixel footprint.
        let f = q - cell;
        let dist = f.x.min(1.0 - f.x).min(f.y.min(1.0 - f.y)) * self.tile;
        let g = line_cover(dist, 0.006, foot);
        col = col.lerp(self.grout, g);
        // Contact shadows under the objects.
        self.shadowed(col, p) * (light.ambient + light.diffuse * light.dir.z.max(0.0))
    }

    fn asphalt(&self, p: Vec3, foot: f32, light: &Light) -> Vec3 {
        let grain = hash2((p.x * 150.0) as i32, (p.y * 150.0) as i32) - 0.5;
        let patch = hash2((p.x * 0.5).floor() as i32, (p.y * 0.5).floor() as i32);
        let mut col = self.floor_a.lerp(self.floor_b, patch) * (1.0 + grain * 0.15 * (0.008 / foot).min(1.0));
        // Dashed lane markings along x every `tile` metres, 12 cm wide.
        let line = line_cover(dist_grid(p.y + self.tile * 0.5, self.tile), 0.06, foot);
        let dash = if (p.x / 3.0).rem_euclid(2.0) < 1.0 { 1.0 } else { 0.0 };
        col = col.lerp(Vec3::new(0.85, 0.83, 0.75), line * dash * 0.8);
        self.shadowed(col, p) * (light.ambient + light.diffuse * light.dir.z.max(0.0))
    }

    fn shadowed(&self, col: Vec3, p: Vec3) -> Vec3 {
        let mut shadow = 1.0f32;
        for b in &self.blobs {
            let (bs, bc) = b.yaw.sin_cos();
            let r = Vec2::new(p.x - b.centre.x, p.y - b.centre.y);
            let l = Vec2::new(bc * r.x + bs * r.y, -bs * r.x + bc * r.y) / b.half;
            let e = l.length();
            if e < 1.6 {
                shadow *= 1.0 - b.strength * smoothstep(1.6, 0.6, e);
            }
        }
        col * shadow
    }

    fn wall_at(&self, w: Vec2, foot: f32, light: &Light) -> Vec3 {
        // w = (horizontal coordinate along the wall, height).
        let z = w.y;
        let lum = light.ambient + light.diffuse * 0.45;
        if z < 0.15 {
            return Vec3::splat(0.25) * lum;
        }
        if z > self.window_sill && z < self.ceiling - 0.3 {
            let mull = line_cover(dist_grid(w.x, 1.6), 0.05, foot).max(line_cover(
                dist_grid(z - self.window_sill, 1.2),
                0.04,
                foot,
            ));
            let sky = self.glass * (0.9 + 0.25 * (z - self.window_sill) / (self.ceiling - self.window_sill));
            return sky.lerp(Vec3::splat(0.3), mull);
        }
        let seam = line_cover(dist_grid(w.x, self.panel), 0.008, foot);
        let h = hash2((w.x / self.panel).floor() as i32, 7) * 0.06;
        (self.wall * (0.97 + h)).lerp(self.wall * 0.6, seam) * lum
    }

    fn ceiling_at(&self, p: Vec3, foot: f32) -> Vec3 {
        let fx = (p.x / 2.4).rem_euclid(1.0);
        let fy = (p.y / 2.4).rem_euclid(1.0);
        if (0.3..0.7).contains(&fx) && (0.35..0.65).contains(&fy) {
            return Vec3::splat(1.0);
        }
        let g = line_cover(dist_grid(p.x, 0.6).min(dist_grid(p.y, 0.6)), 0.01, foot);
        self.ceiling_col.lerp(self.ceiling_col * 0.8, g)
    }
}

/// Fraction of a pixel of size `foot` covered by a line of half-width `half`, given the
/// pixel centre's distance to the line centre.
fn line_cover(dist: f32, half: f32, foot: f32) -> f32 {
    let lo = dist - foot * 0.5;
    let hi = dist + foot * 0.5;
    let inside = (half.min(hi) - lo.max(-half)).max(0.0);
    (inside / foot).min(1.0)
}

fn dist_grid(x: f32, pitch: f32) -> f32 {
    let f = (x / pitch).rem_euclid(1.0);
    f.min(1.0 - f) * pitch
}

fn smoothstep(e0: f32, e1: f32, x: f32) -> f32 {
    let t = ((x - e0) / (e1 - e0)).clamp(0.0, 1.0);
    t * t * (3.0 - 2.0 * t)
}

/// Deterministic hash of two integers to [0, 1).
pub(crate) fn hash2(a: i32, b: i32) -> f32 {
    let mut h = (a as u32).wrapping_mul(0x8DA6_B343) ^ (b as u32).wrapping_mul(0xD816_3841);
    h ^= h >> 13;
    h = h.wrapping_mul(0x5BD1_E995);
    h ^= h >> 15;
    (h >> 8) as f32 / (1u32 << 24) as f32
}
