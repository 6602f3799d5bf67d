//! The time-indexed search tree as an arena. A child is always stored after its
//! parent, so re-rooting ("keep one subtree") is one forward marking pass and a
//! compaction, with no child lists to maintain.
use crate::pose::Pose2;

/// Marker for "no parent".
pub const NONE: u32 = u32::MAX;

/// One tree node: the state reached at absolute time `t` by applying the twist
/// `(v, w)` from its parent for one time step.
#[derive(Clone, Debug)]
pub struct Node {
    /// Pose reached at `t`.
    pub pose: Pose2,
    /// Forward speed applied from the parent, m/s.
    pub v: f64,
    /// Turn rate applied from the parent, rad/s, CCW.
    pub w: f64,
    /// Absolute time, seconds.
    pub t: f64,
    /// Index of the parent node; [`NONE`] for the root.
    pub parent: u32,
    /// Steps from the root (0 for the root).
    pub depth: u32,
    /// Risk of this node alone (end and mid-step pose).
    pub own_risk: f64,
    /// max(own risk, parent's risk), the root excluded (the present cannot be changed).
    pub risk: f64,
    /// Bit k set while control k of this node's window is still untried.
    pub open: u64,
    /// Cached heading direction of motion (cos, sin).
    pub dir: [f64; 2],
}

impl Node {
    /// A root node from the robot state.
    pub fn root(pose: Pose2, v: f64, w: f64, t: f64, n_controls: usize) -> Self {
        let mut n = Node {
            pose,
            v,
            w,
            t,
            parent: NONE,
            depth: 0,
            own_risk: 0.0,
            risk: 0.0,
            open: full_mask(n_controls),
            dir: [1.0, 0.0],
        };
        n.dir = motion_dir(&pose, v);
        n
    }
}

/// Bit mask with the low `n` bits set (n ≤ 64).
pub fn full_mask(n: usize) -> u64 {
    if n >= 64 {
        u64::MAX
    } else {
        (1u64 << n) - 1
    }
}

/// Unit vector of the direction of motion: the heading, flipped when reversing.
pub fn motion_dir(p: &Pose2, v: f64) -> [f64; 2] {
    let (s, c) = p.theta.sin_cos();
    if v < 0.0 {
        [-c, -s]
    } else {
        [c, s]
    }
}

/// Arena of nodes; index 0 is the root.
#[derive(Clone, Debug, Default)]
pub struct Tree {
    /// The nodes, each stored after its parent.
    pub nodes: Vec<Node>,
}

impl Tree {
    /// A tree holding only `root`.
    pub fn with_root(root: Node) -> Self {
        Tree { nodes: vec![root] }
    }

    /// Number of nodes, the root included.
    pub fn len(&self) -> usize {
        self.nodes.len()
    }

    /// Whether there is no node, not even a root.
    pub fn is_empty(&self) -> bool {
        self.nodes.is_empty()
    }

    /// Appends a child and returns its index.
    pub fn push(&mut self, node: Node) -> u32 {
        debug_assert!(node.parent == NONE || (node.parent as usize) < self.nodes.len());
        self.nodes.push(node);
        (self.nodes.len() - 1) as u32
    }

    /// Indices from the root down to `leaf`, inclusive.
    pub fn path_to(&self, leaf: u32) -> Vec<u32> {
        let mut out = vec![leaf];
        let mut k = leaf;
        while self.nodes[k as usize].parent != NONE {
            k = self.nodes[k as usize].parent;
            out.push(k);
        }
        out.reverse();
        out
    }

    /// Keeps only the subtree under `new_root`, which becomes index 0 at depth
    /// 0. Returns the old→new index map (`NONE` for deleted nodes).
    pub fn reroot(&mut self, new_root: u32) -> Vec<u32> {
        let n = self.nodes.len();
        let mut map = vec![NONE; n];
        let mut next = 0u32;
        for i in (new_root as usize)..n {
            let keep = i == new_root as usize || {
                let p = self.nodes[i].parent;
                p != NONE && map[p as usize] != NONE
            };
            if keep {
                map[i] = next;
                next += 1;
            }
        }
        let mut kept = Vec::with_capacity(next as usize);
        for (i, node) in self.nodes.drain(..).enumerate() {
            if map[i] == NONE {
                continue;
            }
            let mut node = node;
            if i == new_root as usize {
                node.parent = NONE;
                node.depth = 0;
            } else {
                node.parent = map[node.parent as usize];
                node.depth = kept.get(node.parent as usize).map_or(1, |p: &Node| p.depth + 1);
            }
            kept.push(node);
        }
        self.nodes = kept;
        map
    }
}
