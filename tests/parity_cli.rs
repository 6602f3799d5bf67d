//! `hpps parity` on references written by `tools/reference/make_reference.py` for the committed
//! small checkpoints (tests/parity/): every layer within tolerance, in execution order; a
//! perturbed layer is named as the first over tolerance with its worst index; NaN on either side
//! fails naming the tensor; `--tol` must be a finite positive number.
mod common;

use common::golden;
use hpps_cli::runtime::weights::save;
use hpps_cli::runtime::{HostTensor, Weights};
use std::path::{Path, PathBuf};
use std::process::Command;

fn parity(weights: &Path, reference: &Path, extra: &[&str]) -> (bool, String, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_hpps"))
        .arg("parity")
        .arg("--weights")
        .arg(weights)
        .arg("--reference")
        .arg(reference)
        .args(extra)
        .output()
        .unwrap();
    (out.status.success(), String::from_utf8_lossy(&out.stdout).into(), String::from_utf8_lossy(&out.stderr).into())
}

fn fixture(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/parity").join(name)
}

/// A copy of `src` with `f` applied to tensor `name`, written to the test temp dir.
fn tampered(src: &Path, name: &str, out: &str, f: impl Fn(&mut [f32])) -> PathBuf {
    let w = Weights::open(src).unwrap();
    let tensors: Vec<(String, HostTensor)> = w
        .names()
        .iter()
        .map(|n| {
            let mut t = w.get(n).unwrap();
            if n == name {
                f(&mut t.data);
            }
            (n.clone(), t)
        })
        .collect();
    let meta = w.metadata().iter().map(|(k, v)| (k.clone(), v.clone())).collect();
    let p = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join(out);
    save(&p, &tensors, Some(meta), true).unwrap();
    p
}

#[test]
fn user_checkpoint_references_pass_layer_by_layer() {
    if common::gpu().is_none() {
        return;
    }
    for (weights, reference, first, last) in [
        ("yolov5n_nc2.weights.safetensors", "yolov5n_nc2.ref.safetensors", "model.2", "pred"),
        ("mebow_small_b360.weights.safetensors", "mebow_small_b360.ref.safetensors", "stage4.0", "orientation"),
    ] {
        let (ok, stdout, stderr) = parity(&golden(weights), &fixture(reference), &["--json"]);
        assert!(ok, "{weights}: {stdout}\n{stderr}");
        let v: serde_json::Value = serde_json::from_str(&stdout).unwrap();
        assert_eq!(v["ok"], true);
        assert!(v["first_over_tolerance"].is_null());
        let layers = v["layers"].as_array().unwrap();
        assert!(layers.len() >= 6, "{weights}: only {} layers compared", layers.len());
        // Execution order, as recorded by make_reference.py.
        assert_eq!(layers[0]["name"], first, "{stdout}");
        assert_eq!(layers.last().unwrap()["name"], last, "{stdout}");
        for l in layers {
            assert!(l["rel_l2"].as_f64().unwrap() < 1e-4, "{l}");
            assert_eq!(l["worst_index"].as_array().unwrap().len(), l["shape"].as_array().unwrap().len());
        }
    }
}

#[test]
fn perturbed_and_nan_layers_are_named() {
    if common::gpu().is_none() {
        return;
    }
    let w = golden("yolov5n_nc2.weights.safetensors");
    let src = fixture("yolov5n_nc2.ref.safetensors");
    // model.9 off by 1% at one element: the first layer over tolerance, at that index.
    let bad = tampered(&src, "model.9", "parity_bad.ref.safetensors", |d| d[37] += 0.5 + d[37].abs());
    let (ok, stdout, stderr) = parity(&w, &bad, &["--json"]);
    assert!(!ok);
    assert!(stderr.contains("`model.9` is the first layer over the tolerance"), "{stderr}");
    let v: serde_json::Value = serde_json::from_str(&stdout).unwrap();
    assert_eq!(v["first_over_tolerance"], "model.9");
    let l = v["layers"].as_array().unwrap().iter().find(|l| l["name"] == "model.9").unwrap().clone();
    let shape: Vec<u64> = l["shape"].as_array().unwrap().iter().map(|x| x.as_u64().unwrap()).collect();
    let idx: Vec<u64> = l["worst_index"].as_array().unwrap().iter().map(|x| x.as_u64().unwrap()).collect();
    let flat = idx.iter().zip(&shape).fold(0, |acc, (i, d)| acc * d + i);
    assert_eq!(flat, 37, "worst index {idx:?} of {shape:?}");
    // The text table marks it too.
    let (_, text, _) = parity(&w, &bad, &[]);
    assert!(text.lines().any(|l| l.starts_with("model.9") && l.contains("first over tolerance")), "{text}");
    // NaN in the reference fails, naming the tensor, even where the error sums would hide it.
    let nan = tampered(&src, "model.17", "parity_nan.ref.safetensors", |d| d.iter_mut().for_each(|x| *x = f32::NAN));
    let (ok, stdout, stderr) = parity(&w, &nan, &["--json"]);
    assert!(!ok);
    assert!(stderr.contains("`model.17` holds non-finite values"), "{stderr}");
    let v: serde_json::Value = serde_json::from_str(&stdout).unwrap();
    assert_eq!(v["first_over_tolerance"], "model.17");
}

#[test]
fn tolerance_must_be_finite_and_positive() {
    let w = golden("yolov5n_nc2.weights.safetensors");
    for tol in ["nan", "inf", "0", "-1e-4"] {
        let arg = format!("--tol={tol}");
        let (ok, _, stderr) = parity(&w, &fixture("yolov5n_nc2.ref.safetensors"), &[&arg]);
        assert!(!ok, "--tol {tol} accepted");
        assert!(stderr.contains("--tol must be a finite number > 0"), "{tol}: {stderr}");
    }
}
