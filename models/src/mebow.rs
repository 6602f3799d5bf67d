//! MEBOW-style orientation network: the HRNet backbone, the channel concatenation of
//! branch 0 of every stage output, ResNet stages `hoe_layer2..` of stride-2 blocks, global
//! average pool, `hoe_fc` to B bins and a softmax. B and every width come from the weights
//! (72 bins in MEBOW, 360 in the HPPS paper).
use crate::hrnet::blocks::{layer_cout, load_layer, record_layer, Block};
use crate::hrnet::Backbone;
use hpps_runtime::{Act, Error, Graph, Result, RootId, Shape, TensorId, Weights};

/// The head's input: branch 0 of every backbone stage, concatenated along channels in one
/// allocation. Each stage copies its branch 0 into its slot as soon as it is recorded (see
/// [`Backbone::record`]), so no stage output lives until the head runs.
pub struct TapConcat {
    root: RootId,
    slots: Vec<TensorId>,
    channels: usize,
}

impl TapConcat {
    /// The allocation for an input of shape `s` (the backbone's outputs are at 1/4 size).
    pub fn alloc(g: &mut Graph, backbone: &Backbone, s: Shape) -> Result<TapConcat> {
        let ch = backbone.branch0_channels();
        let m = backbone.input_multiple();
        if !s.h.is_multiple_of(m) || !s.w.is_multiple_of(m) {
            return Err(Error::invalid(format!(
                "input of {}x{} (HxW): this HRNet needs height and width that are multiples of {m}",
                s.h, s.w
            )));
        }
        let channels = ch.iter().sum();
        let root = g.alloc(s.n, channels, s.h / 4, s.w / 4);
        let mut slots = vec![];
        let mut off = 0;
        for c in ch {
            slots.push(g.view(root, off, c)?);
            off += c;
        }
        Ok(TapConcat { root, slots, channels })
    }

    /// Copy branch 0 `x` of stage `stage` (0 for `stage2`) into its slot.
    pub fn copy(&self, g: &mut Graph, stage: usize, x: TensorId) -> Result<()> {
        g.copy(&format!("stage{}.0.concat", stage + 2), x, self.slots[stage])?;
        Ok(())
    }

    /// The whole concatenation.
    pub fn tensor(&self, g: &mut Graph) -> Result<TensorId> {
        g.view(self.root, 0, self.channels)
    }
}

/// The orientation head (`hoe_*` tensors).
#[derive(Clone, Debug)]
pub struct OrientationHead {
    /// (`hoe_layer{L}`, its blocks), L = 2, 3, ... as long as the file has them.
    pub layers: Vec<(String, Vec<Block>)>,
    /// `hoe_fc.weight` [bins, c], row-major.
    pub fc_weight: Vec<f32>,
    /// `hoe_fc.bias`, one per bin.
    pub fc_bias: Vec<f32>,
    /// Input channels (the concatenated taps).
    pub cin: usize,
}

impl OrientationHead {
    /// Read the head; `cin` is the channel count of the concatenated backbone taps.
    pub fn load(w: &Weights, cin: usize) -> Result<OrientationHead> {
        let mut layers = vec![];
        let mut c = cin;
        let mut l = 2;
        while w.pp(format!("hoe_layer{l}")).contains("0.conv1.weight") || layers.is_empty() {
            let layer = w.pp(format!("hoe_layer{l}"));
            // MEBOW's _make_layer(BasicBlock, planes, 2, stride=2): stride is not stored.
            let blocks = load_layer(&layer, c, 2)?;
            let name = layer.prefix().to_string();
            c = layer_cout(&blocks);
            layers.push((name, blocks));
            l += 1;
        }
        let shape = w.shape("hoe_fc.weight")?;
        if shape.len() != 2 || shape[1] != c || shape[0] < 2 {
            let bins = shape.first().copied().unwrap_or(0).max(2);
            return Err(w.shape_error("hoe_fc.weight", &[bins, c], &shape));
        }
        let fc_weight = w.get("hoe_fc.weight")?.data;
        let fc_bias = w.get_shaped("hoe_fc.bias", &[shape[0]])?.data;
        Ok(OrientationHead { layers, fc_weight, fc_bias, cin })
    }

    /// Orientation bins (B; bin j is centred on j·360/B degrees).
    pub fn bins(&self) -> usize {
        self.fc_bias.len()
    }

    /// Record on the concatenated taps; returns the probabilities [n, bins, 1, 1] and the
    /// `hoe_layer{L}` outputs.
    pub fn record(&self, g: &mut Graph, x: TensorId) -> Result<(TensorId, Vec<(String, TensorId)>)> {
        let mut taps = vec![];
        let mut y = x;
        for (name, blocks) in &self.layers {
            y = record_layer(g, name, blocks, y)?;
            taps.push((name.clone(), y));
        }
        let pooled = g.global_avg("hoe_avgpool", y);
        let logits = g.linear("hoe_fc", pooled, &self.fc_weight, &self.fc_bias, Act::Identity)?;
        Ok((g.softmax("hoe_softmax", logits), taps))
    }

    /// One line: input channels, each layer's width and the bins.
    pub fn describe(&self) -> String {
        let widths: Vec<String> = self.layers.iter().map(|(_, b)| layer_cout(b).to_string()).collect();
        format!("orientation head: {} -> [{}] -> {} bins", self.cin, widths.join("/"), self.bins())
    }
}
