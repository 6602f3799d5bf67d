//! Track the idle trolleys through a folder of frames with the library:
//!
//!     cargo run --release --example track_folder -- FRAMES_DIR [configs/camera.toml]
//!
//! Frames are taken in file-name order at 10 Hz with a static camera (see `hpps track` for
//! stamps and odometry). Without arguments it renders a short approach sequence into
//! `out/example-frames/` first. Prints each frame's tracks: id, pose in odom, 1σ.
use hpps::{CameraSetup, Pose2, TrolleyModel};
use hpps_models::perception::{Perception, PerceptionConfig};
use hpps_runtime::{Gpu, Image};
use std::path::{Path, PathBuf};
use std::sync::Arc;

fn render_frames(dir: &Path) -> Result<CameraSetup, Box<dyn std::error::Error>> {
    let cfg = hpps_sim::synth::scene::SynthConfig::default();
    let seq = hpps_sim::synth::approach::ApproachSequence::new(&cfg, 6, 3)?;
    std::fs::create_dir_all(dir)?;
    for k in 0..seq.len() {
        seq.render(&cfg, k).image.save(dir.join(format!("{k:06}.png")))?;
    }
    Ok(cfg.setup)
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let (dir, setup) = match args.first() {
        Some(d) => {
            let cam = args.get(1).map(String::as_str).unwrap_or("configs/camera.toml");
            (PathBuf::from(d), CameraSetup::load(Path::new(cam))?)
        }
        None => {
            let d = PathBuf::from("out/example-frames");
            let setup = render_frames(&d)?;
            (d, setup)
        }
    };
    let mut frames: Vec<PathBuf> = std::fs::read_dir(&dir)?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|e| e == "png" || e == "jpg"))
        .collect();
    frames.sort();
    let gpu = Arc::new(Gpu::new(None)?);
    let mut perception = Perception::new(&gpu, setup, TrolleyModel::default(), &PerceptionConfig::default())?;
    for (k, path) in frames.iter().enumerate() {
        let rgba = image::open(path)?.to_rgba8();
        let frame = Image::new(rgba.width(), rgba.height(), rgba.into_raw())?;
        let tracks = perception.process(&frame, Pose2::new(0.0, 0.0, 0.0), k as f64 * 0.1)?;
        let name = path.file_name().unwrap_or_default().to_string_lossy();
        for t in &tracks {
            println!(
                "{name} track {}{} x {:.2} y {:.2} yaw {:.0} deg  σ {:.2} m / {:.1} deg",
                t.track,
                if t.target { " (target)" } else { "" },
                t.pose.x,
                t.pose.y,
                t.pose.theta.to_degrees(),
                (t.covariance[0][0] + t.covariance[1][1]).sqrt(),
                t.covariance[2][2].sqrt().to_degrees()
            );
        }
        if tracks.is_empty() {
            println!("{name}: no idle trolley");
        }
    }
    Ok(())
}
