//! The YOLOv5 forward pass as a runtime [`Graph`]. Concat is free: every producer whose output
//! is concatenated writes straight into its channel slot of the concatenation's allocation,
//! and later readers (layer 7 reads layer 6, Detect reads 17...) read that slot as a view.
use super::arch::{HEADS, STRIDES};
use super::load::{Block, Model};
use hpps_runtime::{ConvVariant, Error, Graph, Residual, Result, RootId, Shape, TensorId};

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
        // The output's (h, w) is known before the op: only strided convs change it.
        let (oh, ow) = match block {
            Block::Conv(c) => c.out_size(xs.h, xs.w),
            Block::Upsample => (xs.h * 2, xs.w * 2),
            _ => (xs.h, xs.w),
        };
        let out = match dest[i] {
            Some((j, coff)) => {
                let root = *cat_root[j].get_or_insert_with(|| g.alloc(s.n, m.channels[j], oh, ow));
                Some(g.view(root, coff, m.channels[i])?)
            }
            None => None,
        };
        let label = format!("model.{i}");
        let y = match block {
            Block::Conv(c) => g.conv(&label, input, c, None, out)?,
            Block::C3 { cv1, cv2, cv3, m: bottlenecks, shortcut } => {
                let c_ = cv1.cout();
                let cat = g.alloc(s.n, 2 * c_, xs.h, xs.w);
                let (a, b) = (g.view(cat, 0, c_)?, g.view(cat, c_, c_)?);
                let mut t = g.conv(&format!("{label}.cv1"), input, cv1, None, None)?;
                let last = bottlenecks.len() - 1;
                for (k, (b1, b2)) in bottlenecks.iter().enumerate() {
                    let u = g.conv(&format!("{label}.m.{k}.cv1"), t, b1, None, None)?;
                    let res = shortcut.then_some((t, Residual::AfterAct));
                    t = g.conv(&format!("{label}.m.{k}.cv2"), u, b2, res, (k == last).then_some(a))?;
                }
                g.conv(&format!("{label}.cv2"), input, cv2, None, Some(b))?;
                let whole = g.view(cat, 0, 2 * c_)?;
                g.conv(&format!("{label}.cv3"), whole, cv3, None, out)?
            }
            Block::Sppf { cv1, cv2 } => {
                let c_ = cv1.cout();
                let cat = g.alloc(s.n, 4 * c_, xs.h, xs.w);
                let first = g.view(cat, 0, c_)?;
                let mut prev = g.conv(&format!("{label}.cv1"), input, cv1, None, Some(first))?;
                for k in 1..4 {
                    let slot = g.view(cat, k * c_, c_)?;
                    prev = g.maxpool(&format!("{label}.m.{k}"), prev, 5, 1, 2, Some(slot))?;
                }
                let whole = g.view(cat, 0, 4 * c_)?;
                g.conv(&format!("{label}.cv2"), whole, cv2, None, out)?
            }
            Block::Upsample => g.upsample(&label, input, 2, out)?,
            Block::Concat { .. } => {
                let root =
                    cat_root[i].ok_or_else(|| Error::invalid(format!("{label}: concatenation was never filled")))?;
                g.view(root, 0, m.channels[i])?
            }
        };
        outs.push(y);
    }

    // Detect: three 1x1 heads decoded into pred [N, A, 5 + nc].
    let na = m.na();
    let a_total: usize = STRIDES.iter().map(|st| na * (s.h / st) * (s.w / st)).sum();
    let pred = g.pred_tensor(s.n, a_total, m.no());
    let mut base = 0;
    for (l, (&src, head)) in HEADS.iter().zip(&m.heads).enumerate() {
        let t = g.conv(&format!("model.24.m.{l}"), outs[src], head, None, None)?;
        let ts = g.shape(t);
        let stride = STRIDES[l];
        if ts.h * stride != s.h || ts.w * stride != s.w {
            return Err(Error::invalid(format!(
                "model.24.m.{l}: level grid {}x{} is not the input / {stride}",
                ts.h, ts.w
            )));
        }
        g.detect(&format!("model.24.detect.{l}"), t, pred, base, stride as f32, &m.anchors_px[l])?;
        base += na * ts.h * ts.w;
    }
    g.output("pred", pred);
    if intermediates {
        for i in TAPS {
            g.output(&format!("model.{i}"), outs[i]);
        }
    }
    Ok(g)
}
