//! The closed perception loop: the robot drives itself to the trolley on what
//! its camera sees. Every control tick (10 Hz of simulated time) the true pose
//! integrates the commanded (v, ω) within the kinematic limits and odometry
//! with noise is what the estimator gets. Every perception step the camera
//! image is rendered from the true pose with the simulated pedestrians drawn as
//! people; the caller runs the networks on it (the GPU step is not in this
//! crate) and hands back the idle trolleys it located, in the robot frame. The
//! world-frame MMAF refines the estimate, the grasp goal follows it, and the
//! shared plan→track cycle ([`Navigator`]) drives. Simulated time is decoupled
//! from compute time: a result is applied `latency` seconds of simulated time
//! after its image was taken (the measured compute time or a given one).
//!
//! Everything the robot knows is in its odometry frame, which starts equal to
//! the world frame and drifts with the odometry error.
use super::closed_loop::robot_box;
use super::pedestrians::{step, Pedestrian};
use super::scenario::{PedModel, PedSpec};
use super::tracking::{PedTracker, TrackingSpec};
use super::view_score::ViewScore;
use crate::eval::scene::Condition;
use crate::synth::approach::ApproachSequence;
use crate::synth::render::{render, Rendered};
use crate::synth::scene::{PropKind, Scene, SynthConfig};
use hpps::error::Result;
use hpps::filter::{MmafParams, WorldFilter};
use hpps::planner::{
    grasp_pose, propagate, trolley_obstacle, Navigator, OccupancyMap, Plan, PlanStatus, PlannerKind, PlannerParams,
    RiskParams, RobotLimits, RobotState, SceneRisk, TrackerGains,
};
use hpps::pose::{angle_diff, Pose2};
use hpps::rng::Rng;

/// Wheel odometry error: a scale error and a yaw drift per metre drawn once per
/// episode, plus white noise on every control-tick increment while the wheels turn
/// (standard deviations); a robot standing still reads no motion.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct OdometrySpec {
    /// Scale error of the distance travelled (relative, 1σ).
    pub scale: f64,
    /// Yaw drift per metre driven (rad/m, 1σ).
    pub yaw_per_metre: f64,
    /// White noise on each tick's translation (m, 1σ).
    pub step_translation: f64,
    /// White noise on each tick's rotation (rad, 1σ).
    pub step_yaw: f64,
}

impl Default for OdometrySpec {
    fn default() -> Self {
        OdometrySpec {
            scale: 0.01,
            yaw_per_metre: 0.005,
            step_translation: 0.002,
            step_yaw: 0.002,
        }
    }
}

/// How long a perception result takes to arrive, in simulated time.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Latency {
    /// The compute time the caller measured for that frame.
    Measured,
    /// A fixed delay (s), whatever the device took.
    Fixed(f64),
}

/// Settings of one approach.
#[derive(Clone, Debug)]
pub struct LoopConfig {
    /// Planner settings, its cycle `dt` included.
    pub planner: PlannerParams,
    /// Which planner drives.
    pub kind: PlannerKind,
    /// Robot body and speed and acceleration limits.
    pub limits: RobotLimits,
    /// Pedestrian risk settings of the planner.
    pub risk: RiskParams,
    /// Kanayama tracker gains.
    pub gains: TrackerGains,
    /// Control (tracker, physics, odometry) period, s of simulated time.
    pub control_dt: f64,
    /// Camera frames per second of simulated time.
    pub perception_hz: f64,
    /// When a perception result arrives after its image.
    pub latency: Latency,
    /// Wheel odometry error.
    pub odometry: OdometrySpec,
    /// How pedestrians reach the planner (noise, latency, misses, range).
    pub tracking: TrackingSpec,
    /// The world-frame MMAF that refines the trolley estimate.
    pub mmaf: MmafParams,
    /// Handle edge → robot centre at the grasp pose (m).
    pub standoff: f64,
    /// Extra room (m) the planner keeps around the estimated trolley.
    pub trolley_margin: f64,
    /// Progressive perception's slow band: while the estimated trolley is between
    /// `mmaf.min_range` and this far (m, robot centre to trolley centre), the robot drives
    /// no faster than [`LoopConfig::look_speed`]. The views from there are the best ones
    /// (the view table of `hpps sim-approach`), and at full speed with a result a second
    /// the band gave the filter one or two of them.
    pub look_range: f64,
    /// Top speed (m/s) in the slow band ([`LoopConfig::look_range`]); the robot's own
    /// `limits.v_max` or more turns the band off.
    pub look_speed: f64,
    /// Simulated seconds before the episode is given up.
    pub time_limit: f64,
    /// Simulated seconds the estimated goal must stay unreachable before the robot gives
    /// up; until then it holds and keeps looking. A first estimate can be wrong (a 180° flip
    /// from afar puts the grasp pose inside the occupied trolley beside it), and later views
    /// correct it.
    pub unreachable_patience: f64,
    /// Docked: within this distance (m) and heading (rad) of the true grasp pose.
    pub dock_tol: (f64, f64),
    /// What hides the trolley: nothing; the two people standing on the line of
    /// sight; or those and the occupied trolley beside it.
    pub condition: Condition,
}

impl Default for LoopConfig {
    fn default() -> Self {
        LoopConfig {
            // Tighter goal tolerances than the planner's defaults: the final
            // manoeuvre reaches them, and docking needs them.
            planner: PlannerParams { goal_tol: 0.05, goal_tol_theta: 0.04, ..Default::default() },
            kind: PlannerKind::MultiRiskRrt,
            limits: RobotLimits::default(),
            risk: RiskParams::default(),
            gains: TrackerGains::default(),
            control_dt: 0.1,
            perception_hz: 2.5,
            latency: Latency::Measured,
            odometry: OdometrySpec::default(),
            tracking: TrackingSpec::default(),
            mmaf: MmafParams::default(),
            standoff: 0.55,
            trolley_margin: 0.1,
            look_range: 3.0,
            look_speed: 0.3,
            time_limit: 90.0,
            unreachable_patience: 5.0,
            dock_tol: (0.10, 5f64.to_radians()),
            condition: Condition::OccupiedTrolley,
        }
    }
}

/// What the caller's networks found in one image: the idle trolleys located,
/// each in the robot base frame, and the compute time it took.
#[derive(Clone, Debug, Default)]
pub struct Seen {
    /// Idle trolley poses in the robot base frame at capture time.
    pub idle: Vec<Pose2>,
    /// Compute time of the perception step, ms (used with [`Latency::Measured`]).
    pub compute_ms: f64,
}

/// How the approach ended.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum LoopOutcome {
    /// Not over yet.
    Running,
    /// Stopped at the goal within `dock_tol` of the true grasp pose.
    Docked,
    /// Stopped at the estimated goal, but off the true grasp pose.
    Missed,
    /// The moving robot touched someone or something.
    Collision,
    /// Someone walked into the robot while it stood still.
    HitStanding,
    /// Still short of the goal at the time limit.
    TimedOut,
    /// The planner found the estimated goal unreachable.
    Unreachable,
}

impl LoopOutcome {
    /// Name for reports (kebab-case).
    pub fn name(&self) -> &'static str {
        match self {
            LoopOutcome::Running => "running",
            LoopOutcome::Docked => "docked",
            LoopOutcome::Missed => "missed",
            LoopOutcome::Collision => "collision",
            LoopOutcome::HitStanding => "hit-standing",
            LoopOutcome::TimedOut => "timed-out",
            LoopOutcome::Unreachable => "unreachable",
        }
    }
}

/// One perception result waiting for its (simulated) arrival.
struct Pending {
    due: f64,
    odom_at_capture: Pose2,
    seen: Seen,
}

/// The whole episode's state; drive it with [`ApproachLoop::camera_due`],
/// [`ApproachLoop::deliver`] and [`ApproachLoop::tick`].
pub struct ApproachLoop {
    /// The episode's settings.
    pub cfg: LoopConfig,
    /// Renderer settings (camera, trolley model, sensor noise).
    pub synth: SynthConfig,
    /// The static scene (people are re-placed from `peds` for every frame).
    pub scene: Scene,
    /// The robot's map: the room with pillars and barriers as obstacles (world frame, 5 cm cells).
    pub map: OccupancyMap,
    /// True pose of the idle target trolley (world frame).
    pub target_truth: Pose2,
    /// True grasp pose of the target, which docking is judged against.
    pub grasp_truth: Pose2,
    /// Obstacles the robot knows from its map: the occupied trolley.
    pub known_boxes: Vec<hpps::planner::BoxObstacle>,
    /// Simulated time, s.
    pub t: f64,
    /// True robot pose (world frame).
    pub pose: Pose2,
    /// The robot pose as odometry has it (odometry frame).
    pub odom: Pose2,
    /// Current linear speed, m/s.
    pub v: f64,
    /// Current angular speed, rad/s (CCW positive).
    pub w: f64,
    /// Simulated pedestrians (world frame).
    pub peds: Vec<Pedestrian>,
    /// Scene person index of each pedestrian.
    ped_person: Vec<usize>,
    /// The plan→track cycle.
    pub nav: Navigator,
    /// The MMAF over the located target, kept in the odometry frame.
    pub filter: WorldFilter,
    /// Current trolley estimate (odometry frame), once there is one.
    pub estimate: Option<Pose2>,
    /// The latest planning cycle's result.
    pub last_plan: Option<Plan>,
    /// [`LoopOutcome::Running`] until the episode ends.
    pub outcome: LoopOutcome,
    /// Distance driven, m.
    pub path_length: f64,
    /// Camera frames delivered.
    pub frames: usize,
    /// Frames whose result updated the estimate.
    pub frames_located: usize,
    /// Simulated latency of each delivered frame, ms.
    pub latencies_ms: Vec<f64>,
    /// Closest gap between the robot body and any pedestrian so far, m.
    pub min_ped_gap: f64,
    /// Every delivered view of the target scored against the truth at capture.
    pub views: Vec<ViewScore>,
    tracker: PedTracker,
    /// Since when the estimated goal has been unreachable, if it is.
    unreachable_since: Option<f64>,
    pending: Option<Pending>,
    next_capture: f64,
    tick: u64,
    rng: Rng,
    odo_scale: f64,
    odo_drift: f64,
}

/// The robot-frame → odometry-frame transform error: odom ∘ true⁻¹.
fn odom_from_world(odom: &Pose2, truth: &Pose2) -> Pose2 {
    odom.compose(&truth.inverse())
}

impl ApproachLoop {
    /// The approach scene of `seed` (an idle trolley partly hidden by two
    /// people, an occupied one beside it, a pedestrian crossing, pillars), the
    /// robot at the origin facing the trolley.
    pub fn new(synth: &SynthConfig, cfg: LoopConfig, seed: u64) -> Result<Self> {
        let seq = ApproachSequence::new(synth, 2, seed)?;
        let mut scene = seq.scene.clone();
        let mut walker = seq.walker;
        if cfg.condition != Condition::OccupiedTrolley {
            // The occupied trolley was added after the target.
            scene.trolleys.truncate(seq.distractor.max(seq.target + 1));
        }
        if cfg.condition == Condition::NoOcclusion {
            // The two people on the line of sight are the first two; the walker stays.
            scene.people.drain(0..2);
            walker = walker.map(|(i, v)| (i - 2, v));
        }
        let target_truth = scene.trolleys[seq.target].pose;
        let grasp_truth = grasp_pose(&target_truth, &synth.model, cfg.standoff);
        let [x0, x1] = scene.room.x_range;
        let [y0, y1] = scene.room.y_range;
        let res = 0.05;
        // Pillars and barriers as map obstacles (footprints from the prop meshes).
        let props = scene.props.clone();
        let map = OccupancyMap::from_fn(
            ((x1 - x0) as f64 / res) as usize,
            ((y1 - y0) as f64 / res) as usize,
            res,
            [x0 as f64, y0 as f64],
            |x, y| {
                props.iter().any(|p| {
                    let (dx, dy) = (x - p.x as f64, y - p.y as f64);
                    match p.kind {
                        PropKind::Pillar => dx.abs() < 0.35 && dy.abs() < 0.35,
                        PropKind::Barrier { belt } => {
                            let (s, c) = (p.yaw as f64).sin_cos();
                            let (lx, ly) = (c * dx + s * dy, -s * dx + c * dy);
                            lx.abs() < 0.5 * belt as f64 + 0.2 && ly.abs() < 0.15
                        }
                    }
                })
            },
        );
        let known_boxes =
            scene.trolleys.get(seq.distractor).map(|t| trolley_obstacle(&t.pose, &synth.model)).into_iter().collect();
        let mut peds = vec![];
        let mut ped_person = vec![];
        for (i, p) in scene.people.iter().enumerate() {
            let vel = match walker {
                Some((wi, v)) if wi == i => [v[0] as f64, v[1] as f64],
                _ => [0.0, 0.0],
            };
            let moving = vel != [0.0, 0.0];
            let spec = PedSpec {
                position: [p.x as f64, p.y as f64],
                velocity: vel,
                model: if moving { PedModel::Constant } else { PedModel::Social },
                waypoints: vec![],
                speed: 1.0,
                radius: 0.3,
                start_time: 0.0,
            };
            peds.push(Pedestrian::from_spec(&spec));
            ped_person.push(i);
        }
        let pose = seq.robot_poses[0];
        let mut rng = Rng::new(seed ^ 0x5EED_A11C_E000_0001);
        let o = cfg.odometry;
        let odo_scale = 1.0 + o.scale * rng.normal();
        let odo_drift = o.yaw_per_metre * rng.normal();
        let nav = Navigator::new(cfg.kind, cfg.planner.clone(), cfg.limits, cfg.gains, seed)?;
        let filter = WorldFilter::new(cfg.mmaf);
        let tracker = PedTracker::new(cfg.tracking, seed);
        Ok(ApproachLoop {
            synth: synth.clone(),
            scene,
            map,
            target_truth,
            grasp_truth,
            known_boxes,
            t: 0.0,
            pose,
            odom: pose,
            v: 0.0,
            w: 0.0,
            peds,
            ped_person,
            nav,
            filter,
            estimate: None,
            last_plan: None,
            outcome: LoopOutcome::Running,
            path_length: 0.0,
            frames: 0,
            frames_located: 0,
            latencies_ms: vec![],
            min_ped_gap: f64::INFINITY,
            views: vec![],
            tracker,
            unreachable_since: None,
            pending: None,
            next_capture: 0.0,
            tick: 0,
            rng,
            odo_scale,
            odo_drift,
            cfg,
        })
    }

    /// Whether the episode has ended.
    pub fn done(&self) -> bool {
        self.outcome != LoopOutcome::Running
    }

    /// The scene as the camera sees it now: people where the simulation has them.
    pub fn scene_now(&self) -> Scene {
        let mut s = self.scene.clone();
        for (p, &i) in self.peds.iter().zip(&self.ped_person) {
            let q = &mut s.people[i];
            q.x = p.p[0] as f32;
            q.y = p.p[1] as f32;
            let sp = p.v[0].hypot(p.v[1]);
            if sp > 0.05 {
                q.yaw = p.v[1].atan2(p.v[0]) as f32;
                q.style.phase += (sp * self.t * 5.0) as f32;
            }
        }
        s.noise_seed = self.scene.noise_seed ^ self.tick;
        s
    }

    /// When a camera frame is due (and no earlier one is still being
    /// processed), the image rendered from the robot's true pose.
    pub fn camera_due(&mut self) -> Option<Rendered> {
        if self.done() || self.pending.is_some() || self.t + 1e-9 < self.next_capture {
            return None;
        }
        self.next_capture = self.t + 1.0 / self.cfg.perception_hz;
        Some(render(&self.synth, &self.scene_now(), &self.pose))
    }

    /// Hands back what the networks found in the image of the last
    /// [`ApproachLoop::camera_due`]; it takes effect after the latency.
    pub fn deliver(&mut self, seen: Seen) {
        let lat = match self.cfg.latency {
            Latency::Measured => seen.compute_ms / 1e3,
            Latency::Fixed(s) => s,
        };
        self.frames += 1;
        self.latencies_ms.push(lat * 1e3);
        self.views.push(ViewScore::new(&self.pose.inverse().compose(&self.target_truth), &seen.idle));
        self.pending = Some(Pending { due: self.t + lat, odom_at_capture: self.odom, seen });
    }

    /// Applies a perception result that has arrived.
    fn apply_pending(&mut self) {
        let Some(p) = self.pending.take_if(|p| p.due <= self.t + 1e-9) else {
            return;
        };
        let prior = self.estimate;
        let hint = p.odom_at_capture.compose(&Pose2::new(7.0, 0.0, 0.0));
        let pick = p.seen.idle.iter().map(|q| p.odom_at_capture.compose(q)).min_by(|a, b| {
            let r = prior.unwrap_or(hint);
            a.distance(&r).total_cmp(&b.distance(&r))
        });
        if let Some(world) = pick {
            // A far-off detection is another idle trolley, not the target.
            if prior.is_none_or(|e| world.distance(&e) < 1.5) {
                self.frames_located += 1;
                self.estimate = Some(self.filter.push(p.odom_at_capture.inverse().compose(&world), p.odom_at_capture));
            }
        }
    }

    /// One control tick: new perception applied, a planning cycle when due,
    /// the robot moved, people moved, collisions and the end checked.
    pub fn tick(&mut self) {
        if self.done() {
            return;
        }
        let c = self.cfg.clone();
        let dt = c.control_dt;
        self.apply_pending();
        let ticks_per_plan = (c.planner.dt / dt).round().max(1.0) as u64;
        if self.tick.is_multiple_of(ticks_per_plan) {
            if let Some(est) = self.estimate {
                let to_odom = odom_from_world(&self.odom, &self.pose);
                let peds: Vec<_> = self
                    .tracker
                    .report(self.t, &self.map)
                    .into_iter()
                    .map(|mut q| {
                        let [x, y] = to_odom.transform_point([q.x, q.y]);
                        let (s, co) = to_odom.theta.sin_cos();
                        (q.vx, q.vy) = (co * q.vx - s * q.vy, s * q.vx + co * q.vy);
                        (q.x, q.y) = (x, y);
                        q
                    })
                    .collect();
                let mut boxes = vec![trolley_obstacle(&est, &self.synth.model).padded(c.trolley_margin)];
                boxes.extend(
                    self.known_boxes
                        .iter()
                        .map(|b| hpps::planner::BoxObstacle { pose: to_odom.compose(&b.pose), ..*b }),
                );
                let risk = SceneRisk {
                    map: &self.map,
                    boxes,
                    pedestrians: peds,
                    now: self.t,
                    robot_radius: c.limits.radius(),
                    params: c.risk,
                };
                let range = self.odom.distance(&est);
                let slow = range > c.mmaf.min_range && range <= c.look_range;
                self.nav.set_speed_cap(slow.then_some(c.look_speed));
                let state = RobotState { pose: self.odom, v: self.v, w: self.w, t: self.t };
                let plan = self.nav.plan(grasp_pose(&est, &self.synth.model, c.standoff), &state, &risk);
                let status = plan.status;
                self.last_plan = Some(plan);
                match status {
                    PlanStatus::Reached => {
                        let (ep, eh) = self.final_error();
                        let ok = ep <= c.dock_tol.0 && eh <= c.dock_tol.1;
                        self.outcome = if ok { LoopOutcome::Docked } else { LoopOutcome::Missed };
                        return;
                    }
                    PlanStatus::Unreachable => {
                        let since = *self.unreachable_since.get_or_insert(self.t);
                        if self.t - since >= c.unreachable_patience {
                            self.outcome = LoopOutcome::Unreachable;
                            return;
                        }
                    }
                    _ => self.unreachable_since = None,
                }
            }
        }
        if self.t >= c.time_limit {
            self.outcome = LoopOutcome::TimedOut;
            return;
        }
        // Before the first estimate the robot waits (the tracker brakes without a trajectory).
        (self.v, self.w) = self.nav.control(&self.odom, self.v, self.w, self.t, dt);
        let next = propagate(&self.pose, self.v, self.w, dt);
        let ds = next.distance(&self.pose);
        self.path_length += ds;
        self.pose = next;
        // Encoders count wheel turns: a robot standing still reads no motion.
        if self.v != 0.0 || self.w != 0.0 {
            let o = c.odometry;
            let dv = self.v * self.odo_scale + o.step_translation * self.rng.normal() / dt;
            let dw = self.w + self.odo_drift * self.v + o.step_yaw * self.rng.normal() / dt;
            self.odom = propagate(&self.odom, dv, dw, dt);
        }
        step(&mut self.peds, dt, ([self.pose.x, self.pose.y], c.limits.radius()), &self.map, false);
        self.t += dt;
        self.tick += 1;
        let people = self.peds.iter().map(|p| (p.p, p.v, p.radius)).collect();
        self.tracker.observe(self.t, [self.pose.x, self.pose.y], people);
        self.check_collision();
    }

    fn check_collision(&mut self) {
        let lim = self.cfg.limits;
        let body = robot_box(&self.pose, &lim);
        let mut hit_ped = false;
        for p in &self.peds {
            let gap = body.distance(p.p[0], p.p[1]) - p.radius;
            self.min_ped_gap = self.min_ped_gap.min(gap);
            hit_ped |= gap <= 0.0;
        }
        let (hl, hw) = (0.5 * lim.length, 0.5 * lim.width);
        let corners = [[hl, hw], [hl, -hw], [-hl, hw], [-hl, -hw], [hl, 0.0], [0.0, hw], [0.0, -hw], [-hl, 0.0]];
        let target = trolley_obstacle(&self.target_truth, &self.synth.model);
        let hit_static = corners.iter().any(|&q| {
            let [x, y] = self.pose.transform_point(q);
            self.map.cell(x, y) != hpps::planner::Cell::Free
                || target.distance(x, y) <= 0.0
                || self.known_boxes.iter().any(|b| b.distance(x, y) <= 0.0)
        });
        if hit_static || hit_ped {
            let standing = self.v.abs() < 1e-6 && self.w.abs() < 1e-6;
            self.outcome = if standing && !hit_static { LoopOutcome::HitStanding } else { LoopOutcome::Collision };
        }
    }

    /// Position (m) and heading (rad) error of the robot against the true grasp pose.
    pub fn final_error(&self) -> (f64, f64) {
        (self.pose.distance(&self.grasp_truth), angle_diff(self.grasp_truth.theta, self.pose.theta).abs())
    }

    /// How far (m, rad) the grasp pose of the current estimate (world frame, odometry drift
    /// undone) is from the true grasp pose: the perception share of [`ApproachLoop::final_error`];
    /// the rest is the final manoeuvre's goal tolerance. None before the first estimate.
    pub fn estimate_grasp_error(&self) -> Option<(f64, f64)> {
        let g = grasp_pose(&self.estimate_world()?, &self.synth.model, self.cfg.standoff);
        Some((g.distance(&self.grasp_truth), angle_diff(self.grasp_truth.theta, g.theta).abs()))
    }

    /// The estimated trolley in the world frame (undoing the odometry drift), for drawing and errors.
    pub fn estimate_world(&self) -> Option<Pose2> {
        let to_world = odom_from_world(&self.odom, &self.pose).inverse();
        self.estimate.map(|e| to_world.compose(&e))
    }

    /// Runs the whole approach with `perceive` as the GPU step, calling
    /// `on_frame` after every delivered camera frame (for drawing).
    pub fn run<E>(
        &mut self,
        mut perceive: impl FnMut(&Rendered) -> std::result::Result<Seen, E>,
        mut on_frame: impl FnMut(&ApproachLoop, &Rendered) -> std::result::Result<(), E>,
    ) -> std::result::Result<LoopOutcome, E> {
        while !self.done() {
            if let Some(img) = self.camera_due() {
                let seen = perceive(&img)?;
                self.deliver(seen);
                on_frame(self, &img)?;
            }
            self.tick();
        }
        Ok(self.outcome)
    }
}
