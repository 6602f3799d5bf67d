//! The networks' command-line options, shared by `demo` and `track`; the pipeline itself is
//! [`hpps_models::perception`].
use hpps::filter::MmafParams;
use hpps::tracker::TrackerParams;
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
    /// Detector input size N: a square N x N letterbox, a multiple of 32 [default: the `imgsz`
    /// the detector's weights record, else 320].
    #[arg(long)]
    pub size: Option<usize>,
    /// Views of a trolley closer than this (m) are not admitted to its filter once a view from
    /// farther has been; the estimate rides on odometry from there. The bundled networks fail
    /// close up (see `hpps::filter::MmafParams::min_range`); 0 admits every view.
    #[arg(long, default_value_t = MmafParams::DEFAULT.min_range)]
    pub min_range: f64,
}

impl Default for NetworkArgs {
    fn default() -> Self {
        NetworkArgs {
            detector: PathBuf::from("models/weights/detector.safetensors"),
            keypoints: PathBuf::from("models/weights/keypoints.safetensors"),
            orientation: None,
            size: None,
            min_range: MmafParams::DEFAULT.min_range,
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

    /// The trolley filter's settings: the defaults with `--min-range`.
    pub fn mmaf(&self) -> Result<MmafParams, String> {
        if !(self.min_range.is_finite() && self.min_range >= 0.0) {
            return Err(format!("--min-range must be a distance >= 0 m, got {}", self.min_range));
        }
        Ok(MmafParams { min_range: self.min_range, ..MmafParams::DEFAULT })
    }

    /// Loads the pipeline with these networks.
    pub fn load(
        &self,
        gpu: &Arc<Gpu>,
        setup: CameraSetup,
        model: TrolleyModel,
        nms: NmsConfig,
    ) -> Result<Perception, Box<dyn std::error::Error>> {
        let tracker = TrackerParams { mmaf: self.mmaf()?, ..TrackerParams::default() };
        let config = PerceptionConfig {
            detector: self.detector.clone(),
            keypoints: self.keypoints.clone(),
            orientation: self.orientation_path(),
            size: self.size,
            nms,
            tracker,
        };
        Ok(Perception::new(gpu, setup, model, &config)?)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn min_range_must_be_a_distance() {
        for bad in [-1.0, f64::NAN, f64::INFINITY] {
            let e = NetworkArgs { min_range: bad, ..Default::default() }.mmaf().unwrap_err();
            assert!(e.contains("--min-range"), "{e}");
        }
        let p = NetworkArgs { min_range: 0.0, ..Default::default() }.mmaf().unwrap();
        assert_eq!(p, MmafParams { min_range: 0.0, ..MmafParams::DEFAULT });
        assert_eq!(NetworkArgs::default().mmaf().unwrap(), MmafParams::DEFAULT);
    }
}
