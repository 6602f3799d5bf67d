//! Seeded random YOLOv5 weights in the official state_dict layout, for any depth/width
//! multiple and class count: benchmarks and structure tests need real-sized models without
//! shipping checkpoints. Values are Kaiming-uniform convs and mild BatchNorm statistics, so
//! activations stay finite; they detect nothing.
use super::arch::{self, Layer, ANCHORS_PX, DETECT, HEADS, LAYERS, STRIDES};
use hpps::rng::Rng;
use hpps_runtime::{HostTensor, Result};
use std::collections::HashMap;
use std::path::Path;

/// Uniform in [lo, hi).
fn range(rng: &mut Rng, lo: f32, hi: f32, n: usize) -> Vec<f32> {
    (0..n).map(|_| lo + (hi - lo) * rng.f32()).collect()
}

struct Dict<'a> {
    rng: &'a mut Rng,
    out: Vec<(String, HostTensor)>,
}

impl Dict<'_> {
    fn conv(&mut self, prefix: &str, cin: usize, cout: usize, k: usize) -> usize {
        let fan = (cin * k * k) as f32;
        let a = (3.0 / fan).sqrt();
        let w = range(self.rng, -a, a, cout * cin * k * k);
        self.out.push((format!("{prefix}.conv.weight"), HostTensor::new(vec![cout, cin, k, k], w)));
        for (field, lo, hi) in
            [("weight", 0.8, 1.2), ("bias", -0.1, 0.1), ("running_mean", -0.1, 0.1), ("running_var", 0.5, 1.5)]
        {
            let v = range(self.rng, lo, hi, cout);
            self.out.push((format!("{prefix}.bn.{field}"), HostTensor::new(vec![cout], v)));
        }
        cout
    }
}

/// The state_dict (without `num_batches_tracked`) of a YOLOv5 with multiples `depth`/`width`
/// and `nc` classes, official anchors.
pub fn state_dict(depth: f64, width: f64, nc: usize, seed: u64) -> Vec<(String, HostTensor)> {
    let mut rng = Rng::new(seed);
    let mut d = Dict { rng: &mut rng, out: vec![] };
    let mut ch: Vec<usize> = vec![];
    for (i, layer) in LAYERS.iter().enumerate() {
        let cin = if i == 0 { 3 } else { ch[i - 1] };
        let p = format!("model.{i}");
        let cout = match *layer {
            Layer::Conv { c, k, .. } => d.conv(&p, cin, arch::scale_width(c, width), k),
            Layer::C3 { c, n, .. } => {
                let c2 = arch::scale_width(c, width);
                let c_ = c2 / 2;
                d.conv(&format!("{p}.cv1"), cin, c_, 1);
                d.conv(&format!("{p}.cv2"), cin, c_, 1);
                d.conv(&format!("{p}.cv3"), 2 * c_, c2, 1);
                for b in 0..arch::scale_depth(n, depth) {
                    d.conv(&format!("{p}.m.{b}.cv1"), c_, c_, 1);
                    d.conv(&format!("{p}.m.{b}.cv2"), c_, c_, 3);
                }
                c2
            }
            Layer::Sppf { c } => {
                let c_ = cin / 2;
                d.conv(&format!("{p}.cv1"), cin, c_, 1);
                d.conv(&format!("{p}.cv2"), 4 * c_, arch::scale_width(c, width), 1)
            }
            Layer::Upsample => cin,
            Layer::Concat { other } => cin + ch[other],
        };
        ch.push(cout);
    }
    let no = nc + 5;
    for (l, &src) in HEADS.iter().enumerate() {
        let cin = ch[src];
        let a = 1.0 / (cin as f32).sqrt();
        let w = range(d.rng, -a, a, 3 * no * cin);
        let mut b = range(d.rng, -a, a, 3 * no);
        // The ultralytics bias priors: few objects per cell, classes near uniform.
        let s = STRIDES[l] as f32;
        for anchor in 0..3 {
            b[anchor * no + 4] += (8.0 / (640.0 / s).powi(2)).ln();
            for c in 0..nc {
                b[anchor * no + 5 + c] += (0.6 / (nc as f32 - 0.99)).ln();
            }
        }
        d.out.push((format!("model.{DETECT}.m.{l}.weight"), HostTensor::new(vec![3 * no, cin, 1, 1], w)));
        d.out.push((format!("model.{DETECT}.m.{l}.bias"), HostTensor::new(vec![3 * no], b)));
    }
    let anchors: Vec<f32> = ANCHORS_PX
        .iter()
        .zip(STRIDES)
        .flat_map(|(lvl, s)| lvl.iter().flat_map(move |&(w, h)| [w / s as f32, h / s as f32]))
        .collect();
    d.out.push((format!("model.{DETECT}.anchors"), HostTensor::new(vec![3, 3, 2], anchors)));
    d.out
}

/// Write [`state_dict`] as f32 safetensors with `names` = class0.. and `model` metadata;
/// refuses to overwrite an existing file.
pub fn write(path: &Path, depth: f64, width: f64, nc: usize, seed: u64) -> Result<()> {
    let names: Vec<String> = (0..nc).map(|i| format!("class{i}")).collect();
    let mut meta = HashMap::new();
    meta.insert("names".to_string(), serde_json::to_string(&names).unwrap_or_default());
    meta.insert("model".to_string(), format!("yolov5 synthetic d{depth} w{width}"));
    hpps_runtime::weights::save(path, &state_dict(depth, width, nc, seed), Some(meta), false)
}
