//! Aggregates episodes into the `sim-plan` table and draws one run's
//! trajectories (map, trolley, pedestrians, both planners) as a PNG.
use super::closed_loop::{Episode, Outcome};
use super::scenario::Scenario;
use crate::plot::{Figure, Style};
use hpps::error::Result;
use hpps::planner::Cell;
use hpps::pose::Pose2;
use std::path::Path;

/// Statistics of one planner over many seeds.
#[derive(Clone, Debug, PartialEq)]
pub struct Summary {
    /// Episodes run.
    pub runs: usize,
    /// Episodes that ended at the true grasp pose.
    pub successes: usize,
    /// The moving robot touched someone or something.
    pub collisions: usize,
    /// Someone walked into the robot while it stood still (counted apart).
    pub hit_standing: usize,
    /// Still driving or waiting at the time limit (a stall).
    pub timeouts: usize,
    /// Unreachable goal, or stopped at the estimated goal but off the true one.
    pub other_failures: usize,
    /// Mean execution time of successful runs, s (NaN if none).
    pub mean_exec_time: f64,
    /// Mean path length of successful runs, m (NaN if none).
    pub mean_path_length: f64,
    /// Median planning time per cycle over all cycles of all runs, ms.
    pub cycle_median_ms: f64,
    /// 95th percentile of the same, ms.
    pub cycle_p95_ms: f64,
    /// Longest planning cycle, ms.
    pub cycle_max_ms: f64,
}

/// Quantile by nearest rank of an unsorted sample (NaN when empty).
pub fn quantile(xs: &[f64], q: f64) -> f64 {
    if xs.is_empty() {
        return f64::NAN;
    }
    let mut v = xs.to_vec();
    v.sort_by(f64::total_cmp);
    let k = ((q * v.len() as f64).ceil() as usize).clamp(1, v.len()) - 1;
    v[k]
}

fn mean(xs: impl Iterator<Item = f64>) -> f64 {
    let (s, n) = xs.fold((0.0, 0usize), |(s, n), x| (s + x, n + 1));
    if n == 0 {
        f64::NAN
    } else {
        s / n as f64
    }
}

/// Summarises episodes of one planner.
pub fn summarize(eps: &[Episode]) -> Summary {
    let ok = || eps.iter().filter(|e| e.outcome == Outcome::Success);
    let cycles: Vec<f64> = eps.iter().flat_map(|e| e.cycle_ms.iter().copied()).collect();
    let count = |o: Outcome| eps.iter().filter(|e| e.outcome == o).count();
    Summary {
        runs: eps.len(),
        successes: count(Outcome::Success),
        collisions: count(Outcome::Collision),
        hit_standing: count(Outcome::HitStanding),
        timeouts: count(Outcome::TimedOut),
        other_failures: count(Outcome::Unreachable) + count(Outcome::Missed),
        mean_exec_time: mean(ok().map(|e| e.exec_time)),
        mean_path_length: mean(ok().map(|e| e.path_length)),
        cycle_median_ms: quantile(&cycles, 0.5),
        cycle_p95_ms: quantile(&cycles, 0.95),
        cycle_max_ms: cycles.iter().copied().fold(f64::NAN, f64::max),
    }
}

impl Summary {
    /// Header matching [`Summary::row`].
    pub fn header() -> String {
        format!(
            "{:<22} {:<15} {:>5} {:>8} {:>6} {:>7} {:>8} {:>6} {:>10} {:>9} {:>10} {:>9}",
            "scenario",
            "planner",
            "runs",
            "success",
            "coll.",
            "hit st.",
            "timeout",
            "other",
            "exec t (s)",
            "path (m)",
            "cycle med",
            "cycle p95"
        )
    }
    /// One table row.
    pub fn row(&self, scenario: &str, planner: &str) -> String {
        format!(
            "{:<22} {:<15} {:>5} {:>7.0}% {:>6} {:>7} {:>8} {:>6} {:>10.1} {:>9.1} {:>7.1} ms {:>6.1} ms",
            scenario,
            planner,
            self.runs,
            100.0 * self.successes as f64 / self.runs.max(1) as f64,
            self.collisions,
            self.hit_standing,
            self.timeouts,
            self.other_failures,
            self.mean_exec_time,
            self.mean_path_length,
            self.cycle_median_ms,
            self.cycle_p95_ms
        )
    }
}

fn box_outline(p: &Pose2, hl: f64, hw: f64) -> Vec<(f64, f64)> {
    [[hl, hw], [-hl, hw], [-hl, -hw], [hl, -hw], [hl, hw]]
        .iter()
        .map(|&c| {
            let [x, y] = p.transform_point(c);
            (x, y)
        })
        .collect()
}

/// Draws the map, the trolley, the grasp pose, pedestrian tracks and each
/// labelled robot trajectory into a PNG. Refuses to overwrite unless `force`.
pub fn render_runs(
    scn: &Scenario,
    runs: &[(&str, &Episode)],
    trolley_half: (f64, f64),
    path: &Path,
    force: bool,
) -> Result<()> {
    let mut fig = Figure::new(format!("{}: one run", scn.name)).x_label("x (m)").y_label("y (m)").equal_aspect(true);
    let m = &scn.map;
    let stride = ((0.1 / m.resolution).round() as usize).max(1);
    let mut walls = vec![];
    for j in (0..m.height).step_by(stride) {
        for i in (0..m.width).step_by(stride) {
            if m.cells()[j * m.width + i] != Cell::Free {
                walls.push((
                    m.origin[0] + (i as f64 + 0.5) * m.resolution,
                    m.origin[1] + (j as f64 + 0.5) * m.resolution,
                ));
            }
        }
    }
    let b = m.bounds();
    fig = fig.x_range(b[0], b[2]).y_range(b[1], b[3]);
    fig.add("walls", walls, Style::Scatter, Some([90, 90, 90]));
    if let Some((_, ep)) = runs.first() {
        fig.add("trolley", box_outline(&ep.trolley, trolley_half.0, trolley_half.1), Style::Line, Some([0, 0, 0]));
        let g = ep.grasp;
        let tip = (g.x + 0.4 * g.theta.cos(), g.y + 0.4 * g.theta.sin());
        fig.add("grasp pose", vec![(g.x, g.y), tip], Style::Line, Some([214, 39, 40]));
        let n = ep.ped_paths.first().map_or(0, |v| v.len());
        let mut pts = vec![];
        for k in 0..n {
            let mut last: Option<[f64; 2]> = None;
            for frame in ep.ped_paths.iter().step_by(3) {
                let p = frame[k];
                // Break the line where a wrapping pedestrian jumps across the map.
                if last.is_some_and(|q| hpps::planner::dist(q, p) > 1.0) {
                    pts.push((f64::NAN, f64::NAN));
                }
                pts.push((p[0], p[1]));
                last = Some(p);
            }
            pts.push((f64::NAN, f64::NAN));
        }
        fig.add("pedestrians (first run)", pts, Style::Line, Some([190, 190, 190]));
    }
    let colors = [[31, 119, 180], [255, 127, 14], [44, 160, 44], [148, 103, 189]];
    for (k, (name, ep)) in runs.iter().enumerate() {
        let pts: Vec<(f64, f64)> = ep.robot_path.iter().map(|p| (p.x, p.y)).collect();
        fig.add(format!("{name} ({})", ep.outcome.name()), pts, Style::Line, Some(colors[k % colors.len()]));
    }
    fig.save_png(path, 900, 700, force)
}
