//! Shared test helpers: the GPU (one per test binary), seeded test data, error metrics and
//! the tolerance ladder [`tol`].
#![allow(dead_code)]
use hpps_cli::runtime::{Gpu, GpuOptions, HostTensor};
use std::path::PathBuf;
use std::sync::{Arc, OnceLock};

/// The test GPU, with default options. In CI (`CI` set) a missing adapter fails the test; on
/// a developer machine without a Vulkan driver the GPU tests skip with a loud message.
pub fn gpu() -> Option<Arc<Gpu>> {
    static GPU: OnceLock<Option<Arc<Gpu>>> = OnceLock::new();
    GPU.get_or_init(|| open(GpuOptions::default())).clone()
}

/// A device of its own with `options` (after [`gpu`] has found that one exists).
pub fn gpu_with(options: GpuOptions) -> Option<Arc<Gpu>> {
    gpu()?;
    Some(Arc::new(Gpu::new(options).expect("the adapter opened once")))
}

fn open(options: GpuOptions) -> Option<Arc<Gpu>> {
    match Gpu::new(options) {
        Ok(g) => {
            eprintln!("{}", g.describe());
            Some(Arc::new(g))
        }
        Err(e) => {
            if std::env::var_os("CI").is_some() {
                panic!("GPU tests need a Vulkan adapter in CI: {e}");
            }
            eprintln!("\n!!!!!!!! SKIPPING GPU TEST: {e} !!!!!!!!\n");
            None
        }
    }
}

/// Seeded test data, drawn from the workspace's one generator (`hpps::rng::Rng`).
pub struct Rng(hpps_cli::hpps::rng::Rng);

impl Rng {
    pub fn new(seed: u64) -> Rng {
        Rng(hpps_cli::hpps::rng::Rng::new(seed))
    }
    pub fn next_u64(&mut self) -> u64 {
        self.0.next_u64()
    }
    /// Uniform in [-1, 1), 24 random bits.
    pub fn sym(&mut self) -> f32 {
        self.0.f32() * 2.0 - 1.0
    }
    pub fn below(&mut self, n: u64) -> u64 {
        self.next_u64() % n
    }
    pub fn vec(&mut self, n: usize, scale: f32) -> Vec<f32> {
        (0..n).map(|_| self.sym() * scale).collect()
    }
}

/// The tolerances the tests assert, one ladder from a single kernel to a whole network:
/// relative L2 against float64 references unless the name says otherwise. The network rungs
/// are the ones README states.
pub mod tol {
    /// One f32 kernel, or a small graph, against its f64 CPU reference.
    pub const KERNEL: f64 = 1e-5;
    /// A whole f32 network (outputs and every golden tap) against its PyTorch golden.
    pub const NETWORK: f64 = 1e-4;
    /// Probabilities (softmax outputs, orientation bins): max abs.
    pub const PROBS_MAX_ABS: f64 = 1e-5;
    /// Box corners in pixels after NMS: `atol + rtol |x|`, numpy's allclose as the golden
    /// checker uses it (the f32 error grows with the box size).
    pub const BOX_ATOL_PX: f64 = 1e-3;
    pub const BOX_RTOL: f64 = 1e-5;
    /// f16 weight storage with f32 arithmetic: one layer, and a whole network.
    pub const F16_STORAGE_LAYER: f64 = 1e-3;
    pub const F16_STORAGE_NETWORK: f64 = 5e-3;
    /// f16 arithmetic: one layer and a whole network alike.
    pub const F16: f64 = 2e-2;
}

/// ||a - b|| / ||b||
pub fn rel_l2(a: &[f32], b: &[f64]) -> f64 {
    assert_eq!(a.len(), b.len(), "length mismatch");
    let num: f64 = a.iter().zip(b).map(|(x, y)| (*x as f64 - y).powi(2)).sum();
    let den: f64 = b.iter().map(|y| y * y).sum();
    (num / den.max(1e-300)).sqrt()
}

pub fn max_abs(a: &[f32], b: &[f64]) -> f64 {
    assert_eq!(a.len(), b.len(), "length mismatch");
    a.iter().zip(b).map(|(x, y)| (*x as f64 - y).abs()).fold(0.0, f64::max)
}

/// A file in tests/goldens/.
pub fn golden(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/goldens").join(name)
}

/// A tensor's values as f64, for comparing against float64 references.
pub fn f64s(t: &HostTensor) -> Vec<f64> {
    t.data.iter().map(|&v| v as f64).collect()
}

/// An empty scratch folder `name` under cargo's per-target temporary folder (shared by every
/// test binary, so names carry the binary's prefix).
pub fn scratch(name: &str) -> PathBuf {
    let d = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join(name);
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// The golden detector and the golden MEBOW (keypoints and orientation in one network).
pub fn nets() -> hpps_cli::perception::NetworkArgs {
    hpps_cli::perception::NetworkArgs {
        detector: golden("yolov5n_nc2.weights.safetensors"),
        keypoints: golden("mebow_small_b360.weights.safetensors"),
        orientation: Some(golden("mebow_small_b360.weights.safetensors")),
        size: 256,
    }
}

/// Golden image `b` ([3, H, W], multiples of 1/255) as an RGBA picture, each pixel repeated
/// `f` x `f` times.
pub fn picture(images: &HostTensor, b: usize, f: u32) -> image::RgbaImage {
    let (h, w) = (images.shape[2] as u32, images.shape[3] as u32);
    let plane = (h * w) as usize;
    let base = b * 3 * plane;
    image::RgbaImage::from_fn(w * f, h * f, |x, y| {
        let i = ((y / f) * w + x / f) as usize;
        let c = |k: usize| (images.data[base + k * plane + i] * 255.0).round() as u8;
        image::Rgba([c(0), c(1), c(2), 255])
    })
}
