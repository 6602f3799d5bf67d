//! Tree behaviour: a risk wall the tree never crosses, re-rooting keeps exactly
//! the chosen subtree, and every edge respects the velocity and acceleration limits.
mod planner_support;
use hpps::planner::tree::{Node, Tree, NONE};
use hpps::planner::*;
use hpps::pose::Pose2;
use planner_support::*;

/// Risk 0.95 (above the 0.9 threshold) in the band 4 ≤ x ≤ 4.5, zero elsewhere.
struct RiskWall;
impl RiskField for RiskWall {
    fn risk(&self, x: f64, _y: f64, _t: f64) -> f64 {
        if (4.0..=4.5).contains(&x) {
            0.95
        } else {
            0.0
        }
    }
    fn static_risk(&self, x: f64, y: f64) -> f64 {
        self.risk(x, y, 0.0)
    }
    fn segment_free(&self, a: [f64; 2], b: [f64; 2]) -> bool {
        let (lo, hi) = (a[0].min(b[0]), a[0].max(b[0]));
        hi < 4.0 || lo > 4.5
    }
    fn bounds(&self) -> [f64; 4] {
        [0.0, 0.0, 10.0, 6.0]
    }
}

#[test]
fn risk_wall_is_never_crossed() {
    for kind in [PlannerKind::RiskRrt, PlannerKind::MultiRiskRrt] {
        let mut p =
            Planner::new(kind, PlannerParams { iterations: 400, ..Default::default() }, RobotLimits::default(), 5)
                .unwrap();
        p.set_goal(Pose2::new(8.0, 3.0, 0.0));
        let s = RobotState { pose: Pose2::new(1.0, 3.0, 0.0), v: 0.0, w: 0.0, t: 0.0 };
        let mut last = None;
        // Same time, same state: the tree is kept and keeps growing.
        for _ in 0..8 {
            last = Some(p.plan(&s, &RiskWall));
        }
        let plan = last.unwrap();
        let th = p.params().threshold;
        let tree = p.tree();
        assert!(tree.len() > 500, "{kind:?}: tree did not grow ({})", tree.len());
        // The tree pushed right up to the wall ...
        let reach = tree.nodes.iter().filter(|n| n.risk <= th).map(|n| n.pose.x).fold(0.0, f64::max);
        assert!(reach > 3.4, "{kind:?}: the tree only reached x = {reach}");
        // ... but no free node is on or beyond it, and no node beyond it is free.
        for n in &tree.nodes {
            if n.pose.x >= 4.0 {
                assert!(n.risk > th, "{kind:?}: free node at x = {}", n.pose.x);
            }
        }
        assert!(plan.trajectory.iter().all(|q| q.pose.x < 4.0), "{kind:?}: the trajectory crosses the wall");
    }
}

fn node(x: f64, parent: u32, depth: u32) -> Node {
    let mut n = Node::root(Pose2::new(x, 0.0, 0.0), 0.0, 0.0, depth as f64, 15);
    n.parent = parent;
    n.depth = depth;
    n
}

#[test]
fn reroot_keeps_exactly_the_subtree() {
    //        0
    //      /   \
    //     1     2
    //    / \     \
    //   3   4     5
    //   |
    //   6
    let mut t = Tree::with_root(node(0.0, NONE, 0));
    for (x, parent, depth) in [(1.0, 0, 1), (2.0, 0, 1), (3.0, 1, 2), (4.0, 1, 2), (5.0, 2, 2), (6.0, 3, 3)] {
        t.push(node(x, parent, depth));
    }
    let map = t.reroot(1);
    let xs: Vec<f64> = t.nodes.iter().map(|n| n.pose.x).collect();
    assert_eq!(xs, vec![1.0, 3.0, 4.0, 6.0]);
    assert_eq!(map[1], 0);
    assert_eq!(map[2], NONE);
    assert_eq!(map[5], NONE);
    assert_eq!(t.nodes[0].parent, NONE);
    assert_eq!(t.nodes[0].depth, 0);
    let parents: Vec<u32> = t.nodes.iter().map(|n| n.parent).collect();
    assert_eq!(parents, vec![NONE, 0, 0, 1]);
    let depths: Vec<u32> = t.nodes.iter().map(|n| n.depth).collect();
    assert_eq!(depths, vec![0, 1, 1, 2]);
    assert_eq!(t.path_to(3), vec![0, 1, 3]);
}

#[test]
fn planner_reroots_on_the_followed_node_and_keeps_its_subtree() {
    let map = open_map(12.0, 6.0);
    let risk = scene(&map, vec![]);
    let mut p = Planner::new(PlannerKind::RiskRrt, PlannerParams::default(), RobotLimits::default(), 9).unwrap();
    p.set_goal(Pose2::new(10.0, 3.0, 0.0));
    let s0 = RobotState { pose: Pose2::new(1.0, 3.0, 0.0), v: 0.0, w: 0.0, t: 0.0 };
    let plan = p.plan(&s0, &risk);
    assert_eq!(plan.status, PlanStatus::Following);
    let next = plan.trajectory[1];
    // The subtree under the followed node, and everything else, before the move.
    let tree = p.tree().clone();
    let id = tree.nodes.iter().position(|n| n.parent == 0 && n.pose == next.pose && n.t == next.t).unwrap();
    let mut inside = vec![false; tree.len()];
    inside[id] = true;
    for i in id + 1..tree.len() {
        let par = tree.nodes[i].parent;
        inside[i] = par != NONE && inside[par as usize];
    }
    let key = |n: &Node| (n.pose.x.to_bits(), n.pose.y.to_bits(), n.t.to_bits());
    let kept: std::collections::HashSet<_> =
        tree.nodes.iter().zip(&inside).filter(|(_, &k)| k).map(|(n, _)| key(n)).collect();
    let dropped: Vec<_> = tree.nodes.iter().zip(&inside).filter(|(_, &k)| !k).map(|(n, _)| key(n)).collect();
    assert!(!dropped.is_empty() && kept.len() > 1);
    // Robot exactly on the trajectory one step later.
    let s1 = RobotState { pose: next.pose, v: next.v, w: next.w, t: next.t };
    let plan = p.plan(&s1, &risk);
    assert!(plan.rerooted);
    let after: std::collections::HashSet<_> = p.tree().nodes.iter().map(key).collect();
    assert_eq!(p.tree().nodes[0].pose, next.pose);
    assert!(kept.iter().all(|k| after.contains(k)), "a node of the kept subtree vanished");
    assert!(dropped.iter().all(|k| !after.contains(k)), "a node outside the subtree survived");
    // Off the trajectory by more than the tolerance: a fresh tree.
    let off = RobotState {
        pose: Pose2::new(next.pose.x, next.pose.y + 1.0, 0.0),
        t: next.t + 0.3,
        ..s1
    };
    let plan = p.plan(&off, &risk);
    assert!(!plan.rerooted);
    assert_eq!(p.tree().nodes[0].pose, off.pose);
}

#[test]
fn every_edge_respects_the_limits() {
    let map = OccupancyMap::from_fn(240, 120, 0.05, [0.0, 0.0], |x, y| (5.0..5.4).contains(&x) && y < 4.0);
    let peds = vec![
        PedestrianTrack { x: 3.0, y: 5.0, vx: 0.0, vy: -0.7, radius: 0.25 },
        PedestrianTrack { x: 8.0, y: 1.0, vx: -0.5, vy: 0.5, radius: 0.25 },
    ];
    let risk = scene(&map, peds);
    let lim = RobotLimits::default();
    for kind in [PlannerKind::RiskRrt, PlannerKind::MultiRiskRrt] {
        let params = PlannerParams::default();
        let dt = params.dt;
        let mut p = Planner::new(kind, params, lim, 21).unwrap();
        p.set_goal(Pose2::new(10.0, 2.0, 0.0));
        let mut s = RobotState { pose: Pose2::new(1.0, 2.0, 0.5), v: 0.0, w: 0.0, t: 0.0 };
        let mut checked = 0;
        for _ in 0..15 {
            let plan = p.plan(&s, &risk);
            let tree = p.tree();
            for n in tree.nodes.iter().skip(1) {
                let par = &tree.nodes[n.parent as usize];
                let eps = 1e-9;
                assert!(n.v >= lim.v_min - eps && n.v <= lim.v_max + eps, "v = {}", n.v);
                assert!(n.w.abs() <= lim.w_max + eps, "w = {}", n.w);
                assert!((n.v - par.v).abs() <= lim.a_max * dt + eps, "dv = {}", n.v - par.v);
                assert!((n.w - par.w).abs() <= lim.alpha_max * dt + eps, "dw = {}", n.w - par.w);
                assert!((n.t - par.t - dt).abs() < 1e-9);
                let q = propagate(&par.pose, n.v, n.w, dt);
                assert!(q.distance(&n.pose) < 1e-9 && (q.theta - n.pose.theta).abs() < 1e-9);
                checked += 1;
            }
            match plan.status {
                PlanStatus::Following => {
                    let n = plan.trajectory[1];
                    s = RobotState { pose: n.pose, v: n.v, w: n.w, t: n.t };
                }
                // Standing (the corner of the wall ahead may hide someone): the tree grows on.
                PlanStatus::NoSafeTrajectory => s = RobotState { t: s.t + dt, v: 0.0, w: 0.0, ..s },
                _ => break,
            }
        }
        assert!(checked > 1000, "{kind:?}: only {checked} edges checked");
    }
}

#[test]
fn tracker_commands_respect_the_limits() {
    let lim = RobotLimits::default();
    let gains = TrackerGains::default();
    let mut rng = hpps::rng::Rng::new(4);
    for _ in 0..2000 {
        let p0 = Pose2::new(rng.range(-1.0, 1.0), rng.range(-1.0, 1.0), rng.range(-3.0, 3.0));
        let traj: Vec<TrajPoint> = (0..4)
            .map(|k| TrajPoint {
                t: 0.3 * k as f64,
                pose: Pose2::new(rng.range(-2.0, 2.0), rng.range(-2.0, 2.0), rng.range(-3.0, 3.0)),
                v: rng.range(lim.v_min, lim.v_max),
                w: rng.range(-lim.w_max, lim.w_max),
            })
            .collect();
        let (v0, w0) = (rng.range(lim.v_min, lim.v_max), rng.range(-lim.w_max, lim.w_max));
        let (v, w) = track(&traj, &p0, v0, w0, rng.range(0.0, 1.2), 0.1, &gains, &lim);
        assert!(v >= lim.v_min && v <= lim.v_max && w.abs() <= lim.w_max);
        assert!((v - v0).abs() <= lim.a_max * 0.1 + 1e-12 && (w - w0).abs() <= lim.alpha_max * 0.1 + 1e-12);
    }
}
