//! Simulated pedestrians: constant velocity (ignoring everyone) or a Helbing
//! social force toward looping waypoints that also avoids the others, the
//! robot and the walls.
use super::scenario::{PedModel, PedSpec};
use hpps::planner::{OccupancyMap, PedestrianTrack};

/// Social-force constants (Helbing & Molnár 1995 form; values chosen for a
/// calm airport crowd).
const TAU: f64 = 0.5;
const A_PED: f64 = 2.0;
const B_PED: f64 = 0.3;
const A_ROBOT: f64 = 4.0;
const B_ROBOT: f64 = 0.4;
const A_WALL: f64 = 3.0;
const B_WALL: f64 = 0.2;

/// One pedestrian's state.
#[derive(Clone, Debug)]
pub struct Pedestrian {
    /// Position in the map frame (m).
    pub p: [f64; 2],
    /// Current velocity (m/s).
    pub v: [f64; 2],
    /// Body radius (m).
    pub radius: f64,
    /// Constant velocity or social force.
    pub model: PedModel,
    /// Social model: visited in a loop (empty: stands, yielding when pushed).
    pub waypoints: Vec<[f64; 2]>,
    /// Index of the waypoint it walks toward.
    pub next_wp: usize,
    /// Social model: preferred walking speed (m/s).
    pub speed: f64,
    /// Seconds left standing before walking.
    pub wait: f64,
    /// Velocity once walking (constant model).
    pub walk_v: [f64; 2],
}

impl Pedestrian {
    /// The start state of a pedestrian as written in the scenario file.
    pub fn from_spec(s: &PedSpec) -> Self {
        Pedestrian {
            p: s.position,
            v: if s.start_time > 0.0 { [0.0, 0.0] } else { s.velocity },
            radius: s.radius,
            model: s.model,
            waypoints: s.waypoints.clone(),
            next_wp: 0,
            speed: s.speed,
            wait: s.start_time,
            walk_v: s.velocity,
        }
    }

    /// What a tracker would report: position, velocity and size.
    pub fn track(&self) -> PedestrianTrack {
        PedestrianTrack {
            x: self.p[0],
            y: self.p[1],
            vx: self.v[0],
            vy: self.v[1],
            radius: self.radius,
        }
    }
}

/// Advances every pedestrian by `dt`. `robot` is the robot centre and disc radius.
pub fn step(peds: &mut [Pedestrian], dt: f64, robot: ([f64; 2], f64), map: &OccupancyMap, wrap: bool) {
    let snapshot: Vec<([f64; 2], f64)> = peds.iter().map(|p| (p.p, p.radius)).collect();
    let b = map.bounds();
    for (i, ped) in peds.iter_mut().enumerate() {
        if ped.wait > 0.0 {
            ped.wait -= dt;
            if ped.wait > 1e-9 {
                continue;
            }
            ped.v = ped.walk_v;
        }
        match ped.model {
            PedModel::Constant => {
                ped.p[0] += ped.v[0] * dt;
                ped.p[1] += ped.v[1] * dt;
                if wrap {
                    ped.p[0] = b[0] + (ped.p[0] - b[0]).rem_euclid(b[2] - b[0]);
                    ped.p[1] = b[1] + (ped.p[1] - b[1]).rem_euclid(b[3] - b[1]);
                }
            }
            PedModel::Social => {
                let mut f = [0.0, 0.0];
                let desired = match ped.waypoints.get(ped.next_wp) {
                    Some(wp) => {
                        let d = [wp[0] - ped.p[0], wp[1] - ped.p[1]];
                        let l = d[0].hypot(d[1]);
                        if l < 0.5 {
                            ped.next_wp = (ped.next_wp + 1) % ped.waypoints.len();
                        }
                        if l > 1e-9 {
                            [ped.speed * d[0] / l, ped.speed * d[1] / l]
                        } else {
                            [0.0, 0.0]
                        }
                    }
                    None => [0.0, 0.0],
                };
                f[0] += (desired[0] - ped.v[0]) / TAU;
                f[1] += (desired[1] - ped.v[1]) / TAU;
                let mut push = |q: [f64; 2], reach: f64, a: f64, bb: f64| {
                    let d = [ped.p[0] - q[0], ped.p[1] - q[1]];
                    let l = d[0].hypot(d[1]).max(1e-6);
                    if l > reach + 6.0 * bb {
                        return;
                    }
                    let m = a * ((reach - l) / bb).exp();
                    f[0] += m * d[0] / l;
                    f[1] += m * d[1] / l;
                };
                for (j, &(q, r)) in snapshot.iter().enumerate() {
                    if j != i {
                        push(q, ped.radius + r, A_PED, B_PED);
                    }
                }
                push(robot.0, ped.radius + robot.1, A_ROBOT, B_ROBOT);
                // Walls: along the clearance gradient (the per-cell field, as the world was built with).
                let c = map.cell_clearance(ped.p[0], ped.p[1]);
                if c < ped.radius + 6.0 * B_WALL {
                    let h = map.resolution;
                    let gx = map.cell_clearance(ped.p[0] + h, ped.p[1]) - map.cell_clearance(ped.p[0] - h, ped.p[1]);
                    let gy = map.cell_clearance(ped.p[0], ped.p[1] + h) - map.cell_clearance(ped.p[0], ped.p[1] - h);
                    let gl = gx.hypot(gy);
                    if gl > 1e-9 {
                        let m = A_WALL * ((ped.radius - c) / B_WALL).exp();
                        f[0] += m * gx / gl;
                        f[1] += m * gy / gl;
                    }
                }
                ped.v[0] += f[0] * dt;
                ped.v[1] += f[1] * dt;
                let vmax = 1.3 * ped.speed.max(0.5);
                let sp = ped.v[0].hypot(ped.v[1]);
                if sp > vmax {
                    ped.v = [ped.v[0] * vmax / sp, ped.v[1] * vmax / sp];
                }
                ped.p[0] += ped.v[0] * dt;
                ped.p[1] += ped.v[1] * dt;
            }
        }
    }
}
