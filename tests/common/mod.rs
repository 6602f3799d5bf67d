//! Shared test helpers: the GPU (one per test binary), a seeded PRNG and error metrics.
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

/// SplitMix64: small, seeded, good enough for test data.
pub struct Rng(u64);

impl Rng {
    pub fn new(seed: u64) -> Rng {
        Rng(seed)
    }
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    /// Uniform in [-1, 1).
    pub fn sym(&mut self) -> f32 {
        (self.next_u64() >> 40) as f32 / (1u64 << 23) as f32 - 1.0
    }
    pub fn below(&mut self, n: u64) -> u64 {
        self.next_u64() % n
    }
    pub fn vec(&mut self, n: usize, scale: f32) -> Vec<f32> {
        (0..n).map(|_| self.sym() * scale).collect()
    }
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
