//! The HRNet backbone read from its weights: stem, layer1, then stages of
//! HighResolutionModules, with every width, count and block type taken from tensor names and
//! shapes (the official deep-high-resolution-net layout), and recorded into a [`Graph`].
use super::blocks::{conv_bn, has_prefix, layer_cout, load_layer, record_layer, Block};
use hpps_runtime::{Act, Conv2d, Error, Graph, Residual, Result, TensorId, Weights};

/// How one branch of a stage gets its input from the previous stage's outputs.
#[derive(Clone, Debug)]
pub enum Transition {
    /// The branch passes through unchanged.
    Keep,
    /// 3x3 conv + BN + ReLU (channel change); reads the last previous branch, as upstream.
    Conv(Conv2d),
    /// A new branch: chain of 3x3 stride-2 conv + BN + ReLU from the last previous branch.
    Chain(Vec<Conv2d>),
}

/// One term T_ij of the fuse sum for output branch i.
#[derive(Clone, Debug)]
pub enum FuseTerm {
    Identity,
    /// j > i: 1x1 conv + BN at branch j's resolution, then nearest upsample by `factor`.
    Up {
        conv: Conv2d,
        factor: usize,
    },
    /// j < i: stride-2 3x3 conv + BN chain; ReLU between links, none after the last.
    Down(Vec<Conv2d>),
}

#[derive(Clone, Debug)]
pub struct HrModule {
    pub branches: Vec<Vec<Block>>,
    /// fuse[i][j]; empty for a single-branch module (its outputs are the branches).
    pub fuse: Vec<Vec<FuseTerm>>,
}

#[derive(Clone, Debug)]
pub struct Stage {
    pub transition: Vec<Transition>,
    pub modules: Vec<HrModule>,
    /// Output channels of each branch of the last module.
    pub out_channels: Vec<usize>,
}

/// An HRNet pose network (without any orientation head).
#[derive(Clone, Debug)]
pub struct Backbone {
    pub conv1: Conv2d,
    pub conv2: Conv2d,
    pub layer1: Vec<Block>,
    pub stages: Vec<Stage>,
    pub final_layer: Conv2d,
}

/// Tensors of a built backbone.
pub struct BackboneOut {
    pub heatmaps: TensorId,
    /// Branch 0 of every stage's output, stage 2 first (MEBOW's taps).
    pub branch0: Vec<TensorId>,
    /// Golden-named activations: `stem`, `layer1`, `stage{s}.{b}`.
    pub taps: Vec<(String, TensorId)>,
}

fn stage_name(s: usize) -> String {
    format!("stage{s}")
}

fn load_transition(w: &Weights, t: usize, nb: usize, pre: &[usize]) -> Result<(Vec<Transition>, Vec<usize>)> {
    let last = *pre.last().expect("previous stage has a branch");
    let mut out = vec![];
    let mut ch = vec![];
    for i in 0..nb {
        let p = format!("transition{t}.{i}");
        if i < pre.len() {
            if w.contains(&format!("{p}.0.weight")) {
                let c = conv_bn(w, &format!("{p}.0"), &format!("{p}.1"), last, 3, 1, Act::Relu)?;
                ch.push(c.cout());
                out.push(Transition::Conv(c));
            } else {
                ch.push(pre[i]);
                out.push(Transition::Keep);
            }
        } else {
            let mut chain = vec![];
            let mut c_in = last;
            for k in 0..(i + 1 - pre.len()) {
                let c = conv_bn(w, &format!("{p}.{k}.0"), &format!("{p}.{k}.1"), c_in, 3, 2, Act::Relu)?;
                c_in = c.cout();
                chain.push(c);
            }
            ch.push(c_in);
            out.push(Transition::Chain(chain));
        }
    }
    Ok((out, ch))
}

fn load_module(w: &Weights, p: &str, nb: usize, cin: &[usize], must_keep_all: bool) -> Result<HrModule> {
    let mut branches = vec![];
    let mut c = vec![];
    for (k, &ck) in cin.iter().enumerate().take(nb) {
        let layer = load_layer(w, &format!("{p}.branches.{k}"), ck, 1)?;
        c.push(layer_cout(&layer));
        branches.push(layer);
    }
    if w.contains(&format!("{p}.branches.{nb}.0.conv1.weight")) {
        return Err(Error::invalid(format!(
            "{}: `{p}` has more branches than module 0 of its stage ({nb}): found `{p}.branches.{nb}.0.conv1.weight`",
            w.path().display()
        )));
    }
    let mut fuse = vec![];
    if nb > 1 {
        let mut n_out = 0;
        while has_prefix(w, &format!("{p}.fuse_layers.{n_out}.")) {
            n_out += 1;
        }
        if n_out == 0 {
            return Err(w.missing(&format!("{p}.fuse_layers.0.1.0.weight")));
        }
        if n_out > nb {
            return Err(Error::invalid(format!(
                "{}: `{p}` has fuse_layers for output {} but only {nb} branches",
                w.path().display(),
                n_out - 1
            )));
        }
        if must_keep_all && n_out < nb {
            return Err(Error::invalid(format!(
                "{}: tensor `{p}.fuse_layers.{n_out}.0.0.0.weight` is missing: `{p}` fuses only {n_out} of its {nb} \
                 branches, which only the last module of the last stage may do",
                w.path().display()
            )));
        }
        for i in 0..n_out {
            let mut row = vec![];
            for j in 0..nb {
                let q = format!("{p}.fuse_layers.{i}.{j}");
                row.push(if j == i {
                    FuseTerm::Identity
                } else if j > i {
                    let conv = conv_bn(w, &format!("{q}.0"), &format!("{q}.1"), c[j], 1, 1, Act::Identity)?;
                    if conv.cout() != c[i] {
                        return Err(w.shape_error(&format!("{q}.0.weight"), &[c[i], c[j], 1, 1], &conv.weight.shape));
                    }
                    FuseTerm::Up { conv, factor: 1 << (j - i) }
                } else {
                    let mut chain = vec![];
                    for t in 0..(i - j) {
                        let last = t + 1 == i - j;
                        let act = if last { Act::Identity } else { Act::Relu };
                        let conv = conv_bn(w, &format!("{q}.{t}.0"), &format!("{q}.{t}.1"), c[j], 3, 2, act)?;
                        let want = if last { c[i] } else { c[j] };
                        if conv.cout() != want {
                            let name = format!("{q}.{t}.0.weight");
                            return Err(w.shape_error(&name, &[want, c[j], 3, 3], &conv.weight.shape));
                        }
                        chain.push(conv);
                    }
                    FuseTerm::Down(chain)
                });
            }
            fuse.push(row);
        }
    } else if has_prefix(w, &format!("{p}.fuse_layers.")) {
        return Err(Error::invalid(format!(
            "{}: single-branch module `{p}` has fuse_layers tensors",
            w.path().display()
        )));
    }
    Ok(HrModule { branches, fuse })
}

impl Backbone {
    /// Read the whole structure from `w`. Errors name the file and the offending tensor.
    pub fn load(w: &Weights) -> Result<Backbone> {
        if !w.contains("conv1.weight") || !w.contains("layer1.0.conv1.weight") {
            return Err(Error::invalid(format!(
                "{}: tensors `conv1.weight` / `layer1.0.conv1.weight` are missing: not an HRNet or MEBOW \
                 state_dict with the official deep-high-resolution-net names",
                w.path().display()
            )));
        }
        let conv1 = conv_bn(w, "conv1", "bn1", 3, 3, 2, Act::Relu)?;
        let conv2 = conv_bn(w, "conv2", "bn2", conv1.cout(), 3, 2, Act::Relu)?;
        let layer1 = load_layer(w, "layer1", conv2.cout(), 1)?;
        let mut pre = vec![layer_cout(&layer1)];
        let mut stages = vec![];
        let mut s = 2;
        while w.contains(&format!("{}.0.branches.0.0.conv1.weight", stage_name(s))) {
            let sn = stage_name(s);
            let mut nb = 0;
            while w.contains(&format!("{sn}.0.branches.{nb}.0.conv1.weight")) {
                nb += 1;
            }
            if nb < pre.len() {
                return Err(Error::invalid(format!(
                    "{}: `{sn}` has {nb} branches, fewer than the {} of the stage before",
                    w.path().display(),
                    pre.len()
                )));
            }
            let (transition, mut ch) = load_transition(w, s - 1, nb, &pre)?;
            let mut n_mod = 0;
            while has_prefix(w, &format!("{sn}.{n_mod}.")) {
                n_mod += 1;
            }
            let last_stage = !w.contains(&format!("{}.0.branches.0.0.conv1.weight", stage_name(s + 1)));
            let mut modules = vec![];
            for m in 0..n_mod {
                let keep_all = !(last_stage && m + 1 == n_mod);
                let module = load_module(w, &format!("{sn}.{m}"), nb, &ch, keep_all)?;
                ch = module.branches.iter().map(|b| layer_cout(b)).collect();
                if !module.fuse.is_empty() {
                    ch.truncate(module.fuse.len());
                }
                modules.push(module);
            }
            pre = ch.clone();
            stages.push(Stage { transition, modules, out_channels: ch });
            s += 1;
        }
        if stages.is_empty() {
            return Err(w.missing("stage2.0.branches.0.0.conv1.weight"));
        }
        let fw = w.shape("final_layer.weight")?;
        let c0 = pre[0];
        if fw.len() != 4 || fw[1] != c0 || fw[2] != fw[3] || fw[2] % 2 == 0 || fw[0] == 0 {
            let k = fw.first().copied().unwrap_or(0);
            return Err(w.shape_error("final_layer.weight", &[k, c0, 1, 1], &fw));
        }
        let weight = w.get("final_layer.weight")?;
        let bias = w.get_shaped("final_layer.bias", &[fw[0]])?.data;
        let final_layer = Conv2d::new(weight, Some(bias), 1, fw[2] / 2, Act::Identity)?;
        Ok(Backbone { conv1, conv2, layer1, stages, final_layer })
    }

    pub fn joints(&self) -> usize {
        self.final_layer.cout()
    }

    /// Input height and width must be multiples of this (the fuse upsamples exactly).
    pub fn input_multiple(&self) -> usize {
        let branches = self.stages.iter().map(|s| s.transition.len()).max().unwrap_or(1);
        4 << (branches - 1)
    }

    /// Channels of branch 0 of each stage output (what MEBOW concatenates).
    pub fn branch0_channels(&self) -> Vec<usize> {
        self.stages.iter().map(|s| s.out_channels[0]).collect()
    }

    /// One line: widths, modules, blocks, joints.
    pub fn describe(&self) -> String {
        let stages: Vec<String> = self
            .stages
            .iter()
            .map(|s| {
                let m = &s.modules[0];
                let kind = match m.branches[0][0] {
                    Block::Basic { .. } => "BASIC",
                    Block::Bottleneck { .. } => "BOTTLENECK",
                };
                let ch: Vec<String> = m.branches.iter().map(|b| layer_cout(b).to_string()).collect();
                format!("{}x[{} {}x{}]", s.modules.len(), ch.join("/"), m.branches[0].len(), kind)
            })
            .collect();
        format!(
            "HRNet: stem {}, layer1 {} blocks -> {}, stages {}, {} joints",
            self.conv1.cout(),
            self.layer1.len(),
            layer_cout(&self.layer1),
            stages.join(", "),
            self.joints()
        )
    }

    /// Record the backbone on `x` [n, 3, H, W]. `branch0_out[s]`, when given, receives a
    /// copy of branch 0 of stage s (a slot of MEBOW's concatenation).
    pub fn record(&self, g: &mut Graph, x: TensorId, branch0_out: Option<&[TensorId]>) -> Result<BackboneOut> {
        let xs = g.shape(x);
        let m = self.input_multiple();
        if !xs.h.is_multiple_of(m) || !xs.w.is_multiple_of(m) || xs.h == 0 || xs.w == 0 {
            return Err(Error::invalid(format!(
                "input of {}x{} (HxW): this HRNet needs height and width that are multiples of {m}",
                xs.h, xs.w
            )));
        }
        let mut taps = vec![];
        let y = g.conv("conv1", x, &self.conv1, None, None)?;
        let y = g.conv("conv2", y, &self.conv2, None, None)?;
        taps.push(("stem".to_string(), y));
        let y = record_layer(g, "layer1", &self.layer1, y)?;
        taps.push(("layer1".to_string(), y));
        let mut ys = vec![y];
        let mut branch0 = vec![];
        for (si, stage) in self.stages.iter().enumerate() {
            let sn = stage_name(si + 2);
            let last = *ys.last().expect("a branch");
            let mut xs_ = vec![];
            for (i, t) in stage.transition.iter().enumerate() {
                let tn = format!("transition{}.{i}", si + 1);
                xs_.push(match t {
                    Transition::Keep => ys[i],
                    Transition::Conv(c) => g.conv(&tn, last, c, None, None)?,
                    Transition::Chain(chain) => {
                        let mut v = last;
                        for (k, c) in chain.iter().enumerate() {
                            v = g.conv(&format!("{tn}.{k}"), v, c, None, None)?;
                        }
                        v
                    }
                });
            }
            for (mi, module) in stage.modules.iter().enumerate() {
                xs_ = record_module(g, &format!("{sn}.{mi}"), module, &xs_)?;
            }
            for (b, &t) in xs_.iter().enumerate() {
                taps.push((format!("{sn}.{b}"), t));
            }
            let b0 = match branch0_out {
                Some(slots) => g.copy(&format!("{sn}.0.concat"), xs_[0], slots[si])?,
                None => xs_[0],
            };
            branch0.push(b0);
            ys = xs_;
        }
        let heatmaps = g.conv("final_layer", ys[0], &self.final_layer, None, None)?;
        Ok(BackboneOut { heatmaps, branch0, taps })
    }
}

fn record_module(g: &mut Graph, p: &str, m: &HrModule, xs: &[TensorId]) -> Result<Vec<TensorId>> {
    let mut br = vec![];
    for (k, blocks) in m.branches.iter().enumerate() {
        br.push(record_layer(g, &format!("{p}.branches.{k}"), blocks, xs[k])?);
    }
    if m.fuse.is_empty() {
        return Ok(br);
    }
    let nb = br.len();
    let mut out = vec![];
    for (i, row) in m.fuse.iter().enumerate() {
        // out_i = ReLU(sum_j T_ij(x_j)), j in order; the ReLU rides on the last term.
        let mut acc: Option<TensorId> = None;
        for (j, term) in row.iter().enumerate() {
            let act = if j + 1 == nb { Act::Relu } else { Act::Identity };
            let label = format!("{p}.fuse_layers.{i}.{j}");
            acc = Some(match (term, acc) {
                (FuseTerm::Identity, None) => br[j],
                (FuseTerm::Identity, Some(a)) => g.add(&label, a, br[j], act)?,
                (FuseTerm::Up { conv, factor }, a) => {
                    let t = g.conv(&label, br[j], conv, None, None)?;
                    match a {
                        Some(a) => g.add_upsampled(&format!("{label}.add"), a, t, *factor, act)?,
                        None => g.upsample(&format!("{label}.up"), t, *factor, None)?,
                    }
                }
                (FuseTerm::Down(chain), a) => {
                    let mut v = br[j];
                    for (t, c) in chain.iter().enumerate() {
                        let is_last = t + 1 == chain.len();
                        let name = format!("{label}.{t}");
                        v = match (is_last, a) {
                            (true, Some(a)) => {
                                let mut c = c.clone();
                                c.act = act;
                                g.conv(&name, v, &c, Some((a, Residual::BeforeAct)), None)?
                            }
                            _ => g.conv(&name, v, c, None, None)?,
                        };
                    }
                    v
                }
            });
        }
        out.push(acc.expect("a fuse row has terms"));
    }
    Ok(out)
}
