//! One module per kernel in `kernels/`, the one place for everything about that op: its
//! params struct (the `#[repr(C)]` mirror of the WGSL struct), its binding slots, the
//! builder that turns a layer into dispatches with the grid arithmetic, and its plain f64
//! CPU reference, which the kernel tests compare the GPU against ([`crate::reference`]
//! re-exports them all next to the [`crate::reference::Tensor`] they take).
//!
//! WGSL has no include, so a shader module is a list of files concatenated in order: shared
//! pieces (activations, a conv family's bindings) first, then the entry points. Adding a
//! kernel means a WGSL file, a module here, its entries in [`MODULES`] and [`PARAMS`], and
//! its reference re-exported from [`crate::reference`].
use crate::ir::{Mirror, Params as _};

pub mod act;
pub mod conv2d;
pub mod detect;
pub mod elementwise;
pub mod heatmap;
pub mod linear;
pub mod pool;
pub mod preprocess;
pub mod winograd;

/// Every shader module, for the pipeline cache and the naga tests.
pub const MODULES: &[&ShaderModule] = &[
    &conv2d::DIRECT,
    &conv2d::SUBGROUP,
    &conv2d::TILED,
    &winograd::PORTABLE,
    &winograd::SUBGROUP,
    &elementwise::MODULE,
    &pool::MODULE,
    &linear::MODULE,
    &detect::MODULE,
    &heatmap::MODULE,
    &preprocess::MODULE,
];

/// Every params struct and where its WGSL twin is.
pub const PARAMS: &[Mirror] = &[
    conv2d::ConvParams::MIRROR,
    elementwise::ElementwiseParams::MIRROR,
    pool::PoolParams::MIRROR,
    linear::LinearParams::MIRROR,
    detect::DetectParams::MIRROR,
    heatmap::HeatmapParams::MIRROR,
    preprocess::PreprocessParams::MIRROR,
];

/// How convolution weights are stored and accumulated (see kernels/conv_weights_*.wgsl).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum WeightFormat {
    /// f32 storage and arithmetic: the reference.
    F32,
    /// f16 storage, f32 arithmetic: any adapter.
    F16,
    /// f16 storage and f16 accumulation: adapters with shader-f16.
    F16Arith,
}

impl WeightFormat {
    /// Every format, for [`Kernel::all`].
    pub const ALL: [WeightFormat; 3] = [WeightFormat::F32, WeightFormat::F16, WeightFormat::F16Arith];

    fn part(self) -> &'static str {
        match self {
            WeightFormat::F32 => include_str!("../../../kernels/conv_weights_f32.wgsl"),
            WeightFormat::F16 => include_str!("../../../kernels/conv_weights_f16.wgsl"),
            WeightFormat::F16Arith => include_str!("../../../kernels/conv_weights_f16_arith.wgsl"),
        }
    }

    fn suffix(self) -> &'static str {
        match self {
            WeightFormat::F32 => "",
            WeightFormat::F16 => "_f16",
            WeightFormat::F16Arith => "_f16arith",
        }
    }
}

/// A shader module: the WGSL files it is made of and what it needs of the adapter.
#[derive(Debug)]
pub struct ShaderModule {
    /// The pipeline-cache and label name; convolution modules get the weight format's suffix.
    pub name: &'static str,
    /// The files after the weight format's part (if any), in order.
    pub parts: &'static [&'static str],
    /// The entry points, each of which becomes one pipeline.
    pub entries: &'static [&'static str],
    /// Whether it uses subgroup operations (`Features::SUBGROUP`).
    pub needs_subgroups: bool,
    /// Convolution modules read weights through a `conv_weights_*.wgsl` part put first.
    pub conv_weights: bool,
    /// Whether it has an f16-arithmetic form (subgroup broadcasts carry f32 values).
    pub f16_arith: bool,
    /// Values of the WGSL `override` declarations, from the host constants that size the
    /// dispatch grids, so shader and host cannot disagree (checked by tests/wgsl_validate.rs).
    pub overrides: &'static [(&'static str, u32)],
    /// WGSL `const`s that the shader's unrolled code fixes (tile shapes) and the host's grid
    /// arithmetic repeats: where a shader cannot be generic the host cannot pass the value, so
    /// tests/wgsl_validate.rs checks that the shader declares each with this value instead.
    pub shape: &'static [(&'static str, u32)],
}

/// A compilable module: a shader module with, for convolutions, its weight format.
#[derive(Clone, Copy, Debug)]
pub struct Kernel {
    /// The shader module.
    pub module: &'static ShaderModule,
    /// How it reads convolution weights; [`WeightFormat::F32`] for other modules.
    pub weights: WeightFormat,
}

impl PartialEq for Kernel {
    fn eq(&self, o: &Kernel) -> bool {
        self.module.name == o.module.name && self.weights == o.weights
    }
}
impl Eq for Kernel {}
impl std::hash::Hash for Kernel {
    fn hash<H: std::hash::Hasher>(&self, h: &mut H) {
        self.module.name.hash(h);
        self.weights.hash(h);
    }
}

impl Kernel {
    /// `module` with f32 weights: how ops name a kernel before the device's precision applies.
    pub const fn of(module: &'static ShaderModule) -> Kernel {
        Kernel { module, weights: WeightFormat::F32 }
    }

    /// Every compilable module: each shader module in every weight format it has.
    pub fn all() -> Vec<Kernel> {
        let mut v = vec![];
        for &m in MODULES {
            for f in WeightFormat::ALL {
                let k = Kernel::of(m).with_weights(f);
                if !v.contains(&k) {
                    v.push(k);
                }
            }
        }
        v
    }

    /// The files that make up this kernel, in order.
    pub fn parts(self) -> Vec<&'static str> {
        let mut v = vec![];
        if self.module.conv_weights {
            v.push(self.weights.part());
        }
        v.extend_from_slice(self.module.parts);
        v
    }

    /// The WGSL source: [`Kernel::parts`] concatenated, as WGSL has no include.
    pub fn source(self) -> String {
        self.parts().join("\n")
    }

    /// The module's name with the weight format's suffix (`conv2d_direct_f16`), unique per kernel.
    pub fn name(self) -> String {
        if self.module.conv_weights {
            format!("{}{}", self.module.name, self.weights.suffix())
        } else {
            self.module.name.to_string()
        }
    }

    /// The module's entry points.
    pub fn entry_points(self) -> &'static [&'static str] {
        self.module.entries
    }

    /// Whether the module needs `Features::SUBGROUP`.
    pub fn needs_subgroups(self) -> bool {
        self.module.needs_subgroups
    }

    /// Whether the module needs `Features::SHADER_F16`.
    pub fn needs_f16(self) -> bool {
        self.module.conv_weights && self.weights == WeightFormat::F16Arith
    }

    /// The weight format of a convolution kernel; `None` for other kernels.
    pub fn weight_format(self) -> Option<WeightFormat> {
        self.module.conv_weights.then_some(self.weights)
    }

    /// This kernel with weights in `f` (the closest form it has); other kernels unchanged.
    pub fn with_weights(self, f: WeightFormat) -> Kernel {
        if !self.module.conv_weights {
            return self;
        }
        let f = if f == WeightFormat::F16Arith && !self.module.f16_arith { WeightFormat::F16 } else { f };
        Kernel { module: self.module, weights: f }
    }
}
