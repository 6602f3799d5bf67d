//! Static obstacles known from the map: the clearance the planner reads is never more
//! than the true distance, and a robot whose disc may already touch an obstacle does not
//! turn on the spot (loitering seed 60002: a corner of the body touched a pillar).
mod planner_support;
use hpps::planner::subtrees::Heuristic;
use hpps::planner::*;
use hpps::pose::Pose2;
use planner_support::*;

/// A 10 m × 6 m hall at 5 cm with a round pillar of radius 0.4 m at (5, 3).
fn pillar_map() -> OccupancyMap {
    OccupancyMap::from_fn(200, 120, 0.05, [0.0, 0.0], |x, y| (x - 5.0).hypot(y - 3.0) < 0.4)
}

/// Distance from (x, y) to the nearest blocked cell's square (brute force).
fn true_clearance(m: &OccupancyMap, x: f64, y: f64) -> f64 {
    let mut best = f64::INFINITY;
    for j in 0..m.height {
        for i in 0..m.width {
            if !m.blocked_ij(i, j) {
                continue;
            }
            let x0 = m.origin[0] + i as f64 * m.resolution;
            let y0 = m.origin[1] + j as f64 * m.resolution;
            let dx = (x0 - x).max(x - x0 - m.resolution).max(0.0);
            let dy = (y0 - y).max(y - y0 - m.resolution).max(0.0);
            best = best.min(dx.hypot(dy));
        }
    }
    best
}

/// Whether the rectangular body at `pose` overlaps a blocked cell (the simulator's test).
fn body_touches(m: &OccupancyMap, pose: &Pose2, lim: &RobotLimits) -> bool {
    let (hl, hw) = (0.5 * lim.length, 0.5 * lim.width);
    let n = 40;
    (0..=n).any(|k| {
        let s = -1.0 + 2.0 * k as f64 / n as f64;
        [[s * hl, hw], [s * hl, -hw], [hl, s * hw], [-hl, s * hw]].iter().any(|&q| {
            let [x, y] = pose.transform_point(q);
            m.cell(x, y) != Cell::Free
        })
    })
}

#[test]
fn clearance_is_never_more_than_the_distance_to_the_nearest_obstacle() {
    let m = pillar_map();
    let mut worst: f64 = 0.0;
    // A 1 cm grid around the pillar, off the cell centres.
    for a in 0..120 {
        for b in 0..120 {
            let (x, y) = (4.4 + 0.01 * a as f64 + 0.003, 2.4 + 0.01 * b as f64 + 0.007);
            let over = m.clearance(x, y) - true_clearance(&m, x, y);
            worst = worst.max(over);
        }
    }
    assert!(worst <= 1e-6, "the lookup overstates the clearance by {worst:.3} m");
    // And it stays useful: within a cell diagonal of the truth 1 m out.
    let (x, y) = (6.4, 3.0);
    assert!(true_clearance(&m, x, y) - m.clearance(x, y) < m.resolution * std::f64::consts::SQRT_2);
}

#[test]
fn a_robot_whose_disc_may_touch_a_pillar_does_not_turn_on_the_spot() {
    // Where the cell-centre value said the disc was clear but it was not (the closed loop
    // put the robot there by tracking error), facing away from the goal: turning on the spot
    // sweeps the body's corners through the pillar. The robot must drive out first.
    let m = pillar_map();
    let lim = RobotLimits::default();
    let r = lim.radius();
    let (x, y) = (0..400)
        .flat_map(|k| {
            let a = 0.01 * k as f64;
            (0..30).map(move |d| {
                let rho = 0.4 + r - 0.03 + 0.002 * d as f64;
                (5.0 + rho * a.cos(), 3.0 + rho * a.sin())
            })
        })
        .find(|&(x, y)| {
            let tc = true_clearance(&m, x, y);
            m.cell_clearance(x, y) > r + 0.005 && tc < r && tc > r - 0.01
        })
        .expect("a place where the per-cell value overstates the clearance past the disc");
    // Facing the pillar's centre, body touching nothing yet, the goal behind.
    let heading = (3.0 - y).atan2(5.0 - x);
    let goals = [heading + std::f64::consts::PI, heading + 0.5 * std::f64::consts::PI];
    for kind in [PlannerKind::RiskRrt, PlannerKind::MultiRiskRrt] {
        for (g, &away) in goals.iter().enumerate() {
            for seed in 0..3 {
                // Heading turned by 45° so the corners, not the faces, are nearest; not touching.
                let start = [heading, heading + 0.785]
                    .into_iter()
                    .map(|th| Pose2::new(x, y, th))
                    .find(|p| !body_touches(&m, p, &lim))
                    .expect("a start heading that does not touch");
                let risk = scene(&m, vec![]);
                let mut p = Planner::new(kind, PlannerParams::default(), lim, seed).unwrap();
                p.set_goal(Pose2::new(x + 2.0 * away.cos(), y + 2.0 * away.sin(), away));
                let states = drive_ideal(&mut p, &risk, start, 20);
                for w in states.windows(2) {
                    // Intermediate headings of each step too (a turn sweeps the corners).
                    for k in 0..=10 {
                        let s = k as f64 / 10.0;
                        let q = propagate(&w[0].pose, w[1].v, w[1].w, s * p.params().dt);
                        if w[1].t > w[0].t && (w[1].v != 0.0 || w[1].w != 0.0) {
                            assert!(
                                !body_touches(&m, &q, &lim),
                                "{kind:?} goal {g} seed {seed}: the moving body touches the pillar at {q:?}"
                            );
                        }
                    }
                }
            }
        }
    }
}

#[test]
fn only_the_ends_of_a_wall_hide_people_from_the_side() {
    // A wall x ∈ [5, 5.3] from the bottom border up to y = 3: its end is a convex corner,
    // its faces and the map border are not.
    let m = OccupancyMap::from_fn(200, 120, 0.05, [0.0, 0.0], |x, y| (5.0..5.3).contains(&x) && y < 3.0);
    let end = |x: f64, y: f64| (x - 5.0).hypot(y - 3.0).min((x - 5.3).hypot(y - 3.0));
    for (x, y) in [(4.5, 1.5), (4.5, 3.5), (2.0, 5.0), (5.15, 4.0), (1.0, 1.0)] {
        let d = m.corner_distance(x, y);
        assert!(d <= end(x, y) + 1e-9, "({x}, {y}): {d:.3} past the wall's end at {:.3}", end(x, y));
        assert!(d > end(x, y) - 0.15, "({x}, {y}): {d:.3}, the wall's end is {:.3} away", end(x, y));
    }
    // Beside the face, 0.5 m from it: the corner is 1.5 m up, the face does not count.
    assert!(m.corner_distance(4.5, 1.5) > 1.4);
    let open = open_map(10.0, 6.0);
    assert!(open.corner_distance(5.0, 3.0).is_infinite(), "nothing hides anyone in an empty hall");
    let risk = scene(&m, vec![]);
    let lim = RobotLimits::default();
    // Asking only that the robot can stop before the corner (`occlusion_walk_speed` 0).
    let stopping = PlannerParams { occlusion_walk_speed: 0.0, ..PlannerParams::default() };
    let p = Planner::new(PlannerKind::MultiRiskRrt, stopping, lim, 1).unwrap();
    // Far from the end: full speed; right by it, driving toward it: only the crawl.
    let crawl = PlannerParams::default().occlusion_min_speed;
    assert!(p.occlusion_allows(&Pose2::new(2.0, 5.0, 0.0), lim.v_max, &risk));
    let toward = Pose2::new(4.6, 3.2, 0.0);
    assert!(p.occlusion_allows(&toward, crawl, &risk));
    assert!(!p.occlusion_allows(&toward, crawl + 0.1, &risk));
    // Reversing toward it is limited too; driving away from it (it is behind) is not.
    assert!(!p.occlusion_allows(&Pose2::new(4.6, 3.2, std::f64::consts::PI), -(crawl + 0.1), &risk));
    assert!(p.occlusion_allows(&Pose2::new(4.6, 3.2, std::f64::consts::PI), lim.v_max, &risk));
    // Just past the end, moving on (the end beside and behind): full speed.
    assert!(p.occlusion_allows(&Pose2::new(5.6, 3.4, 0.0), lim.v_max, &risk));
    // 1.4 m from the end (gap to the disc), driving at it at 0.8 m/s: it can stop before the
    // corner (0.77 m), but someone stepping out there at 1.2 m/s (the default) would meet it first.
    let before = Pose2::new(5.0 - 1.4 - lim.radius(), 3.0, 0.0);
    assert!(p.occlusion_allows(&before, lim.v_max, &risk));
    let q = Planner::new(PlannerKind::MultiRiskRrt, PlannerParams::default(), lim, 1).unwrap();
    assert!(!q.occlusion_allows(&before, lim.v_max, &risk));
    assert!(!q.occlusion_allows(&before, 0.5, &risk));
    assert!(q.occlusion_allows(&before, crawl, &risk));
    // The gap ahead: the nearest corner cell in front, none past `reach`.
    let d = m.corner_distance_ahead(4.0, 3.0, [1.0, 0.0], 2.0);
    assert!(d <= 1.0 && d > 0.9, "{d}");
    assert!(m.corner_distance_ahead(4.0, 3.0, [-1.0, 0.0], 2.0).is_infinite());
    assert!(m.corner_distance_ahead(4.0, 3.0, [1.0, 0.0], 0.5).is_infinite());
}

/// The margin waiver lets a robot already inside an obstacle's margin take a step that does
/// not bring it closer; it asks [`RiskField::smooth_clearance`]. A step straight away from the
/// pillar, of the lengths the tree takes from rest, is never read as closer there. The lower
/// bound ([`OccupancyMap::clearance`]) falls off in every direction from a cell's centre, and
/// reads many such steps as closer.
#[test]
fn a_step_straight_away_from_a_pillar_is_never_read_as_closer() {
    let m = pillar_map();
    let (mut n, mut closer, mut lb_closer) = (0, 0, 0);
    for k in 0..720 {
        let a = k as f64 * std::f64::consts::TAU / 720.0;
        let dir = [a.cos(), a.sin()];
        for d in 0..25 {
            // From touching (0.306 m) to past the margin (0.356 m) and beyond.
            let rho = 0.4 + 0.29 + 0.004 * d as f64;
            let p = [5.0 + rho * dir[0], 3.0 + rho * dir[1]];
            for step in [0.0135, 0.027, 0.054] {
                let q = [p[0] + step * dir[0], p[1] + step * dir[1]];
                n += 1;
                closer += (m.smooth_clearance(q[0], q[1]) < m.smooth_clearance(p[0], p[1]) - 1e-9) as usize;
                lb_closer += (m.clearance(q[0], q[1]) < m.clearance(p[0], p[1])) as usize;
            }
        }
    }
    assert_eq!(closer, 0, "{closer} of {n} steps straight away from the pillar read as closer");
    assert!(lb_closer * 10 > n, "the lower bound read only {lb_closer} of {n} steps as closer");
}

/// A robot stopped just inside a pillar's margin (the closed loop brakes it there), facing
/// the pillar, with the goal behind it, must turn round and drive out, as it does from the
/// trolley's margin (planner_reach). The margin waiver lets a step through when it does not
/// bring the robot closer to the obstacle; it used to ask the clearance's lower bound, which
/// falls off in every direction from a cell's centre, so from most places in a map
/// obstacle's margin every step out counted as closer and the robot turned on the spot
/// until the time limit (loitering seed 80012, beside a pillar). Tried all round the pillar.
#[test]
fn a_robot_stopped_inside_a_pillars_margin_turns_round_and_drives_out() {
    let m = pillar_map();
    let lim = RobotLimits::default();
    let th = PlannerParams::default().threshold;
    let risk = scene(&m, vec![]);
    let (mut tried, mut stuck) = (0, vec![]);
    for k in 0..16 {
        let a = k as f64 * std::f64::consts::TAU / 16.0;
        let at = |rho: f64| (5.0 + rho * a.cos(), 3.0 + rho * a.sin());
        // Outward from the pillar to where the risk drops to the threshold, then back in to
        // the first place over it where the disc does not touch the pillar.
        let edge = (0..800)
            .map(|d| 0.4 + 0.001 * d as f64)
            .find(|&rho| {
                let (x, y) = at(rho);
                risk.risk(x, y, 0.0) <= th
            })
            .unwrap();
        let Some(start) = (1..40).map(|d| at(edge - 0.002 * d as f64)).find_map(|(x, y)| {
            let start = Pose2::new(x, y, a + std::f64::consts::PI);
            let r = risk.risk(x, y, 0.0);
            (r > th + 0.03 && r < 1.0 && !body_touches(&m, &start, &lim)).then_some(start)
        }) else {
            continue;
        };
        let (x, y) = (start.x, start.y);
        tried += 1;
        let goal = Pose2::new(x + 1.5 * a.cos(), y + 1.5 * a.sin(), a);
        for kind in [PlannerKind::RiskRrt, PlannerKind::MultiRiskRrt] {
            let mut p = Planner::new(kind, PlannerParams::default(), lim, 5).unwrap();
            p.set_goal(goal);
            let states = drive_ideal(&mut p, &risk, start, 120);
            let last = states.last().unwrap();
            if !p.at_goal(&last.pose) {
                stuck.push(format!("{kind:?} from {start:?} (angle {k}/16) stood at {:?}", last.pose));
            }
        }
    }
    assert!(tried >= 12, "only {tried} starting places inside the margin");
    assert!(stuck.is_empty(), "{} of {} runs did not drive out:\n{}", stuck.len(), 2 * tried, stuck.join("\n"));
}

/// A robot at rest just outside a wall's margin, whose way on through a door passes inside the
/// margin of the door's jamb: every first step forward takes on static risk, which standing
/// still never does. Weighed against standing with that risk, no move beat the root, and the
/// robot stood there until the time limit (doorway-counterflow seed 180014 once the occlusion
/// speed counted people walking out of the door: 60 s at (9.19, 3.35) after the crowd had
/// passed). After `planner.recovery_after` standing, a move counts the people's share of its
/// risk only: waiting lets people walk on, it does not move the walls. Tried on several seeds.
#[test]
fn a_robot_at_rest_beside_a_door_jamb_drives_on_through_the_door() {
    // The doorway scenario's map: a wall x ∈ [10, 10.3] with a door y ∈ [3.2, 4.8].
    let m =
        OccupancyMap::from_fn(400, 160, 0.05, [0.0, 0.0], |x, y| (10.0..10.3).contains(&x) && !(3.2..4.8).contains(&y));
    let risk = scene(&m, vec![]);
    let start = Pose2::new(9.19, 3.35, 19f64.to_radians());
    let ahead = Pose2::new(9.24, 3.36, start.theta);
    assert!(
        risk.static_risk(ahead.x, ahead.y) > risk.static_risk(start.x, start.y) + 0.05,
        "the first step forward must take on static risk for this test to mean anything"
    );
    for seed in 1..=4 {
        let mut p =
            Planner::new(PlannerKind::MultiRiskRrt, PlannerParams::default(), RobotLimits::default(), seed).unwrap();
        p.set_goal(Pose2::new(16.45, 6.0, 0.0));
        let states = drive_ideal(&mut p, &risk, start, 150);
        let end = states.last().unwrap().pose;
        assert!(end.x > 11.0, "seed {seed}: still at ({:.2}, {:.2}) after {} cycles", end.x, end.y, states.len() - 1);
    }
}

/// Largest static risk along the polyline, sampled every 2 cm.
fn worst_static_risk(risk: &dyn RiskField, pts: &[[f64; 2]]) -> f64 {
    let mut worst: f64 = 0.0;
    for w in pts.windows(2) {
        let n = (dist(w[0], w[1]) / 0.02).ceil() as usize;
        for k in 0..=n {
            let s = k as f64 / n as f64;
            worst = worst.max(risk.static_risk(w[0][0] + s * (w[1][0] - w[0][0]), w[0][1] + s * (w[1][1] - w[0][1])));
        }
    }
    worst
}

#[test]
fn the_heuristic_path_keeps_off_a_pillars_margin_where_there_is_room() {
    // Multi-Risk-RRT's heuristic path is the sub-trees' polyline shortened by straight
    // shortcuts. A shortcut that only cleared contact ran along the edge of the pillar's
    // margin, and a robot following it stood there with no step better than standing
    // (crowd-trolley 140001 with `occlusion_walk_speed` 1.2: 26 s beside the pillar).
    let m = pillar_map();
    let risk = scene(&m, vec![]);
    let (a, b, c) = ([1.0, 3.85], [5.0, 4.6], [9.0, 3.85]);
    // The control: the straight line a–c is free of contact but deep in the margin.
    assert!(risk.segment_free(a, c));
    assert!(worst_static_risk(&risk, &[a, c]) > 0.7, "the test's line does not graze the pillar's margin");
    let h = Heuristic::new(vec![a, b, c], 0.5, true, &risk);
    assert!(h.pts.len() == 3, "the shortcut took the line past the pillar: {:?}", h.pts);
    let worst = worst_static_risk(&risk, &h.pts);
    assert!(worst <= 0.5, "the heuristic path reaches static risk {worst:.2}");
    // On an open floor the shortcut still straightens the path.
    let open = open_map(10.0, 6.0);
    let free = scene(&open, vec![]);
    assert_eq!(Heuristic::new(vec![a, b, c], 0.5, true, &free).pts, vec![a, c]);
}

/// The robot heads for the end of the heuristic path's segment it is on. Which segment that is
/// was chosen by its closest point alone, so beside a partition's end the robot took the
/// segment round the end, whose far vertex lies behind the wall, faced the wall on the
/// straight line to it and stood there (static-hall 160000, loitering 40008 by a pillar:
/// the one timeout of the eleven sets). The segment's end must be in reach too.
#[test]
fn the_robot_heads_for_a_point_of_the_heuristic_path_it_can_drive_to() {
    // The hall's partition: x 9–9.3 up to y = 6, the way round above it.
    let m = OccupancyMap::from_fn(300, 200, 0.05, [0.0, 0.0], |x, y| (9.0..9.3).contains(&x) && y < 6.0);
    let risk = scene(&m, vec![]);
    let pts = vec![[5.3, 5.7], [8.4, 6.7], [9.3, 6.7], [10.1, 6.2], [14.5, 3.0]];
    let h = Heuristic::new(pts.clone(), 0.5, false, &risk);
    let p = [7.55, 5.59];
    // The trap: the segment round the wall's end starts in sight, its end is behind the wall.
    assert!(risk.segment_free(p, pts[2]) && !risk.segment_free(p, pts[3]));
    let lambda = PlannerParams::default().multi.lambda;
    let k = h.progress_segment(p, &risk);
    let (_, aim) = h.to_go_and_aim(p, k, lambda);
    assert!(k <= 1, "segment {k}, heading for ({:.1}, {:.1})", aim[0], aim[1]);
    assert!(risk.segment_free(p, aim), "aims at {aim:?}");
    // Past the wall's end, the robot goes on along the path.
    let beyond = [9.6, 6.8];
    assert!(h.progress_segment(beyond, &risk) >= 2);
}

/// A robot facing its goal through a wall, with the door off to the side: every step toward
/// the door takes it farther from the goal in a straight line, so on the straight-line
/// cost-to-go (Risk-RRT's) no step beats standing, and without the recovery it stood there.
/// Once it has stayed put for `recovery_after`, the planner goes by a navigation field around
/// the walls until it has made a metre of progress on it (doorway 180006 with
/// `occlusion_walk_speed` 1.2 stalled so beside the jamb until the time limit).
#[test]
fn a_robot_facing_its_goal_through_a_wall_finds_the_door() {
    let m =
        OccupancyMap::from_fn(400, 160, 0.05, [0.0, 0.0], |x, y| (10.0..10.3).contains(&x) && !(3.2..4.8).contains(&y));
    let risk = scene(&m, vec![]);
    let start = Pose2::new(8.5, 1.6, 0.0);
    let goal = Pose2::new(16.0, 1.6, 0.0);
    let run = |params: PlannerParams, seed: u64| {
        let mut p = Planner::new(PlannerKind::RiskRrt, params, RobotLimits::default(), seed).unwrap();
        p.set_goal(goal);
        drive_ideal(&mut p, &risk, start, 300)
    };
    for seed in 1..=3 {
        let states = run(PlannerParams::default(), seed);
        let end = states.last().unwrap().pose;
        assert!(
            end.distance(&goal) < 0.5,
            "seed {seed}: at ({:.2}, {:.2}) after {} cycles",
            end.x,
            end.y,
            states.len() - 1
        );
        // The control: with the recovery off the robot never gets past the wall.
        let off = PlannerParams { recovery_after: 1e9, ..PlannerParams::default() };
        let stuck = run(off, seed);
        assert!(stuck.iter().all(|s| s.pose.x < 10.0), "seed {seed}: the control passed the wall without the recovery");
    }
}
