//! A small z-buffered triangle rasteriser with flat Lambert shading. It writes colour,
//! depth (optical-axis z, metres) and an object-id buffer; the id buffer is what the
//! labels (visible boxes, keypoint visibility, visible fraction) are computed from.
use super::mesh::{Mesh, Pattern};
use super::view::FastView;
use glam::{Vec2, Vec3};

/// Id of pixels that belong to no object (floor, walls, ceiling).
pub const BACKGROUND: u16 = 0;
const NEAR: f32 = 0.05;

/// Scene lighting: one directional light plus ambient, and an overall colour tint.
#[derive(Clone, Copy, Debug)]
pub struct Light {
    /// Unit vector pointing towards the light, world frame.
    pub dir: Vec3,
    /// Shading factor every surface gets, lit or not.
    pub ambient: f32,
    /// Extra shading factor of the directional light at normal incidence (Lambert).
    pub diffuse: f32,
    /// Colour multiplying all shading (colour temperature and exposure).
    pub tint: Vec3,
}

impl Default for Light {
    fn default() -> Self {
        Light {
            dir: Vec3::new(0.3, 0.2, 0.93).normalize(),
            ambient: 0.55,
            diffuse: 0.5,
            tint: Vec3::ONE,
        }
    }
}

/// A rectangular window of the image plane. `x0, y0` is the image coordinate of the
/// window's first pixel, so a window may extend past the image (used to measure how
/// much of a trolley the image border cuts off).
#[derive(Clone, Debug)]
pub struct Frame {
    /// Image column of the window's first pixel.
    pub x0: i32,
    /// Image row of the window's first pixel.
    pub y0: i32,
    /// Window width, pixels.
    pub w: u32,
    /// Window height, pixels.
    pub h: u32,
    /// Colour per pixel (RGB, 0–1), row-major.
    pub color: Vec<Vec3>,
    /// Optical-axis depth per pixel, metres (infinity where nothing is drawn).
    pub depth: Vec<f32>,
    /// Object id per pixel ([`BACKGROUND`] where no object is drawn).
    pub id: Vec<u16>,
}

impl Frame {
    /// A window cleared to black, infinite depth and [`BACKGROUND`].
    pub fn new(x0: i32, y0: i32, w: u32, h: u32) -> Self {
        let n = (w * h) as usize;
        Frame {
            x0,
            y0,
            w,
            h,
            color: vec![Vec3::ZERO; n],
            depth: vec![f32::INFINITY; n],
            id: vec![BACKGROUND; n],
        }
    }

    /// Index of image pixel (i, j), if inside this window.
    pub fn index(&self, i: i32, j: i32) -> Option<usize> {
        let (x, y) = (i - self.x0, j - self.y0);
        if x < 0 || y < 0 || x >= self.w as i32 || y >= self.h as i32 {
            return None;
        }
        Some(y as usize * self.w as usize + x as usize)
    }

    /// Draws `mesh` with object id `id`. Pixels pass where they are nearer than the
    /// depth already stored.
    pub fn draw(&mut self, view: &FastView, mesh: &Mesh, id: u16, light: &Light) {
        for tri in &mesh.tris {
            self.draw_tri(view, tri, id, light);
        }
    }

    fn draw_tri(&mut self, view: &FastView, tri: &super::mesh::Tri, id: u16, light: &Light) {
        let mut n = (tri.p[1] - tri.p[0]).cross(tri.p[2] - tri.p[0]);
        let len = n.length();
        if len < 1e-12 {
            return;
        }
        n /= len;
        if n.dot(view.pos - tri.p[0]) < 0.0 {
            n = -n;
        }
        let shade = match tri.pattern {
            Pattern::Emissive => Vec3::ONE,
            _ => (light.ambient + light.diffuse * n.dot(light.dir).max(0.0)) * light.tint,
        };
        let base = tri.color * shade;

        // Clip against the near plane in the optical frame.
        let mut poly: [(Vec3, Vec2); 4] = [(Vec3::ZERO, Vec2::ZERO); 4];
        let mut np = 0usize;
        let cam = [view.to_cam(tri.p[0]), view.to_cam(tri.p[1]), view.to_cam(tri.p[2])];
        if cam.iter().all(|c| c.z < NEAR) {
            return;
        }
        for k in 0..3 {
            let (a, b) = ((cam[k], tri.uv[k]), (cam[(k + 1) % 3], tri.uv[(k + 1) % 3]));
            let (ina, inb) = (a.0.z >= NEAR, b.0.z >= NEAR);
            if ina {
                poly[np] = a;
                np += 1;
            }
            if ina != inb {
                let t = (NEAR - a.0.z) / (b.0.z - a.0.z);
                poly[np] = (a.0.lerp(b.0, t), a.1.lerp(b.1, t));
                np += 1;
            }
        }
        // Screen-space vertices: (x, y) in window pixels, 1/z, uv/z.
        let mut s = [(Vec2::ZERO, 0.0f32, Vec2::ZERO); 4];
        let off = Vec2::new(self.x0 as f32, self.y0 as f32);
        for k in 0..np {
            let (c, uv) = poly[k];
            let iz = 1.0 / c.z;
            let xy = Vec2::new(c.x * iz, c.y * iz) * view.f + view.c - off;
            s[k] = (xy, iz, uv * iz);
        }
        for k in 1..np.saturating_sub(1) {
            self.fill(&[s[0], s[k], s[k + 1]], base, tri.pattern, id, view.f.x);
        }
    }

    fn fill(&mut self, v: &[(Vec2, f32, Vec2); 3], base: Vec3, pattern: Pattern, id: u16, fx: f32) {
        let (a, b, c) = (v[0].0, v[1].0, v[2].0);
        let area = (b - a).perp_dot(c - a);
        if area.abs() < 1e-9 {
            return;
        }
        let minx = a.x.min(b.x).min(c.x).ceil().max(0.0);
        let maxx = a.x.max(b.x).max(c.x).floor().min(self.w as f32 - 1.0);
        let miny = a.y.min(b.y).min(c.y).ceil().max(0.0);
        let maxy = a.y.max(b.y).max(c.y).floor().min(self.h as f32 - 1.0);
        if minx > maxx || miny > maxy {
            return;
        }
        let inv = 1.0 / area;
        for y in miny as i32..=maxy as i32 {
            let py = y as f32;
            let row = y as usize * self.w as usize;
            for x in minx as i32..=maxx as i32 {
                let p = Vec2::new(x as f32, py);
                let w0 = (c - b).perp_dot(p - b) * inv;
                let w1 = (a - c).perp_dot(p - c) * inv;
                let w2 = 1.0 - w0 - w1;
                if w0 < 0.0 || w1 < 0.0 || w2 < 0.0 {
                    continue;
                }
                let iz = w0 * v[0].1 + w1 * v[1].1 + w2 * v[2].1;
                let z = 1.0 / iz;
                let idx = row + x as usize;
                if z >= self.depth[idx] {
                    continue;
                }
                let mut col = base;
                if pattern != Pattern::Solid && pattern != Pattern::Emissive {
                    let uv = (v[0].2 * w0 + v[1].2 * w1 + v[2].2 * w2) * z;
                    match pattern {
                        Pattern::Grille { pitch, wire } => {
                            // Wires thinner than ~0.4 px would vanish; widen them with distance.
                            let wire = wire.max(0.4 * z / fx).min(pitch * 0.5);
                            let du = dist_to_line(uv.x, pitch);
                            let dv = dist_to_line(uv.y, pitch);
                            if du > wire && dv > wire {
                                continue;
                            }
                        }
                        Pattern::Stripes { pitch, tone } if (uv.y / pitch).floor() as i32 % 2 == 0 => col *= tone,
                        _ => {}
                    }
                }
                self.depth[idx] = z;
                self.id[idx] = id;
                self.color[idx] = col;
            }
        }
    }
}

fn dist_to_line(u: f32, pitch: f32) -> f32 {
    let f = (u / pitch).rem_euclid(1.0);
    f.min(1.0 - f) * pitch
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::Mat3;

    /// Camera at the origin looking along world +x, optical frame x right, y down.
    fn view() -> FastView {
        let rot = Mat3::from_cols(Vec3::new(0.0, 0.0, 1.0), Vec3::new(-1.0, 0.0, 0.0), Vec3::new(0.0, -1.0, 0.0));
        FastView {
            rot,
            pos: Vec3::ZERO,
            f: Vec2::splat(100.0),
            c: Vec2::new(50.0, 50.0),
        }
    }

    #[test]
    fn nearer_box_wins_the_depth_test_whatever_the_draw_order() {
        let v = view();
        let mut near = Mesh::new();
        near.cuboid(Vec3::new(2.0, -0.1, -0.1), Vec3::new(2.2, 0.1, 0.1), Vec3::X, Pattern::Solid);
        let mut far = Mesh::new();
        far.cuboid(Vec3::new(4.0, -1.0, -1.0), Vec3::new(4.2, 1.0, 1.0), Vec3::Y, Pattern::Solid);
        for order in [[1u16, 2], [2, 1]] {
            let mut f = Frame::new(0, 0, 100, 100);
            for id in order {
                f.draw(&v, if id == 1 { &near } else { &far }, id, &Light::default());
            }
            let centre = f.index(50, 50).unwrap();
            assert_eq!(f.id[centre], 1);
            assert!((f.depth[centre] - 2.0).abs() < 1e-3);
            // Near box spans 0.2 m at 2 m: 10 px wide; the far one covers the rest.
            assert_eq!(f.id[f.index(50, 30).unwrap()], 2);
            assert_eq!(f.id[f.index(2, 2).unwrap()], BACKGROUND);
            let count = f.id.iter().filter(|&&i| i == 1).count();
            assert!((100..=130).contains(&count), "near box covers {count} px");
        }
    }

    #[test]
    fn window_offset_places_pixels_at_image_coordinates() {
        let v = view();
        let mut m = Mesh::new();
        m.cuboid(Vec3::new(2.0, -0.1, -0.1), Vec3::new(2.2, 0.1, 0.1), Vec3::X, Pattern::Solid);
        let mut f = Frame::new(40, 40, 20, 20);
        f.draw(&v, &m, 3, &Light::default());
        assert_eq!(f.id[f.index(50, 50).unwrap()], 3);
        assert!(f.index(39, 50).is_none());
    }

    #[test]
    fn geometry_behind_the_camera_is_clipped() {
        let v = view();
        let mut m = Mesh::new();
        m.cuboid(Vec3::new(-3.0, -1.0, -1.0), Vec3::new(-2.0, 1.0, 1.0), Vec3::X, Pattern::Solid);
        let mut f = Frame::new(0, 0, 100, 100);
        f.draw(&v, &m, 1, &Light::default());
        assert!(f.id.iter().all(|&i| i == BACKGROUND));
    }
}
