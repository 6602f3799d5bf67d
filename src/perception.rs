//! The networks' command-line options, shared by `demo` and `track`; the pipeline itself is
//! [`hpps_models::perception`].
use hpps::{CameraSetup, TrolleyModel};
use hpps_models::nms::NmsConfig;
pub use hpps_models::perception::*;
use hpps_runtime::Gpu;
use std::path::PathBuf;
use std::sync::Arc;

/// The networks' command-line options, shared by `demo` and `track`.
#[derive(clap::Args, Clone, Debug)]
pub struct NetworkArgs {
    /// YOLOv5 detector weights (safetensors).
    #[arg(long, default_value = "models/weights/detector.safetensors")]
    pub detector: PathBuf,
    /// Keypoint network weights: HRNet, or MEBOW-style for keypoints and orientation together.
    #[arg(long, default_value = "models/weights/keypoints.safetensors")]
    pub keypoints: PathBuf,
    /// Separate orientation network; by default models/weights/orientation.safetensors when it
    /// exists, else the keypoint network must carry the orientation head.
    #[arg(long)]
    pub orientation: Option<PathBuf>,
    /// Detector input size N: a square N x N letterbox, a multiple of 32.
    #[arg(long, default_value_t = 320)]
    pub size: usize,
}

impl Default for NetworkArgs {
    fn default() -> Self {
        NetworkArgs {
            detector: PathBuf::from("models/weights/detector.safetensors"),
            keypoints: PathBuf::from("models/weights/keypoints.safetensors"),
            orientation: None,
            size: 320,
        }
    }
}

impl NetworkArgs {
    /// The orientation network to load: the one named, else the bundled one if present.
    pub fn orientation_path(&self) -> Option<PathBuf> {
        self.orientation.clone().or_else(|| {
            let p = PathBuf::from("models/weights/orientation.safetensors");
            p.exists().then_some(p)
        })
    }

    /// Loads the pipeline with these networks.
    pub fn load(
        &self,
        gpu: &Arc<Gpu>,
        setup: CameraSetup,
        model: TrolleyModel,
        nms: NmsConfig,
    ) -> Result<Perception, Box<dyn std::error::Error>> {
        let config = PerceptionConfig {
            detector: self.detector.clone(),
            keypoints: self.keypoints.clone(),
            orientation: self.orientation_path(),
            size: self.size,
            nms,
            ..PerceptionConfig::default()
        };
        Ok(Perception::new(gpu, setup, model, &config)?)
    }
}
