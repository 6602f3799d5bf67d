//! The YOLOv5 forward pass as a runtime [`Graph`]. Concat is free: every producer whose output
//! is concatenated writes straight into its channel slot of the concatenation's allocation,
//! and later readers (layer 7 reads layer 6, Detect reads 17...) read that slot as a view.
use super::arch::HEADS;
use super::load::{Block, Model};
use hpps_runtime::{ConvVariant, Error, Graph, Result, RootId, Shape, TensorId};

/// The intermediate activations `forward(.., true)` returns, as in the golden file.
pub const TAPS: [usize; 6] = [2, 4, 9, 17, 20, 23];

/// Check an input shape [N, 3, H, W] with H and W positive multiples of 32.
pub fn check_input(s: Shape) -> Result<()> {
    if s.c != 3 {
        return Err(Error::invalid(format!(
            "YOLOv5 input `images` must have 3 channels (RGB), got {} in shape [{}, {}, {}, {}]",
            s.c, s.n, s.c, s.h, s.w
        )));
    }
    if s.n == 0 || s.h == 0 || s.w == 0 || !s.h.is_multiple_of(32) || !s.w.is_multiple_of(32) {
        return Err(Error::invalid(format!(
            "YOLOv5 input `images` must be [N >= 1, 3, H, W] with H and W positive multiples of 32 (the largest stride), got {}x{} (HxW) for batch {}",
            s.h, s.w, s.n
        )));
    }
    Ok(())
}

/// Build the graph for input `s`; with `intermediates`, the TAPS are outputs after `pred`.
pub fn build(m: &Model, variant: ConvVariant, s: Shape, intermediates: bool) -> Result<Graph> {
    check_input(s)?;
    let mut g = Graph::new(variant);
    let x = g.input("images", s);
    let n = m.blocks.len();
    // For every Concat j = [j-1, other]: its root, and which slot each producer fills.
    let mut cat_root: Vec<Option<RootId>> = vec![None; n];
    let mut dest: Vec<Option<(usize, usize)>> = vec![None; n]; // producer -> (concat, channel offset)
    for (j, b) in m.blocks.iter().enumerate() {
        if let Block::Concat { other } = *b {
            dest[j - 1] = Some((j, 0));
            dest[other] = Some((j, m.channels[j - 1]));
        }
    }
    let mut outs: Vec<TensorId> = Vec::with_capacity(n);
    for (i, block) in m.blocks.iter().enumerate() {
        let input = if i == 0 { x } else { outs[i - 1] };
        let xs = g.shape(input);
        let (oh, ow) = block.out_size(xs.h, xs.w);
        let out = match dest[i] {
            Some((j, coff)) => {
                let root = *cat_root[j].get_or_insert_with(|| g.alloc(s.n, m.channels[j], oh, ow));
                Some(g.view(root, coff, m.channels[i])?)
            }
            None => None,
        };
        let y = match block {
            Block::Concat { .. } => {
                let root =
                    cat_root[i].ok_or_else(|| Error::invalid(format!("model.{i}: concatenation was never filled")))?;
                g.view(root, 0, m.channels[i])?
            }
            _ => block.forward(&mut g, input, out)?,
        };
        outs.push(y);
    }
    let pred = m.detect.forward(&mut g, HEADS.map(|src| outs[src]), s)?;
    g.output("pred", pred);
    if intermediates {
        for i in TAPS {
            g.output(&format!("model.{i}"), outs[i]);
        }
    }
    Ok(g)
}
