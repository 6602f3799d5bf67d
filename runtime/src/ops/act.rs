//! kernels/act.wgsl: the fused activations, codes as in [`crate::Act`]. A part of every
//! module whose epilogue applies one; it has no entry point of its own. Its CPU reference is
//! [`crate::Act::apply`].
pub(crate) const SRC: &str = include_str!("../../../kernels/act.wgsl");
