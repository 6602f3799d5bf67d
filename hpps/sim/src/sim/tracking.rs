//! What the planner learns about pedestrians: a tracker between the simulated
//! people and the planner, with position and velocity noise, a latency, missed
//! detections, a sensor range and occlusion by walls and pillars. A missed
//! person keeps being reported from their last track (predicted at constant
//! velocity) until `forget` seconds have passed.
use hpps::planner::{OccupancyMap, PedestrianTrack};
use hpps::rng::Rng;
use serde::{Deserialize, Serialize};
use std::collections::VecDeque;

/// Tracker error model. The defaults are those of a camera-and-lidar people
/// tracker on a slow robot (project choices, not measurements).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TrackingSpec {
    /// σ of each reported position coordinate (m).
    pub sigma_pos: f64,
    /// σ of each reported velocity component (m/s): a filtered track's
    /// velocity, not a difference of two noisy positions.
    pub sigma_vel: f64,
    /// Age of the newest observation when the planner gets it (s).
    pub latency: f64,
    /// Probability that a visible person is missed in one report.
    pub miss_prob: f64,
    /// People farther than this from the robot are not seen (m).
    pub range: f64,
    /// Walls and pillars hide the people behind them.
    pub occlusion: bool,
    /// A person unseen for this long is dropped (s).
    pub forget: f64,
}

impl Default for TrackingSpec {
    fn default() -> Self {
        TrackingSpec {
            sigma_pos: 0.05,
            sigma_vel: 0.05,
            latency: 0.2,
            miss_prob: 0.1,
            range: 12.0,
            occlusion: true,
            forget: 1.5,
        }
    }
}

/// One ground-truth snapshot: time, robot position, each person (position, velocity, radius).
type Snapshot = (f64, [f64; 2], Vec<([f64; 2], [f64; 2], f64)>);

/// The tracker. Feed it the truth every control tick; ask it for tracks at planning time.
pub struct PedTracker {
    spec: TrackingSpec,
    history: VecDeque<Snapshot>,
    /// Last report per person: (time observed, track).
    last: Vec<Option<(f64, PedestrianTrack)>>,
    rng: Rng,
}

impl PedTracker {
    /// A tracker with no history; `seed` drives its noise and missed detections.
    pub fn new(spec: TrackingSpec, seed: u64) -> Self {
        PedTracker {
            spec,
            history: VecDeque::new(),
            last: vec![],
            rng: Rng::new(seed ^ 0x7A3C_51D2_9E4F_0B61),
        }
    }

    /// Records the truth at time `t`.
    pub fn observe(&mut self, t: f64, robot: [f64; 2], people: Vec<([f64; 2], [f64; 2], f64)>) {
        self.history.push_back((t, robot, people));
        let keep_from = t - self.spec.latency - 1.0;
        while self.history.len() > 2 && self.history[1].0 <= keep_from {
            self.history.pop_front();
        }
    }

    /// Tracks for the planner at time `now`: the observation `latency` old,
    /// noisy and with misses, each predicted forward to `now`.
    pub fn report(&mut self, now: f64, map: &OccupancyMap) -> Vec<PedestrianTrack> {
        let s = self.spec;
        let want = now - s.latency;
        let Some(snap) = self.history.iter().rev().find(|h| h.0 <= want + 1e-9).or(self.history.front()) else {
            return vec![];
        };
        let (t_obs, robot, people) = (snap.0, snap.1, snap.2.clone());
        if self.last.len() < people.len() {
            self.last.resize(people.len(), None);
        }
        for (i, (p, v, r)) in people.iter().enumerate() {
            let d = (p[0] - robot[0]).hypot(p[1] - robot[1]);
            let seen = d <= s.range && !(s.occlusion && occluded(map, robot, *p)) && self.rng.uniform() >= s.miss_prob;
            if seen {
                let track = PedestrianTrack {
                    x: p[0] + s.sigma_pos * self.rng.normal(),
                    y: p[1] + s.sigma_pos * self.rng.normal(),
                    vx: v[0] + s.sigma_vel * self.rng.normal(),
                    vy: v[1] + s.sigma_vel * self.rng.normal(),
                    radius: *r,
                };
                self.last[i] = Some((t_obs, track));
            }
        }
        self.last
            .iter_mut()
            .filter_map(|slot| {
                let (t0, tr) = (*slot)?;
                if now - t0 > s.forget + s.latency {
                    *slot = None;
                    return None;
                }
                let dt = now - t0;
                Some(PedestrianTrack { x: tr.x + tr.vx * dt, y: tr.y + tr.vy * dt, ..tr })
            })
            .collect()
    }
}

/// Whether a blocked map cell lies on the sight line from `a` (the robot) to `b` (a person).
/// Outside the map nothing blocks: people walk in from beyond its edge, through the frame of
/// blocked cells that bounds the map for the robot, so the cells next to the person that are
/// outside the map or blocked (the frame they are in or beyond) hide nothing; past the first
/// free cell toward the robot, any blocked cell does.
pub fn occluded(map: &OccupancyMap, a: [f64; 2], b: [f64; 2]) -> bool {
    let len = (b[0] - a[0]).hypot(b[1] - a[1]);
    let n = (len / (0.5 * map.resolution)).ceil().max(1.0) as usize;
    let blocked = |k: usize| {
        // Sample k of n from the person (k = 0) to the robot (k = n).
        let s = k as f64 / n as f64;
        let (x, y) = (b[0] + s * (a[0] - b[0]), b[1] + s * (a[1] - b[1]));
        map.cell_of(x, y).map(|(i, j)| map.blocked_ij(i, j))
    };
    (0..n).map(blocked).skip_while(|c| *c != Some(false)).any(|c| c == Some(true))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn delays_hides_and_forgets() {
        // A wall at x ∈ [4, 4.5], y < 5.
        let map = OccupancyMap::from_fn(200, 200, 0.05, [0.0, 0.0], |x, y| (4.0..4.5).contains(&x) && y < 5.0);
        let spec = TrackingSpec {
            sigma_pos: 0.0,
            sigma_vel: 0.0,
            miss_prob: 0.0,
            latency: 0.3,
            ..Default::default()
        };
        let mut tr = PedTracker::new(spec, 1);
        for k in 0..=10 {
            let t = k as f64 * 0.1;
            // One person in view walking +x, one behind the wall.
            tr.observe(t, [1.0, 2.0], vec![([2.0 + t, 8.0], [1.0, 0.0], 0.25), ([7.0, 2.0], [0.0, 0.0], 0.25)]);
        }
        let r = tr.report(1.0, &map);
        assert_eq!(r.len(), 1, "the person behind the wall is hidden");
        // Observed at 0.7 s (x = 2.7) and predicted on to 1.0 s.
        assert!((r[0].x - 3.0).abs() < 1e-9 && (r[0].y - 8.0).abs() < 1e-9, "{:?}", r[0]);
        // Out of sight for longer than `forget`: dropped.
        for k in 11..=40 {
            let t = k as f64 * 0.1;
            tr.observe(t, [1.0, 2.0], vec![([50.0, 8.0], [1.0, 0.0], 0.25), ([7.0, 2.0], [0.0, 0.0], 0.25)]);
        }
        assert!(tr.report(4.0, &map).is_empty());
    }

    #[test]
    fn people_beyond_the_maps_edge_are_seen_over_its_frame_but_not_through_walls() {
        // A 10 m square with a 0.15 m frame, a wall at x ∈ [4, 4.5] for y ∈ [2, 6] and
        // a pillar at (7, 1).
        let map = OccupancyMap::from_fn(200, 200, 0.05, [0.0, 0.0], |x, y| {
            let frame = !(0.15..9.85).contains(&x) || !(0.15..9.85).contains(&y);
            frame || ((4.0..4.5).contains(&x) && (2.0..6.0).contains(&y)) || (x - 7.0).hypot(y - 1.0) < 0.3
        });
        let robot = [2.0, 8.0];
        assert!(!occluded(&map, robot, [2.0, -3.0]), "someone walking in from beyond the edge");
        assert!(!occluded(&map, robot, [2.0, 0.05]), "someone crossing the frame");
        assert!(occluded(&map, robot, [6.0, 4.0]), "someone behind the wall");
        // From (8, 8) the line to (6.57, -2) runs through the pillar's centre.
        assert!(occluded(&map, [8.0, 8.0], [8.0 - 10.0 / 7.0, -2.0]), "someone beyond the edge behind the pillar");
        assert!(!occluded(&map, [8.0, 8.0], [8.0, -2.0]));
        assert!(!occluded(&map, robot, [8.0, 8.0]));
    }
}
