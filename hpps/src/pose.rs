//! Planar poses (SE(2)) in the ROS REP-103 convention: x forward, y left, yaw
//! counter-clockwise from +x, in radians. Used for the trolley pose in the robot
//! frame, the robot pose in the world frame (odometry), and the planner.
use serde::{Deserialize, Serialize};
use std::f64::consts::PI;

/// Wraps an angle to (−π, π].
pub fn wrap_angle(a: f64) -> f64 {
    if !a.is_finite() {
        return a;
    }
    let mut r = a.rem_euclid(2.0 * PI); // [0, 2π)
    if r > PI {
        r -= 2.0 * PI;
    }
    r
}

/// Signed smallest difference `a − b`, wrapped to (−π, π].
pub fn angle_diff(a: f64, b: f64) -> f64 {
    wrap_angle(a - b)
}

/// Circular mean of weighted angles; `None` when the weights are all zero or the
/// angles cancel out (resultant length ~0).
pub fn circular_mean(angles: impl IntoIterator<Item = (f64, f64)>) -> Option<f64> {
    let (mut s, mut c, mut w) = (0.0, 0.0, 0.0);
    for (a, wi) in angles {
        s += wi * a.sin();
        c += wi * a.cos();
        w += wi;
    }
    if w <= 0.0 || (s * s + c * c).sqrt() < 1e-9 * w {
        return None;
    }
    Some(s.atan2(c))
}

/// A pose in the plane: position (x, y) in metres and heading `theta` in radians.
///
/// As a transform, `a.compose(b)` maps points expressed in `b`'s frame (when `b`
/// is given relative to `a`) into the frame `a` lives in: world←robot ∘ robot←trolley
/// gives world←trolley.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Pose2 {
    /// Metres.
    pub x: f64,
    /// Metres.
    pub y: f64,
    /// Heading, radians, CCW from +x.
    pub theta: f64,
}

impl Pose2 {
    /// The origin, heading along +x: the pose of a frame in itself.
    pub const IDENTITY: Pose2 = Pose2 { x: 0.0, y: 0.0, theta: 0.0 };

    /// A pose from its position (metres) and heading (radians).
    pub fn new(x: f64, y: f64, theta: f64) -> Self {
        Pose2 { x, y, theta }
    }

    /// Maps a point given in this pose's local frame to the parent frame.
    pub fn transform_point(&self, p: [f64; 2]) -> [f64; 2] {
        let (s, c) = self.theta.sin_cos();
        [self.x + c * p[0] - s * p[1], self.y + s * p[0] + c * p[1]]
    }

    /// Maps a point given in the parent frame into this pose's local frame.
    pub fn inverse_transform_point(&self, p: [f64; 2]) -> [f64; 2] {
        let (s, c) = self.theta.sin_cos();
        let (dx, dy) = (p[0] - self.x, p[1] - self.y);
        [c * dx + s * dy, -s * dx + c * dy]
    }

    /// `self ∘ other`: `other` is expressed in `self`'s frame; the result is in
    /// `self`'s parent frame. The heading is wrapped to (−π, π].
    pub fn compose(&self, other: &Pose2) -> Pose2 {
        let [x, y] = self.transform_point([other.x, other.y]);
        Pose2 { x, y, theta: wrap_angle(self.theta + other.theta) }
    }

    /// The inverse transform, so that `p.compose(&p.inverse())` is the identity.
    pub fn inverse(&self) -> Pose2 {
        let (s, c) = self.theta.sin_cos();
        Pose2 {
            x: -(c * self.x + s * self.y),
            y: -(-s * self.x + c * self.y),
            theta: wrap_angle(-self.theta),
        }
    }

    /// `other` expressed in this pose's frame: `self.inverse() ∘ other`.
    pub fn between(&self, other: &Pose2) -> Pose2 {
        self.inverse().compose(other)
    }

    /// Euclidean distance between the positions.
    pub fn distance(&self, other: &Pose2) -> f64 {
        (self.x - other.x).hypot(self.y - other.y)
    }

    /// Same pose with the heading wrapped to (−π, π].
    pub fn wrapped(&self) -> Pose2 {
        Pose2 { theta: wrap_angle(self.theta), ..*self }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wrap_and_diff() {
        assert!((wrap_angle(3.0 * PI) - PI).abs() < 1e-12);
        assert!((wrap_angle(-PI) - PI).abs() < 1e-12);
        assert!((angle_diff(0.1, 2.0 * PI - 0.1) - 0.2).abs() < 1e-12);
        assert!((angle_diff(-3.1, 3.1) - (2.0 * PI - 6.2)).abs() < 1e-12);
    }

    #[test]
    fn compose_inverse_roundtrip() {
        let a = Pose2::new(1.0, -2.0, 0.7);
        let b = Pose2::new(-0.3, 0.5, -2.9);
        let ab = a.compose(&b);
        let back = a.between(&ab);
        assert!((back.x - b.x).abs() < 1e-12 && (back.y - b.y).abs() < 1e-12);
        assert!(angle_diff(back.theta, b.theta).abs() < 1e-12);
        let id = a.compose(&a.inverse());
        assert!(id.x.abs() < 1e-12 && id.y.abs() < 1e-12 && id.theta.abs() < 1e-12);
        let p = [0.4, 1.1];
        let q = a.inverse_transform_point(a.transform_point(p));
        assert!((q[0] - p[0]).abs() < 1e-12 && (q[1] - p[1]).abs() < 1e-12);
    }

    #[test]
    fn circular_mean_across_zero() {
        let m = circular_mean([(0.1, 1.0), (-0.1, 1.0), (2.0 * PI - 0.05, 2.0)]).unwrap();
        assert!(angle_diff(m, -0.025).abs() < 1e-3, "{m}");
        assert!(circular_mean([(0.0, 1.0), (PI, 1.0)]).is_none());
    }
}
