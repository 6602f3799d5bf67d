//! The HRNet backbone read from its weights: stem, layer1, then stages of
//! HighResolutionModules, with every width, count and block type taken from tensor names and
//! shapes (the official deep-high-resolution-net layout), and recorded into a [`Graph`].
use super::blocks::{conv_bn, layer_cout, load_layer, record_layer, Block};
use hpps_runtime::weights::Prefix;
use hpps_runtime::{Act, Conv2d, Error, Graph, Residual, Result, TensorId, Weights};

/// How one branch of a stage gets its input from the previous stage's outputs.
#[derive(Clone, Debug)]
pub enum TransitionBranch {
    /// The branch passes through unchanged.
    Keep,
    /// 3x3 conv + BN + ReLU (channel change); reads the last previous branch, as upstream.
    Conv(Conv2d),
    /// A new branch: chain of 3x3 stride-2 conv + BN + ReLU from the last previous branch.
    Chain(Vec<Conv2d>),
}

/// `transition{t}`: the inputs of a stage's branches from the previous stage's outputs.
#[derive(Clone, Debug)]
pub struct Transition {
    /// Tensor prefix (`transition1`, ...), also the dispatch label.
    pub name: String,
    /// One entry per branch of the next stage.
    pub branches: Vec<TransitionBranch>,
    /// Channels of each branch it outputs.
    pub out_channels: Vec<usize>,
}

impl Transition {
    /// The transition to `nb` branches from a stage whose branches have `pre` channels.
    pub fn load(w: Prefix, nb: usize, pre: &[usize]) -> Result<Transition> {
        let last = *pre.last().expect("previous stage has a branch");
        let mut branches = vec![];
        let mut ch = vec![];
        for i in 0..nb {
            let p = w.pp(i);
            if i < pre.len() {
                if p.contains("0.weight") {
                    let c = conv_bn(&p.pp(0), &p.pp(1), last, 3, 1, Act::Relu)?;
                    ch.push(c.cout());
                    branches.push(TransitionBranch::Conv(c));
                } else {
                    ch.push(pre[i]);
                    branches.push(TransitionBranch::Keep);
                }
            } else {
                let mut chain = vec![];
                let mut c_in = last;
                for k in 0..(i + 1 - pre.len()) {
                    let c = conv_bn(&p.pp(k).pp(0), &p.pp(k).pp(1), c_in, 3, 2, Act::Relu)?;
                    c_in = c.cout();
                    chain.push(c);
                }
                ch.push(c_in);
                branches.push(TransitionBranch::Chain(chain));
            }
        }
        Ok(Transition { name: w.prefix().to_string(), branches, out_channels: ch })
    }

    /// The stage inputs from the previous stage's outputs `ys`.
    pub fn record(&self, g: &mut Graph, ys: &[TensorId]) -> Result<Vec<TensorId>> {
        let last = *ys.last().expect("a branch");
        let mut xs = vec![];
        for (i, t) in self.branches.iter().enumerate() {
            let tn = format!("{}.{i}", self.name);
            xs.push(match t {
                TransitionBranch::Keep => ys[i],
                TransitionBranch::Conv(c) => g.conv(&tn, last, c, None, None)?,
                TransitionBranch::Chain(chain) => {
                    let mut v = last;
                    for (k, c) in chain.iter().enumerate() {
                        v = g.conv(&format!("{tn}.{k}"), v, c, None, None)?;
                    }
                    v
                }
            });
        }
        Ok(xs)
    }
}

/// One term T_ij of the fuse sum for output branch i.
#[derive(Clone, Debug)]
pub enum FuseTerm {
    /// i = j: branch i as it is.
    Identity,
    /// j > i: 1x1 conv + BN at branch j's resolution, then nearest upsample by `factor`.
    Up {
        /// The 1x1 conv, BN folded.
        conv: Conv2d,
        /// 2^(j − i): branch j's resolution over branch i's.
        factor: usize,
    },
    /// j < i: stride-2 3x3 conv + BN chain; ReLU between links, none after the last.
    Down(Vec<Conv2d>),
}

/// `HighResolutionModule`: a ResNet layer per branch, then the fuse (every output branch
/// the ReLU of the sum over all branches brought to its resolution).
#[derive(Clone, Debug)]
pub struct HrModule {
    /// Tensor prefix (`stage2.0`, ...), also the dispatch label.
    pub name: String,
    /// The blocks of each branch, highest resolution first.
    pub branches: Vec<Vec<Block>>,
    /// fuse[i][j]; empty for a single-branch module (its outputs are the branches).
    pub fuse: Vec<Vec<FuseTerm>>,
}

impl HrModule {
    /// The module at `w` (`stage3.2`) with `nb` branches of `cin` channels. Only the last
    /// module of the last stage may fuse fewer outputs than it has branches
    /// (`must_keep_all` false).
    pub fn load(w: Prefix, nb: usize, cin: &[usize], must_keep_all: bool) -> Result<HrModule> {
        let p = w.prefix();
        let path = w.weights().path().display();
        let mut branches = vec![];
        let mut c = vec![];
        for (k, &ck) in cin.iter().enumerate().take(nb) {
            let layer = load_layer(&w.pp("branches").pp(k), ck, 1)?;
            c.push(layer_cout(&layer));
            branches.push(layer);
        }
        if w.pp("branches").pp(nb).contains("0.conv1.weight") {
            return Err(Error::invalid(format!(
                "{path}: `{p}` has more branches than module 0 of its stage ({nb}): found `{p}.branches.{nb}.0.conv1.weight`",
            )));
        }
        let fuse_layers = w.pp("fuse_layers");
        let mut fuse = vec![];
        if nb > 1 {
            let mut n_out = 0;
            while fuse_layers.pp(n_out).exists() {
                n_out += 1;
            }
            if n_out == 0 {
                return Err(fuse_layers.missing("0.1.0.weight"));
            }
            if n_out > nb {
                return Err(Error::invalid(format!(
                    "{path}: `{p}` has fuse_layers for output {} but only {nb} branches",
                    n_out - 1
                )));
            }
            if must_keep_all && n_out < nb {
                return Err(Error::invalid(format!(
                    "{path}: tensor `{p}.fuse_layers.{n_out}.0.0.0.weight` is missing: `{p}` fuses only {n_out} of its {nb} \
                     branches, which only the last module of the last stage may do",
                )));
            }
            for i in 0..n_out {
                let mut row = vec![];
                for j in 0..nb {
                    let q = fuse_layers.pp(i).pp(j);
                    row.push(if j == i {
                        FuseTerm::Identity
                    } else if j > i {
                        let conv = conv_bn(&q.pp(0), &q.pp(1), c[j], 1, 1, Act::Identity)?;
                        if conv.cout() != c[i] {
                            return Err(q.shape_error("0.weight", &[c[i], c[j], 1, 1], &conv.weight.shape));
                        }
                        FuseTerm::Up { conv, factor: 1 << (j - i) }
                    } else {
                        let mut chain = vec![];
                        for t in 0..(i - j) {
                            let last = t + 1 == i - j;
                            let act = if last { Act::Identity } else { Act::Relu };
                            let conv = conv_bn(&q.pp(t).pp(0), &q.pp(t).pp(1), c[j], 3, 2, act)?;
                            let want = if last { c[i] } else { c[j] };
                            if conv.cout() != want {
                                return Err(q.pp(t).shape_error("0.weight", &[want, c[j], 3, 3], &conv.weight.shape));
                            }
                            chain.push(conv);
                        }
                        FuseTerm::Down(chain)
                    });
                }
                fuse.push(row);
            }
        } else if fuse_layers.exists() {
            return Err(Error::invalid(format!("{path}: single-branch module `{p}` has fuse_layers tensors")));
        }
        Ok(HrModule { name: p.to_string(), branches, fuse })
    }

    /// Channels of each output branch.
    pub fn out_channels(&self) -> Vec<usize> {
        let mut ch: Vec<usize> = self.branches.iter().map(|b| layer_cout(b)).collect();
        if !self.fuse.is_empty() {
            ch.truncate(self.fuse.len());
        }
        ch
    }

    /// Record on the branch inputs `xs`; returns the output branches.
    pub fn record(&self, g: &mut Graph, xs: &[TensorId]) -> Result<Vec<TensorId>> {
        let p = &self.name;
        let mut br = vec![];
        for (k, blocks) in self.branches.iter().enumerate() {
            br.push(record_layer(g, &format!("{p}.branches.{k}"), blocks, xs[k])?);
        }
        if self.fuse.is_empty() {
            return Ok(br);
        }
        let nb = br.len();
        let mut out = vec![];
        for (i, row) in self.fuse.iter().enumerate() {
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
}

/// `stage{s}`: the transition into it and its modules.
#[derive(Clone, Debug)]
pub struct Stage {
    /// `transition{s-1}`, into this stage's branches.
    pub transition: Transition,
    /// The stage's `HighResolutionModule`s, in order.
    pub modules: Vec<HrModule>,
    /// Output channels of each branch of the last module.
    pub out_channels: Vec<usize>,
}

/// An HRNet pose network (without any orientation head).
#[derive(Clone, Debug)]
pub struct Backbone {
    /// Stem conv 1 (3x3 stride 2, BN `bn1` folded, ReLU).
    pub conv1: Conv2d,
    /// Stem conv 2 (3x3 stride 2, BN `bn2` folded, ReLU).
    pub conv2: Conv2d,
    /// `layer1`'s blocks.
    pub layer1: Vec<Block>,
    /// `stage2`, `stage3`, ... in order.
    pub stages: Vec<Stage>,
    /// `final_layer`: conv with bias (usually 1x1) from branch 0 to one heatmap per joint.
    pub final_layer: Conv2d,
}

/// Tensors of a built backbone.
pub struct BackboneOut {
    /// [n, joints, H/4, W/4].
    pub heatmaps: TensorId,
    /// Golden-named activations: `stem`, `layer1`, `stage{s}.{b}`.
    pub taps: Vec<(String, TensorId)>,
}

/// Called with (stage index from 0, branch 0 of that stage's output) during [`Backbone::record`].
pub type StageTap<'a> = &'a mut dyn FnMut(&mut Graph, usize, TensorId) -> Result<()>;

fn stage_name(s: usize) -> String {
    format!("stage{s}")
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
        let conv1 = conv_bn(&w.pp("conv1"), &w.pp("bn1"), 3, 3, 2, Act::Relu)?;
        let conv2 = conv_bn(&w.pp("conv2"), &w.pp("bn2"), conv1.cout(), 3, 2, Act::Relu)?;
        let layer1 = load_layer(&w.pp("layer1"), conv2.cout(), 1)?;
        let mut pre = vec![layer_cout(&layer1)];
        let mut stages = vec![];
        let mut s = 2;
        let has_stage = |s: usize| w.pp(stage_name(s)).contains("0.branches.0.0.conv1.weight");
        while has_stage(s) {
            let sw = w.pp(stage_name(s));
            let mut nb = 0;
            while sw.pp(0).pp("branches").pp(nb).contains("0.conv1.weight") {
                nb += 1;
            }
            if nb < pre.len() {
                return Err(Error::invalid(format!(
                    "{}: `{}` has {nb} branches, fewer than the {} of the stage before",
                    w.path().display(),
                    sw.prefix(),
                    pre.len()
                )));
            }
            let transition = Transition::load(w.pp(format!("transition{}", s - 1)), nb, &pre)?;
            let mut ch = transition.out_channels.clone();
            let mut n_mod = 0;
            while sw.pp(n_mod).exists() {
                n_mod += 1;
            }
            let last_stage = !has_stage(s + 1);
            let mut modules = vec![];
            for m in 0..n_mod {
                let keep_all = !(last_stage && m + 1 == n_mod);
                let module = HrModule::load(sw.pp(m), nb, &ch, keep_all)?;
                ch = module.out_channels();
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

    /// Keypoints (heatmap channels) the network outputs.
    pub fn joints(&self) -> usize {
        self.final_layer.cout()
    }

    /// Input height and width must be multiples of this (the fuse upsamples exactly).
    pub fn input_multiple(&self) -> usize {
        let branches = self.stages.iter().map(|s| s.transition.branches.len()).max().unwrap_or(1);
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

    /// Record the backbone on `x` [n, 3, H, W]. `branch0_tap`, when given, is called with
    /// branch 0 of each stage's output (stage index from 0) as soon as the stage is recorded,
    /// so a reader of it (MEBOW's concatenation) does not keep the stage alive longer.
    pub fn record(&self, g: &mut Graph, x: TensorId, mut branch0_tap: Option<StageTap<'_>>) -> Result<BackboneOut> {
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
        for (si, stage) in self.stages.iter().enumerate() {
            let sn = stage_name(si + 2);
            let mut xs = stage.transition.record(g, &ys)?;
            for module in &stage.modules {
                xs = module.record(g, &xs)?;
            }
            for (b, &t) in xs.iter().enumerate() {
                taps.push((format!("{sn}.{b}"), t));
            }
            if let Some(tap) = branch0_tap.as_mut() {
                tap(g, si, xs[0])?;
            }
            ys = xs;
        }
        let heatmaps = g.conv("final_layer", ys[0], &self.final_layer, None, None)?;
        Ok(BackboneOut { heatmaps, taps })
    }
}
