//! One closed-loop episode: HPPS-like trolley estimate → grasp goal → planner
//! (every Δt) → Kanayama tracker (every control tick) → unicycle robot, with
//! pedestrians moving, reaching the planner through a noisy tracker, and
//! collisions checked on the true body outlines.
use super::pedestrians::{step, Pedestrian};
use super::scenario::Scenario;
use super::tracking::{PedTracker, TrackingSpec};
use hpps::error::Result;
use hpps::planner::{
    grasp_pose, propagate, trolley_obstacle, BoxObstacle, Navigator, PlanStatus, PlannerKind, PlannerParams,
    RiskParams, RobotLimits, RobotState, SceneRisk, TrackerGains,
};
use hpps::pose::{angle_diff, wrap_angle, Pose2};
use hpps::rng::Rng;
use hpps::trolley::TrolleyModel;
use std::time::Instant;

/// Everything an episode needs besides the scenario.
#[derive(Clone, Debug)]
pub struct SimConfig {
    /// Planner settings, its cycle `dt` included.
    pub planner: PlannerParams,
    /// Robot body and speed and acceleration limits.
    pub limits: RobotLimits,
    /// Pedestrian risk settings of the planner.
    pub risk: RiskParams,
    /// Kanayama tracker gains.
    pub gains: TrackerGains,
    /// Control (tracker and physics) period, s; the planner runs every `planner.dt`.
    pub control_dt: f64,
    /// The trolley model (body for collisions, handle for the grasp pose).
    pub trolley: TrolleyModel,
    /// Success: stopped within this distance (m) and heading (rad) of the *true* grasp
    /// pose. The planner only knows the estimate and aims inside its own, tighter goal
    /// tolerances, so the difference is what the trolley estimate's error may use.
    pub success_tol: (f64, f64),
    /// Keep the trajectories for drawing.
    pub record: bool,
    /// Ablation: do not report pedestrians to the planner (they still move and collide).
    pub blind_to_pedestrians: bool,
    /// How pedestrians reach the planner; `None`: their true position and velocity.
    pub tracking: Option<TrackingSpec>,
    /// The planner keeps this much more room (m) around the estimated trolley
    /// than its body, for the estimate's error.
    pub trolley_margin: f64,
}

impl Default for SimConfig {
    fn default() -> Self {
        SimConfig {
            planner: PlannerParams::default(),
            limits: RobotLimits::default(),
            risk: RiskParams::default(),
            gains: TrackerGains::default(),
            control_dt: 0.1,
            trolley: TrolleyModel::default(),
            success_tol: (0.25, 0.4),
            record: false,
            blind_to_pedestrians: false,
            tracking: Some(TrackingSpec::default()),
            trolley_margin: 0.1,
        }
    }
}

/// How an episode ended.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Outcome {
    /// At the true grasp pose within tolerance.
    Success,
    /// The moving robot touched a pedestrian, a wall or the trolley.
    Collision,
    /// A pedestrian walked into the robot while it stood still.
    HitStanding,
    /// Still driving when the scenario's time limit ran out.
    TimedOut,
    /// The planner reported the goal unreachable.
    Unreachable,
    /// The planner stopped at its (estimated) goal but the true grasp pose is off.
    Missed,
}

impl Outcome {
    /// Name as in the `sim-plan` table (kebab-case).
    pub fn name(&self) -> &'static str {
        match self {
            Outcome::Success => "success",
            Outcome::Collision => "collision",
            Outcome::HitStanding => "hit-standing",
            Outcome::TimedOut => "timed-out",
            Outcome::Unreachable => "unreachable",
            Outcome::Missed => "missed",
        }
    }
}

/// Result and measurements of one episode.
#[derive(Clone, Debug)]
pub struct Episode {
    /// How the episode ended.
    pub outcome: Outcome,
    /// Simulated time until the episode ended, s.
    pub exec_time: f64,
    /// Distance driven, m.
    pub path_length: f64,
    /// Wall-clock time of every planning cycle, ms.
    pub cycle_ms: Vec<f64>,
    /// Closest gap between the robot body and any pedestrian, m.
    pub min_ped_gap: f64,
    /// Final position (m) and heading (rad) error against the true grasp pose.
    pub final_error: (f64, f64),
    /// Cycles that ended without a safe trajectory (the robot braked).
    pub brake_cycles: usize,
    /// Control ticks on which the navigator's guard braked instead of the command.
    pub guard_stops: usize,
    /// Recorded robot poses (if `record`).
    pub robot_path: Vec<Pose2>,
    /// Recorded pedestrian positions per control tick (if `record`).
    pub ped_paths: Vec<Vec<[f64; 2]>>,
    /// Per planning cycle (if `record`): time, robot pose, speed, plan status
    /// and whether the tree was kept (re-rooted).
    pub cycle_log: Vec<(f64, Pose2, f64, PlanStatus, bool)>,
    /// True trolley pose (map frame).
    pub trolley: Pose2,
    /// True grasp pose, derived from the true trolley pose.
    pub grasp: Pose2,
}

/// The robot body as a box obstacle (for distance queries).
pub fn robot_box(pose: &Pose2, lim: &RobotLimits) -> BoxObstacle {
    BoxObstacle::new(*pose, 0.5 * lim.length, 0.5 * lim.width)
}

/// Whether the robot body touches a blocked map cell or the trolley box.
pub fn body_hits_static(pose: &Pose2, lim: &RobotLimits, scn: &Scenario, trolley: &BoxObstacle) -> bool {
    let (hl, hw) = (0.5 * lim.length, 0.5 * lim.width);
    let step = 0.02;
    let nl = (2.0 * hl / step).ceil() as usize;
    let nw = (2.0 * hw / step).ceil() as usize;
    let mut pts = Vec::with_capacity(2 * (nl + nw) + 4);
    for k in 0..=nl {
        let x = -hl + 2.0 * hl * k as f64 / nl as f64;
        pts.push([x, hw]);
        pts.push([x, -hw]);
    }
    for k in 0..=nw {
        let y = -hw + 2.0 * hw * k as f64 / nw as f64;
        pts.push([hl, y]);
        pts.push([-hl, y]);
    }
    pts.iter().any(|&q| {
        let [x, y] = pose.transform_point(q);
        scn.map.cell(x, y) != hpps::planner::Cell::Free || trolley.distance(x, y) <= 0.0
    })
}

/// Runs one episode. `seed` fixes the scenario jitter, the perception noise and
/// the planner's random draws; both planners see the same world for a seed.
pub fn run_episode(scn: &Scenario, kind: PlannerKind, seed: u64, cfg: &SimConfig) -> Result<Episode> {
    let lim = cfg.limits;
    let mut world = Rng::new(seed.wrapping_mul(0x9E37_79B9).wrapping_add(17));
    let j = scn.jitter;
    let mut pose = scn.robot_start;
    pose.x += world.range(-j.robot_position, j.robot_position);
    pose.y += world.range(-j.robot_position, j.robot_position);
    let mut peds: Vec<Pedestrian> = scn
        .pedestrians
        .iter()
        .map(|s| {
            let mut p = Pedestrian::from_spec(s);
            p.p[0] += world.range(-j.pedestrian_position, j.pedestrian_position);
            p.p[1] += world.range(-j.pedestrian_position, j.pedestrian_position);
            let k = 1.0 + world.range(-j.pedestrian_speed, j.pedestrian_speed);
            p.v = [p.v[0] * k, p.v[1] * k];
            p.walk_v = [p.walk_v[0] * k, p.walk_v[1] * k];
            p.speed *= k;
            p
        })
        .collect();
    let truth = scn.trolley;
    let grasp = grasp_pose(&truth, &cfg.trolley, scn.standoff);
    let true_box = trolley_obstacle(&truth, &cfg.trolley);
    let mut nav = Navigator::new(kind, cfg.planner.clone(), lim, cfg.gains, seed)?;
    let mut tracker = cfg.tracking.map(|spec| PedTracker::new(spec, seed));
    let per = scn.perception;
    let mut err = [0.0f64; 3];
    let mut first = true;
    let (mut v, mut w) = (0.0, 0.0);
    let ticks_per_plan = (cfg.planner.dt / cfg.control_dt).round().max(1.0) as u64;
    let max_ticks = (scn.time_limit / cfg.control_dt).ceil() as u64;
    let mut ep = Episode {
        outcome: Outcome::TimedOut,
        exec_time: scn.time_limit,
        path_length: 0.0,
        cycle_ms: vec![],
        min_ped_gap: f64::INFINITY,
        final_error: (0.0, 0.0),
        brake_cycles: 0,
        guard_stops: 0,
        robot_path: vec![],
        ped_paths: vec![],
        cycle_log: vec![],
        trolley: truth,
        grasp,
    };
    let radius = lim.radius();
    let truth_of = |peds: &[Pedestrian]| peds.iter().map(|p| (p.p, p.v, p.radius)).collect::<Vec<_>>();
    if let Some(tr) = tracker.as_mut() {
        tr.observe(0.0, [pose.x, pose.y], truth_of(&peds));
    }
    for tick in 0..=max_ticks {
        let t = tick as f64 * cfg.control_dt;
        if tick % ticks_per_plan == 0 {
            // Perception: slowly varying error whose size shrinks with distance.
            let d = pose.distance(&truth);
            let f = (d / per.range).clamp(0.0, 1.0);
            let sp = per.sigma_pos_near + f * (per.sigma_pos_far - per.sigma_pos_near);
            let st = per.sigma_theta_near + f * (per.sigma_theta_far - per.sigma_theta_near);
            let rho = if first { 0.0 } else { per.correlation };
            let k = (1.0 - rho * rho).sqrt();
            err[0] = rho * err[0] + k * sp * world.normal();
            err[1] = rho * err[1] + k * sp * world.normal();
            err[2] = rho * err[2] + k * st * world.normal();
            first = false;
            let est = Pose2::new(truth.x + err[0], truth.y + err[1], wrap_angle(truth.theta + err[2]));
            let pedestrians = match (&mut tracker, cfg.blind_to_pedestrians) {
                (_, true) => vec![],
                (Some(tr), false) => tr.report(t, &scn.map),
                (None, false) => peds.iter().map(|p| p.track()).collect(),
            };
            let risk = SceneRisk {
                map: &scn.map,
                boxes: vec![trolley_obstacle(&est, &cfg.trolley).padded(cfg.trolley_margin)],
                pedestrians,
                now: t,
                robot_radius: radius,
                params: cfg.risk,
            };
            let state = RobotState { pose, v, w, t };
            let start = Instant::now();
            let plan = nav.plan(grasp_pose(&est, &cfg.trolley, scn.standoff), &state, &risk);
            ep.cycle_ms.push(start.elapsed().as_secs_f64() * 1e3);
            if cfg.record {
                ep.cycle_log.push((t, pose, v, plan.status, plan.rerooted));
            }
            match plan.status {
                PlanStatus::Reached => {
                    ep.exec_time = t;
                    let e = (pose.distance(&grasp), angle_diff(grasp.theta, pose.theta).abs());
                    ep.final_error = e;
                    let ok = e.0 <= cfg.success_tol.0 && e.1 <= cfg.success_tol.1;
                    ep.outcome = if ok { Outcome::Success } else { Outcome::Missed };
                    break;
                }
                PlanStatus::Unreachable | PlanStatus::NoGoal => {
                    ep.exec_time = t;
                    ep.outcome = Outcome::Unreachable;
                    break;
                }
                PlanStatus::Following => {}
                PlanStatus::NoSafeTrajectory => ep.brake_cycles += 1,
            }
        }
        if tick == max_ticks {
            break;
        }
        (v, w) = nav.control(&pose, v, w, t, cfg.control_dt);
        let next = propagate(&pose, v, w, cfg.control_dt);
        ep.path_length += next.distance(&pose);
        pose = next;
        step(&mut peds, cfg.control_dt, ([pose.x, pose.y], radius), &scn.map, scn.wrap);
        if let Some(tr) = tracker.as_mut() {
            tr.observe(t + cfg.control_dt, [pose.x, pose.y], truth_of(&peds));
        }
        if cfg.record {
            ep.robot_path.push(pose);
            ep.ped_paths.push(peds.iter().map(|p| p.p).collect());
        }
        let body = robot_box(&pose, &lim);
        let hit_static = body_hits_static(&pose, &lim, scn, &true_box);
        let mut hit_ped = false;
        for p in &peds {
            let gap = body.distance(p.p[0], p.p[1]) - p.radius;
            ep.min_ped_gap = ep.min_ped_gap.min(gap);
            hit_ped |= gap <= 0.0;
        }
        if hit_static || hit_ped {
            let standing = v.abs() < 1e-6 && w.abs() < 1e-6;
            ep.outcome = if standing && !hit_static { Outcome::HitStanding } else { Outcome::Collision };
            ep.exec_time = t + cfg.control_dt;
            break;
        }
    }
    ep.guard_stops = nav.guard_stops();
    if ep.outcome == Outcome::TimedOut {
        ep.final_error = (pose.distance(&grasp), angle_diff(grasp.theta, pose.theta).abs());
    }
    Ok(ep)
}
