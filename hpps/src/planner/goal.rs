//! The grasp pose the planner drives to, derived from the (estimated) trolley
//! pose: behind the handle, facing the trolley along its yaw, at a stand-off.
use super::risk::BoxObstacle;
use crate::pose::Pose2;
use crate::trolley::TrolleyModel;

/// Where the robot should stop to grasp the trolley. The handle is at the
/// trolley's −x end (see [`crate::trolley`]), so the robot centre sits at
/// `−(length/2 + standoff)` on the trolley's x axis with the trolley's heading:
/// it faces the handle, aligned with the trolley's yaw. `standoff` is from the
/// handle edge to the robot centre (m).
pub fn grasp_pose(trolley: &Pose2, model: &TrolleyModel, standoff: f64) -> Pose2 {
    let [x, y] = trolley.transform_point([-(0.5 * model.body.length + standoff), 0.0]);
    Pose2::new(x, y, trolley.theta)
}

/// The trolley body as a static obstacle for the planner.
pub fn trolley_obstacle(trolley: &Pose2, model: &TrolleyModel) -> BoxObstacle {
    BoxObstacle::new(*trolley, 0.5 * model.body.length, 0.5 * model.body.width)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn grasp_is_behind_handle_facing_trolley() {
        let m = TrolleyModel::default();
        let t = Pose2::new(5.0, 2.0, std::f64::consts::FRAC_PI_2); // trolley nose points +y
        let g = grasp_pose(&t, &m, 0.5);
        assert!((g.x - 5.0).abs() < 1e-12);
        assert!((g.y - (2.0 - 0.395 - 0.5)).abs() < 1e-12);
        assert_eq!(g.theta, t.theta);
        // The trolley lies ahead of the robot at the grasp pose.
        let ahead = g.inverse_transform_point([t.x, t.y]);
        assert!(ahead[0] > 0.8 && ahead[1].abs() < 1e-12);
        assert!((trolley_obstacle(&t, &m).distance(g.x, g.y) - 0.5).abs() < 1e-12);
    }
}
