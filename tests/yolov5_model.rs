//! YOLOv5 built from weights alone (no GPU needed): the official n/s layouts are recognised
//! with PyTorch's parameter counts and README FLOPs, custom multiples load, and damaged or
//! foreign files fail with the tensor named.
use hpps_cli::models::yolov5::{graph, load, random_weights};
use hpps_cli::runtime::{weights, ConvVariant, HostTensor, Shape, Weights};
use std::collections::HashMap;
use std::path::PathBuf;

struct TempDir(PathBuf);

impl TempDir {
    fn new(name: &str) -> TempDir {
        let p = std::env::temp_dir().join(format!("hpps-yolov5-model-{}-{name}", std::process::id()));
        std::fs::create_dir_all(&p).unwrap();
        TempDir(p)
    }
}

impl Drop for TempDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

fn save(dir: &TempDir, name: &str, t: &[(String, HostTensor)], meta: Option<HashMap<String, String>>) -> Weights {
    let p = dir.0.join(name);
    weights::save(&p, t, meta, true).unwrap();
    Weights::open(&p).unwrap()
}

fn load_err(w: &Weights) -> String {
    load::load(w).err().map(|e| e.to_string()).unwrap_or_else(|| panic!("{} loaded", w.path().display()))
}

#[test]
fn official_n_and_s_layouts_are_recognised() {
    let dir = TempDir::new("official");
    // (name, depth, width, PyTorch parameters, README GFLOPs at 640 from 2 x conv MACs)
    for (v, gd, gw, params, gflops) in [("n", 0.33, 0.25, 1_872_157, 4.468), ("s", 0.33, 0.50, 7_235_389, 16.434)] {
        let p = dir.0.join(format!("{v}.safetensors"));
        random_weights::write(&p, gd, gw, 80, 7).unwrap();
        let w = Weights::open(&p).unwrap();
        let m = load::load(&w).unwrap();
        assert_eq!(m.variant(), Some(v));
        assert_eq!(m.parameters(), params, "yolov5{v}");
        assert_eq!(m.nc, 80);
        assert_eq!(m.repeats, [1, 2, 3, 1, 1, 1, 1, 1]);
        assert_eq!(m.names[79], "class79");
        assert!(w.unused().is_empty(), "{:?}", w.unused());
        assert_eq!(m.detect.anchors_px[2][2], (373.0, 326.0));
        let g = graph::build(&m, ConvVariant::Direct, Shape::new(1, 3, 640, 640), false).unwrap();
        // Conv FLOPs dominate; pools, upsample and decode add under 1 %.
        let got = g.flops() / 1e9;
        assert!(got >= gflops && got < gflops * 1.01, "yolov5{v}: {got} GFLOPs, README {gflops}");
        // Writing random weights overwrites nothing.
        assert!(random_weights::write(&p, gd, gw, 80, 7).is_err());
    }
}

#[test]
fn custom_multiples_class_counts_and_sizes_load() {
    let dir = TempDir::new("custom");
    let sd = random_weights::state_dict(0.67, 0.3, 3, 1);
    let mut meta = HashMap::new();
    meta.insert("names".to_string(), r#"{"0": "a", "1": "b", "2": "c"}"#.to_string());
    let w = save(&dir, "custom.safetensors", &sd, Some(meta));
    let m = load::load(&w).unwrap();
    assert_eq!(m.depth_multiple, Some(0.67));
    assert_eq!(m.width_multiple, None, "0.3 is not an official width");
    assert_eq!(m.variant(), None);
    assert_eq!(m.repeats, [2, 4, 6, 2, 2, 2, 2, 2]);
    assert_eq!(m.channels[0], 24, "make_divisible(64 * 0.3, 8)");
    assert_eq!(m.names, ["a", "b", "c"]);
    // Non-square input, batch 3, with the intermediates.
    let g = graph::build(&m, ConvVariant::Direct, Shape::new(3, 3, 64, 96), true).unwrap();
    assert!(g.num_ops() > 50);
}

#[test]
fn foreign_and_damaged_files_name_the_problem() {
    let dir = TempDir::new("damaged");
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    let hrnet = Weights::open(root.join("tests/goldens/hrnet_small_k6.weights.safetensors")).unwrap();
    let e = load_err(&hrnet);
    assert!(e.contains("not an anchor-based YOLOv5") && e.contains("`model.0.conv.weight` is missing"), "{e}");
    assert!(e.contains("hrnet_small_k6.weights.safetensors"), "{e}");

    let base = random_weights::state_dict(0.33, 0.25, 2, 3);
    #[allow(clippy::type_complexity)] // a table of cases reads best inline
    let edit = |f: &dyn Fn(&mut Vec<(String, HostTensor)>)| {
        let mut sd = base.clone();
        f(&mut sd);
        sd
    };
    let drop = |name: &'static str| edit(&move |sd| sd.retain(|(n, _)| n != name));

    // A missing BatchNorm statistic.
    let w = save(&dir, "bn.safetensors", &drop("model.4.m.1.cv2.bn.running_var"), None);
    let e = load_err(&w);
    assert!(e.contains("`model.4.m.1.cv2.bn.running_var` is missing"), "{e}");
    // No bottleneck in a C3.
    let w = save(&dir, "c3.safetensors", &edit(&|sd| sd.retain(|(n, _)| !n.starts_with("model.13.m."))), None);
    let e = load_err(&w);
    assert!(e.contains("`model.13.m.0.cv1.conv.weight` is missing"), "{e}");
    // A conv whose input channels do not follow the previous layer.
    let w = save(
        &dir,
        "cin.safetensors",
        &edit(&|sd| {
            let t = &mut sd.iter_mut().find(|(n, _)| n == "model.3.conv.weight").unwrap().1;
            *t = HostTensor::zeros(vec![64, 16, 3, 3]);
        }),
        None,
    );
    let e = load_err(&w);
    assert!(e.contains("`model.3.conv.weight` has shape [64, 16, 3, 3], expected [64, 32, 3, 3]"), "{e}");
    // Anchors of the wrong rank.
    let w = save(
        &dir,
        "anchors.safetensors",
        &edit(&|sd| {
            let t = &mut sd.iter_mut().find(|(n, _)| n == "model.24.anchors").unwrap().1;
            *t = HostTensor::zeros(vec![9, 2]);
        }),
        None,
    );
    let e = load_err(&w);
    assert!(e.contains("`model.24.anchors` has shape [9, 2]"), "{e}");
    // Detect levels that disagree on the class count.
    let w = save(
        &dir,
        "head.safetensors",
        &edit(&|sd| {
            for (n, t) in sd.iter_mut() {
                if n == "model.24.m.2.weight" {
                    *t = HostTensor::zeros(vec![24, 64, 1, 1]);
                } else if n == "model.24.m.2.bias" {
                    *t = HostTensor::zeros(vec![24]);
                }
            }
        }),
        None,
    );
    let e = load_err(&w);
    assert!(e.contains("`model.24.m.2.weight` has shape [24, 64, 1, 1]") && e.contains("21 outputs"), "{e}");
    // Class names that do not match the head.
    let mut meta = HashMap::new();
    meta.insert("names".to_string(), r#"["only_one"]"#.to_string());
    let w = save(&dir, "names.safetensors", &base, Some(meta));
    let e = load_err(&w);
    assert!(e.contains("metadata `names`: 1 names for 2 classes"), "{e}");
    let mut meta = HashMap::new();
    meta.insert("names".to_string(), "[not json".to_string());
    let w = save(&dir, "names2.safetensors", &base, Some(meta));
    assert!(load_err(&w).contains("metadata `names`: not JSON"));
    // An anchor-free head is called what it is.
    let w = save(
        &dir,
        "v8.safetensors",
        &[("model.22.dfl.conv.weight".to_string(), HostTensor::zeros(vec![1, 16, 1, 1]))],
        None,
    );
    assert!(load_err(&w).contains("anchor-free"));
}

#[test]
fn input_shapes_are_checked_before_building() {
    let dir = TempDir::new("shapes");
    let p = dir.0.join("n.safetensors");
    random_weights::write(&p, 0.33, 0.25, 1, 5).unwrap();
    let m = load::load(&Weights::open(&p).unwrap()).unwrap();
    let build =
        |n, c, h, w| graph::build(&m, ConvVariant::Direct, Shape::new(n, c, h, w), false).err().map(|e| e.to_string());
    assert!(build(1, 4, 64, 64).unwrap().contains("must have 3 channels"));
    assert!(build(1, 3, 250, 320).unwrap().contains("multiples of 32"));
    assert!(build(1, 3, 256, 0).unwrap().contains("multiples of 32"));
    assert!(build(0, 3, 64, 64).unwrap().contains("N >= 1"));
    assert!(build(2, 3, 32, 32).is_none(), "32x32 is the smallest valid input");
}

#[test]
fn a_tensor_the_structure_does_not_use_is_an_error_as_in_every_model() {
    let dir = TempDir::new("unused");
    let base = random_weights::state_dict(0.33, 0.25, 2, 3);
    // BatchNorm's training counters are the one exemption.
    let mut sd = base.clone();
    sd.push(("model.2.cv1.bn.num_batches_tracked".into(), HostTensor::new(vec![1], vec![7.0])));
    let w = save(&dir, "counters.safetensors", &sd, None);
    assert!(load::load(&w).is_ok());
    // A fourth bottleneck cv3 that a different C3 variant would have, and a fourth Detect level.
    for extra in ["model.2.m.0.cv3.conv.weight", "model.24.m.3.weight"] {
        let mut sd = base.clone();
        sd.push((extra.to_string(), HostTensor::zeros(vec![4, 4, 1, 1])));
        let name = format!("{}.safetensors", extra.replace('.', "_"));
        let w = save(&dir, &name, &sd, None);
        let e = load_err(&w);
        assert!(e.contains(&name) && e.contains(extra) && e.contains("not part of the YOLOv5 structure"), "{e}");
    }
}
