//! Collision risk of the robot disc at a place and time, from the static map
//! (plus box obstacles such as the trolley itself) and from pedestrians
//! predicted at constant velocity (people slower than a walk only for a short
//! look-ahead): P = P_s + (1 − P_s)·(1 − ∏(1 − P_i(t))).
use super::dist;
use super::map::OccupancyMap;
use crate::pose::Pose2;
use serde::{Deserialize, Serialize};

/// What the planner needs to know about the world; a grid stack, an analytic
/// field or a test fixture can all implement it.
pub trait RiskField {
    /// Risk in [0, 1] of the robot disc centred at (x, y) at absolute time `t`.
    fn risk(&self, x: f64, y: f64, t: f64) -> f64;
    /// Risk from static obstacles only (used by the geometric sub-trees).
    fn static_risk(&self, x: f64, y: f64) -> f64;
    /// Whether the robot disc at (x, y) may touch a static obstacle, where even turning on
    /// the spot can put a corner of the body into it. The default: static risk 1.
    fn contact(&self, x: f64, y: f64) -> bool {
        self.static_risk(x, y) >= 1.0
    }
    /// Whether the disc can move straight from `a` to `b` past static obstacles.
    fn segment_free(&self, a: [f64; 2], b: [f64; 2]) -> bool;
    /// Sampling region `[x_min, y_min, x_max, y_max]`.
    fn bounds(&self) -> [f64; 4];
    /// Distance (m) from the robot centre to the nearest static obstacle, never more than the
    /// true one (the static risk and the contact test read it).
    fn clearance(&self, _x: f64, _y: f64) -> f64 {
        f64::INFINITY
    }
    /// A continuous estimate of [`RiskField::clearance`], not a bound: for asking whether a
    /// step moves toward or away from the nearest static obstacle. The default is
    /// `clearance` itself.
    fn smooth_clearance(&self, x: f64, y: f64) -> f64 {
        self.clearance(x, y)
    }
    /// Distance (m) from the robot's disc at (x, y) to the nearest place ahead along the
    /// unit vector `dir`, within `reach`, where a person hidden by a static obstacle can
    /// step into view (a convex obstacle corner); the planner keeps the speed at which it
    /// can stop within it. Infinite: nothing hides there.
    fn occlusion_gap(&self, _x: f64, _y: f64, _dir: [f64; 2], _reach: f64) -> f64 {
        f64::INFINITY
    }
    /// Whether `b` can be reached from `a` at all past static obstacles.
    fn reachable(&self, _a: [f64; 2], _b: [f64; 2]) -> bool {
        true
    }
    /// The pedestrian tracks behind the moving risk and the time they were observed at,
    /// for the navigator's control-rate guard; none for a field without pedestrians.
    fn pedestrians(&self) -> (&[PedestrianTrack], f64) {
        (&[], 0.0)
    }
    /// Risk from moving obstacles alone. The default recovers it from
    /// P = P_s + (1 − P_s)·P_d, and says 1 where the static part already is.
    fn dynamic_risk(&self, x: f64, y: f64, t: f64) -> f64 {
        let ps = self.static_risk(x, y);
        if ps >= 1.0 {
            return 1.0;
        }
        ((self.risk(x, y, t) - ps) / (1.0 - ps)).clamp(0.0, 1.0)
    }
}

/// Tunables of the risk model. The paper gives the combination rule only; the
/// shapes and numbers here are project choices.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RiskParams {
    /// Static risk falls linearly from 1 at contact to 0 at this extra clearance (m).
    pub inflation: f64,
    /// Pedestrian risk is exp(−g²/2σ²) for a gap g (m) between the discs, σ = sigma0 + sigma_rate·Δt.
    pub sigma0: f64,
    /// Growth of the prediction uncertainty with look-ahead time, m/s.
    pub sigma_rate: f64,
    /// Extra distance (m) kept from pedestrians: the risk is 1 within
    /// robot radius + pedestrian radius + this margin.
    pub ped_margin: f64,
    /// Look-ahead (s) after which the constant-velocity prediction stops moving.
    pub horizon: f64,
    /// A person tracked slower than this (m/s) is milling about, not walking
    /// somewhere: their constant-velocity prediction only holds for `loiter_horizon`.
    pub loiter_speed: f64,
    /// Look-ahead (s) after which the prediction of a person slower than
    /// `loiter_speed` stops moving and stops spreading: over a longer look-ahead a
    /// loitering person turns, and extrapolating their drift (with an uncertainty
    /// still growing) swept a standing robot's every waiting place.
    pub loiter_horizon: f64,
}

impl Default for RiskParams {
    fn default() -> Self {
        RiskParams {
            inflation: 0.5,
            sigma0: 0.25,
            sigma_rate: 0.1,
            ped_margin: 0.15,
            horizon: 15.0,
            loiter_speed: 0.5,
            loiter_horizon: 2.0,
        }
    }
}

/// A tracked pedestrian: position and velocity at the observation time.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PedestrianTrack {
    /// Position x at the observation time, metres.
    pub x: f64,
    /// Position y at the observation time, metres.
    pub y: f64,
    /// Velocity along x, m/s.
    pub vx: f64,
    /// Velocity along y, m/s.
    pub vy: f64,
    /// Radius of the pedestrian's disc, metres.
    pub radius: f64,
}

impl PedestrianTrack {
    /// Gap (m) between a disc of `radius` at (x, y) and this person `ahead` seconds after
    /// the observation, walking on at the tracked velocity (negative: overlap).
    pub fn gap_ahead(&self, x: f64, y: f64, radius: f64, ahead: f64) -> f64 {
        (x - self.x - self.vx * ahead).hypot(y - self.y - self.vy * ahead) - radius - self.radius
    }
}

/// A rectangular static obstacle (e.g. the target trolley at its estimated pose).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BoxObstacle {
    /// Centre and yaw of the box.
    pub pose: Pose2,
    /// Half the extent along the box's own x axis, metres.
    pub half_length: f64,
    /// Half the extent along the box's own y axis, metres.
    pub half_width: f64,
    /// Room (m) kept on every side for the error of the box's estimated pose. The planner
    /// keeps off it as off the box, but a disc in it does not touch the box: when the
    /// estimate moves onto a robot standing near it, the robot may still turn on the spot
    /// to leave ([`RiskField::contact`]).
    pub margin: f64,
}

impl BoxObstacle {
    /// A box without margin.
    pub fn new(pose: Pose2, half_length: f64, half_width: f64) -> Self {
        BoxObstacle { pose, half_length, half_width, margin: 0.0 }
    }

    /// Distance from a point to the box grown by its margin (0 inside).
    pub fn distance(&self, x: f64, y: f64) -> f64 {
        self.distance_grown(x, y, self.margin)
    }

    /// Distance from a point to the box itself, without its margin.
    pub fn core_distance(&self, x: f64, y: f64) -> f64 {
        self.distance_grown(x, y, 0.0)
    }

    /// The same box with `m` more margin on every side.
    pub fn padded(self, m: f64) -> Self {
        BoxObstacle { margin: self.margin + m, ..self }
    }

    fn distance_grown(&self, x: f64, y: f64, m: f64) -> f64 {
        let [lx, ly] = self.pose.inverse_transform_point([x, y]);
        let dx = (lx.abs() - self.half_length - m).max(0.0);
        let dy = (ly.abs() - self.half_width - m).max(0.0);
        dx.hypot(dy)
    }
}

/// The concrete risk field used by the simulator and the CLI.
#[derive(Clone, Debug)]
pub struct SceneRisk<'a> {
    /// The static map, with its clearance field.
    pub map: &'a OccupancyMap,
    /// Static rectangular obstacles on top of the map.
    pub boxes: Vec<BoxObstacle>,
    /// Pedestrians, predicted at constant velocity from `now`.
    pub pedestrians: Vec<PedestrianTrack>,
    /// Time at which the pedestrian tracks were observed.
    pub now: f64,
    /// Radius of the robot's disc, metres.
    pub robot_radius: f64,
    /// Shape and numbers of the risk model.
    pub params: RiskParams,
}

impl<'a> SceneRisk<'a> {
    /// Clearance (m) from the robot centre to the nearest static obstacle.
    pub fn static_clearance(&self, x: f64, y: f64) -> f64 {
        self.boxes.iter().fold(self.map.clearance(x, y), |c, b| c.min(b.distance(x, y)))
    }

    /// As [`SceneRisk::static_clearance`], to the boxes themselves without their margins.
    fn core_clearance(&self, x: f64, y: f64) -> f64 {
        self.boxes.iter().fold(self.map.clearance(x, y), |c, b| c.min(b.core_distance(x, y)))
    }

    fn static_from_clearance(&self, c: f64) -> f64 {
        let gap = c - self.robot_radius;
        if gap <= 0.0 {
            1.0
        } else {
            (1.0 - gap / self.params.inflation).clamp(0.0, 1.0)
        }
    }

    /// Risk from pedestrians alone at (x, y, t).
    pub fn pedestrian_risk(&self, x: f64, y: f64, t: f64) -> f64 {
        // Past the horizon the prediction is frozen at its last position, so
        // standing groups stay obstacles for the whole tree depth. People slower
        // than `loiter_speed` are frozen after `loiter_horizon` instead.
        let ahead = (t - self.now).max(0.0);
        let walk = ahead.min(self.params.horizon);
        let loiter = walk.min(self.params.loiter_horizon.max(0.0));
        let spread = |dt: f64| {
            let sigma = self.params.sigma0 + self.params.sigma_rate * dt;
            (sigma, 1.0 / (2.0 * sigma * sigma))
        };
        let (sw, iw) = spread(walk);
        let (sl, il) = spread(loiter);
        let slow2 = self.params.loiter_speed * self.params.loiter_speed;
        let mut free = 1.0;
        for p in &self.pedestrians {
            let (dt, sigma, inv) = if p.vx * p.vx + p.vy * p.vy < slow2 { (loiter, sl, il) } else { (walk, sw, iw) };
            let px = p.x + p.vx * dt;
            let py = p.y + p.vy * dt;
            let reach = self.robot_radius + p.radius + self.params.ped_margin;
            let d2 = (x - px).powi(2) + (y - py).powi(2);
            // Cheap reject: beyond 4σ past contact the risk is < 3e-4.
            let far = reach + 4.0 * sigma;
            if d2 > far * far {
                continue;
            }
            let g = d2.sqrt() - reach;
            let pi = if g <= 0.0 { 1.0 } else { (-g * g * inv).exp() };
            free *= 1.0 - pi;
        }
        1.0 - free
    }
}

impl RiskField for SceneRisk<'_> {
    fn risk(&self, x: f64, y: f64, t: f64) -> f64 {
        let ps = self.static_risk(x, y);
        if ps >= 1.0 {
            return 1.0;
        }
        ps + (1.0 - ps) * self.pedestrian_risk(x, y, t)
    }

    fn dynamic_risk(&self, x: f64, y: f64, t: f64) -> f64 {
        self.pedestrian_risk(x, y, t)
    }

    fn static_risk(&self, x: f64, y: f64) -> f64 {
        self.static_from_clearance(self.static_clearance(x, y))
    }

    fn contact(&self, x: f64, y: f64) -> bool {
        // The static risk's own contact rule, with a box's margin (room for its estimate's
        // error) not counted as the box.
        self.static_from_clearance(self.core_clearance(x, y)) >= 1.0
    }

    fn segment_free(&self, a: [f64; 2], b: [f64; 2]) -> bool {
        let len = dist(a, b);
        let step = 0.5 * self.map.resolution;
        let n = (len / step).ceil().max(1.0) as usize;
        let need = self.robot_radius + 0.1 * self.params.inflation;
        (0..=n).all(|k| {
            let s = k as f64 / n as f64;
            self.static_clearance(a[0] + s * (b[0] - a[0]), a[1] + s * (b[1] - a[1])) > need
        })
    }

    fn bounds(&self) -> [f64; 4] {
        self.map.bounds()
    }

    fn clearance(&self, x: f64, y: f64) -> f64 {
        self.static_clearance(x, y)
    }

    fn smooth_clearance(&self, x: f64, y: f64) -> f64 {
        let mut c = self.map.smooth_clearance(x, y);
        for b in &self.boxes {
            c = c.min(b.distance(x, y));
        }
        c
    }

    fn occlusion_gap(&self, x: f64, y: f64, dir: [f64; 2], reach: f64) -> f64 {
        // Only the map hides people; the trolley is low and seen over.
        self.map.corner_distance_ahead(x, y, dir, reach + self.robot_radius) - self.robot_radius
    }

    fn reachable(&self, a: [f64; 2], b: [f64; 2]) -> bool {
        // Box obstacles are small and convex; the grid connectivity decides.
        self.map.connected(a, b, self.robot_radius)
    }

    fn pedestrians(&self) -> (&[PedestrianTrack], f64) {
        (&self.pedestrians, self.now)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn combines_static_and_predicted_pedestrians() {
        let map = OccupancyMap::from_fn(100, 100, 0.1, [0.0, 0.0], |_, _| false);
        let ped = PedestrianTrack { x: 2.0, y: 5.0, vx: 1.0, vy: 0.0, radius: 0.25 };
        let r = SceneRisk {
            map: &map,
            boxes: vec![],
            pedestrians: vec![ped],
            now: 10.0,
            robot_radius: 0.3,
            params: RiskParams::default(),
        };
        // Where the pedestrian will be in 3 s.
        assert!(r.risk(5.0, 5.0, 13.0) > 0.99);
        assert!(r.risk(5.0, 5.0, 10.0) < 1e-3);
        // Next to the map border (a wall): static risk 1.
        assert_eq!(r.risk(0.2, 5.0, 10.0), 1.0);
        let b = BoxObstacle::new(Pose2::new(5.0, 2.0, 0.5), 0.4, 0.25);
        assert_eq!(b.distance(5.0, 2.0), 0.0);
        assert!((b.distance(5.0 + 1.4 * 0.5f64.cos(), 2.0 + 1.4 * 0.5f64.sin()) - 1.0).abs() < 1e-9);
    }

    #[test]
    fn a_disc_in_a_boxs_margin_has_static_risk_1_but_no_contact() {
        let map = OccupancyMap::from_fn(100, 100, 0.1, [0.0, 0.0], |_, _| false);
        let b = BoxObstacle::new(Pose2::new(5.0, 5.0, 0.0), 0.4, 0.25);
        let r = SceneRisk {
            map: &map,
            boxes: vec![b.padded(0.1)],
            pedestrians: vec![],
            now: 0.0,
            robot_radius: 0.3,
            params: RiskParams::default(),
        };
        // The grown box has square corners, as the box itself.
        assert!((r.boxes[0].distance(6.0, 5.0) - 0.5).abs() < 1e-12);
        assert!((r.boxes[0].core_distance(6.0, 5.0) - 0.6).abs() < 1e-12);
        assert!((r.boxes[0].distance(6.0, 5.75) - 0.5f64.hypot(0.4)).abs() < 1e-12);
        // 0.05 m into the margin: as blocked as the box for the risk, but not touching it.
        assert_eq!(r.static_risk(5.75, 5.0), 1.0);
        assert!(!r.contact(5.75, 5.0));
        assert!(r.contact(5.65, 5.0));
        // A wall is contact at once (the map border).
        assert!(r.contact(0.25, 5.0));
    }

    #[test]
    fn a_loitering_persons_drift_is_extrapolated_only_for_the_loiter_horizon() {
        let map = OccupancyMap::from_fn(200, 100, 0.1, [0.0, 0.0], |_, _| false);
        let field = |ped: PedestrianTrack| SceneRisk {
            map: &map,
            boxes: vec![],
            pedestrians: vec![ped],
            now: 0.0,
            robot_radius: 0.3,
            params: RiskParams::default(),
        };
        // Drifting at 0.3 m/s (under `loiter_speed`): 2 s ahead the prediction has
        // moved 0.6 m, and there it stays, with the spread it had then.
        let slow = field(PedestrianTrack { x: 5.0, y: 5.0, vx: 0.3, vy: 0.0, radius: 0.25 });
        assert!(slow.risk(5.6, 5.0, 2.0) > 0.99);
        assert_eq!(slow.risk(7.0, 5.0, 8.0), slow.risk(7.0, 5.0, 2.0));
        assert!(slow.risk(7.4, 5.0, 8.0) < 0.1, "a loiterer's 8 s drift is still extrapolated");
        // Walking at 1 m/s: the constant-velocity prediction goes on to `horizon`.
        let walker = field(PedestrianTrack { x: 5.0, y: 5.0, vx: 1.0, vy: 0.0, radius: 0.25 });
        assert!(walker.risk(13.0, 5.0, 8.0) > 0.99);
        assert!(walker.risk(7.0, 5.0, 8.0) < 1e-3);
    }
}
