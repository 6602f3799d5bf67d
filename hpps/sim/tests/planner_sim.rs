//! Closed-loop behaviour: waiting for a crossing pedestrian in a corridor,
//! Multi-Risk-RRT's heuristic path through the only opening, and the shipped
//! scenario files.
use hpps::planner::*;
use hpps::pose::Pose2;
use hpps_sim::sim::scenario::{JitterSpec, PedModel, PedSpec, PerceptionSpec};
use hpps_sim::sim::{run_episode, Outcome, Scenario, SimConfig};
use std::path::{Path, PathBuf};

/// A 2 m wide corridor along x (y ∈ [2, 4]) with a doorway at x ∈ [3, 4.2]
/// through which one pedestrian crosses at constant velocity. Reaching the
/// doorway at full acceleration takes the robot about 4 s, exactly when the
/// pedestrian is there: the robot has to wait.
fn corridor(with_ped: bool) -> Scenario {
    let map = OccupancyMap::from_fn(280, 120, 0.05, [0.0, 0.0], |x, y| {
        let wall = (1.5..2.0).contains(&y) || (4.0..4.5).contains(&y);
        wall && !(3.0..4.2).contains(&x)
    });
    let pedestrians = if with_ped {
        vec![PedSpec {
            position: [3.6, 3.0 - 0.7 * 4.0],
            velocity: [0.0, 0.7],
            model: PedModel::Constant,
            waypoints: vec![],
            speed: 0.7,
            radius: 0.25,
            start_time: 0.0,
        }]
    } else {
        vec![]
    };
    Scenario {
        name: "corridor".into(),
        description: String::new(),
        map_path: PathBuf::new(),
        map,
        time_limit: 60.0,
        wrap: false,
        robot_start: Pose2::new(0.9, 3.0, 0.0),
        trolley: Pose2::new(12.0, 3.0, 0.0),
        standoff: 0.55,
        perception: PerceptionSpec {
            sigma_pos_near: 0.0,
            sigma_pos_far: 0.0,
            sigma_theta_near: 0.0,
            sigma_theta_far: 0.0,
            ..Default::default()
        },
        jitter: JitterSpec {
            pedestrian_position: 0.0,
            pedestrian_speed: 0.0,
            robot_position: 0.0,
        },
        pedestrians,
    }
}

#[test]
fn robot_waits_for_a_crossing_pedestrian() {
    let scn = corridor(true);
    let cfg = SimConfig { record: true, ..Default::default() };
    // Control: a planner that cannot see the pedestrian runs into it (asked only to stop before
    // the gap's corners: counting a person walking out of the gap, it crawls there and the blind
    // robot arrives after the pedestrian has crossed).
    let mut blind = SimConfig { blind_to_pedestrians: true, ..cfg.clone() };
    blind.planner.occlusion_walk_speed = 0.0;
    let blind = run_episode(&scn, PlannerKind::MultiRiskRrt, 0, &blind).unwrap();
    assert_eq!(blind.outcome, Outcome::Collision, "the scenario does not force a conflict");
    let free = run_episode(&corridor(false), PlannerKind::MultiRiskRrt, 0, &cfg).unwrap();
    assert_eq!(free.outcome, Outcome::Success);
    for kind in [PlannerKind::RiskRrt, PlannerKind::MultiRiskRrt] {
        for seed in 0..3 {
            let ep = run_episode(&scn, kind, seed, &cfg).unwrap();
            assert_eq!(ep.outcome, Outcome::Success, "{kind:?} seed {seed}: {:?}", ep.outcome);
            assert!(ep.min_ped_gap > 0.0);
            // While the pedestrian is in the doorway (t ≈ 3.2 … 4.8 s) the robot is before it.
            for (k, p) in ep.robot_path.iter().enumerate() {
                let t = (k + 1) as f64 * cfg.control_dt;
                if (3.2..4.8).contains(&t) {
                    assert!(p.x < 3.6 - 0.5, "{kind:?} seed {seed}: at t = {t:.1} s the robot is at x = {:.2}", p.x);
                }
            }
            assert!(ep.exec_time > free.exec_time, "{kind:?}: waiting should cost time");
        }
    }
}

fn scenario_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../scenarios")
}

#[test]
fn shipped_scenarios_load_and_bad_files_name_the_problem() {
    for (name, peds) in [
        ("static-hall", 0),
        ("crossing-crowd", 12),
        ("crowd-trolley", 6),
        ("doorway-counterflow", 22),
        ("loitering", 7),
        ("pillar-stepout", 3),
    ] {
        let s = Scenario::load(&scenario_dir().join(format!("{name}.toml"))).unwrap();
        assert_eq!(s.name, name);
        assert_eq!(s.pedestrians.len(), peds);
        assert!(s.map.resolution == 0.05 && s.map.width >= 400);
        // The trolley and the start are in free space.
        assert!(s.map.clearance(s.robot_start.x, s.robot_start.y) > 0.5);
        assert!(s.map.clearance(s.trolley.x, s.trolley.y) > 0.5);
    }
    let dir = std::env::temp_dir().join(format!("hpps-plan-test-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let bad = dir.join("bad.toml");
    std::fs::write(
        &bad,
        "name = \"x\"\nmap = \"nowhere.yaml\"\n[robot]\nstart = [1.0, 2.0]\n[trolley]\npose = [1.0, 2.0, 0.0]\n",
    )
    .unwrap();
    let e = Scenario::load(&bad).unwrap_err().to_string();
    assert!(e.contains("bad.toml") && e.contains("line 4"), "{e}");
    std::fs::write(
        &bad,
        "name = \"x\"\nmap = \"nowhere.yaml\"\n[robot]\nstart = [1.0, 2.0, 0.0]\n[trolley]\npose = [1.0, 2.0, 0.0]\n",
    )
    .unwrap();
    let e = Scenario::load(&bad).unwrap_err().to_string();
    assert!(e.contains("nowhere.yaml"), "{e}");
    // A trolley standing in the partition wall is refused, naming the field.
    let hall = scenario_dir().join("maps/hall.yaml");
    std::fs::write(
        &bad,
        format!(
            "name = \"x\"\nmap = {:?}\n[robot]\nstart = [2.0, 2.5, 0.0]\n[trolley]\npose = [9.1, 3.0, 0.0]\n",
            hall.display().to_string()
        ),
    )
    .unwrap();
    let e = Scenario::load(&bad).unwrap_err().to_string();
    assert!(e.contains("trolley.pose") && e.contains("overlaps an obstacle"), "{e}");
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn multi_risk_rrt_finds_a_heuristic_path_through_the_opening() {
    let s = Scenario::load(&scenario_dir().join("static-hall.toml")).unwrap();
    let lim = RobotLimits::default();
    let risk = SceneRisk {
        map: &s.map,
        boxes: vec![],
        pedestrians: vec![],
        now: 0.0,
        robot_radius: lim.radius(),
        params: RiskParams::default(),
    };
    let mut p = Planner::new(PlannerKind::MultiRiskRrt, PlannerParams::default(), lim, 2).unwrap();
    p.set_goal(grasp_pose(&s.trolley, &hpps::TrolleyModel::default(), s.standoff));
    let st = RobotState { pose: s.robot_start, v: 0.0, w: 0.0, t: 0.0 };
    for _ in 0..40 {
        p.plan(&st, &risk);
        if p.heuristic().is_some() {
            break;
        }
    }
    let h = p.heuristic().expect("the goal tree never met the rooted tree");
    // The partition at x ∈ [9, 9.3] is open only above y = 6.
    let crossing = h
        .pts
        .windows(2)
        .find(|w| (w[0][0] - 9.15) * (w[1][0] - 9.15) <= 0.0)
        .expect("heuristic does not cross x = 9.15");
    let f = (9.15 - crossing[0][0]) / (crossing[1][0] - crossing[0][0]);
    let y = crossing[0][1] + f * (crossing[1][1] - crossing[0][1]);
    assert!(y > 6.0, "heuristic crosses the partition at y = {y}");
    assert!(h.pts.iter().all(|q| s.map.clearance(q[0], q[1]) > lim.radius()));
}

/// Episodes that used to end standing 0.2–0.3 m short of the grasp pose until
/// the time limit (the tree full, every node costlier than the root, no
/// reversing), with perfect pedestrian knowledge as when they were found. The robot must
/// stop at its goal: crowd-trolley seed 5010 with the occlusion speed takes another way in
/// and stops at a trolley estimate 0.25 m off (`Missed`, a perception miss, not a stall).
#[test]
fn no_stall_on_the_seeds_that_used_to_stall() {
    let cfg = SimConfig { tracking: None, ..Default::default() };
    for (file, kind, seed) in [
        ("static-hall", PlannerKind::MultiRiskRrt, 5000),
        ("crowd-trolley", PlannerKind::MultiRiskRrt, 5010),
        ("crowd-trolley", PlannerKind::MultiRiskRrt, 90001),
        ("crossing-crowd", PlannerKind::RiskRrt, 5010),
        ("crossing-crowd", PlannerKind::RiskRrt, 90001),
        ("crossing-crowd", PlannerKind::RiskRrt, 90006),
    ] {
        let s = Scenario::load(&scenario_dir().join(format!("{file}.toml"))).unwrap();
        let ep = run_episode(&s, kind, seed, &cfg).unwrap();
        assert!(
            matches!(ep.outcome, Outcome::Success | Outcome::Missed),
            "{file} {kind:?} seed {seed}: {:?} {:?}",
            ep.outcome,
            ep.final_error
        );
    }
}

/// Episodes that reached the grasp pose's position facing across it and turned there until the
/// time limit with the old goal tolerance (0.15 m; loitering 160014 ended 0.02 m / 111° off,
/// doorway 180014 0.17 m / 86° off). Noisy tracking, the default configuration.
#[test]
fn no_turning_on_the_spot_at_the_goal_until_the_time_limit() {
    let cfg = SimConfig::default();
    for (file, seed) in [("loitering", 160014), ("doorway-counterflow", 180014)] {
        let s = Scenario::load(&scenario_dir().join(format!("{file}.toml"))).unwrap();
        let ep = run_episode(&s, PlannerKind::MultiRiskRrt, seed, &cfg).unwrap();
        assert_eq!(ep.outcome, Outcome::Success, "{file} seed {seed}: {:?}", ep.final_error);
    }
}

/// Doorway 180012 of the README's sets: the robot stopped 0.2 m past its goal, and the trolley
/// estimate, 0.14 m too far on the way in, then came back onto it, so the robot's disc lay in the
/// margin kept round the estimate; turning on the spot counted as contact, it cannot reverse,
/// and it stood from 60 s to the time limit. A box's margin is not contact: it turns round,
/// drives back and turns again.
#[test]
fn no_standing_where_the_trolley_estimate_moved_onto_the_robot() {
    let s = Scenario::load(&scenario_dir().join("doorway-counterflow.toml")).unwrap();
    let ep = run_episode(&s, PlannerKind::MultiRiskRrt, 180012, &SimConfig::default()).unwrap();
    assert_eq!(ep.outcome, Outcome::Success, "{:?} after {:.1} s, {:?}", ep.outcome, ep.exec_time, ep.final_error);
}

/// A doorway-counterflow seed (outside the other tests' range, occlusion speed off) on which,
/// without the navigator's control-rate guard, the moving robot drives into someone, and with
/// it the guard brakes and the robot is not in motion when they meet (here the person walks into
/// it standing). The seed moves as the planner changes: 20036 until the recovery went by a
/// navigation field, 20046 until the robot headed only for points of the heuristic path it can
/// drive to; of 20000–20259, 20219 and 20255 show it now. The guard is the safety net between
/// planning cycles, not what keeps the robot off people.
#[test]
fn the_guard_stops_the_collisions_the_planner_alone_drove_into() {
    let s = Scenario::load(&scenario_dir().join("doorway-counterflow.toml")).unwrap();
    let seed = 20219;
    // Without the occlusion speed, which keeps the robot slow enough near the door that the
    // guard has less to do.
    let mut base = SimConfig::default();
    base.planner.occlusion = false;
    let guarded = run_episode(&s, PlannerKind::MultiRiskRrt, seed, &base).unwrap();
    assert!(
        matches!(guarded.outcome, Outcome::Success | Outcome::HitStanding),
        "seed {seed}: {:?} with the guard on",
        guarded.outcome
    );
    assert!(guarded.guard_stops > 0, "seed {seed}: the guard never acted");
    let mut bare = base.clone();
    bare.planner.guard = false;
    let unguarded = run_episode(&s, PlannerKind::MultiRiskRrt, seed, &bare).unwrap();
    assert_eq!(unguarded.outcome, Outcome::Collision, "seed {seed}: {:?} without the guard", unguarded.outcome);
}

/// Loitering seeds (outside the README's seed sets) on which Multi-Risk-RRT waited until the
/// time limit: people drifting on small loops at 0.3 m/s were extrapolated at constant
/// velocity for up to 15 s, with an uncertainty growing all along, so their predicted
/// paths swept every place the robot could brake and stand near the opening and the handle
/// (`planner.path_hold`, `planner.hold`). A person slower than `risk.loiter_speed` is now
/// predicted for `risk.loiter_horizon` only. The control run extrapolates them as before (on
/// 20029: on 20026, the control's seed until the robot counted people walking out at corners and
/// the heuristic path kept off the walls' margins, and on 20028, until the robot headed only for
/// points of that path it could drive to, it no longer stalls).
#[test]
fn no_wait_until_the_time_limit_behind_loitering_people() {
    let s = Scenario::load(&scenario_dir().join("loitering.toml")).unwrap();
    let mut old = SimConfig::default();
    old.risk.loiter_speed = 0.0;
    old.planner.occlusion = false;
    let seed = 20029;
    let control = run_episode(&s, PlannerKind::MultiRiskRrt, seed, &old).unwrap();
    assert_eq!(control.outcome, Outcome::TimedOut, "seed {seed}: no stall without the loiter horizon either");
    for seed in [20024, 20026, 20028] {
        let ep = run_episode(&s, PlannerKind::MultiRiskRrt, seed, &SimConfig::default()).unwrap();
        assert_eq!(ep.outcome, Outcome::Success, "seed {seed}: {:?} after {:.1} s", ep.outcome, ep.exec_time);
        assert!(ep.exec_time < 90.0, "seed {seed}: {:.1} s to the trolley", ep.exec_time);
    }
}

/// Doorway-counterflow seeds (outside the README's seed sets) on which people hidden by the
/// door's wall ends stepped into view within the robot's braking distance and it drove into
/// them while braking (as seed 20017, and the two collisions at seeds 40000). Driving toward a
/// convex corner of the map the robot now keeps a speed from which it can stop before the
/// corner (`planner.occlusion`); the control runs without it collide. (Seed 30040 stopped
/// colliding without it once the tracker saw people walking in from beyond the map's edge, 30010
/// and 30059 once the heuristic path kept off the walls' margins and the recovery went by a
/// navigation field, 30024 and 30084 once the robot headed only for points of that path it could
/// drive to; 30030 is the one seed of 30000–30119 where the control now collides.)
#[test]
fn no_collision_with_people_stepping_out_from_behind_the_doorway() {
    let s = Scenario::load(&scenario_dir().join("doorway-counterflow.toml")).unwrap();
    let mut off = SimConfig::default();
    off.planner.occlusion = false;
    let seed = 30030;
    let control = run_episode(&s, PlannerKind::MultiRiskRrt, seed, &off).unwrap();
    assert_eq!(control.outcome, Outcome::Collision, "seed {seed}: no collision without the occlusion speed");
    let ep = run_episode(&s, PlannerKind::MultiRiskRrt, seed, &SimConfig::default()).unwrap();
    assert_eq!(ep.outcome, Outcome::Success, "seed {seed}: {:?} after {:.1} s", ep.outcome, ep.exec_time);
}

/// Doorway-counterflow seeds on which the robot, waiting in or driving along the lane of the
/// people coming through the door's lower half, was walked into by someone the wall hid until
/// 1.3–1.95 m away: 180010, 180013 and 200019 of the README's sets (so no longer held out) with
/// the code of the time, and 30329 (outside the sets) on the code of this test. Asking only
/// that the robot can stop before the door's corner (`planner.occlusion_walk_speed` 0) it
/// collides on 30329; counting the person walking at it at 1.2 m/s (the default) it reaches the
/// trolley on all four. (30024, the control's seed until the robot headed only for points of
/// the heuristic path it can drive to, no longer collides; of 30000–30399 only 30329 does.)
#[test]
fn the_walking_person_at_a_corner_keeps_the_robot_off_people_stepping_out_of_the_door() {
    let s = Scenario::load(&scenario_dir().join("doorway-counterflow.toml")).unwrap();
    let mut stopping = SimConfig::default();
    stopping.planner.occlusion_walk_speed = 0.0;
    let control = run_episode(&s, PlannerKind::MultiRiskRrt, 30329, &stopping).unwrap();
    assert_eq!(
        control.outcome,
        Outcome::Collision,
        "seed 30329: no collision when the robot only stops before the corner"
    );
    for seed in [30329, 180010, 180013, 200019] {
        let ep = run_episode(&s, PlannerKind::MultiRiskRrt, seed, &SimConfig::default()).unwrap();
        assert_eq!(ep.outcome, Outcome::Success, "seed {seed}: {:?} after {:.1} s", ep.outcome, ep.exec_time);
    }
}

/// Seeds of the README's sets (so no longer held out) on which the robot stood or crawled until
/// the time limit: loitering 120012 beside the partition's corner and a pillar, every first step
/// taking on more margin risk than the progress it made; doorway 40008 and 60006 before the door,
/// where no step beat standing on the cost-to-go; loitering 40008, facing the end of a heuristic
/// segment behind the pillar and then the partition. After `planner.recovery_after` within 0.3 m
/// of one place, moves count the people's share of their risk only and go by a navigation field
/// around the walls until the robot has made a metre of progress on it; and the robot heads only
/// for points of the heuristic path it can drive to. Since the second, Multi-Risk-RRT no longer
/// times out on these seeds even without the recovery (nor on 20000–20199 of the doorway, 20000–20079
/// of loitering, static-hall and crowd-trolley), so the recovery's control is Risk-RRT's
/// (`a_robot_facing_its_goal_through_a_wall_finds_the_door` in `hpps/tests/planner_static.rs`).
#[test]
fn no_stall_before_a_door_or_in_a_walls_margin() {
    let seeds =
        [("doorway-counterflow", 40008), ("doorway-counterflow", 60006), ("loitering", 120012), ("loitering", 40008)];
    for (file, seed) in seeds {
        let s = Scenario::load(&scenario_dir().join(format!("{file}.toml"))).unwrap();
        let ep = run_episode(&s, PlannerKind::MultiRiskRrt, seed, &SimConfig::default()).unwrap();
        assert_eq!(ep.outcome, Outcome::Success, "{file} seed {seed}: {:?} after {:.1} s", ep.outcome, ep.exec_time);
    }
}
