//! No silent wrong answers from broken numbers: NaN/Inf weights and input tensors, a negative
//! BatchNorm variance and a widened convolution are refused at load with the file, the tensor
//! and the first bad index; non-finite network outputs are an error, never "0 detections".
mod common;

use common::{golden, scratch};
use hpps_cli::models::convbn::ConvBn;
use hpps_cli::runtime::{weights, Act, HostTensor, Weights};
use std::path::PathBuf;

/// A conv [cout, 3, 3, 3] with its BatchNorm [bn_c], as a safetensors file.
fn conv_file(name: &str, cout: usize, bn_c: usize, edit: impl FnOnce(&mut Vec<(String, HostTensor)>)) -> PathBuf {
    let mut t = vec![
        ("c.weight".to_string(), HostTensor::new(vec![cout, 3, 3, 3], vec![0.1; cout * 27])),
        ("c.bn.weight".to_string(), HostTensor::new(vec![bn_c], vec![1.0; bn_c])),
        ("c.bn.bias".to_string(), HostTensor::new(vec![bn_c], vec![0.0; bn_c])),
        ("c.bn.running_mean".to_string(), HostTensor::new(vec![bn_c], vec![0.0; bn_c])),
        ("c.bn.running_var".to_string(), HostTensor::new(vec![bn_c], vec![1.0; bn_c])),
    ];
    edit(&mut t);
    let p = scratch(&format!("guards-{name}")).join("w.safetensors");
    weights::save(&p, &t, None, true).unwrap();
    p
}

fn load(p: &PathBuf) -> String {
    let w = Weights::open(p).unwrap();
    let spec = ConvBn { cin: 3, k: 3, stride: 1, pad: 1, act: Act::Silu, eps: 1e-3 };
    match spec.load(&w.pp("c"), &w.pp("c.bn")) {
        Ok(_) => "loaded".into(),
        Err(e) => e.to_string(),
    }
}

#[test]
fn a_healthy_conv_loads() {
    assert_eq!(load(&conv_file("ok", 4, 4, |_| {})), "loaded");
}

#[test]
fn nan_and_inf_weights_are_refused_naming_tensor_and_index() {
    let p = conv_file("nan", 4, 4, |t| t[0].1.data[2 * 27 + 9 + 2 * 3 + 1] = f32::NAN);
    let e = load(&p);
    assert!(e.contains("tensor `c.weight`") && e.contains("NaN") && e.contains("[2, 1, 2, 1]"), "{e}");
    let p = conv_file("inf", 4, 4, |t| t[2].1.data[3] = f32::INFINITY);
    let e = load(&p);
    assert!(e.contains("tensor `c.bn.bias`") && e.contains("inf") && e.contains("[3]"), "{e}");
}

#[test]
fn negative_batchnorm_variance_is_refused() {
    let p = conv_file("var", 4, 4, |t| t[4].1.data[2] = -0.5);
    let e = load(&p);
    assert!(e.contains("`c.bn.running_var`") && e.contains("-0.5") && e.contains("[2]"), "{e}");
}

#[test]
fn a_widened_conv_is_named_not_its_batchnorm() {
    let e = load(&conv_file("wide", 5, 4, |_| {}));
    assert!(
        e.contains("convolution `c.weight` has 5 output channels") && e.contains("`c.bn.weight` has shape [4]"),
        "{e}"
    );
}

#[test]
fn a_nan_input_tensor_is_refused() {
    let p = scratch("guards-input").join("in.safetensors");
    let mut data = vec![0.5f32; 3 * 8 * 8];
    data[3 * 8 + 5] = f32::NAN;
    weights::save(&p, &[("images".into(), HostTensor::new(vec![1, 3, 8, 8], data))], None, true).unwrap();
    let e = Weights::open(&p).unwrap().get("images").unwrap_err().to_string();
    assert!(e.contains("tensor `images`") && e.contains("[0, 0, 3, 5]"), "{e}");
}

#[test]
fn non_finite_outputs_are_an_error() {
    let mut t = HostTensor::new(vec![1, 2, 3], vec![0.0; 6]);
    assert!(t.check_finite("pred").is_ok());
    t.data[4] = f32::NEG_INFINITY;
    let e = t.check_finite("the detector's output `pred`").unwrap_err().to_string();
    assert!(e.contains("`pred`") && e.contains("[0, 1, 1]"), "{e}");
}

#[test]
fn yolov5_with_a_nan_weight_fails_at_load_not_with_zero_detections() {
    let Some(gpu) = common::gpu() else { return };
    let src = Weights::open(golden("yolov5n_nc2.weights.safetensors")).unwrap();
    let mut tensors: Vec<(String, HostTensor)> = src.names().iter().map(|n| (n.clone(), src.get(n).unwrap())).collect();
    let victim = tensors.iter().position(|(n, _)| n.ends_with(".conv.weight")).unwrap();
    tensors[victim].1.data[0] = f32::NAN;
    let name = tensors[victim].0.clone();
    let p = scratch("guards-yolo").join("w.safetensors");
    let meta = src.metadata().clone().into_iter().collect();
    weights::save(&p, &tensors, Some(meta), true).unwrap();
    let w = Weights::open(&p).unwrap();
    let e = hpps_cli::models::yolov5::Yolov5::new(&gpu, &w).err().expect("must refuse").to_string();
    assert!(e.contains(&format!("tensor `{name}`")) && e.contains("NaN"), "{e}");
}
