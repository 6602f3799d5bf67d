//! f16 weight storage and f16 arithmetic (`--precision f16-storage|f16`): the error they
//! reach against the float64 references, per kernel and end to end on the YOLOv5 and HRNet
//! goldens. The tolerances asserted here are the ones README states.
mod common;

use common::{conv_variants, f64s, golden, rel_l2, run_conv, tol, ConvCase, Rng};
use hpps_cli::models;
use hpps_cli::models::hrnet::{GraphOptions, PoseModel};
use hpps_cli::runtime::reference as cpu;
use hpps_cli::runtime::{Act, Executable, Gpu, GpuOptions, Precision, Shape, Weights};
use std::sync::Arc;

fn device(precision: Precision) -> Option<Arc<Gpu>> {
    common::gpu_with(GpuOptions { precision, ..Default::default() })
}

#[test]
fn f16_convolutions_stay_within_their_tolerance() {
    // A 1x1 GEMM, 3x3 with long reductions, the 6x6 stem; padded by k / 2.
    let cases = [
        ConvCase::new(2, 64, 12, 12, 40),
        ConvCase::new(2, 128, 9, 7, 30).k(3).pad(1),
        ConvCase::new(2, 3, 20, 18, 16).k(6).stride(2).pad(3),
    ];
    for (p, limit) in [(Precision::F16Storage, tol::F16_STORAGE_LAYER), (Precision::F16, tol::F16)] {
        let Some(gpu) = device(p) else { return };
        let mut rng = Rng::new(77);
        for case in cases {
            let case = case.act(Act::Silu);
            let (cin, cout, k) = (case.cin, case.cout, case.k.0);
            let conv = case.conv(&mut rng);
            let x = case.input(&mut rng);
            let want = cpu::conv2d(&x, &conv, None);
            for v in conv_variants(&gpu) {
                let (got, _) = run_conv(&gpu, v, &x, &conv, None);
                let rel = rel_l2(&got, &want.data);
                eprintln!("{p:?} {v:?} {cin}->{cout} k{k}: rel L2 {rel:.2e}");
                assert!(rel <= limit, "{p:?} {v:?} {case:?}: rel L2 {rel:.2e} > {limit:.0e}");
                // f16 must actually be in use: exact f32 results would mean it was not.
                assert!(rel > 1e-6, "{p:?} {v:?}: error {rel:.1e} looks like f32 weights");
            }
        }
    }
}

#[test]
fn f16_storage_halves_the_weight_memory() {
    let (Some(a), Some(b)) = (device(Precision::F32), device(Precision::F16Storage)) else { return };
    let w = Weights::open(golden("yolov5n_nc2.weights.safetensors")).unwrap();
    let net = models::yolov5::Yolov5::new(&a, &w).unwrap();
    let s = Shape::new(1, 3, 64, 64);
    let build = |gpu: &Arc<Gpu>| {
        let g = models::yolov5::graph::build(net.model(), gpu.conv_variant(), s, false).unwrap();
        Executable::compile(gpu, g).unwrap().const_bytes
    };
    let (full, half) = (build(&a), build(&b));
    eprintln!("weights: f32 {full} bytes, f16 {half} bytes");
    assert!((half as f64) < 0.55 * full as f64, "f16 weights take {half} of {full} bytes");
}

#[test]
fn yolov5n_and_hrnet_goldens_in_f16() {
    for (p, limit) in [(Precision::F16Storage, tol::F16_STORAGE_NETWORK), (Precision::F16, tol::F16)] {
        let Some(gpu) = device(p) else { return };
        let yw = Weights::open(golden("yolov5n_nc2.weights.safetensors")).unwrap();
        let yr = Weights::open(golden("yolov5n_nc2.ref.safetensors")).unwrap();
        let yolo = models::yolov5::Yolov5::new(&gpu, &yw).unwrap();
        let hw = Weights::open(golden("hrnet_small_k6.weights.safetensors")).unwrap();
        let hr = Weights::open(golden("hrnet_small_k6.ref.safetensors")).unwrap();
        let hrnet = PoseModel::load(&hw, false).unwrap();
        for v in conv_variants(&gpu) {
            for (name, r, output) in [("yolov5n", &yr, "pred"), ("hrnet", &hr, "heatmaps")] {
                let images = r.get("images").unwrap();
                let s = Shape::new(images.shape[0], images.shape[1], images.shape[2], images.shape[3]);
                let g = if name == "yolov5n" {
                    models::yolov5::graph::build(yolo.model(), v, s, false).unwrap()
                } else {
                    let opt = GraphOptions {
                        intermediates: false,
                        heatmaps: true,
                        orientation: false,
                        decode: false,
                    };
                    hrnet.build(v, s, &opt).unwrap()
                };
                let exe = Executable::compile(&gpu, g).unwrap();
                let out = exe.run(&[("images", &images.data)]).unwrap();
                let got = &out.iter().find(|(n, _)| n == output).unwrap().1;
                let rel = rel_l2(&got.data, &f64s(&r.get(output).unwrap()));
                eprintln!("{p:?} {v:?} {name} {output}: rel L2 {rel:.2e}");
                assert!(rel <= limit, "{p:?} {v:?} {name} {output}: rel L2 {rel:.2e} > {limit:.0e}");
            }
        }
    }
}
