//! Planner tunables. Values the papers leave open (λ, σ, sub-tree deletion)
//! are exposed here with the project's choice documented on each field.
use crate::error::{Error, Result};
use serde::{Deserialize, Serialize};

/// Which planner a [`super::Planner`] runs.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum PlannerKind {
    /// Plain Risk-RRT (Fulgenzi et al.): goal-biased window sampling.
    RiskRrt,
    /// Multi-Risk-RRT (Sun et al.): heuristic sub-trees and Gaussian-mixture sampling.
    MultiRiskRrt,
}

impl PlannerKind {
    /// Display name, as the papers write it.
    pub fn name(&self) -> &'static str {
        match self {
            PlannerKind::RiskRrt => "Risk-RRT",
            PlannerKind::MultiRiskRrt => "Multi-Risk-RRT",
        }
    }
}

/// Parameters shared by both planners.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PlannerParams {
    /// Tree time step Δt (s): a node at depth k is valid at t_root + k·Δt.
    pub dt: f64,
    /// Deepest node (horizon = max_depth·Δt).
    pub max_depth: u32,
    /// Linear-velocity samples per control window.
    pub nv: usize,
    /// Angular-velocity samples per control window.
    pub nw: usize,
    /// A node is free when its (propagated) risk is ≤ this (0–1 scale; the reference uses 90/100).
    pub threshold: f64,
    /// β: weight of risk against the distance cost when scoring nodes.
    pub risk_weight: f64,
    /// w2: weight of the heading error (rad) in the cost.
    pub rot_weight: f64,
    /// Probability that a sample is the goal itself.
    pub goal_bias: f64,
    /// Risk-RRT samples uniformly inside ±window (m) around the best node.
    pub window: f64,
    /// Goal reached when within this distance (m) ... The default (0.10 m) leaves room for
    /// an unfiltered goal estimate that moves by centimetres each cycle; a loop that follows
    /// a filtered estimate (`sim-approach`) docks with tighter tolerances.
    pub goal_tol: f64,
    /// ... and this heading error (rad).
    pub goal_tol_theta: f64,
    /// Below this distance to the goal the heading cost turns from "face the
    /// goal" into "match the goal heading" (m).
    pub align_radius: f64,
    /// Tree extensions per planning cycle (a count, not a wall-clock budget, so
    /// that a seed fully determines the plan).
    pub iterations: usize,
    /// Tree size cap.
    pub max_nodes: usize,
    /// The robot counts as on its trajectory within this distance (m); else the tree is re-initialised.
    pub on_track_tol: f64,
    /// A trajectory may only end where the robot can brake to a stop and then
    /// stand this long (s) below the threshold (an inevitable-collision guard
    /// the papers do not have).
    pub hold: f64,
    /// While standing in that guard the pedestrians' risk must stay below this
    /// (lower than `threshold`: a waiting robot cannot dodge a person whose
    /// predicted path was a little off).
    pub stand_threshold: f64,
    /// How many of the best end nodes are tried for that guard per cycle.
    pub brake_checks: usize,
    /// Every point of a trajectory before its end must also allow braking to a stop
    /// and then standing this long (s) under `stand_threshold` (the end: `hold`): a cycle
    /// that finds nothing better brakes wherever the robot then is. Shorter than `hold`:
    /// the robot is not meant to stay there, only to survive until a later cycle finds
    /// a way on (project addition).
    pub path_hold: f64,
    /// Within this distance (m) of the goal the tree also gets a turn–drive–turn
    /// branch to the goal (see [`super::dock`]).
    pub dock_radius: f64,
    /// When standing still becomes unsafe (someone will walk into the robot),
    /// a path that only delays the threat is taken once it is this close (s);
    /// before that the robot waits and grows its tree for a fully safe escape.
    pub evade_lead: f64,
    /// The control-rate guard ([`super::Navigator::control`]): a command is replaced by
    /// braking when driving it for a tick and then braking would bring the robot's disc
    /// within `guard_margin` of a pedestrian predicted at constant velocity, and braking now
    /// keeps more room. It acts between planning cycles, on the latest tracks, against the
    /// motion the controller really makes (which leaves the planned path a little).
    pub guard: bool,
    /// Gap (m) between the robot's disc and a pedestrian's that the guard keeps.
    pub guard_margin: f64,
    /// Occlusion-aware speed: a step that does not brake may not be faster than the speed from which the robot,
    /// reacting after `occlusion_reaction`, is at rest before a person stepping out at the
    /// nearest convex corner of the map ahead of it (a wall's end, a pillar), hidden from the
    /// sensor until then, reaches it walking at `occlusion_walk_speed`. Project addition: at the
    /// doorway, people behind the wall ends were seen only within braking distance.
    pub occlusion: bool,
    /// Time (s) from a person stepping into view to the robot braking: the tracker's latency
    /// plus one planning cycle.
    pub occlusion_reaction: f64,
    /// The occlusion speed limit never goes below this (m/s): a crawl that still passes a
    /// door or a pillar (without it the robot crept through openings among loitering people
    /// until the time limit).
    pub occlusion_min_speed: f64,
    /// Walking speed (m/s) of the person who may step out at a corner toward the robot: the
    /// robot must be at rest before they reach it. 1.2 (the default), the fastest non-yielding
    /// walker #13 names, removed the doorway's collisions with people the wall hid; 0 asks only
    /// that it can stop before the corner. The robot crawls near pillars and wall ends, and it
    /// stalled there until the heuristic path kept off the walls' margins and the recovery
    /// went by a navigation field (`docs/planner-notes.md`, "People walking out of the door").
    pub occlusion_walk_speed: f64,
    /// Seconds within 0.3 m of one place after which the robot is stuck and recovers
    /// ([`super::Planner`]'s recovery: people-only risk, the navigation field as
    /// cost-to-go): a robot held by static risk or by a wall between it and the goal, with
    /// nobody near, must not stand until the time limit.
    pub recovery_after: f64,
    /// Multi-Risk-RRT only.
    pub multi: MultiParams,
}

impl Default for PlannerParams {
    fn default() -> Self {
        PlannerParams {
            dt: 0.3,
            max_depth: 30,
            nv: 3,
            nw: 5,
            threshold: 0.9,
            risk_weight: 0.2,
            rot_weight: 0.5,
            goal_bias: 0.05,
            window: 5.0,
            goal_tol: 0.10,
            goal_tol_theta: 0.3,
            align_radius: 1.5,
            iterations: 150,
            max_nodes: 3000,
            on_track_tol: 0.3,
            hold: 4.0,
            stand_threshold: 0.5,
            brake_checks: 200,
            path_hold: 2.0,
            dock_radius: 1.5,
            evade_lead: 2.0,
            guard: true,
            guard_margin: 0.05,
            occlusion: true,
            occlusion_reaction: 0.3,
            occlusion_min_speed: 0.4,
            occlusion_walk_speed: 1.2,
            recovery_after: 5.0,
            multi: MultiParams::default(),
        }
    }
}

/// Multi-Risk-RRT's additions. The paper does not give λ, σ or when a
/// sub-tree is deleted; these are the project's choices.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct MultiParams {
    /// λ (m): a uniform sample within λ of the rooted tree extends it; within λ
    /// of a sub-tree it joins that sub-tree; otherwise it seeds a new sub-tree.
    /// Trees closer than λ (with a free straight segment) "meet".
    pub lambda: f64,
    /// σ (m) of each Gaussian of the mixture around the heuristic path.
    pub sigma: f64,
    /// h_r: share of samples drawn from the mixture once a heuristic path exists.
    pub heuristic_prob: f64,
    /// Spacing (m) of the mixture means along the heuristic path.
    pub mean_spacing: f64,
    /// Most random sub-trees alive at once (new seeds are dropped beyond it).
    pub max_subtrees: usize,
    /// Cap on sub-tree nodes of all trees together.
    pub max_subtree_nodes: usize,
    /// After the goal tree has met the rooted tree and given its heuristic
    /// path, restart it from the goal (true: the paper found this faster) or
    /// prune it to the used chain (false).
    pub refresh_goal_tree: bool,
    /// Shorten the heuristic path by straight-line shortcuts (project addition).
    pub shortcut: bool,
    /// Rebuild the goal tree when the goal moves by more than this (m).
    pub goal_moved: f64,
}

impl Default for MultiParams {
    fn default() -> Self {
        MultiParams {
            lambda: 1.5,
            sigma: 0.6,
            heuristic_prob: 0.5,
            mean_spacing: 0.5,
            max_subtrees: 30,
            max_subtree_nodes: 2000,
            refresh_goal_tree: true,
            shortcut: true,
            goal_moved: 0.25,
        }
    }
}

impl PlannerParams {
    /// Rejects values that would make the planner loop or divide by zero.
    pub fn validate(&self) -> Result<()> {
        let pos = [
            ("planner.dt", self.dt),
            ("planner.goal_tol", self.goal_tol),
            ("planner.goal_tol_theta", self.goal_tol_theta),
            ("planner.align_radius", self.align_radius),
            ("planner.on_track_tol", self.on_track_tol),
            ("planner.dock_radius", self.dock_radius),
            ("planner.evade_lead", self.evade_lead),
            ("planner.multi.lambda", self.multi.lambda),
            ("planner.multi.sigma", self.multi.sigma),
            ("planner.multi.mean_spacing", self.multi.mean_spacing),
            ("planner.multi.goal_moved", self.multi.goal_moved),
        ];
        for (f, v) in pos {
            if !(v.is_finite() && v > 0.0) {
                return Err(Error::invalid(f, format!("must be a finite number > 0, got {v}")));
            }
        }
        let unit = [
            ("planner.threshold", self.threshold),
            ("planner.stand_threshold", self.stand_threshold),
            ("planner.goal_bias", self.goal_bias),
            ("planner.multi.heuristic_prob", self.multi.heuristic_prob),
        ];
        for (f, v) in unit {
            if !(0.0..=1.0).contains(&v) {
                return Err(Error::invalid(f, format!("must be in [0, 1], got {v}")));
            }
        }
        if self.goal_bias + self.multi.heuristic_prob > 1.0 {
            return Err(Error::invalid("planner.goal_bias", "goal_bias + multi.heuristic_prob must be ≤ 1"));
        }
        for (f, v) in [
            ("planner.risk_weight", self.risk_weight),
            ("planner.rot_weight", self.rot_weight),
            ("planner.window", self.window),
            ("planner.guard_margin", self.guard_margin),
            ("planner.occlusion_reaction", self.occlusion_reaction),
            ("planner.occlusion_min_speed", self.occlusion_min_speed),
            ("planner.occlusion_walk_speed", self.occlusion_walk_speed),
            ("planner.recovery_after", self.recovery_after),
            ("planner.path_hold", self.path_hold),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(Error::invalid(f, format!("must be a finite number ≥ 0, got {v}")));
            }
        }
        if self.nv == 0 || self.nw == 0 || self.nv * self.nw > 64 {
            return Err(Error::invalid("planner.nv", "need nv ≥ 1, nw ≥ 1 and nv·nw ≤ 64"));
        }
        for (f, v, min) in [
            ("max_depth", self.max_depth as usize, 1),
            ("iterations", self.iterations, 1),
            ("max_nodes", self.max_nodes, 2),
        ] {
            if v < min {
                return Err(Error::invalid(format!("planner.{f}"), format!("must be at least {min}, got {v}")));
            }
        }
        Ok(())
    }
}
