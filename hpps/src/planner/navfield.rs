//! Distance to the goal around the static obstacles, for the recovery of a stuck robot.
//!
//! The tree's cost-to-go is the straight line (Risk-RRT) or the heuristic path (Multi-Risk-RRT),
//! and a robot whose every step must beat the root's cost has local minima at walls: beside a
//! door jamb, facing the goal through the wall, no step brings it closer, and it stood there
//! until the time limit (doorway 180006 with `occlusion_walk_speed` 1.2). A navigation function
//! has no such minima: Dijkstra from the goal over a coarse grid of the places where the disc
//! is clear of the map, each step costing its length times (1 + [`MARGIN_COST`] × static risk),
//! so the way it gives keeps to the middle of openings.
use super::dist;
use super::map::neighbours8;
use super::risk::RiskField;
use std::cmp::Ordering;
use std::collections::BinaryHeap;

/// Cell size (m): coarse, since the field is only the cost-to-go; the tree keeps the footprint.
const CELL: f64 = 0.1;
/// A step through a wall's margin costs up to 1 + this times its length.
const MARGIN_COST: f64 = 4.0;
/// At most this many cells (a 60 m × 60 m floor at [`CELL`]); larger maps get coarser cells.
const MAX_CELLS: usize = 360_000;

/// Cost-to-go from every reachable grid cell to one goal point.
#[derive(Clone, Debug)]
pub struct NavField {
    origin: [f64; 2],
    cell: f64,
    cols: usize,
    rows: usize,
    cost: Vec<f64>,
    goal: [f64; 2],
}

#[derive(PartialEq)]
struct Open(f64, usize);
impl Eq for Open {}
impl Ord for Open {
    fn cmp(&self, o: &Self) -> Ordering {
        o.0.total_cmp(&self.0).then(o.1.cmp(&self.1))
    }
}
impl PartialOrd for Open {
    fn partial_cmp(&self, o: &Self) -> Option<Ordering> {
        Some(self.cmp(o))
    }
}

impl NavField {
    /// The field toward `goal` over `risk`'s bounds; `None` when the goal's cell is blocked.
    pub fn build(risk: &dyn RiskField, goal: [f64; 2]) -> Option<Self> {
        let [x0, y0, x1, y1] = risk.bounds();
        let area = ((x1 - x0) * (y1 - y0)).max(0.0);
        let cell = CELL.max((area / MAX_CELLS as f64).sqrt());
        let cols = ((x1 - x0) / cell).ceil().max(1.0) as usize;
        let rows = ((y1 - y0) / cell).ceil().max(1.0) as usize;
        let mut f = NavField {
            origin: [x0, y0],
            cell,
            cols,
            rows,
            cost: vec![f64::INFINITY; cols * rows],
            goal,
        };
        let weight: Vec<f64> = (0..cols * rows)
            .map(|k| {
                let [x, y] = f.centre(k);
                let s = risk.static_risk(x, y);
                if s < 1.0 {
                    1.0 + MARGIN_COST * s
                } else {
                    f64::INFINITY
                }
            })
            .collect();
        let gi = ((goal[0] - x0) / cell).floor();
        let gj = ((goal[1] - y0) / cell).floor();
        if gi < 0.0 || gj < 0.0 || gi >= cols as f64 || gj >= rows as f64 {
            return None;
        }
        let g = gj as usize * cols + gi as usize;
        if !weight[g].is_finite() {
            return None;
        }
        let cost = &mut f.cost;
        cost[g] = 0.0;
        let mut open = BinaryHeap::from([Open(0.0, g)]);
        while let Some(Open(c, k)) = open.pop() {
            if c > cost[k] {
                continue;
            }
            let (i, j) = (k % cols, k / cols);
            for (ni, nj, di, dj) in neighbours8(i, j, cols, rows) {
                let n = nj * cols + ni;
                // A diagonal step needs both cells beside it clear, or it cuts a corner.
                if di != 0 && dj != 0 && !(weight[j * cols + ni].is_finite() && weight[nj * cols + i].is_finite()) {
                    continue;
                }
                let step = cell * ((di * di + dj * dj) as f64).sqrt() * 0.5 * (weight[k] + weight[n]);
                if c + step < cost[n] {
                    cost[n] = c + step;
                    open.push(Open(cost[n], n));
                }
            }
        }
        Some(f)
    }

    /// The centre of cell `k` (row-major).
    fn centre(&self, k: usize) -> [f64; 2] {
        [
            self.origin[0] + ((k % self.cols) as f64 + 0.5) * self.cell,
            self.origin[1] + ((k / self.cols) as f64 + 0.5) * self.cell,
        ]
    }

    /// The goal it leads to.
    pub fn goal(&self) -> [f64; 2] {
        self.goal
    }

    /// The point `length` (m) down the field's way from (x, y), or the goal if that is
    /// nearer: cell to cheapest neighbouring cell, as Dijkstra reached them. What the robot
    /// faces, as it faces the end of the heuristic path's segment: the way at its own cell
    /// turns from cell to cell, and facing it the robot turned instead of driving.
    pub fn ahead(&self, x: f64, y: f64, length: f64) -> [f64; 2] {
        let cell_of = |x: f64, y: f64| {
            let i = ((x - self.origin[0]) / self.cell).floor();
            let j = ((y - self.origin[1]) / self.cell).floor();
            (i >= 0.0 && j >= 0.0 && i < self.cols as f64 && j < self.rows as f64)
                .then(|| j as usize * self.cols + i as usize)
        };
        let Some(mut k) = cell_of(x, y).filter(|&k| self.cost[k].is_finite()) else {
            return self.goal;
        };
        let mut walked = 0.0;
        while walked < length && self.cost[k] > 0.0 {
            let mut next = k;
            for (ni, nj, _, _) in neighbours8(k % self.cols, k / self.cols, self.cols, self.rows) {
                let n = nj * self.cols + ni;
                if self.cost[n] < self.cost[next] {
                    next = n;
                }
            }
            if next == k {
                break;
            }
            walked += dist(self.centre(k), self.centre(next));
            k = next;
        }
        if self.cost[k] > 0.0 {
            self.centre(k)
        } else {
            self.goal
        }
    }

    /// Cost-to-go (m, margins weighed) from (x, y): bilinear among the four surrounding cell
    /// centres, so that it falls smoothly along the way (a lookup of the nearest cell's value
    /// plus the distance to it rose on some steps forward, and the robot stood in the door);
    /// beside blocked cells the cheapest reachable neighbour plus the distance to it; infinite
    /// where none is reachable.
    pub fn cost(&self, x: f64, y: f64) -> f64 {
        let fi = (x - self.origin[0]) / self.cell - 0.5;
        let fj = (y - self.origin[1]) / self.cell - 0.5;
        if !(fi.is_finite() && fj.is_finite()) {
            return f64::INFINITY;
        }
        let (i0, j0) = (fi.floor() as isize, fj.floor() as isize);
        let (u, v) = (fi - i0 as f64, fj - j0 as f64);
        let at = |i: isize, j: isize| {
            if i < 0 || j < 0 || i >= self.cols as isize || j >= self.rows as isize {
                f64::INFINITY
            } else {
                self.cost[j as usize * self.cols + i as usize]
            }
        };
        let c = [at(i0, j0), at(i0 + 1, j0), at(i0, j0 + 1), at(i0 + 1, j0 + 1)];
        if c.iter().all(|c| c.is_finite()) {
            return (1.0 - v) * ((1.0 - u) * c[0] + u * c[1]) + v * ((1.0 - u) * c[2] + u * c[3]);
        }
        let corners = [(0.0, 0.0), (1.0, 0.0), (0.0, 1.0), (1.0, 1.0)];
        c.iter().zip(corners).map(|(c, (cu, cv))| c + self.cell * (u - cu).hypot(v - cv)).fold(f64::INFINITY, f64::min)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::planner::{OccupancyMap, RiskParams, RobotLimits, SceneRisk};

    fn doorway() -> OccupancyMap {
        OccupancyMap::from_fn(400, 160, 0.05, [0.0, 0.0], |x, y| (10.0..10.3).contains(&x) && !(3.2..4.8).contains(&y))
    }

    fn scene(map: &OccupancyMap) -> SceneRisk<'_> {
        SceneRisk {
            map,
            boxes: vec![],
            pedestrians: vec![],
            now: 0.0,
            robot_radius: RobotLimits::default().radius(),
            params: RiskParams::default(),
        }
    }

    #[test]
    fn the_cost_goes_round_the_wall_through_the_door() {
        let m = doorway();
        let risk = scene(&m);
        let f = NavField::build(&risk, [16.0, 1.6]).unwrap();
        // Through the door's middle: (9, 1.6) → (10.15, 4) → (16, 1.6) is 8.98 m, 7 m straight;
        // the grid's eight directions and the jambs' margins add to it.
        let c = f.cost(9.0, 1.6);
        assert!((8.9..11.5).contains(&c), "cost-to-go {c:.2} m");
        // It falls all the way along that route, and is ~0 at the goal.
        let route = [[9.0, 1.6], [9.6, 2.8], [10.15, 4.0], [11.0, 3.6], [13.0, 2.8], [16.0, 1.6]];
        let costs: Vec<f64> = route.iter().map(|p| f.cost(p[0], p[1])).collect();
        assert!(costs.windows(2).all(|w| w[1] < w[0]), "{costs:?}");
        assert!(costs[5] < 0.1);
        // Inside the wall nothing is reachable.
        assert!(f.cost(10.15, 1.0).is_infinite());
        // The way ahead from below the door leads up to it, not at the goal through the wall.
        let [ax, ay] = f.ahead(9.0, 1.6, 1.0);
        assert!(ay > 2.2 && ax < 10.0, "aims at ({ax:.2}, {ay:.2})");
        assert_eq!(f.ahead(16.0, 1.6, 1.0), [16.0, 1.6]);
    }

    #[test]
    fn a_goal_the_disc_cannot_stand_on_gives_no_field() {
        let m = doorway();
        assert!(NavField::build(&scene(&m), [10.15, 1.0]).is_none());
        assert!(NavField::build(&scene(&m), [-5.0, 1.0]).is_none());
    }
}
