//! The command line: [`Cli`] and its subcommands, parsed by `src/main.rs` (and walked by the
//! tests, which check that every option has a help text). Each subcommand lives in
//! `src/cmd/<name>.rs` and exposes `Args` (clap) and `run(args) -> CliResult`.
use crate::cmd::{self, CliResult};
use clap::{Parser, Subcommand};

/// `hpps`: the whole command line.
#[derive(Parser)]
#[command(name = "hpps", version, about = "HPPS luggage-trolley perception on any Vulkan device")]
pub struct Cli {
    /// The subcommand; none runs the demo with its defaults.
    #[command(subcommand)]
    pub command: Option<Command>,
}

/// The subcommands, one per module of [`crate::cmd`].
#[derive(Subcommand)]
pub enum Command {
    /// List every Vulkan adapter with the features and limits that matter.
    Devices(cmd::devices::Args),
    /// Reproduce the paper's localisation table (HPPS vs EPnP) on synthetic occlusion sequences.
    EvalLocalization(cmd::eval_localization::Args),
    /// The paper's evaluation from rendered pixels: localisation table, keypoint and orientation accuracy, detector mAP, approach.
    EvalPipeline(cmd::eval_pipeline::Args),
    /// The runtime's perception scored on a labelled folder (`hpps synth` output): mAP, keypoints, orientation, pose by visibility.
    EvalDataset(cmd::eval_dataset::Args),
    /// Trolley pose from keypoints (kp.json) and a camera file: the geometry alone, as JSON.
    Locate(cmd::locate::Args),
    /// Closed-loop planner benchmark: Multi-Risk-RRT vs Risk-RRT on scenario files.
    SimPlan(cmd::sim_plan::Args),
    /// The closed perception loop over seeds and occlusion conditions: docked share, final error, collisions.
    SimApproach(cmd::sim_approach::Args),
    /// Render a labelled synthetic airport dataset (YOLO + COCO keypoints) or an approach sequence.
    Synth(cmd::synth::Args),
    /// Run a network on a raw tensor file: `images` in, its outputs out (safetensors).
    Forward(cmd::forward::Args),
    /// Per-layer error of a network against a reference file of named activations.
    Parity(cmd::parity::Args),
    /// YOLOv5 on images, folders or patterns: print detections, write JSON, annotated PNGs and YOLO labels.
    Detect(cmd::detect::Args),
    /// Keypoints and orientation of boxes in a picture (HRNet / MEBOW on the GPU), optionally drawn.
    Keypoints(cmd::keypoints::Args),
    /// Portability benchmark: latency, GFLOP/s per layer and device memory on this adapter.
    Bench(cmd::bench::Args),
    /// The full HPPS on a rendered approach sequence (what `cargo run --release` runs).
    Demo(cmd::demo::Args),
    /// The HPPS pipeline on your own frames: one JSON line per frame with each idle trolley's filtered pose.
    Track(cmd::track::Args),
    // New subcommands go here, one line each, in the form `Name(cmd::name::Args),`.
}

/// Runs the parsed command line.
pub fn run(cli: Cli) -> CliResult {
    match cli.command {
        None => cmd::demo::run_default(),
        Some(Command::Devices(a)) => cmd::devices::run(a),
        Some(Command::EvalLocalization(a)) => cmd::eval_localization::run(a),
        Some(Command::EvalPipeline(a)) => cmd::eval_pipeline::run(a),
        Some(Command::EvalDataset(a)) => cmd::eval_dataset::run(a),
        Some(Command::Locate(a)) => cmd::locate::run(a),
        Some(Command::SimPlan(a)) => cmd::sim_plan::run(a),
        Some(Command::SimApproach(a)) => cmd::sim_approach::run(a),
        Some(Command::Synth(a)) => cmd::synth::run(a),
        Some(Command::Forward(a)) => cmd::forward::run(a),
        Some(Command::Parity(a)) => cmd::parity::run(a),
        Some(Command::Detect(a)) => cmd::detect::run(a),
        Some(Command::Keypoints(a)) => cmd::keypoints::run(a),
        Some(Command::Bench(a)) => cmd::bench::run(a),
        Some(Command::Demo(a)) => cmd::demo::run(a),
        Some(Command::Track(a)) => cmd::track::run(a),
        // New dispatch arms go here: `Some(Command::Name(a)) => cmd::name::run(a),`.
    }
}
