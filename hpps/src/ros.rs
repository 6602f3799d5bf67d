//! ROS message shapes for what HPPS reports, so a robot integrator can hand the JSON to a
//! ROS node field by field: `geometry_msgs/PoseWithCovarianceStamped` for trolley poses and
//! `geometry_msgs/Twist` for the planner's command. Frame names follow REP-105:
//! [`BASE_FOOTPRINT`] (the robot, on the ground) and [`ODOM`] (the odometry frame).
//!
//! A planar pose (x, y, θ) becomes position (x, y, 0) and the quaternion of a rotation θ
//! about z; its 3×3 covariance fills the (x, y, yaw) rows and columns (0, 1, 5) of the
//! row-major 6×6 covariance over (x, y, z, roll, pitch, yaw). z, roll and pitch are fixed
//! by the ground plane, so their rows are 0.
use crate::filter::Cov3;
use crate::pose::Pose2;
use serde::{Deserialize, Serialize};

/// REP-105 robot frame on the ground (x forward, y left, z up).
pub const BASE_FOOTPRINT: &str = "base_footprint";
/// REP-105 odometry frame (continuous, drifts).
pub const ODOM: &str = "odom";

/// `builtin_interfaces/Time` as seconds and nanoseconds.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Time {
    /// Whole seconds.
    pub sec: i64,
    /// Nanoseconds within the second, 0..1e9.
    pub nanosec: u32,
}

impl Time {
    /// From seconds (a non-finite stamp becomes 0).
    pub fn from_secs(t: f64) -> Time {
        if !t.is_finite() {
            return Time { sec: 0, nanosec: 0 };
        }
        let sec = t.floor();
        let nanosec = (((t - sec) * 1e9).round() as u32).min(999_999_999);
        Time { sec: sec as i64, nanosec }
    }
}

/// `std_msgs/Header`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Header {
    /// When the pose was observed.
    pub stamp: Time,
    /// The frame the pose is expressed in.
    pub frame_id: String,
}

/// `geometry_msgs/Point`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Point {
    /// Metres.
    pub x: f64,
    /// Metres.
    pub y: f64,
    /// Metres.
    pub z: f64,
}

/// `geometry_msgs/Quaternion`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Quaternion {
    /// Vector part, x.
    pub x: f64,
    /// Vector part, y.
    pub y: f64,
    /// Vector part, z.
    pub z: f64,
    /// Scalar part.
    pub w: f64,
}

impl Quaternion {
    /// A rotation by `yaw` radians about +z.
    pub fn from_yaw(yaw: f64) -> Quaternion {
        let (s, c) = (yaw / 2.0).sin_cos();
        Quaternion { x: 0.0, y: 0.0, z: s, w: c }
    }
    /// The yaw of a rotation about z (the inverse of [`Quaternion::from_yaw`]).
    pub fn yaw(&self) -> f64 {
        2.0 * self.z.atan2(self.w)
    }
}

/// `geometry_msgs/Pose`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Pose {
    /// Position.
    pub position: Point,
    /// Orientation.
    pub orientation: Quaternion,
}

/// `geometry_msgs/PoseWithCovariance`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PoseWithCovariance {
    /// The pose.
    pub pose: Pose,
    /// Row-major 6×6 over (x, y, z, roll, pitch, yaw).
    pub covariance: Vec<f64>,
}

/// `geometry_msgs/PoseWithCovarianceStamped`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PoseWithCovarianceStamped {
    /// Stamp and frame.
    pub header: Header,
    /// Pose and covariance.
    pub pose: PoseWithCovariance,
}

/// The 6×6 row-major covariance of a planar 3×3 (x, y, θ) one.
pub fn covariance_6x6(c: &Cov3) -> Vec<f64> {
    let idx = [0usize, 1, 5];
    let mut out = vec![0.0; 36];
    for (r, &i) in idx.iter().enumerate() {
        for (q, &j) in idx.iter().enumerate() {
            out[i * 6 + j] = c[r][q];
        }
    }
    out
}

impl PoseWithCovarianceStamped {
    /// A planar pose in `frame_id` observed at `stamp` seconds.
    pub fn planar(pose: &Pose2, cov: &Cov3, stamp: f64, frame_id: &str) -> Self {
        PoseWithCovarianceStamped {
            header: Header {
                stamp: Time::from_secs(stamp),
                frame_id: frame_id.to_string(),
            },
            pose: PoseWithCovariance {
                pose: Pose {
                    position: Point { x: pose.x, y: pose.y, z: 0.0 },
                    orientation: Quaternion::from_yaw(pose.theta),
                },
                covariance: covariance_6x6(cov),
            },
        }
    }
}

/// `geometry_msgs/Vector3`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Vector3 {
    /// x component.
    pub x: f64,
    /// y component.
    pub y: f64,
    /// z component.
    pub z: f64,
}

/// `geometry_msgs/Twist`: the planner's command in [`BASE_FOOTPRINT`], `linear.x` = v (m/s)
/// and `angular.z` = ω (rad/s).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Twist {
    /// Linear velocity, m/s.
    pub linear: Vector3,
    /// Angular velocity, rad/s.
    pub angular: Vector3,
}

impl Twist {
    /// A unicycle command (v, ω).
    pub fn unicycle(v: f64, w: f64) -> Twist {
        Twist {
            linear: Vector3 { x: v, y: 0.0, z: 0.0 },
            angular: Vector3 { x: 0.0, y: 0.0, z: w },
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn planar_pose_maps_to_ros_fields() {
        let c = [[0.04, 0.01, 0.002], [0.01, 0.09, -0.003], [0.002, -0.003, 0.0025]];
        let m = PoseWithCovarianceStamped::planar(&Pose2::new(1.5, -0.5, 2.0), &c, 12.25, ODOM);
        assert_eq!(m.header.frame_id, "odom");
        assert_eq!(m.header.stamp, Time { sec: 12, nanosec: 250_000_000 });
        assert!((m.pose.pose.orientation.yaw() - 2.0).abs() < 1e-12);
        let cv = &m.pose.covariance;
        assert_eq!((cv[0], cv[1], cv[5]), (0.04, 0.01, 0.002));
        assert_eq!((cv[6], cv[7], cv[11]), (0.01, 0.09, -0.003));
        assert_eq!((cv[30], cv[31], cv[35]), (0.002, -0.003, 0.0025));
        assert_eq!(cv[14] + cv[21] + cv[28], 0.0);
        let t = Twist::unicycle(0.3, -0.2);
        assert_eq!((t.linear.x, t.angular.z), (0.3, -0.2));
    }
}
