//! Seeded random weights in the official HRNet / MEBOW layout (names and shapes as the
//! PyTorch state_dict, `num_batches_tracked` omitted), for benchmarks and structure tests
//! without downloading a checkpoint. Values are scaled so activations stay O(1).
use hpps::rng::Rng;
use hpps_runtime::HostTensor;

/// Residual block type of a stage, as HRNet's `BLOCK` setting.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum BlockKind {
    /// Two 3x3 convs (expansion 1).
    Basic,
    /// 1x1, 3x3, 1x1 convs (expansion 4).
    Bottleneck,
}

impl BlockKind {
    fn expansion(self) -> usize {
        match self {
            BlockKind::Basic => 1,
            BlockKind::Bottleneck => 4,
        }
    }
}

/// One stage of a [`Spec`], as HRNet's `STAGE{s}` settings.
#[derive(Clone, Debug)]
pub struct StageSpec {
    /// `NUM_MODULES`: `HighResolutionModule`s in the stage.
    pub modules: usize,
    /// `BLOCK`: the branches' block type.
    pub block: BlockKind,
    /// `NUM_BLOCKS`: blocks per branch.
    pub blocks: Vec<usize>,
    /// `NUM_CHANNELS`: planes per branch, before the block's expansion.
    pub channels: Vec<usize>,
}

/// An HRNet configuration, optionally with a MEBOW head (`hoe_planes`, `bins`).
#[derive(Clone, Debug)]
pub struct Spec {
    /// Stem width (`conv1`, `conv2`).
    pub stem: usize,
    /// `layer1`'s bottleneck planes (output 4× this).
    pub layer1_planes: usize,
    /// Bottlenecks in `layer1`.
    pub layer1_blocks: usize,
    /// `stage2`, `stage3`, ... in order.
    pub stages: Vec<StageSpec>,
    /// Heatmap channels of `final_layer`.
    pub joints: usize,
    /// MEBOW head: (output planes of `hoe_layer2`, `hoe_layer3`, ..., orientation bins).
    pub hoe: Option<(Vec<usize>, usize)>,
}

impl Spec {
    /// HRNet-W32 (experiments/coco/hrnet/w32_256x192_adam_lr1e-3.yaml) with `joints` joints.
    pub fn w32(joints: usize) -> Spec {
        let basic = |modules, n: usize, ch: &[usize]| StageSpec {
            modules,
            block: BlockKind::Basic,
            blocks: vec![4; n],
            channels: ch.to_vec(),
        };
        Spec {
            stem: 64,
            layer1_planes: 64,
            layer1_blocks: 4,
            stages: vec![basic(1, 2, &[32, 64]), basic(4, 3, &[32, 64, 128]), basic(3, 4, &[32, 64, 128, 256])],
            joints,
            hoe: None,
        }
    }

    /// MEBOW: the W32 backbone plus hoe_layer2..4 of 128/256/512 and `bins` bins.
    pub fn mebow_w32(joints: usize, bins: usize) -> Spec {
        Spec { hoe: Some((vec![128, 256, 512], bins)), ..Spec::w32(joints) }
    }

    /// The state_dict, in PyTorch's key order.
    pub fn state_dict(&self, seed: u64) -> Vec<(String, HostTensor)> {
        let mut g = Gen { rng: Rng::new(seed), out: vec![] };
        g.conv("conv1", self.stem, 3, 3);
        g.bn("bn1", self.stem);
        g.conv("conv2", self.stem, self.stem, 3);
        g.bn("bn2", self.stem);
        let mut c = g.layer("layer1", BlockKind::Bottleneck, self.stem, self.layer1_planes, self.layer1_blocks, 1);
        let mut pre = vec![c];
        let n_stages = self.stages.len();
        for (si, st) in self.stages.iter().enumerate() {
            let s = si + 2;
            let cur: Vec<usize> = st.channels.iter().map(|&ch| ch * st.block.expansion()).collect();
            for (i, &ci) in cur.iter().enumerate() {
                let p = format!("transition{}.{i}", s - 1);
                if i < pre.len() {
                    if ci != pre[i] {
                        g.conv(&format!("{p}.0"), ci, *pre.last().expect("branch"), 3);
                        g.bn(&format!("{p}.1"), ci);
                    }
                } else {
                    let last = *pre.last().expect("branch");
                    for t in 0..(i + 1 - pre.len()) {
                        let co = if t == i - pre.len() { ci } else { last };
                        g.conv(&format!("{p}.{t}.0"), co, last, 3);
                        g.bn(&format!("{p}.{t}.1"), co);
                    }
                }
            }
            let mut inch = cur.clone();
            for m in 0..st.modules {
                let p = format!("stage{s}.{m}");
                let nb = st.channels.len();
                for (k, c) in inch.iter_mut().enumerate().take(nb) {
                    *c = g.layer(&format!("{p}.branches.{k}"), st.block, *c, st.channels[k], st.blocks[k], 1);
                }
                let n_out = if si + 1 == n_stages && m + 1 == st.modules { 1 } else { nb };
                if nb > 1 {
                    for i in 0..n_out {
                        for j in 0..nb {
                            let q = format!("{p}.fuse_layers.{i}.{j}");
                            if j > i {
                                g.conv(&format!("{q}.0"), inch[i], inch[j], 1);
                                g.bn(&format!("{q}.1"), inch[i]);
                            } else if j < i {
                                for t in 0..(i - j) {
                                    let co = if t + 1 == i - j { inch[i] } else { inch[j] };
                                    g.conv(&format!("{q}.{t}.0"), co, inch[j], 3);
                                    g.bn(&format!("{q}.{t}.1"), co);
                                }
                            }
                        }
                    }
                }
            }
            pre = inch;
        }
        c = pre[0];
        g.conv("final_layer", self.joints, c, 1);
        g.bias("final_layer.bias", self.joints);
        if let Some((planes, bins)) = &self.hoe {
            let mut c = pre[0] * n_stages;
            for (l, &pl) in planes.iter().enumerate() {
                c = g.layer(&format!("hoe_layer{}", l + 2), BlockKind::Basic, c, pl, 2, 2);
            }
            let fc = g.normal(bins * c, 1.0 / (c as f32).sqrt());
            g.out.push(("hoe_fc.weight".into(), HostTensor::new(vec![*bins, c], fc)));
            g.bias("hoe_fc.bias", *bins);
        }
        g.out
    }
}

struct Gen {
    rng: Rng,
    out: Vec<(String, HostTensor)>,
}

impl Gen {
    fn uniform(&mut self) -> f32 {
        self.rng.f32()
    }

    /// Uniform with standard deviation `std`.
    fn normal(&mut self, n: usize, std: f32) -> Vec<f32> {
        (0..n).map(|_| (self.uniform() * 2.0 - 1.0) * std * 3f32.sqrt()).collect()
    }

    fn conv(&mut self, p: &str, cout: usize, cin: usize, k: usize) {
        let w = self.normal(cout * cin * k * k, (1.0 / (cin * k * k) as f32).sqrt());
        self.out.push((format!("{p}.weight"), HostTensor::new(vec![cout, cin, k, k], w)));
    }

    fn bias(&mut self, name: &str, n: usize) {
        let b = self.normal(n, 0.1);
        self.out.push((name.to_string(), HostTensor::new(vec![n], b)));
    }

    fn bn(&mut self, p: &str, c: usize) {
        let gamma: Vec<f32> = (0..c).map(|_| 0.4 + 0.4 * self.uniform()).collect();
        let beta = self.normal(c, 0.1);
        let mean = self.normal(c, 0.1);
        let var: Vec<f32> = (0..c).map(|_| 0.5 + self.uniform()).collect();
        for (f, v) in [("weight", gamma), ("bias", beta), ("running_mean", mean), ("running_var", var)] {
            self.out.push((format!("{p}.{f}"), HostTensor::new(vec![c], v)));
        }
    }

    /// A ResNet layer; returns its output channels.
    fn layer(&mut self, p: &str, kind: BlockKind, cin: usize, planes: usize, blocks: usize, stride: usize) -> usize {
        let cout = planes * kind.expansion();
        let mut c = cin;
        for b in 0..blocks {
            let q = format!("{p}.{b}");
            match kind {
                BlockKind::Basic => {
                    self.conv(&format!("{q}.conv1"), planes, c, 3);
                    self.bn(&format!("{q}.bn1"), planes);
                    self.conv(&format!("{q}.conv2"), planes, planes, 3);
                    self.bn(&format!("{q}.bn2"), planes);
                }
                BlockKind::Bottleneck => {
                    self.conv(&format!("{q}.conv1"), planes, c, 1);
                    self.bn(&format!("{q}.bn1"), planes);
                    self.conv(&format!("{q}.conv2"), planes, planes, 3);
                    self.bn(&format!("{q}.bn2"), planes);
                    self.conv(&format!("{q}.conv3"), cout, planes, 1);
                    self.bn(&format!("{q}.bn3"), cout);
                }
            }
            if b == 0 && (stride != 1 || c != cout) {
                self.conv(&format!("{q}.downsample.0"), cout, c, 1);
                self.bn(&format!("{q}.downsample.1"), cout);
            }
            c = cout;
        }
        cout
    }
}
