//! The graph's intermediate representation: tensors, what a dispatch binds, and the grid
//! arithmetic every op shares. Ops (`crate::ops`) build `Dispatch`es from these; the
//! executor turns them into GPU objects.
use crate::ops::Kernel;

/// A tensor of a [`crate::Graph`]: a channel view of one of its roots.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct TensorId(pub(crate) usize);

/// An allocation of a [`crate::Graph`], which tensors are channel views of.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct RootId(pub(crate) usize);

/// Shape of a tensor, NCHW. Vectors are [n, c, 1, 1].
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Shape {
    /// Batch.
    pub n: usize,
    /// Channels.
    pub c: usize,
    /// Height.
    pub h: usize,
    /// Width.
    pub w: usize,
}

impl Shape {
    /// The shape `[n, c, h, w]`.
    pub fn new(n: usize, c: usize, h: usize, w: usize) -> Shape {
        Shape { n, c, h, w }
    }
    /// Number of elements.
    pub fn numel(&self) -> usize {
        self.n * self.c * self.h * self.w
    }
    /// `[n, c, h, w]`, as a [`crate::HostTensor`] shape.
    pub fn dims(&self) -> Vec<usize> {
        vec![self.n, self.c, self.h, self.w]
    }
}

/// One allocation. Tensors are channel views of roots.
#[derive(Clone, Debug)]
pub(crate) struct Root {
    pub n: usize,
    pub ctot: usize,
    pub h: usize,
    pub w: usize,
    /// Extra f32 elements for roots that are not NCHW (pred, keypoints); 0 otherwise.
    pub flat: usize,
}

impl Root {
    pub fn numel(&self) -> usize {
        if self.flat > 0 {
            self.flat
        } else {
            self.n * self.ctot * self.h * self.w
        }
    }

    pub fn bytes(&self) -> u64 {
        self.numel() as u64 * 4
    }
}

#[derive(Clone, Debug)]
pub(crate) struct TensorInfo {
    pub shape: Shape,
    pub root: usize,
    pub coff: usize,
}

/// What a binding slot refers to.
#[derive(Clone, Copy, Debug)]
pub(crate) enum Bind {
    /// A tensor's root allocation (whole buffer; kernels index with ctot/coff).
    Tensor(TensorId),
    /// A constant buffer uploaded once at compile (weights, bias).
    Const(usize),
    /// The op's uniform parameters.
    Params,
    /// A placeholder for an unused optional binding.
    Dummy,
}

/// One kernel dispatch, fully resolved.
#[derive(Clone, Debug)]
pub(crate) struct Dispatch {
    pub kernel: Kernel,
    pub entry: &'static str,
    pub label: String,
    /// The uniform block, as the words of the op's `#[repr(C)]` params struct.
    pub params: Vec<u32>,
    pub binds: Vec<(u32, Bind)>,
    pub reads: Vec<TensorId>,
    pub writes: Vec<TensorId>,
    pub groups: [u32; 3],
    pub flops: f64,
}

/// WebGPU guarantees at least this many workgroups per dimension on every device; larger
/// 1-D grids are folded into x and z and the kernels rebuild the index from `tiles_x`.
pub const MAX_GROUPS: u32 = 65535;

/// A 1-D grid of `groups` workgroups folded into (x, z), with the `tiles_x` the kernels
/// divide by: (x, z, tiles_x).
pub(crate) fn fold(groups: usize) -> (u32, u32, u32) {
    let g = groups.max(1) as u64;
    let x = g.min(MAX_GROUPS as u64);
    let z = g.div_ceil(x);
    (x as u32, z as u32, x as u32)
}

/// Where a params struct's WGSL twin is, and what its fields are, so a CPU-only test can
/// compare the two with naga.
#[derive(Clone, Copy, Debug)]
pub struct Mirror {
    /// The Rust struct.
    pub rust: &'static str,
    /// The kernel whose source declares the WGSL struct, and its name there.
    pub kernel: Kernel,
    /// The WGSL struct's name.
    pub wgsl: &'static str,
    /// The Rust fields, in declaration order (padding `_pN` included).
    pub fields: &'static [&'static str],
    /// Byte offset of each field, as `offset_of!` gives it.
    pub offsets: &'static [usize],
    /// Size of the Rust struct in bytes.
    pub size: usize,
}

/// A `#[repr(C)]` uniform block that mirrors a WGSL struct member for member.
pub(crate) trait Params: bytemuck::Pod {
    const MIRROR: Mirror;

    /// The block as uniform words.
    fn words(&self) -> Vec<u32> {
        bytemuck::cast_slice(std::slice::from_ref(self)).to_vec()
    }
}

/// Declares a params struct and its [`Mirror`]: `params! { /// doc
/// pub struct PoolParams = "P" in POOL { n: u32, ... } }`.
macro_rules! params {
    ($(#[$m:meta])* $vis:vis struct $name:ident = $wgsl:literal in $kernel:path {
        $($(#[$fm:meta])* $f:ident : $t:ty),* $(,)?
    }) => {
        $(#[$m])*
        #[repr(C)]
        #[derive(Clone, Copy, Debug, Default, bytemuck::Pod, bytemuck::Zeroable)]
        $vis struct $name { $($(#[$fm])* pub $f: $t),* }

        impl $crate::ir::Params for $name {
            const MIRROR: $crate::ir::Mirror = $crate::ir::Mirror {
                rust: stringify!($name),
                kernel: $crate::ops::Kernel::of(&$kernel),
                wgsl: $wgsl,
                fields: &[$(stringify!($f)),*],
                offsets: &[$(std::mem::offset_of!($name, $f)),*],
                size: std::mem::size_of::<$name>(),
            };
        }
    };
}
pub(crate) use params;
