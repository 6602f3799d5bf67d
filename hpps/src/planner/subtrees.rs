//! Multi-Risk-RRT's heuristic sub-trees: a goal tree and random sub-trees grown
//! geometrically (straight, collision-checked segments; no boundary-value
//! problem is ever solved). They only feed the heuristic path that guides the
//! rooted tree's sampling; the rooted tree alone is grown with admissible controls.
use super::dist;
use super::risk::RiskField;
use crate::rng::Rng;

/// A geometric sub-tree node.
#[derive(Clone, Copy, Debug)]
pub struct SubNode {
    /// Position (x, y), metres.
    pub p: [f64; 2],
    /// Index of the parent in [`Forest::nodes`]; `u32::MAX` for a sub-tree's root.
    pub parent: u32,
    /// Index of the owning sub-tree in [`Forest::trees`].
    pub tree: u32,
}

/// Book-keeping for one sub-tree.
#[derive(Clone, Copy, Debug)]
pub struct SubTree {
    /// False once the sub-tree is deleted or merged into another.
    pub alive: bool,
    /// Whether this is the goal tree (rooted at the goal).
    pub is_goal: bool,
    /// Index of its root in [`Forest::nodes`].
    pub root: u32,
    /// Number of nodes.
    pub size: usize,
}

/// All sub-trees in one arena. Deleted trees are marked dead and compacted lazily.
#[derive(Clone, Debug, Default)]
pub struct Forest {
    /// Every sub-tree's nodes, dead ones included until compaction.
    pub nodes: Vec<SubNode>,
    /// Every sub-tree, indexed by [`SubNode::tree`].
    pub trees: Vec<SubTree>,
    /// Index of the goal tree in `trees`, if there is one.
    pub goal_tree: Option<u32>,
}

const NONE: u32 = u32::MAX;

impl Forest {
    /// Drops everything and plants a goal tree at `goal`.
    pub fn reset_goal(&mut self, goal: [f64; 2]) {
        if let Some(g) = self.goal_tree.take() {
            self.trees[g as usize].alive = false;
        }
        let id = self.new_tree(goal, true);
        self.goal_tree = Some(id);
        self.compact_if_sparse();
    }

    fn new_tree(&mut self, p: [f64; 2], is_goal: bool) -> u32 {
        let id = self.trees.len() as u32;
        let root = self.nodes.len() as u32;
        self.nodes.push(SubNode { p, parent: NONE, tree: id });
        self.trees.push(SubTree { alive: true, is_goal, root, size: 1 });
        id
    }

    /// Number of live random (non-goal) sub-trees.
    pub fn random_trees(&self) -> usize {
        self.trees.iter().filter(|t| t.alive && !t.is_goal).count()
    }

    /// Live nodes in total.
    pub fn live_nodes(&self) -> usize {
        self.trees.iter().filter(|t| t.alive).map(|t| t.size).sum()
    }

    /// Nearest live node to `p`, optionally skipping one tree: (index, distance).
    pub fn nearest(&self, p: [f64; 2], skip_tree: Option<u32>) -> Option<(u32, f64)> {
        let mut best: Option<(u32, f64)> = None;
        for (i, n) in self.nodes.iter().enumerate() {
            if !self.trees[n.tree as usize].alive || Some(n.tree) == skip_tree {
                continue;
            }
            let d2 = (n.p[0] - p[0]).powi(2) + (n.p[1] - p[1]).powi(2);
            if best.is_none_or(|(_, b)| d2 < b) {
                best = Some((i as u32, d2));
            }
        }
        best.map(|(i, d2)| (i, d2.sqrt()))
    }

    /// Adds `p` as a child of node `parent` (same tree).
    pub fn add_node(&mut self, p: [f64; 2], parent: u32) -> u32 {
        let tree = self.nodes[parent as usize].tree;
        self.nodes.push(SubNode { p, parent, tree });
        self.trees[tree as usize].size += 1;
        (self.nodes.len() - 1) as u32
    }

    /// Seeds a random sub-tree at `p`.
    pub fn seed(&mut self, p: [f64; 2]) -> u32 {
        let id = self.new_tree(p, false);
        self.trees[id as usize].root
    }

    /// Deletes a sub-tree (after its heuristic information has been used).
    pub fn delete(&mut self, tree: u32) {
        self.trees[tree as usize].alive = false;
        if self.goal_tree == Some(tree) {
            self.goal_tree = None;
        }
        self.compact_if_sparse();
    }

    /// Positions from node `n` up to its tree's root.
    pub fn chain_to_root(&self, mut n: u32) -> Vec<[f64; 2]> {
        let mut out = vec![self.nodes[n as usize].p];
        while self.nodes[n as usize].parent != NONE {
            n = self.nodes[n as usize].parent;
            out.push(self.nodes[n as usize].p);
        }
        out
    }

    /// A random live node of `tree` (heuristicSample of a random sub-tree).
    pub fn sample_node(&self, tree: u32, rng: &mut Rng) -> [f64; 2] {
        let members: Vec<usize> = (0..self.nodes.len()).filter(|&i| self.nodes[i].tree == tree).collect();
        self.nodes[members[rng.below(members.len())]].p
    }

    /// Merges tree of node `b` into the tree of node `a` by linking b under a:
    /// b's tree is re-rooted at b (parent pointers reversed along b→root).
    pub fn merge(&mut self, a: u32, b: u32) {
        let ta = self.nodes[a as usize].tree;
        let tb = self.nodes[b as usize].tree;
        if ta == tb {
            return;
        }
        // Reverse the chain b → root_b.
        let mut prev = a;
        let mut cur = b;
        while cur != NONE {
            let next = self.nodes[cur as usize].parent;
            self.nodes[cur as usize].parent = prev;
            prev = cur;
            cur = next;
        }
        let moved = self.trees[tb as usize].size;
        for n in self.nodes.iter_mut() {
            if n.tree == tb {
                n.tree = ta;
            }
        }
        self.trees[ta as usize].size += moved;
        self.trees[tb as usize].alive = false;
        self.trees[tb as usize].size = 0;
    }

    /// Rebuilds the arena without dead trees once they are the majority.
    fn compact_if_sparse(&mut self) {
        let live = self.live_nodes();
        if self.nodes.len() < 64 || live * 2 > self.nodes.len() {
            return;
        }
        let mut map = vec![NONE; self.nodes.len()];
        let mut tmap = vec![NONE; self.trees.len()];
        let mut trees = Vec::new();
        for (i, t) in self.trees.iter().enumerate() {
            if t.alive {
                tmap[i] = trees.len() as u32;
                trees.push(*t);
            }
        }
        let mut nodes = Vec::with_capacity(live);
        for (i, n) in self.nodes.iter().enumerate() {
            if tmap[n.tree as usize] != NONE {
                map[i] = nodes.len() as u32;
                nodes.push(*n);
            }
        }
        for n in nodes.iter_mut() {
            n.tree = tmap[n.tree as usize];
            if n.parent != NONE {
                n.parent = map[n.parent as usize];
            }
        }
        for t in trees.iter_mut() {
            t.root = map[t.root as usize];
        }
        self.goal_tree = self.goal_tree.and_then(|g| (tmap[g as usize] != NONE).then_some(tmap[g as usize]));
        self.nodes = nodes;
        self.trees = trees;
    }
}

/// Static risk a shortcut may reach where its ends are lower: the middle of the wall margin.
const ROOMY_RISK: f64 = 0.5;

/// Whether the straight line a–b keeps off the walls' margins: its static risk never exceeds
/// the larger of [`ROOMY_RISK`] and its ends' own. A shortcut that only clears contact runs
/// along the edge of the margin (the free threshold), and a robot following it past a pillar
/// stood in that margin with no step better than standing.
fn roomy(a: [f64; 2], b: [f64; 2], risk: &dyn RiskField) -> bool {
    let bound = ROOMY_RISK.max(risk.static_risk(a[0], a[1])).max(risk.static_risk(b[0], b[1]));
    let n = (dist(a, b) / 0.05).ceil().max(1.0) as usize;
    (1..n).all(|k| {
        let s = k as f64 / n as f64;
        risk.static_risk(a[0] + s * (b[0] - a[0]), a[1] + s * (b[1] - a[1])) <= bound
    })
}

/// Whether the robot may follow the straight line a–b on a heuristic path: free of contact and
/// [`roomy`]. Shortcuts must be, and so must the line to the end of the segment it heads for.
fn followable(a: [f64; 2], b: [f64; 2], risk: &dyn RiskField) -> bool {
    risk.segment_free(a, b) && roomy(a, b, risk)
}

/// Closest point to `p` on the segment a–b.
fn project(p: [f64; 2], a: [f64; 2], b: [f64; 2]) -> [f64; 2] {
    let ab = [b[0] - a[0], b[1] - a[1]];
    let l2 = ab[0] * ab[0] + ab[1] * ab[1];
    let s = if l2 < 1e-12 { 0.0 } else { (((p[0] - a[0]) * ab[0] + (p[1] - a[1]) * ab[1]) / l2).clamp(0.0, 1.0) };
    [a[0] + s * ab[0], a[1] + s * ab[1]]
}

/// The heuristic path (rooted-tree meeting point → goal) and its Gaussian-mixture means.
#[derive(Clone, Debug)]
pub struct Heuristic {
    /// Polyline vertices, the last one is the goal.
    pub pts: Vec<[f64; 2]>,
    /// Length along the polyline from each vertex to the goal.
    pub togo: Vec<f64>,
    /// Mixture means, evenly spaced along the polyline.
    pub means: Vec<[f64; 2]>,
    /// Remaining length from each mean.
    pub means_togo: Vec<f64>,
}

impl Heuristic {
    /// Builds it from a polyline, optionally shortened by shortcuts.
    pub fn new(mut pts: Vec<[f64; 2]>, spacing: f64, shortcut: bool, risk: &dyn RiskField) -> Self {
        if shortcut && pts.len() > 2 {
            let mut out = vec![pts[0]];
            let mut i = 0;
            while i + 1 < pts.len() {
                let mut j = pts.len() - 1;
                while j > i + 1 && !followable(pts[i], pts[j], risk) {
                    j -= 1;
                }
                out.push(pts[j]);
                i = j;
            }
            pts = out;
        }
        let mut togo = vec![0.0; pts.len()];
        for k in (0..pts.len().saturating_sub(1)).rev() {
            togo[k] = togo[k + 1] + dist(pts[k], pts[k + 1]);
        }
        let mut means = vec![];
        let mut means_togo = vec![];
        for (k, w) in pts.windows(2).enumerate() {
            let l = dist(w[0], w[1]);
            let n = (l / spacing).ceil().max(1.0) as usize;
            for s in 0..n {
                let f = s as f64 / n as f64;
                means.push([w[0][0] + f * (w[1][0] - w[0][0]), w[0][1] + f * (w[1][1] - w[0][1])]);
                means_togo.push((1.0 - f) * l + togo[k + 1]);
            }
        }
        if let Some(last) = pts.last() {
            means.push(*last);
            means_togo.push(0.0);
        }
        Heuristic { pts, togo, means, means_togo }
    }

    /// Remaining length measured along segment `k` (the robot's), or along
    /// segment k + 1 for points within `reach` of the vertex joining them, and
    /// the point to head for (the end of that segment). Later segments are never
    /// used, so a point cannot "see" the far end of the path through a wall.
    pub fn to_go_and_aim(&self, p: [f64; 2], k: usize, reach: f64) -> (f64, [f64; 2]) {
        if self.pts.len() == 1 {
            return (dist(p, self.pts[0]), self.pts[0]);
        }
        let nseg = self.pts.len() - 1;
        let k = k.min(nseg - 1);
        let along = |k: usize| {
            let (a, b) = (self.pts[k], self.pts[k + 1]);
            let q = project(p, a, b);
            (dist(p, q) + dist(q, b) + self.togo[k + 1], b)
        };
        let mut best = along(k);
        if k + 1 < nseg && dist(p, self.pts[k + 1]) <= reach {
            let next = along(k + 1);
            if next.0 < best.0 {
                best = next;
            }
        }
        best
    }

    /// The segment the robot at `p` is on: the best one whose closest point it can reach in a
    /// straight line and whose end, where the robot heads ([`Heuristic::to_go_and_aim`]), it
    /// can drive to in a straight line off the margins (0 when none can be). Reaching the
    /// closest point alone, the robot aimed at a segment's end past a wall's end or a pillar
    /// and stood facing it.
    pub fn progress_segment(&self, p: [f64; 2], risk: &dyn RiskField) -> usize {
        let mut best = (f64::INFINITY, 0);
        for k in 0..self.pts.len().saturating_sub(1) {
            let q = project(p, self.pts[k], self.pts[k + 1]);
            let b = self.pts[k + 1];
            let c = dist(p, q) + dist(q, b) + self.togo[k + 1];
            if c < best.0 && risk.segment_free(p, q) && followable(p, b, risk) {
                best = (c, k);
            }
        }
        best.1
    }

    /// Total length.
    pub fn length(&self) -> f64 {
        self.togo.first().copied().unwrap_or(0.0)
    }

    /// x_rand ~ (1/L)·Σ N(μ_κ, σ²) over the means still ahead, i.e. with less
    /// than `here` (m) left to the goal.
    pub fn sample(&self, here: f64, sigma: f64, rng: &mut Rng) -> [f64; 2] {
        let ahead: Vec<usize> = (0..self.means.len()).filter(|&k| self.means_togo[k] < here).collect();
        let mu =
            if ahead.is_empty() { self.pts[self.pts.len() - 1] } else { self.means[ahead[rng.below(ahead.len())]] };
        [mu[0] + sigma * rng.normal(), mu[1] + sigma * rng.normal()]
    }
}
