//! YOLOv5n (2 classes) against the float64 PyTorch golden: `pred`, every intermediate the
//! golden holds, and the detections after NMS (tests/goldens/README.md §1).
mod common;

use common::{f64s, golden, gpu, max_abs, rel_l2, tol};
use hpps_cli::models;
use hpps_cli::models::nms::{nms, NmsConfig};
use hpps_cli::runtime::Weights;

#[test]
fn yolov5n_matches_pytorch_float64() {
    let Some(gpu) = gpu() else { return };
    let weights = Weights::open(golden("yolov5n_nc2.weights.safetensors")).unwrap();
    let reference = Weights::open(golden("yolov5n_nc2.ref.safetensors")).unwrap();
    let mut net = models::load("yolov5", &gpu, &weights).unwrap();
    assert_eq!(net.kind(), "yolov5");
    let d = net.describe();
    eprintln!("{d}");
    assert!(d.contains("yolov5n") && d.contains("2 classes") && d.contains("idle_trolley, occupied_trolley"), "{d}");
    assert!(weights.unused().is_empty(), "tensors the model never read: {:?}", weights.unused());

    let images = reference.get("images").unwrap();
    assert_eq!(images.shape, [2, 3, 256, 320]);
    let out = net.forward(&images, true).unwrap();
    let names: Vec<&str> = out.iter().map(|(n, _)| n.as_str()).collect();
    assert_eq!(names, ["pred", "model.2", "model.4", "model.9", "model.17", "model.20", "model.23"]);
    for (name, got) in &out {
        let want = reference.get(name).unwrap();
        assert_eq!(got.shape, want.shape, "{name}");
        let want = f64s(&want);
        let (rel, abs) = (rel_l2(&got.data, &want), max_abs(&got.data, &want));
        eprintln!("{name:10} rel L2 {rel:.2e}  max abs {abs:.2e}");
        assert!(rel <= tol::NETWORK, "{name}: relative L2 error {rel:.3e} > {:.0e} (max abs {abs:.3e})", tol::NETWORK);
    }

    // NMS with the defaults gives PyTorch's 28 boxes: same order, class, boxes within 1e-3 px.
    let det = reference.get("det").unwrap();
    assert_eq!(det.shape, [28, 7]);
    let pred = &out[0].1;
    let got: Vec<(usize, [f32; 4], f32, usize)> = nms(pred, &NmsConfig::default())
        .unwrap()
        .into_iter()
        .enumerate()
        .flat_map(|(b, ds)| ds.into_iter().map(move |d| (b, [d.x0, d.y0, d.x1, d.y1], d.conf, d.class)))
        .collect();
    assert_eq!(got.len(), 28, "detections: {got:?}");
    let mut worst = 0f32;
    for (i, (row, g)) in det.data.chunks_exact(7).zip(&got).enumerate() {
        assert_eq!(g.0, row[0] as usize, "det {i}: batch");
        assert_eq!(g.3, row[6] as usize, "det {i}: class");
        for k in 0..4 {
            // numpy's allclose(atol=1e-3), as tools/goldens/verify_goldens.py checks `det`: the
            // f32 forward's error grows with box size (wh = 4 s^2 anchor, anchors up to 373 px).
            let err = (g.1[k] - row[1 + k]).abs();
            worst = worst.max(err);
            let bound = tol::BOX_ATOL_PX + tol::BOX_RTOL * row[1 + k].abs() as f64;
            assert!(err as f64 <= bound, "det {i}: box {:?} vs {:?}", g.1, &row[1..5]);
        }
        assert!((g.2 - row[5]).abs() as f64 <= tol::PROBS_MAX_ABS, "det {i}: conf {} vs {}", g.2, row[5]);
    }
    eprintln!("det: 28 boxes equal, worst corner error {worst:.2e} px");
}
