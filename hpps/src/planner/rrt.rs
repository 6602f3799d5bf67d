//! The planner: one time-indexed risk-aware RRT over unicycle controls, with
//! either Risk-RRT's window sampling or Multi-Risk-RRT's sub-trees and
//! Gaussian-mixture sampling. One call to [`Planner::plan`] is one cycle:
//! re-root (or re-initialise), refresh every node's risk, grow a fixed number
//! of iterations, and return the best trajectory toward the goal.
use super::dist;
use super::dock::dock_controls;
use super::kinematics::{control_window, propagate, RobotLimits};
use super::navfield::NavField;
use super::params::{PlannerKind, PlannerParams};
use super::risk::RiskField;
use super::subtrees::{Forest, Heuristic};
use super::tree::{full_mask, motion_dir, Node, Tree};
use crate::error::Result;
use crate::pose::{angle_diff, Pose2};
use crate::rng::Rng;

/// The robot's measured state at the start of a cycle.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RobotState {
    /// Pose in the map frame.
    pub pose: Pose2,
    /// Forward speed, m/s.
    pub v: f64,
    /// Turn rate, rad/s, CCW.
    pub w: f64,
    /// Absolute time, seconds.
    pub t: f64,
}

/// One step of a planned trajectory: the state at time `t`, reached with twist `(v, w)`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TrajPoint {
    /// Absolute time, seconds.
    pub t: f64,
    /// Pose at `t`, map frame.
    pub pose: Pose2,
    /// Forward speed that led here, m/s.
    pub v: f64,
    /// Turn rate that led here, rad/s, CCW.
    pub w: f64,
}

/// Outcome of one planning cycle.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum PlanStatus {
    /// The robot is at the goal (within the position and heading tolerances).
    Reached,
    /// A safe trajectory of at least one step is available.
    Following,
    /// No node beats standing still safely: the robot must brake and wait.
    NoSafeTrajectory,
    /// The goal lies inside an obstacle or is cut off from the robot by static obstacles.
    Unreachable,
    /// No goal was set.
    NoGoal,
}

/// Result of one cycle.
#[derive(Clone, Debug)]
pub struct Plan {
    /// What the cycle found.
    pub status: PlanStatus,
    /// Root first; empty unless `status` is `Following`.
    pub trajectory: Vec<TrajPoint>,
    /// Nodes in the rooted tree after growing.
    pub tree_size: usize,
    /// Whether this cycle kept the previous tree (re-rooted) rather than starting afresh.
    pub rerooted: bool,
}

#[derive(Clone, Copy)]
enum Target {
    Goal,
    Point([f64; 2]),
}

/// Risk-RRT / Multi-Risk-RRT planner. Deterministic for a given seed and input sequence.
pub struct Planner {
    kind: PlannerKind,
    params: PlannerParams,
    limits: RobotLimits,
    /// The robot's own top speed; `limits.v_max` is this or a cap below it.
    full_v_max: f64,
    rng: Rng,
    tree: Tree,
    goal: Option<Pose2>,
    path: Vec<u32>,
    best_pos: Option<[f64; 2]>,
    forest: Forest,
    heuristic: Option<Heuristic>,
    forest_goal: Option<[f64; 2]>,
    reachable: Option<bool>,
    /// Goal position the reachability answer is for.
    reach_goal: [f64; 2],
    /// Heuristic segment the root is on; nodes are scored on it and the next one.
    h_seg: usize,
    /// End node of the previous trajectory in the current tree, if it survived:
    /// it was brake-safe, so it stays a fallback when nothing better is.
    prev_end: Option<u32>,
    norm: f64,
    /// Since when (planner time) the robot has stayed within [`STILL_RADIUS`] of where it
    /// was then (turning and creeping count as staying): [`PlannerParams::recovery_after`]
    /// counts from here.
    still_since: Option<(f64, [f64; 2])>,
    /// The recovery of a stuck robot, while it lasts.
    recovery: Option<Recovery>,
}

/// A robot that has moved less than this (m) counts as standing for the recovery.
const STILL_RADIUS: f64 = 0.3;
/// The recovery ends once the robot's cost-to-go on the navigation field has fallen this
/// much (m) below where it started: out of the local minimum, not just a step from it.
const RECOVERY_PROGRESS: f64 = 1.0;

/// What a stuck robot plans with ([`Planner::find_path`]): the navigation field toward the
/// goal as cost-to-go, and the field's value where the recovery started.
struct Recovery {
    field: NavField,
    entry: f64,
    /// The point [`RECOVERY_AIM`] down the field from the robot, which nodes are to face.
    aim: [f64; 2],
}

/// How far down the navigation field (m) the recovering robot aims.
const RECOVERY_AIM: f64 = 0.5;

fn xy(p: &Pose2) -> [f64; 2] {
    [p.x, p.y]
}

/// Angle (rad) between the unit vector `dir` and the vector `d` of length `len`.
fn angle_to(dir: [f64; 2], d: [f64; 2], len: f64) -> f64 {
    if len < 1e-9 {
        return 0.0;
    }
    ((dir[0] * d[0] + dir[1] * d[1]) / len).clamp(-1.0, 1.0).acos()
}

impl Planner {
    /// A planner with validated parameters; `seed` fixes all its random draws.
    pub fn new(kind: PlannerKind, params: PlannerParams, limits: RobotLimits, seed: u64) -> Result<Self> {
        params.validate()?;
        limits.validate()?;
        Ok(Planner {
            kind,
            params,
            limits,
            full_v_max: limits.v_max,
            rng: Rng::new(seed),
            tree: Tree::default(),
            goal: None,
            path: vec![],
            best_pos: None,
            forest: Forest::default(),
            heuristic: None,
            forest_goal: None,
            reachable: None,
            reach_goal: [f64::NAN, f64::NAN],
            h_seg: 0,
            prev_end: None,
            norm: 1.0,
            still_since: None,
            recovery: None,
        })
    }

    /// Which planner this is.
    pub fn kind(&self) -> PlannerKind {
        self.kind
    }
    /// The tunables it was built with.
    pub fn params(&self) -> &PlannerParams {
        &self.params
    }
    /// The robot's velocity, acceleration and body limits.
    pub fn limits(&self) -> &RobotLimits {
        &self.limits
    }
    /// Caps the linear speed below the robot's own top speed (`None` lifts it), e.g. where
    /// the camera's views are best and the approach should give it more of them. A lower
    /// cap drops the tree, whose faster nodes the robot would otherwise keep following; it
    /// then brakes to the cap at its acceleration limit ([`RobotLimits::clamp_command`]).
    /// Returns whether the top speed went down.
    pub fn set_speed_cap(&mut self, cap: Option<f64>) -> bool {
        let v = cap.map_or(self.full_v_max, |c| c.clamp(0.0, self.full_v_max));
        let lowered = v < self.limits.v_max - 1e-9;
        if lowered {
            self.tree = Tree::default();
            self.path.clear();
            self.prev_end = None;
        }
        self.limits.v_max = v;
        lowered
    }
    /// The rooted tree (index 0 is the root).
    pub fn tree(&self) -> &Tree {
        &self.tree
    }
    /// Multi-Risk-RRT's sub-trees.
    pub fn forest(&self) -> &Forest {
        &self.forest
    }
    /// The current heuristic path, if the goal tree has met the rooted tree.
    pub fn heuristic(&self) -> Option<&Heuristic> {
        self.heuristic.as_ref()
    }
    /// The current goal, if one was set.
    pub fn goal(&self) -> Option<Pose2> {
        self.goal
    }

    /// Sets or refines the goal (e.g. a new grasp pose from a refined trolley
    /// pose). The tree is kept: its nodes are time-indexed states that do not
    /// depend on the goal. Multi-Risk-RRT's goal tree restarts when the goal has
    /// moved by more than `multi.goal_moved`.
    pub fn set_goal(&mut self, goal: Pose2) {
        let moved = self.goal.is_none_or(|g| g.distance(&goal) > 1e-6 || angle_diff(g.theta, goal.theta).abs() > 1e-6);
        if !moved {
            return;
        }
        self.goal = Some(goal);
        // Re-check reachability (a flood fill) only when the goal moved noticeably.
        let moved_by = dist(self.reach_goal, xy(&goal));
        if moved_by.is_nan() || moved_by > 0.5 * self.params.goal_tol {
            self.reachable = None;
        }
        let far = self.forest_goal.is_none_or(|g| dist(g, xy(&goal)) > self.params.multi.goal_moved);
        if self.kind == PlannerKind::MultiRiskRrt && far {
            self.forest = Forest::default();
            self.forest.reset_goal(xy(&goal));
            self.forest_goal = Some(xy(&goal));
            self.heuristic = None;
        }
    }

    /// Whether `pose` is within the goal tolerances.
    pub fn at_goal(&self, pose: &Pose2) -> bool {
        self.goal.is_some_and(|g| {
            g.distance(pose) <= self.params.goal_tol
                && angle_diff(g.theta, pose.theta).abs() <= self.params.goal_tol_theta
        })
    }

    /// One planning cycle from the measured robot state.
    pub fn plan(&mut self, state: &RobotState, risk: &dyn RiskField) -> Plan {
        let done = |status, tree_size| Plan { status, trajectory: vec![], tree_size, rerooted: false };
        let Some(goal) = self.goal else {
            return done(PlanStatus::NoGoal, 0);
        };
        if self.at_goal(&state.pose) {
            return done(PlanStatus::Reached, self.tree.len());
        }
        if self.reachable.is_none() {
            let ok =
                risk.static_risk(goal.x, goal.y) <= self.params.threshold && risk.reachable(xy(&state.pose), xy(&goal));
            self.reachable = Some(ok);
            self.reach_goal = xy(&goal);
        }
        if self.reachable == Some(false) {
            self.tree = Tree::default();
            self.path.clear();
            return done(PlanStatus::Unreachable, 0);
        }
        let rerooted = self.update(state, risk);
        self.update_recovery(state, &goal, risk);
        self.update_progress(risk);
        self.norm = dist(xy(&self.tree.nodes[0].pose), xy(&goal)).max(1.0);
        self.add_dock_branch(&goal, risk);
        // `iterations` counts rooted-tree extensions. Multi-Risk-RRT samples
        // that only feed the sub-trees are extra (at most 3 per extension), so
        // that both planners grow the rooted tree equally often.
        let mut extensions = 0;
        let mut samples = 0;
        while extensions < self.params.iterations && samples < 4 * self.params.iterations {
            if self.tree.len() >= self.params.max_nodes {
                break;
            }
            samples += 1;
            let extended = match self.kind {
                PlannerKind::RiskRrt => {
                    self.grow_risk_rrt(risk);
                    true
                }
                PlannerKind::MultiRiskRrt => self.grow_multi(risk),
            };
            extensions += extended as usize;
        }
        let mut plan = self.find_path(risk);
        plan.rerooted = rerooted;
        plan
    }

    /// Re-roots on the trajectory node matching the current time when the robot
    /// is on track; otherwise starts a new tree at the measured state. Then
    /// refreshes every node's risk with the newest predictions.
    fn update(&mut self, state: &RobotState, risk: &dyn RiskField) -> bool {
        let nc = self.params.nv * self.params.nw;
        let mut keep = false;
        let half = 0.5 * self.params.dt;
        if let Some(&id) = self.path.iter().find(|&&id| (self.tree.nodes[id as usize].t - state.t).abs() < half) {
            let n = &self.tree.nodes[id as usize];
            // A node at the goal with the robot not there is not "on track": kept, the tree
            // would believe the goal reached and plan to stand where tracking left the robot.
            let on_track = n.pose.distance(&state.pose) < self.params.on_track_tol
                && angle_diff(n.pose.theta, state.pose.theta).abs() < 0.5
                && (!self.at_goal(&n.pose) || self.at_goal(&state.pose));
            if on_track {
                let end = self.path.last().copied();
                self.prev_end = end;
                if id != 0 {
                    let map = self.tree.reroot(id);
                    self.prev_end = end.and_then(|e| (map[e as usize] != super::tree::NONE).then_some(map[e as usize]));
                }
                keep = true;
            }
        }
        // Standing still where the last cycle left the root (it found nothing
        // safe to do): keep the tree and delay it by the elapsed time, so the
        // search accumulates while the robot waits instead of restarting.
        if !keep && self.path.len() == 1 && !self.tree.is_empty() {
            let r = &self.tree.nodes[0];
            let still = |v: f64, w: f64| v.abs() < 1e-6 && w.abs() < 1e-6;
            // A full tree cannot grow: start afresh rather than wait on it forever.
            if still(r.v, r.w)
                && still(state.v, state.w)
                && self.tree.len() < self.params.max_nodes
                && r.pose.distance(&state.pose) < 0.02
                && angle_diff(r.pose.theta, state.pose.theta).abs() < 0.02
            {
                let shift = state.t - r.t;
                for n in self.tree.nodes.iter_mut() {
                    n.t += shift;
                }
                keep = true;
            }
        }
        if !keep {
            self.prev_end = None;
            self.tree = Tree::with_root(Node::root(state.pose, state.v, state.w, state.t, nc));
        }
        self.path.clear();
        self.refresh_risk(risk);
        keep
    }

    /// Near the goal, adds the turn–drive–turn manoeuvre from the root as a
    /// chain of nodes when it is free and the tree holds no free node at the
    /// goal yet; [`Planner::find_path`] then prefers it like any node at the goal.
    fn add_dock_branch(&mut self, goal: &Pose2, risk: &dyn RiskField) {
        let p = &self.params;
        let th = self.free_th();
        let root = self.tree.nodes[0].clone();
        if root.pose.distance(goal) > p.dock_radius
            || self.tree.len() + p.max_depth as usize > p.max_nodes
            || self.tree.nodes.iter().skip(1).any(|n| n.risk <= th && self.at_goal(&n.pose) && self.at_rest(n))
        {
            return;
        }
        let tol = (p.goal_tol, p.goal_tol_theta);
        let Some(ctrls) = dock_controls(
            &RobotState { pose: root.pose, v: root.v, w: root.w, t: root.t },
            goal,
            &self.limits,
            p.dt,
            p.max_depth as usize,
            tol,
        ) else {
            return;
        };
        let nc = p.nv * p.nw;
        let mut chain: Vec<Node> = Vec::with_capacity(ctrls.len());
        for &(v, w) in &ctrls {
            let parent = chain.last().unwrap_or(&root);
            let pose = propagate(&parent.pose, v, w, p.dt);
            let mid = propagate(&parent.pose, v, w, 0.5 * p.dt);
            let t = parent.t + p.dt;
            let own = self.step_risk(parent, &pose, &mid, v, t, risk);
            let inherited = if chain.is_empty() { 0.0 } else { parent.risk };
            if own.max(inherited) > th {
                return;
            }
            chain.push(Node {
                pose,
                v,
                w,
                t,
                parent: 0,
                depth: parent.depth + 1,
                own_risk: own,
                risk: own.max(inherited),
                open: full_mask(nc),
                dir: motion_dir(&pose, v),
            });
        }
        let mut parent = 0u32;
        for mut n in chain {
            n.parent = parent;
            parent = self.tree.push(n);
        }
    }

    /// The free-node threshold (see [`Planner::step_risk`] for backing out of a margin).
    fn free_th(&self) -> f64 {
        self.params.threshold
    }

    /// Starts the recovery once the robot has stayed within [`STILL_RADIUS`] for
    /// `recovery_after` seconds, and ends it once the robot has made [`RECOVERY_PROGRESS`] on
    /// the field or the goal has moved.
    fn update_recovery(&mut self, state: &RobotState, goal: &Pose2, risk: &dyn RiskField) {
        let here = xy(&state.pose);
        if self.still_since.is_none_or(|(_, at)| dist(at, here) > STILL_RADIUS) {
            self.still_since = Some((state.t, here));
        }
        if let Some(r) = &self.recovery {
            let c = r.field.cost(here[0], here[1]);
            if dist(r.field.goal(), xy(goal)) > self.params.goal_tol || c <= r.entry - RECOVERY_PROGRESS {
                self.recovery = None;
            }
        }
        let stuck = self.still_since.is_some_and(|(t0, _)| state.t - t0 >= self.params.recovery_after);
        if stuck && self.recovery.is_none() {
            self.recovery = NavField::build(risk, xy(goal)).and_then(|field| {
                let entry = field.cost(here[0], here[1]);
                entry.is_finite().then_some(Recovery { field, entry, aim: here })
            });
        }
        if let Some(r) = &mut self.recovery {
            r.aim = r.field.ahead(here[0], here[1], RECOVERY_AIM);
        }
    }

    fn update_progress(&mut self, risk: &dyn RiskField) {
        let root = xy(&self.tree.nodes[0].pose);
        self.h_seg = self.heuristic.as_ref().map_or(0, |h| h.progress_segment(root, risk));
    }

    /// Risk of reaching `pose` (via `mid`) at `t` from `parent`. When the parent
    /// is already over the threshold (or was itself waived to it), a step that does
    /// not bring the robot closer to a static obstacle counts as just free, so it can
    /// back out of a wall's margin, turning on the spot first if it must; the waiver
    /// never covers pedestrians (it once let a robot inside a pedestrian's reach
    /// drive on into them) nor a place where the disc may touch a static obstacle.
    ///
    /// A step that does not slow down, at a speed [`Planner::occlusion_allows`] forbids at its
    /// end, has risk 1 (cruising on toward a corner is as fast as speeding up to it).
    fn step_risk(&self, parent: &Node, pose: &Pose2, mid: &Pose2, v: f64, t: f64, risk: &dyn RiskField) -> f64 {
        if self.params.occlusion && v.abs() >= parent.v.abs() - 1e-9 && !self.occlusion_allows(pose, v, risk) {
            return 1.0;
        }
        let half = 0.5 * self.params.dt;
        let own = risk.risk(pose.x, pose.y, t).max(risk.risk(mid.x, mid.y, t - half));
        let th = self.params.threshold;
        // `>=`: a waived parent holds exactly `th`, and its children must keep the waiver,
        // or a robot that overshot into the trolley's margin could never turn to leave it.
        if own > th && parent.own_risk >= th {
            // "Not closer" on the continuous estimate: the lower bound falls off in every
            // direction from a cell's centre, so on it every step out of the margin was closer.
            let c0 = risk.smooth_clearance(parent.pose.x, parent.pose.y);
            let c1 = risk.smooth_clearance(pose.x, pose.y).min(risk.smooth_clearance(mid.x, mid.y));
            let people = risk.dynamic_risk(pose.x, pose.y, t).max(risk.dynamic_risk(mid.x, mid.y, t - half));
            // Never into contact: where the disc may touch a static obstacle (from a
            // clearance that is a lower bound), even turning on the spot can put a corner of
            // the body into it. A box's margin is not contact.
            let contact = risk.contact(pose.x, pose.y) || risk.contact(mid.x, mid.y);
            if c1 >= c0 - 1e-9 && people <= th && !contact {
                return th;
            }
        }
        own
    }

    /// Whether the robot may drive at speed `v` (forward, or backward when negative) at
    /// `pose`: at most `occlusion_min_speed`, or braking at `a_max` after
    /// `occlusion_reaction` it is at rest before a person stepping into view at the nearest
    /// place ahead where one can be hidden, and walking at it at `occlusion_walk_speed`,
    /// reaches it: v·L + v²/2a + u·(L + v/a) ≤ gap. Corners beside or behind do not count:
    /// the robot is moving away from whoever steps out there.
    pub fn occlusion_allows(&self, pose: &Pose2, v: f64, risk: &dyn RiskField) -> bool {
        let s = v.abs();
        if s <= self.params.occlusion_min_speed {
            return true;
        }
        let (l, a, u) = (self.params.occlusion_reaction, self.limits.a_max, self.params.occlusion_walk_speed);
        let stop = s * l + s * s / (2.0 * a) + u * (l + s / a);
        let (sn, cs) = pose.theta.sin_cos();
        let dir = if v < 0.0 { [-cs, -sn] } else { [cs, sn] };
        risk.occlusion_gap(pose.x, pose.y, dir, stop) >= stop
    }

    /// Recomputes own and propagated risk of every node (parents come first).
    pub fn refresh_risk(&mut self, risk: &dyn RiskField) {
        let half = 0.5 * self.params.dt;
        for i in 0..self.tree.nodes.len() {
            let n = &self.tree.nodes[i];
            if i == 0 {
                let r = risk.risk(n.pose.x, n.pose.y, n.t);
                let n = &mut self.tree.nodes[0];
                n.own_risk = r;
                n.risk = 0.0;
                continue;
            }
            let p = &self.tree.nodes[n.parent as usize];
            let mid = propagate(&p.pose, n.v, n.w, half);
            let own = self.step_risk(p, &n.pose, &mid, n.v, n.t, risk);
            let inherited = if n.parent == 0 { 0.0 } else { p.risk };
            let n = &mut self.tree.nodes[i];
            n.own_risk = own;
            n.risk = own.max(inherited);
        }
    }

    fn goal_cost(&self, pose: &Pose2, dir: [f64; 2]) -> f64 {
        let Some(g) = self.goal else { return 0.0 };
        let p = xy(pose);
        let gd = [g.x - p[0], g.y - p[1]];
        let d = gd[0].hypot(gd[1]);
        // With a heuristic path, progress and the direction to face follow it
        // (toward the end of the nearest segment); otherwise the straight line.
        let a = (d / self.params.align_radius).clamp(0.0, 1.0);
        let to_goal = (1.0 - a) * angle_diff(g.theta, pose.theta).abs();
        // A stuck robot goes by the navigation field and faces the way it gives.
        if let Some(r) = &self.recovery {
            let way = [r.aim[0] - p[0], r.aim[1] - p[1]];
            let heading = a * angle_to(dir, way, way[0].hypot(way[1])) + to_goal;
            return r.field.cost(p[0], p[1]) / self.norm + self.params.rot_weight * heading;
        }
        let (togo, aim) = match &self.heuristic {
            Some(h) => h.to_go_and_aim(p, self.h_seg, self.params.multi.lambda),
            None => (d, [g.x, g.y]),
        };
        let ad = [aim[0] - p[0], aim[1] - p[1]];
        let heading = a * angle_to(dir, ad, ad[0].hypot(ad[1])) + to_goal;
        togo / self.norm + self.params.rot_weight * heading
    }

    fn point_cost(&self, pose: &Pose2, dir: [f64; 2], target: [f64; 2], bound: f64) -> f64 {
        let d = [target[0] - pose.x, target[1] - pose.y];
        let len = d[0].hypot(d[1]);
        let c = len / self.norm;
        if c >= bound {
            return c;
        }
        c + self.params.rot_weight * angle_to(dir, d, len)
    }

    fn cost(&self, pose: &Pose2, dir: [f64; 2], target: Target, bound: f64) -> f64 {
        match target {
            Target::Goal => self.goal_cost(pose, dir),
            Target::Point(p) => self.point_cost(pose, dir, p, bound),
        }
    }

    /// Extends the best candidate node with its best open control toward
    /// `target`; returns the new node's index. Risk-RRT (as in the reference
    /// implementation) picks the node by its cost to the *final goal*, a
    /// best-first search; Multi-Risk-RRT scores nodes against the sample
    /// (C_node = 1/(Cost(x_k, x_rand) + β·risk_k)).
    fn extend(&mut self, target: Target, risk: &dyn RiskField) -> Option<u32> {
        let p = &self.params;
        let th = self.free_th();
        let node_target = match self.kind {
            PlannerKind::RiskRrt => Target::Goal,
            PlannerKind::MultiRiskRrt => target,
        };
        let mut best: Option<usize> = None;
        let mut best_c = f64::INFINITY;
        for (i, n) in self.tree.nodes.iter().enumerate() {
            if n.open == 0 || n.depth >= p.max_depth || (i > 0 && n.risk > th) {
                continue;
            }
            let rc = p.risk_weight * if i == 0 { n.own_risk } else { n.risk };
            if rc >= best_c {
                continue;
            }
            let c = rc + self.cost(&n.pose, n.dir, node_target, best_c - rc);
            if c < best_c {
                best_c = c;
                best = Some(i);
            }
        }
        let bi = best?;
        let node = self.tree.nodes[bi].clone();
        let ctrls = control_window(&self.limits, node.v, node.w, p.dt, p.nv, p.nw);
        let open = node.open & full_mask(ctrls.len());
        let mut bk = None;
        let mut bc = f64::INFINITY;
        let mut bpose = node.pose;
        for (k, &(v, w)) in ctrls.iter().enumerate() {
            if open & (1u64 << k) == 0 {
                continue;
            }
            let q = propagate(&node.pose, v, w, p.dt);
            let c = self.cost(&q, motion_dir(&q, v), target, bc);
            if c < bc {
                bc = c;
                bk = Some(k);
                bpose = q;
            }
        }
        let Some(k) = bk else {
            self.tree.nodes[bi].open = 0;
            return None;
        };
        self.tree.nodes[bi].open = open & !(1u64 << k);
        let (v, w) = ctrls[k];
        let t = node.t + p.dt;
        let mid = propagate(&node.pose, v, w, 0.5 * p.dt);
        let own = self.step_risk(&node, &bpose, &mid, v, t, risk);
        let inherited = if bi == 0 { 0.0 } else { node.risk };
        let child = Node {
            pose: bpose,
            v,
            w,
            t,
            parent: bi as u32,
            depth: node.depth + 1,
            own_risk: own,
            risk: own.max(inherited),
            open: full_mask(p.nv * p.nw),
            dir: motion_dir(&bpose, v),
        };
        Some(self.tree.push(child))
    }

    fn uniform_in(&mut self, b: [f64; 4]) -> [f64; 2] {
        [self.rng.range(b[0], b[2]), self.rng.range(b[1], b[3])]
    }

    /// Risk-RRT: goal with probability `goal_bias`, else uniform in a window
    /// around the current best node, clipped to the map.
    fn grow_risk_rrt(&mut self, risk: &dyn RiskField) {
        if self.rng.uniform() < self.params.goal_bias {
            self.extend(Target::Goal, risk);
            return;
        }
        let c = self.best_pos.unwrap_or_else(|| xy(&self.tree.nodes[0].pose));
        let b = risk.bounds();
        let w = self.params.window;
        let win = [(c[0] - w).max(b[0]), (c[1] - w).max(b[1]), (c[0] + w).min(b[2]), (c[1] + w).min(b[3])];
        let x = self.uniform_in(win);
        self.extend(Target::Point(x), risk);
    }

    /// Nearest free node of the rooted tree: (index, distance).
    fn nearest_in_tree(&self, p: [f64; 2]) -> Option<(u32, f64)> {
        let th = self.free_th();
        let mut best: Option<(u32, f64)> = None;
        for (i, n) in self.tree.nodes.iter().enumerate() {
            if i > 0 && n.risk > th {
                continue;
            }
            let d2 = (n.pose.x - p[0]).powi(2) + (n.pose.y - p[1]).powi(2);
            if best.is_none_or(|(_, b)| d2 < b) {
                best = Some((i as u32, d2));
            }
        }
        best.map(|(i, d2)| (i, d2.sqrt()))
    }

    /// Multi-Risk-RRT's multiGrow: mixture/goal samples extend the rooted tree;
    /// uniform samples extend it when within λ, else grow or seed sub-trees.
    fn grow_multi(&mut self, risk: &dyn RiskField) -> bool {
        let m = self.params.multi.clone();
        let u = self.rng.uniform();
        let hr = if self.heuristic.is_some() { m.heuristic_prob } else { 0.0 };
        if u < hr {
            let from = self.best_pos.unwrap_or_else(|| xy(&self.tree.nodes[0].pose));
            let x = match &self.heuristic {
                Some(h) => {
                    let here = h.to_go_and_aim(from, self.h_seg, m.lambda).0;
                    h.sample(here, m.sigma, &mut self.rng)
                }
                None => from,
            };
            if let Some(n) = self.extend(Target::Point(x), risk) {
                self.after_tree_extend(n, risk);
            }
            return true;
        }
        if u < hr + self.params.goal_bias {
            if let Some(n) = self.extend(Target::Goal, risk) {
                self.after_tree_extend(n, risk);
            }
            return true;
        }
        let x = self.uniform_in(risk.bounds());
        if self.nearest_in_tree(x).is_some_and(|(_, d)| d < m.lambda) {
            if let Some(n) = self.extend(Target::Point(x), risk) {
                self.after_tree_extend(n, risk);
            }
            return true;
        }
        if self.forest.live_nodes() >= m.max_subtree_nodes || risk.static_risk(x[0], x[1]) > self.params.threshold {
            return false;
        }
        let added = match self.forest.nearest(x, None) {
            Some((q, d)) if d < m.lambda => {
                let qp = self.forest.nodes[q as usize].p;
                risk.segment_free(qp, x).then(|| self.forest.add_node(x, q))
            }
            _ => (self.forest.random_trees() < m.max_subtrees).then(|| self.forest.seed(x)),
        };
        if let Some(n) = added {
            self.after_subtree_add(n, risk);
        }
        false
    }

    /// A new rooted-tree node may meet a sub-tree.
    fn after_tree_extend(&mut self, n: u32, risk: &dyn RiskField) {
        let node = &self.tree.nodes[n as usize];
        if node.risk > self.free_th() {
            return;
        }
        let p = xy(&node.pose);
        if let Some((s, d)) = self.forest.nearest(p, None) {
            if d < self.params.multi.lambda && risk.segment_free(p, self.forest.nodes[s as usize].p) {
                self.meet_rooted(n, s, risk);
            }
        }
    }

    /// A new sub-tree node may meet the rooted tree or another sub-tree.
    fn after_subtree_add(&mut self, s: u32, risk: &dyn RiskField) {
        let lambda = self.params.multi.lambda;
        let p = self.forest.nodes[s as usize].p;
        if let Some((n, d)) = self.nearest_in_tree(p) {
            if d < lambda && risk.segment_free(xy(&self.tree.nodes[n as usize].pose), p) {
                self.meet_rooted(n, s, risk);
                return;
            }
        }
        let ts = self.forest.nodes[s as usize].tree;
        if let Some((o, d)) = self.forest.nearest(p, Some(ts)) {
            if d < lambda && risk.segment_free(self.forest.nodes[o as usize].p, p) {
                let to = self.forest.nodes[o as usize].tree;
                let (gs, go) = (self.forest.trees[ts as usize].is_goal, self.forest.trees[to as usize].is_goal);
                let bigger_o = self.forest.trees[to as usize].size >= self.forest.trees[ts as usize].size;
                if go || (!gs && bigger_o) {
                    self.forest.merge(o, s);
                } else {
                    self.forest.merge(s, o);
                }
            }
        }
    }

    /// The rooted tree (node `n`) met sub-tree node `s`. The goal tree yields a
    /// heuristic path (kept if shorter than the current one) and is refreshed or
    /// pruned; a random sub-tree lends one heuristic sample and is deleted.
    fn meet_rooted(&mut self, n: u32, s: u32, risk: &dyn RiskField) {
        let tree = self.forest.nodes[s as usize].tree;
        let m = self.params.multi.clone();
        if self.forest.trees[tree as usize].is_goal {
            // Root → (rooted tree) → meeting node → (goal tree) → goal, so the
            // path starts where the robot is.
            let mut pts: Vec<[f64; 2]> =
                self.tree.path_to(n).iter().map(|&i| xy(&self.tree.nodes[i as usize].pose)).collect();
            pts.extend(self.forest.chain_to_root(s));
            let h = Heuristic::new(pts, m.mean_spacing, m.shortcut, risk);
            let root = xy(&self.tree.nodes[0].pose);
            let from = |h: &Heuristic| {
                let k = h.progress_segment(root, risk);
                h.to_go_and_aim(root, k, m.lambda).0
            };
            let better = self.heuristic.as_ref().is_none_or(|old| from(&h) < from(old) - 1e-6);
            let chain = self.forest.chain_to_root(s);
            if better {
                self.heuristic = Some(h);
                self.update_progress(risk);
            }
            let Some(goal) = self.forest_goal else { return };
            self.forest.reset_goal(goal);
            if !m.refresh_goal_tree {
                // Keep only the used chain (goal → meeting node).
                let mut parent = self.forest.nodes.len() as u32 - 1;
                for p in chain.iter().rev().skip(1) {
                    parent = self.forest.add_node(*p, parent);
                }
            }
        } else {
            let x = self.forest.sample_node(tree, &mut self.rng);
            self.forest.delete(tree);
            self.extend(Target::Point(x), risk);
        }
    }

    /// Whether a node is slow enough to stop within one step: a node passing
    /// the goal at speed is not at the goal (braking would carry it on).
    fn at_rest(&self, n: &Node) -> bool {
        n.v.abs() <= self.limits.a_max * self.params.dt + 1e-9
            && n.w.abs() <= self.limits.alpha_max * self.params.dt + 1e-9
    }

    /// Whether the robot can stop from node `i` (full deceleration along its
    /// arc) and then stand for `params.hold` seconds without exceeding the
    /// threshold, so a committed trajectory never ends in an inevitable collision.
    fn brake_safe(&self, i: usize, risk: &dyn RiskField, th: f64) -> bool {
        self.brake_survival(&self.tree.nodes[i], risk, th).is_none()
    }

    /// Whether the robot can brake safely from node `i` and from every node before it
    /// on its path (the root excepted: the present cannot be changed). A cycle that
    /// finds nothing better brakes wherever the robot then is, so every point of a
    /// committed trajectory must be a place to brake, not only its end: the end must
    /// stay safe for `hold` after the stop, the points before it for `path_hold`
    /// (long enough for the next cycles to find a way on). `memo` caches the answer
    /// per node (0 unknown, 1 safe, 2 unsafe) across the candidates of one cycle.
    fn path_brake_safe(&self, i: usize, risk: &dyn RiskField, th: f64, memo: &mut [u8]) -> bool {
        let mut chain = vec![];
        let mut k = i;
        while k != 0 {
            match memo[k] {
                1 => break,
                2 => {
                    memo[i] = 2;
                    return false;
                }
                _ => chain.push(k),
            }
            k = self.tree.nodes[k].parent as usize;
        }
        // From the root down: the first unsafe node makes its descendants unsafe too.
        // `memo` holds the shorter hold's answer; the end's own is not cached.
        let (hold, stand) = (self.params.path_hold, self.params.stand_threshold);
        for (j, &c) in chain.iter().enumerate().rev() {
            if self.brake_survival_with(&self.tree.nodes[c], risk, th, hold, stand).is_some() {
                for &d in &chain[..=j] {
                    memo[d] = 2;
                }
                return false;
            }
            memo[c] = 1;
        }
        self.brake_safe(i, risk, th)
    }

    /// Braking from node `n` then standing for `hold`: the time at which the
    /// threshold is first exceeded, or `None` if never.
    fn brake_survival(&self, n: &Node, risk: &dyn RiskField, th: f64) -> Option<f64> {
        self.brake_survival_with(n, risk, th, self.params.hold, self.params.stand_threshold)
    }

    fn brake_survival_with(&self, n: &Node, risk: &dyn RiskField, th: f64, hold: f64, stand_th: f64) -> Option<f64> {
        // Standing, the robot is a sitting target for a prediction error:
        // it only stops where the risk stays well below the threshold.
        self.braking(n, hold)
            .find(|&(q, t, standing)| {
                risk.risk(q.x, q.y, t) > th || (standing && risk.dynamic_risk(q.x, q.y, t) > stand_th)
            })
            .map(|s| s.1)
    }

    /// Braking from node `n` at full deceleration along its arc, then standing for `hold`:
    /// (pose, time, standing) at the end of every step, lazily (callers stop at the first
    /// step that fails).
    fn braking(&self, n: &Node, hold: f64) -> impl Iterator<Item = (Pose2, f64, bool)> + '_ {
        let dt = self.params.dt;
        let (mut pose, mut v, mut w, mut t) = (n.pose, n.v, n.w, n.t);
        let hold_steps = (hold / dt).ceil() as usize;
        let mut stopped = 0;
        let (dv, dw) = (self.limits.a_max * dt, self.limits.alpha_max * dt);
        (0..64).map_while(move |_| {
            if v.abs() < 1e-9 && w.abs() < 1e-9 {
                stopped += 1;
                if stopped > hold_steps {
                    return None;
                }
            }
            let nv = if v > 0.0 { (v - dv).max(0.0) } else { (v + dv).min(0.0) };
            let nw = if w > 0.0 { (w - dw).max(0.0) } else { (w + dw).min(0.0) };
            // Average twist over the step for the arc.
            pose = propagate(&pose, 0.5 * (v + nv), 0.5 * (w + nw), dt);
            (v, w, t) = (nv, nw, t + dt);
            Some((pose, t, v.abs() < 1e-9 && w.abs() < 1e-9))
        })
    }

    /// The escape of [`Planner::find_path`] when nothing is free: if braking and standing for
    /// `params.hold` is predicted to bring a tracked person into contact of the robot's disc
    /// (people walk on at their tracked velocity), the node whose path, braking and standing
    /// keep the most room from everyone, if any keeps room. A place where the disc may touch
    /// a static obstacle counts as no room: from there no step is free again.
    fn escape(&self, risk: &dyn RiskField) -> Option<usize> {
        let (people, t_obs) = risk.pedestrians();
        let r = self.limits.radius();
        let gap = |pose: &Pose2, t: f64| {
            if risk.static_risk(pose.x, pose.y) >= 1.0 {
                return f64::NEG_INFINITY;
            }
            let ahead = (t - t_obs).max(0.0);
            people.iter().map(|p| p.gap_ahead(pose.x, pose.y, r, ahead)).fold(f64::INFINITY, f64::min)
        };
        let nodes = &self.tree.nodes;
        let stop =
            |i: usize, g: f64| self.braking(&nodes[i], self.params.hold).fold(g, |g, (q, t, _)| g.min(gap(&q, t)));
        if stop(0, gap(&nodes[0].pose, nodes[0].t)) >= 0.0 {
            return None;
        }
        // Parents come first: the gap along each node's path in one pass.
        let mut path = Vec::with_capacity(nodes.len());
        let (mut most, mut best) = (0.0, None);
        for (i, n) in nodes.iter().enumerate() {
            let g = gap(&n.pose, n.t).min(if i == 0 { f64::INFINITY } else { path[n.parent as usize] });
            path.push(g);
            if i > 0 && n.risk < 1.0 && g > most {
                let g = stop(i, g);
                if g > most {
                    (most, best) = (g, Some(i));
                }
            }
        }
        best
    }

    /// Best free node for the final goal, backtracked to the root. Candidates
    /// are tried in order of cost and the first brake-safe one wins.
    fn find_path(&mut self, risk: &dyn RiskField) -> Plan {
        let p = &self.params;
        let th = self.free_th();
        let root = &self.tree.nodes[0];
        let root_c = p.risk_weight * root.own_risk + self.goal_cost(&root.pose, root.dir);
        // Recovery (`update_recovery`: the robot has stayed put for `recovery_after`): moves
        // are weighed, against standing and among themselves, by the people's share of their
        // risk only, and `goal_cost` reads the navigation field. Waiting lets people walk on,
        // but the walls stay where they are, so the static risk a move takes on is the price
        // of the way on and no reason to stand.
        // Weighing it, the robot stood until the time limit where every first step took on
        // more margin risk than the progress it made: beside a door jamb once the crowd had
        // passed (doorway 180014 with `occlusion_walk_speed` 1.2), by the partition and a
        // pillar (loitering 120012). Only when stuck: weighed so all the time, the robot cut
        // close past pillars and stalled in their margins (crowd-trolley 40016).
        let stuck = self.recovery.is_some();
        // When stuck: the people's share of each node's path risk (parents come first), and
        // the root's cost weighed so.
        let mut people = vec![];
        let mut root_people = f64::INFINITY;
        if stuck {
            people = vec![0.0f64; self.tree.len()];
            for (i, n) in self.tree.nodes.iter().enumerate().skip(1) {
                people[i] = people[n.parent as usize].max(risk.dynamic_risk(n.pose.x, n.pose.y, n.t));
            }
            root_people = p.risk_weight * risk.dynamic_risk(root.pose.x, root.pose.y, root.t)
                + self.goal_cost(&root.pose, root.dir);
        }
        let mut cands: Vec<(f64, usize)> = vec![];
        for (i, n) in self.tree.nodes.iter().enumerate().skip(1) {
            if n.risk > th {
                continue;
            }
            let g = self.goal_cost(&n.pose, n.dir);
            if self.at_goal(&n.pose) && self.at_rest(n) {
                cands.push((-1.0 + 1e-3 * (n.t - root.t), i));
            } else if !stuck && p.risk_weight * n.risk + g < root_c {
                cands.push((p.risk_weight * n.risk + g, i));
            } else if stuck && p.risk_weight * people[i] + g < root_people {
                cands.push((p.risk_weight * people[i] + g, i));
            }
        }
        cands.sort_by(|a, b| a.0.total_cmp(&b.0));
        let mut memo = vec![0u8; self.tree.len()];
        let mut best = 0usize;
        for &(_, i) in cands.iter().take(p.brake_checks) {
            if self.path_brake_safe(i, risk, th, &mut memo) {
                best = i;
                break;
            }
        }
        if best == 0 {
            if let Some(e) = self.prev_end.filter(|&e| e != 0 && (e as usize) < self.tree.len()) {
                let n = &self.tree.nodes[e as usize];
                if n.risk <= th && self.path_brake_safe(e as usize, risk, th, &mut memo) {
                    best = e as usize;
                }
            }
        }
        if best == 0 {
            // Nothing better than standing still is safe. If standing still is
            // not safe either (someone is walking into the robot), evade: take
            // the free node whose braking sequence stays safe the longest.
            let stay = self.brake_survival(&self.tree.nodes[0], risk, th);
            // Only an escape that is safe to the end, or, when the threat is
            // close, the one that stays safe longest: a robot evading a far
            // threat on a short tree drove itself into a crossing crowd.
            let urgent = stay.is_some_and(|t| t - self.tree.nodes[0].t < p.evade_lead);
            if let Some(stay_t) = stay {
                let mut all: Vec<(f64, usize)> = (1..self.tree.len())
                    .filter(|&i| self.tree.nodes[i].risk <= th)
                    .map(|i| {
                        (
                            p.risk_weight * self.tree.nodes[i].risk
                                + self.goal_cost(&self.tree.nodes[i].pose, self.tree.nodes[i].dir),
                            i,
                        )
                    })
                    .collect();
                all.sort_by(|a, b| a.0.total_cmp(&b.0));
                let mut best_t = stay_t;
                for &(_, i) in all.iter().take(p.brake_checks) {
                    match self.brake_survival(&self.tree.nodes[i], risk, th) {
                        None if self.path_brake_safe(i, risk, th, &mut memo) => {
                            best = i;
                            break;
                        }
                        Some(t) if urgent && t > best_t + 1e-9 => {
                            best_t = t;
                            best = i;
                        }
                        _ => {}
                    }
                }
            }
            if best == 0 && stay.is_some() {
                // Nothing is free, and standing will not stay so. Close to people the risk
                // saturates, so every move reads as bad as standing, and the robot braked
                // where it was and was walked into. When standing is predicted to bring
                // someone into contact, take the move that keeps the most room from the
                // people as tracked (driving it, braking and standing at its end), if it
                // keeps any: geometry where the risk no longer tells the moves apart.
                best = self.escape(risk).unwrap_or(0);
            }
        }
        self.path = self.tree.path_to(best as u32);
        self.best_pos = Some(xy(&self.tree.nodes[best].pose));
        let tree_size = self.tree.len();
        if best == 0 {
            return Plan {
                status: PlanStatus::NoSafeTrajectory,
                trajectory: vec![],
                tree_size,
                rerooted: false,
            };
        }
        let trajectory = self
            .path
            .iter()
            .map(|&i| {
                let n = &self.tree.nodes[i as usize];
                TrajPoint { t: n.t, pose: n.pose, v: n.v, w: n.w }
            })
            .collect();
        Plan {
            status: PlanStatus::Following,
            trajectory,
            tree_size,
            rerooted: false,
        }
    }
}
