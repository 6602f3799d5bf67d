//! Detect trolleys on one image with the library alone (no CLI):
//!
//!     cargo run --release --example detect_image -- PICTURE.png
//!
//! Without an argument it renders a synthetic airport scene first. Run from the repository
//! root: the bundled detector is read from `models/weights/`.
use hpps_models::nms::NmsConfig;
use hpps_models::yolov5::Yolov5;
use hpps_runtime::{Gpu, Image, Weights};
use std::sync::Arc;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let rgba = match std::env::args().nth(1) {
        Some(path) => image::open(&path).map_err(|e| format!("{path}: {e}"))?.to_rgba8(),
        None => {
            let cfg = hpps_sim::synth::scene::SynthConfig::default();
            let seq = hpps_sim::synth::approach::ApproachSequence::new(&cfg, 2, 1)?;
            image::DynamicImage::ImageRgb8(seq.render(&cfg, 0).image).to_rgba8()
        }
    };
    let gpu = Arc::new(Gpu::new(None)?);
    eprintln!("{}", gpu.describe());
    let weights = Weights::open("models/weights/detector.safetensors")?;
    let mut detector = Yolov5::new(&gpu, &weights)?;
    let frame = Image::new(rgba.width(), rgba.height(), rgba.into_raw())?;
    let result = detector.detect(&[&frame], 320, 320, &NmsConfig::default())?.remove(0);
    for d in &result.detections {
        let name = detector.names().get(d.class).map(String::as_str).unwrap_or("?");
        println!("{name:<18} {:.2}  box ({:.0}, {:.0}) - ({:.0}, {:.0})", d.conf, d.x0, d.y0, d.x1, d.y1);
    }
    println!("{} detections", result.detections.len());
    Ok(())
}
