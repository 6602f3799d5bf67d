//! Shared test helpers: the GPU (one per test binary), seeded test data, convolution
//! problems ([`ConvCase`]) and how to run one, error metrics and the tolerance ladder [`tol`].
#![allow(dead_code)]
use hpps_cli::runtime::reference::Tensor;
use hpps_cli::runtime::{Act, Conv2d, ConvVariant, Executable, Gpu, GpuOptions, Graph, HostTensor, Residual, Shape};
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

/// A random tensor of shape `s`, values uniform in [-1, 1) ([`Rng::sym`]), drawn in NCHW order.
pub fn rand_tensor(rng: &mut Rng, s: Shape) -> Tensor {
    Tensor::new(s, (0..s.numel()).map(|_| rng.sym() as f64).collect())
}

/// A size given once for both axes (`3`) or as (vertical, horizontal) (`(3, 5)`).
pub trait Pair {
    fn pair(self) -> (usize, usize);
}
impl Pair for usize {
    fn pair(self) -> (usize, usize) {
        (self, self)
    }
}
impl Pair for (usize, usize) {
    fn pair(self) -> (usize, usize) {
        self
    }
}

/// One convolution problem: an input [n, cin, h, w] and `cout` filters of `k`, with their
/// stride, zero padding, dilation and fused activation. [`ConvCase::new`] gives a 1x1,
/// stride-1, unpadded, undilated convolution without activation; each builder method
/// changes one thing, so a table of cases reads
/// `ConvCase::new(2, 3, 13, 11, 5).k(3).stride(2).pad(1)`. Its `Debug` form names a failing
/// case completely.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ConvCase {
    pub n: usize,
    pub cin: usize,
    pub h: usize,
    pub w: usize,
    pub cout: usize,
    /// (kh, kw)
    pub k: (usize, usize),
    pub stride: (usize, usize),
    pub pad: (usize, usize),
    pub dilation: (usize, usize),
    pub act: Act,
}

impl Default for ConvCase {
    fn default() -> ConvCase {
        ConvCase {
            n: 1,
            cin: 1,
            h: 1,
            w: 1,
            cout: 1,
            k: (1, 1),
            stride: (1, 1),
            pad: (0, 0),
            dilation: (1, 1),
            act: Act::Identity,
        }
    }
}

impl ConvCase {
    /// Input [n, cin, h, w], `cout` output channels, the rest as [`Default`] has it.
    pub fn new(n: usize, cin: usize, h: usize, w: usize, cout: usize) -> ConvCase {
        ConvCase { n, cin, h, w, cout, ..ConvCase::default() }
    }
    // The builder: each method sets one field; sizes are given once for both axes or as
    // (vertical, horizontal).
    pub fn k(self, k: impl Pair) -> ConvCase {
        ConvCase { k: k.pair(), ..self }
    }
    pub fn stride(self, s: impl Pair) -> ConvCase {
        ConvCase { stride: s.pair(), ..self }
    }
    pub fn pad(self, p: impl Pair) -> ConvCase {
        ConvCase { pad: p.pair(), ..self }
    }
    pub fn dilation(self, d: impl Pair) -> ConvCase {
        ConvCase { dilation: d.pair(), ..self }
    }
    pub fn act(self, act: Act) -> ConvCase {
        ConvCase { act, ..self }
    }

    /// The input's shape, [n, cin, h, w].
    pub fn input_shape(&self) -> Shape {
        Shape::new(self.n, self.cin, self.h, self.w)
    }

    /// A random input ([`rand_tensor`]).
    pub fn input(&self, rng: &mut Rng) -> Tensor {
        rand_tensor(rng, self.input_shape())
    }

    /// A random layer: weights uniform within +-1/sqrt(cin kh kw) (so outputs stay of the
    /// inputs' size), then a bias within +-0.5.
    pub fn conv(&self, rng: &mut Rng) -> Conv2d {
        let fan = (self.cin * self.k.0 * self.k.1) as f32;
        self.conv_scaled(rng, 1.0 / fan.sqrt(), 0.5)
    }

    /// A random layer with weights within +-`weight` and a bias within +-`bias`, drawn in
    /// that order ([`Rng::vec`]).
    pub fn conv_scaled(&self, rng: &mut Rng, weight: f32, bias: f32) -> Conv2d {
        let (kh, kw) = self.k;
        let wt = HostTensor::new(vec![self.cout, self.cin, kh, kw], rng.vec(self.cout * self.cin * kh * kw, weight));
        let mut c = Conv2d::new(wt, Some(rng.vec(self.cout, bias)), 1, 0, self.act).unwrap();
        c.stride = self.stride;
        c.pad = self.pad;
        c.dilation = self.dilation;
        c
    }
}

/// Every convolution kernel family this adapter can run: direct, tiled and, with 8-wide
/// subgroups, subgroup. The tiled kernel needs only workgroup memory, so lavapipe checks its
/// correctness too, though it is never chosen there.
pub fn conv_variants(gpu: &Gpu) -> Vec<ConvVariant> {
    let mut v = vec![ConvVariant::Direct, ConvVariant::Tiled];
    if gpu.subgroup8 {
        v.push(ConvVariant::Subgroup);
    }
    v
}

/// `conv` on `x` (plus a residual joined as its [`Residual`] says) as a graph of its own,
/// compiled for `gpu` with `variant` and run: the output, and how many dispatches the
/// executable has (three where the layer took the Winograd path).
pub fn run_conv(
    gpu: &Arc<Gpu>,
    variant: ConvVariant,
    x: &Tensor,
    conv: &Conv2d,
    res: Option<(&Tensor, Residual)>,
) -> (Vec<f32>, usize) {
    let mut g = Graph::new(variant);
    let xi = g.input("x", x.shape);
    let ri = res.map(|(r, m)| (g.input("r", r.shape), m));
    let y = g.conv("conv", xi, conv, ri, None).unwrap();
    g.output("y", y);
    let exe = Executable::compile(gpu, g).unwrap();
    let xf = x.to_f32();
    let rf = res.map(|(r, _)| r.to_f32());
    let mut inputs: Vec<(&str, &[f32])> = vec![("x", &xf)];
    if let Some(rf) = &rf {
        inputs.push(("r", rf));
    }
    (exe.run(&inputs).unwrap().remove(0).1.data, exe.num_ops())
}

/// The tolerances the tests assert, one ladder from a single kernel to a whole network:
/// relative L2 against float64 references unless the name says otherwise. The network rungs
/// are the ones README states.
pub mod tol {
    /// One f32 kernel, or a small graph, against its f64 CPU reference.
    pub const KERNEL: f64 = 1e-5;
    /// One f32 kernel: the largest single error over the largest |reference| value, checked
    /// next to [`KERNEL`] where an algorithm adds roundings of its own (Winograd's transforms).
    pub const KERNEL_MAX_REL: f64 = 1e-5;
    /// One softmax kernel against its f64 reference: max abs (a single kernel's rounding, ten
    /// times tighter than a network's [`PROBS_MAX_ABS`]).
    pub const KERNEL_PROBS_MAX_ABS: f64 = 1e-6;
    /// f64 arithmetic on parameters rounded to f32 once (a batch norm folded into the
    /// weights) against the same arithmetic unrounded: max abs.
    pub const F32_ROUNDING_MAX_ABS: f64 = 1e-5;
    /// A whole f32 network (outputs and every golden tap) against its PyTorch golden.
    pub const NETWORK: f64 = 1e-4;
    /// Probabilities (softmax outputs, orientation bins): max abs.
    pub const PROBS_MAX_ABS: f64 = 1e-5;
    /// Box corners in pixels after NMS: `atol + rtol |x|`, numpy's allclose as the golden
    /// checker uses it (the f32 error grows with the box size).
    pub const BOX_ATOL_PX: f64 = 1e-3;
    pub const BOX_RTOL: f64 = 1e-5;
    /// f16 weight storage with f32 arithmetic: one layer, and a whole network (YOLOv5n
    /// `pred`, HRNet `heatmaps`). f16 weights (11-bit mantissa) with f32 sums stay near the
    /// weights' own rounding, 2^-11 = 4.9e-4.
    pub const F16_STORAGE_LAYER: f64 = 1e-3;
    pub const F16_STORAGE_NETWORK: f64 = 5e-3;
    /// f16 arithmetic: one layer and a whole network alike. f16 sums over hundreds of terms
    /// lose about 2^-11 sqrt(K).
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
        size: Some(256),
        ..Default::default()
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

/// The input size the bundled detector's weights record (`imgsz`), what the commands run it at.
pub fn bundled_detector_size() -> usize {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("models/weights/detector.safetensors");
    let w = hpps_cli::runtime::Weights::open(&path).expect("the bundled detector");
    w.metadata().get("imgsz").and_then(|s| s.trim().parse().ok()).expect("the bundled detector records its imgsz")
}
