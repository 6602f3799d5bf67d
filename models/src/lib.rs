//! The networks of HPPS on the runtime, each built from its weights alone:
//! [`yolov5`] (detector), [`hrnet`] (keypoints) and [`mebow`] (orientation, HRNet
//! backbone plus a ResNet head). All implement [`Network`], the raw-tensor interface used by
//! `hpps forward` and `hpps parity`.
#![warn(missing_docs)]
pub mod convbn;
pub mod hrnet;
pub mod keypoints;
pub mod mebow;
pub mod nms;
pub mod perception;
pub mod runner;
pub mod yolov5;

pub use runner::Runner;

use hpps_runtime::{Error, Gpu, HostTensor, Result, Weights};
use std::sync::Arc;

/// A network that maps an input batch `images` [N, 3, H, W] to named outputs.
pub trait Network {
    /// "yolov5", "hrnet" or "mebow".
    fn kind(&self) -> &'static str;
    /// One line describing what was inferred from the weights (sizes, classes, bins...).
    fn describe(&self) -> String;
    /// Run on `images`. With `intermediates`, also return the named activations that the
    /// reference goldens hold (`model.4`, `stage2.0`, ...), for `hpps parity`.
    fn forward(&mut self, images: &HostTensor, intermediates: bool) -> Result<Vec<(String, HostTensor)>>;
}

/// Model kinds `load` understands.
pub const KINDS: &[&str] = &["yolov5", "hrnet", "mebow"];

/// Load a network of `kind` from a safetensors file.
pub fn load(kind: &str, gpu: &Arc<Gpu>, weights: &Weights) -> Result<Box<dyn Network>> {
    match kind {
        "yolov5" => Ok(Box::new(yolov5::Yolov5::new(gpu, weights)?)),
        "hrnet" => Ok(Box::new(hrnet::PoseNetwork::load(gpu, weights, false)?)),
        "mebow" => Ok(Box::new(hrnet::PoseNetwork::load(gpu, weights, true)?)),
        _ => Err(Error::invalid(format!("unknown model kind `{kind}`; expected one of {}", KINDS.join(", ")))),
    }
}
