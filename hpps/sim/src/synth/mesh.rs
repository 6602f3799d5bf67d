//! Triangle meshes for the scene objects: boxes, tubes (cylinders), spheres and flat
//! panels, each tagged with a surface pattern so the rasteriser can draw wire grilles
//! (see-through basket) and simple cloth/suitcase textures.
use glam::{Mat3, Vec2, Vec3};

/// How a surface is coloured beyond its base colour.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Pattern {
    /// The base colour only.
    Solid,
    /// A square wire mesh: texels farther than `wire` from a grid line (pitch in uv
    /// units, metres) are holes and are not drawn.
    Grille {
        /// Grid spacing, metres of uv.
        pitch: f32,
        /// Half-width of a wire, metres of uv (widened to stay about 0.4 px thick).
        wire: f32,
    },
    /// Horizontal stripes of two tones (clothing, suitcases).
    Stripes {
        /// Width of one stripe, metres of uv (along v).
        pitch: f32,
        /// Brightness factor of every other stripe.
        tone: f32,
    },
    /// Light emitter: drawn at full brightness, no shading.
    Emissive,
}

/// One triangle in world coordinates with a flat normal and per-vertex uv (metres).
#[derive(Clone, Copy, Debug)]
pub struct Tri {
    /// Vertices, world frame (or the object's own frame before [`Mesh::transform`]).
    pub p: [Vec3; 3],
    /// Surface coordinates of the vertices, metres, for the patterns.
    pub uv: [Vec2; 3],
    /// Base colour (RGB, 0–1).
    pub color: Vec3,
    /// Surface pattern.
    pub pattern: Pattern,
}

/// A bag of triangles belonging to one labelled object.
#[derive(Clone, Debug, Default)]
pub struct Mesh {
    /// The triangles, in drawing order.
    pub tris: Vec<Tri>,
}

impl Mesh {
    /// An empty mesh.
    pub fn new() -> Self {
        Mesh { tris: Vec::new() }
    }

    /// Moves the triangles of `other` into this mesh.
    pub fn append(&mut self, other: Mesh) {
        self.tris.extend(other.tris);
    }

    /// Rotates about the origin by `r`, then translates by `t`.
    pub fn transform(&mut self, r: Mat3, t: Vec3) {
        for tri in &mut self.tris {
            for p in &mut tri.p {
                *p = r * *p + t;
            }
        }
    }

    /// Planar quad p0-p1-p2-p3 (in order around the edge); uv follow the edges in metres.
    pub fn quad(&mut self, q: [Vec3; 4], color: Vec3, pattern: Pattern) {
        let u = (q[1] - q[0]).length();
        let v = (q[3] - q[0]).length();
        let uv = [Vec2::ZERO, Vec2::new(u, 0.0), Vec2::new(u, v), Vec2::new(0.0, v)];
        self.tris.push(Tri {
            p: [q[0], q[1], q[2]],
            uv: [uv[0], uv[1], uv[2]],
            color,
            pattern,
        });
        self.tris.push(Tri {
            p: [q[0], q[2], q[3]],
            uv: [uv[0], uv[2], uv[3]],
            color,
            pattern,
        });
    }

    /// Axis-aligned box from `lo` to `hi` (then transform the mesh to place it).
    pub fn cuboid(&mut self, lo: Vec3, hi: Vec3, color: Vec3, pattern: Pattern) {
        let c = |x: bool, y: bool, z: bool| {
            Vec3::new(if x { hi.x } else { lo.x }, if y { hi.y } else { lo.y }, if z { hi.z } else { lo.z })
        };
        let (f, t) = (false, true);
        self.quad([c(f, f, f), c(t, f, f), c(t, t, f), c(f, t, f)], color, pattern); // bottom
        self.quad([c(f, f, t), c(t, f, t), c(t, t, t), c(f, t, t)], color, pattern); // top
        self.quad([c(f, f, f), c(t, f, f), c(t, f, t), c(f, f, t)], color, pattern); // -y
        self.quad([c(f, t, f), c(t, t, f), c(t, t, t), c(f, t, t)], color, pattern); // +y
        self.quad([c(f, f, f), c(f, t, f), c(f, t, t), c(f, f, t)], color, pattern); // -x
        self.quad([c(t, f, f), c(t, t, f), c(t, t, t), c(t, f, t)], color, pattern);
        // +x
    }

    /// Cylinder (tube) from `a` to `b`, `seg` sides, capped.
    pub fn tube(&mut self, a: Vec3, b: Vec3, r: f32, seg: u32, color: Vec3) {
        let axis = b - a;
        let len = axis.length();
        if len < 1e-6 {
            return;
        }
        let w = axis / len;
        let helper = if w.z.abs() < 0.9 { Vec3::Z } else { Vec3::X };
        let u = w.cross(helper).normalize();
        let v = w.cross(u);
        let ring = |k: u32| {
            let t = k as f32 / seg as f32 * std::f32::consts::TAU;
            (u * t.cos() + v * t.sin()) * r
        };
        for k in 0..seg {
            let (o0, o1) = (ring(k), ring(k + 1));
            let s0 = k as f32 / seg as f32 * std::f32::consts::TAU * r;
            let s1 = (k + 1) as f32 / seg as f32 * std::f32::consts::TAU * r;
            let uv = [Vec2::new(s0, 0.0), Vec2::new(s1, 0.0), Vec2::new(s1, len), Vec2::new(s0, len)];
            let q = [a + o0, a + o1, b + o1, b + o0];
            self.tris.push(Tri {
                p: [q[0], q[1], q[2]],
                uv: [uv[0], uv[1], uv[2]],
                color,
                pattern: Pattern::Solid,
            });
            self.tris.push(Tri {
                p: [q[0], q[2], q[3]],
                uv: [uv[0], uv[2], uv[3]],
                color,
                pattern: Pattern::Solid,
            });
            let z = [Vec2::ZERO; 3];
            self.tris.push(Tri {
                p: [a, a + o1, a + o0],
                uv: z,
                color,
                pattern: Pattern::Solid,
            });
            self.tris.push(Tri {
                p: [b, b + o0, b + o1],
                uv: z,
                color,
                pattern: Pattern::Solid,
            });
        }
    }

    /// Low-poly sphere (`seg` around, `seg/2` rings), optionally squashed by `scale`.
    pub fn ellipsoid(&mut self, c: Vec3, scale: Vec3, seg: u32, color: Vec3, pattern: Pattern) {
        let rings = (seg / 2).max(2);
        let pt = |i: u32, k: u32| {
            let th = i as f32 / rings as f32 * std::f32::consts::PI;
            let ph = k as f32 / seg as f32 * std::f32::consts::TAU;
            c + Vec3::new(th.sin() * ph.cos(), th.sin() * ph.sin(), th.cos()) * scale
        };
        for i in 0..rings {
            for k in 0..seg {
                let q = [pt(i, k), pt(i + 1, k), pt(i + 1, k + 1), pt(i, k + 1)];
                let uv = [
                    Vec2::new(k as f32, i as f32) * 0.1,
                    Vec2::new(k as f32, i as f32 + 1.0) * 0.1,
                    Vec2::new(k as f32 + 1.0, i as f32 + 1.0) * 0.1,
                    Vec2::new(k as f32 + 1.0, i as f32) * 0.1,
                ];
                if i > 0 {
                    self.tris.push(Tri {
                        p: [q[0], q[1], q[2]],
                        uv: [uv[0], uv[1], uv[2]],
                        color,
                        pattern,
                    });
                }
                if i + 1 < rings {
                    self.tris.push(Tri {
                        p: [q[0], q[2], q[3]],
                        uv: [uv[0], uv[2], uv[3]],
                        color,
                        pattern,
                    });
                }
            }
        }
    }

    /// Wheel: a short cylinder with its axis along `axle` (unit), centre `c`.
    pub fn wheel(&mut self, c: Vec3, axle: Vec3, r: f32, thick: f32, color: Vec3) {
        self.tube(c - axle * (thick * 0.5), c + axle * (thick * 0.5), r, 12, color);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cuboid_has_twelve_triangles_inside_its_bounds() {
        let mut m = Mesh::new();
        m.cuboid(Vec3::new(-1.0, -2.0, 0.0), Vec3::new(1.0, 2.0, 3.0), Vec3::ONE, Pattern::Solid);
        assert_eq!(m.tris.len(), 12);
        for t in &m.tris {
            for p in t.p {
                assert!(p.x.abs() <= 1.0 && p.y.abs() <= 2.0 && (0.0..=3.0).contains(&p.z));
            }
        }
    }

    #[test]
    fn tube_vertices_lie_at_radius_from_axis() {
        let mut m = Mesh::new();
        let (a, b) = (Vec3::new(0.0, 0.0, 0.0), Vec3::new(1.0, 0.0, 0.0));
        m.tube(a, b, 0.1, 8, Vec3::ONE);
        for t in &m.tris {
            for p in t.p {
                let d = Vec3::new(0.0, p.y, p.z).length();
                assert!(d < 0.1 + 1e-5, "vertex {p} off the tube");
                assert!((-1e-5..=1.0 + 1e-5).contains(&p.x));
            }
        }
    }
}
