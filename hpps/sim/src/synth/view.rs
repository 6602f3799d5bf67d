//! The pinhole view the rasteriser draws through: world→optical-frame rotation, camera
//! centre and intrinsics. It is built from the project's `Camera` (see `scene.rs`) so
//! that rendered pixels and projected keypoint labels use the very same numbers.
use glam::{DMat3, DVec3, Vec2, Vec3};

/// World (REP-103, z up) to pixel mapping. Pixel `(i, j)` is sampled at image
/// coordinate `(i, j)` (OpenCV convention: integer coordinates are pixel centres).
#[derive(Clone, Copy, Debug)]
pub struct View {
    /// Rotation taking world vectors into the optical frame (x right, y down, z forward).
    pub rot: DMat3,
    /// Camera centre in the world frame, metres.
    pub pos: DVec3,
    /// Focal length along x, pixels.
    pub fx: f64,
    /// Focal length along y, pixels.
    pub fy: f64,
    /// Principal point x, image coordinates (pixel centres at integers).
    pub cx: f64,
    /// Principal point y, image coordinates (pixel centres at integers).
    pub cy: f64,
    /// Image width, pixels.
    pub width: u32,
    /// Image height, pixels.
    pub height: u32,
}

impl View {
    /// World point to optical-frame point (z is the depth along the optical axis).
    pub fn to_cam(&self, p: DVec3) -> DVec3 {
        self.rot * (p - self.pos)
    }

    /// Optical-frame point to image coordinates; `None` behind or on the camera plane.
    pub fn cam_to_pixel(&self, pc: DVec3) -> Option<[f64; 2]> {
        if pc.z <= 1e-9 {
            return None;
        }
        Some([self.fx * pc.x / pc.z + self.cx, self.fy * pc.y / pc.z + self.cy])
    }

    /// World point to image coordinates and depth.
    pub fn project(&self, p: DVec3) -> Option<([f64; 2], f64)> {
        let pc = self.to_cam(p);
        self.cam_to_pixel(pc).map(|uv| (uv, pc.z))
    }

    /// f32 copy of the transform for the inner loops.
    pub fn fast(&self) -> FastView {
        let r = self.rot.as_mat3();
        FastView {
            rot: r,
            pos: self.pos.as_vec3(),
            f: Vec2::new(self.fx as f32, self.fy as f32),
            c: Vec2::new(self.cx as f32, self.cy as f32),
        }
    }

    /// World direction of the ray through image coordinate (u, v), scaled so that its
    /// optical-frame z component is 1 (so a ray parameter t equals depth).
    pub(crate) fn ray_dir(&self, u: f64, v: f64) -> DVec3 {
        let d = DVec3::new((u - self.cx) / self.fx, (v - self.cy) / self.fy, 1.0);
        self.rot.transpose() * d
    }
}

/// [`View`] in f32 for the rasteriser's inner loops (made by [`View::fast`]).
#[derive(Clone, Copy, Debug)]
pub struct FastView {
    /// World to optical-frame rotation.
    pub rot: glam::Mat3,
    /// Camera centre, world frame, metres.
    pub pos: Vec3,
    /// Focal lengths `(fx, fy)`, pixels.
    pub f: Vec2,
    /// Principal point `(cx, cy)`, image coordinates.
    pub c: Vec2,
}

impl FastView {
    /// World point to optical-frame point (z is the depth).
    pub fn to_cam(&self, p: Vec3) -> Vec3 {
        self.rot * (p - self.pos)
    }
}
