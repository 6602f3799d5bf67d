//! The closed perception loop with a stand-in for the networks that sees the target's true
//! pose from afar and a wrong one up close (0.5 m off, turned by π, under the default
//! `min_range`, where the bundled networks fail): with close views kept out of the filter the
//! robot docks, admitting them it does not.
use hpps::filter::MmafParams;
use hpps::planner::grasp_pose;
use hpps::pose::Pose2;
use hpps_sim::eval::scene::Condition;
use hpps_sim::sim::approach_loop::{ApproachLoop, Latency, LoopConfig, LoopOutcome, Seen};
use hpps_sim::synth::scene::SynthConfig;
use std::f64::consts::PI;

/// What one stand-in run saw: the outcome, close views held out, the closest view, the
/// views from the slow band, and the top speed in it once braked (from 0.5 m inside it).
struct Run {
    outcome: LoopOutcome,
    held: usize,
    closest: f64,
    band_views: usize,
    band_speed: f64,
}

fn run_with(cfg: LoopConfig, seed: u64) -> Run {
    let synth = SynthConfig::default();
    let (min_range, look_range) = (cfg.mmaf.min_range, cfg.look_range);
    let mut lp = ApproachLoop::new(&synth, cfg, seed).unwrap();
    let (mut closest, mut band_views, mut band_speed) = (f64::INFINITY, 0, 0.0f64);
    while !lp.done() {
        let truth = lp.pose.inverse().compose(&lp.target_truth);
        let range = truth.x.hypot(truth.y);
        if range > min_range + 0.1 && range < look_range - 0.5 {
            band_speed = band_speed.max(lp.v);
        }
        if lp.camera_due().is_some() {
            closest = closest.min(range);
            band_views += (range > min_range && range <= look_range) as usize;
            let seen = if range < MmafParams::DEFAULT.min_range {
                Pose2::new(truth.x + 0.5, truth.y, truth.theta + PI)
            } else {
                truth
            };
            lp.deliver(Seen { idle: vec![seen], compute_ms: 0.0 });
        }
        lp.tick();
    }
    Run {
        outcome: lp.outcome,
        held: lp.filter.held_close(),
        closest,
        band_views,
        band_speed,
    }
}

fn stand_in(min_range: f64) -> LoopConfig {
    LoopConfig {
        latency: Latency::Fixed(0.4),
        condition: Condition::NoOcclusion,
        mmaf: MmafParams { min_range, ..MmafParams::DEFAULT },
        time_limit: 60.0,
        ..LoopConfig::default()
    }
}

fn run(min_range: f64, seed: u64) -> (LoopOutcome, usize, f64) {
    let r = run_with(stand_in(min_range), seed);
    (r.outcome, r.held, r.closest)
}

#[test]
fn close_views_wrong_as_the_networks_are_do_not_stop_the_robot_docking() {
    let (outcome, held, closest) = run(MmafParams::DEFAULT.min_range, 1000);
    assert_eq!(outcome, LoopOutcome::Docked, "held {held}, closest view {closest:.2} m");
    assert!(held > 0 && closest < 1.0, "the robot saw the trolley close up: held {held}, closest {closest:.2} m");
    let (outcome, held, _) = run(0.0, 1000);
    assert_eq!(held, 0);
    assert_ne!(outcome, LoopOutcome::Docked, "admitting the close views must send the robot wrong");
}

#[test]
fn a_robot_standing_still_reads_no_odometry_motion() {
    // Nothing is seen, so the robot waits for its first estimate: its wheels do not
    // turn, and odometry must stay where it started instead of drifting with noise.
    let cfg = LoopConfig { time_limit: 5.0, ..LoopConfig::default() };
    let mut lp = ApproachLoop::new(&SynthConfig::default(), cfg, 7).unwrap();
    let start = lp.odom;
    while !lp.done() {
        if lp.camera_due().is_some() {
            lp.deliver(Seen { idle: vec![], compute_ms: 0.0 });
        }
        lp.tick();
    }
    assert_eq!(lp.outcome, LoopOutcome::TimedOut);
    assert!(lp.pose.distance(&start) < 1e-12, "the robot did not move");
    assert_eq!((lp.odom.x, lp.odom.y, lp.odom.theta), (start.x, start.y, start.theta));
}

#[test]
fn the_robot_slows_down_where_the_views_are_best_and_gets_more_of_them() {
    let cfg = stand_in(MmafParams::DEFAULT.min_range);
    let slow = run_with(cfg.clone(), 1001);
    assert_eq!(slow.outcome, LoopOutcome::Docked);
    assert!(slow.band_speed <= cfg.look_speed + 1e-9, "top speed in the band {:.2} m/s", slow.band_speed);
    let fast = run_with(LoopConfig { look_speed: cfg.limits.v_max, ..cfg.clone() }, 1001);
    assert!(fast.band_speed > cfg.look_speed + 0.2, "without the band: {:.2} m/s", fast.band_speed);
    assert!(
        2 * slow.band_views >= 3 * fast.band_views,
        "views from the band: {} slow, {} at full speed",
        slow.band_views,
        fast.band_views
    );
}

/// The occupied-trolley scene of seed 1011 with the target's first views turned by π and
/// put where their grasp pose falls on the occupied trolley beside it (the networks read
/// it 1.1 m off and turned by 166° from 7 m, half hidden): that goal is not reachable.
fn flipped_first(patience: f64) -> LoopOutcome {
    let cfg = LoopConfig {
        latency: Latency::Fixed(0.4),
        condition: Condition::OccupiedTrolley,
        unreachable_patience: patience,
        time_limit: 60.0,
        ..LoopConfig::default()
    };
    let synth = SynthConfig::default();
    let standoff = cfg.standoff;
    let mut lp = ApproachLoop::new(&synth, cfg, 1011).unwrap();
    let flipped = Pose2::new(lp.target_truth.x, lp.target_truth.y, lp.target_truth.theta + PI);
    let grasp_in_trolley = Pose2::default().between(&grasp_pose(&Pose2::default(), &synth.model, standoff));
    let on_box = Pose2 { theta: flipped.theta, ..lp.known_boxes[0].pose };
    let wrong = on_box.compose(&grasp_in_trolley.inverse());
    eprintln!("wrong estimate {:.2} m from the target", wrong.distance(&lp.target_truth));
    while !lp.done() {
        if lp.camera_due().is_some() {
            let truth = lp.pose.inverse().compose(&lp.target_truth);
            let seen = if lp.frames < 3 { lp.pose.inverse().compose(&wrong) } else { truth };
            lp.deliver(Seen { idle: vec![seen], compute_ms: 0.0 });
        }
        lp.tick();
    }
    lp.outcome
}

#[test]
fn a_wrong_first_estimate_with_an_unreachable_goal_is_waited_out() {
    assert_eq!(flipped_first(0.0), LoopOutcome::Unreachable, "without patience the robot gives up at once");
    assert_eq!(flipped_first(LoopConfig::default().unreachable_patience), LoopOutcome::Docked);
}
