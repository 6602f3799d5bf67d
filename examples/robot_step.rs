//! One perception + planning step, as a robot's control loop calls it at each camera frame:
//! frame, odometry and stamp in; the target trolley's pose and a (v, ω) command out.
//!
//!     cargo run --release --example robot_step
//!
//! Here the "robot" is a rendered approach sequence; on a robot the frame comes from the
//! camera driver, the odometry from `/odom` (base_footprint in odom) and the people from a
//! person tracker. The command is a `geometry_msgs/Twist` (linear.x = v, angular.z = ω).
use hpps::planner::{ApproachPlanner, PedestrianTrack};
use hpps::TrolleyModel;
use hpps_models::perception::{Perception, PerceptionConfig};
use hpps_runtime::{Gpu, Image};
use std::sync::Arc;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let cfg = hpps_sim::synth::scene::SynthConfig::default();
    let seq = hpps_sim::synth::approach::ApproachSequence::new(&cfg, 60, 11)?;
    let gpu = Arc::new(Gpu::new(None)?);
    let mut perception = Perception::new(&gpu, cfg.setup, TrolleyModel::default(), &PerceptionConfig::default())?;
    // No map: an open floor of 30 m x 30 m around the odometry origin.
    let mut planner = ApproachPlanner::open_floor(15.0, TrolleyModel::default(), 1)?;
    // The first few cycles of the approach (the tracker confirms a trolley after 3 hits).
    for k in 0..6 {
        // --- inputs of one control cycle ---
        let rgba = image::DynamicImage::ImageRgb8(seq.render(&cfg, k).image).to_rgba8();
        let frame = Image::new(rgba.width(), rgba.height(), rgba.into_raw())?;
        let odometry = seq.robot_poses[k];
        let stamp = k as f64 * seq.dt;
        let people: Vec<PedestrianTrack> = seq
            .scene_at(k)
            .people
            .iter()
            .map(|p| PedestrianTrack { x: p.x as f64, y: p.y as f64, vx: 0.0, vy: 0.0, radius: 0.3 })
            .collect();
        // --- perception, then planning ---
        let tracks = perception.process(&frame, odometry, stamp)?;
        let Some(target) = tracks.iter().find(|t| t.target) else {
            println!("t {stamp:.1} s: no confirmed idle trolley yet ({} tentative tracks); stand still", tracks.len());
            continue;
        };
        let others: Vec<_> = tracks.iter().filter(|t| !t.target).map(|t| t.pose).collect();
        let cmd = planner.step(&odometry, stamp, seq.dt, &target.pose, &others, &people);
        println!(
            "t {stamp:.1} s: target {} at ({:.2}, {:.2}) in odom, σxy {:.2} m -> {:?}, cmd_vel linear.x {:.2} m/s angular.z {:.2} rad/s",
            target.track,
            target.pose.x,
            target.pose.y,
            (target.covariance[0][0] + target.covariance[1][1]).sqrt(),
            cmd.status,
            cmd.twist.linear.x,
            cmd.twist.angular.z
        );
    }
    Ok(())
}
