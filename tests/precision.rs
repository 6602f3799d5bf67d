//! f16 weight storage and f16 arithmetic (`--precision f16-storage|f16`): the error they
//! reach against the float64 references, per kernel and end to end on the YOLOv5 and HRNet
//! goldens. The tolerances asserted here are the ones README states.
mod common;

use common::{f64s, golden, rel_l2, Rng};
use hpps_cli::models;
use hpps_cli::models::hrnet::{GraphOptions, PoseModel};
use hpps_cli::runtime::reference::{self as cpu, Tensor};
use hpps_cli::runtime::{
    Act, Conv2d, ConvVariant, Executable, Gpu, GpuOptions, Graph, HostTensor, Precision, Shape, Weights,
};
use std::sync::Arc;

/// Relative L2 bounds: f16 weights (11-bit mantissa) with f32 sums stay near the weights'
/// own rounding (2^-11 = 4.9e-4); f16 sums over hundreds of terms lose about 2^-11 * sqrt(K).
const TOL_F16_STORAGE: f64 = 1e-3;
const TOL_F16_ARITH: f64 = 2e-2;
/// Whole networks (YOLOv5n `pred`, HRNet `heatmaps` against the float64 goldens).
const TOL_NET_F16_STORAGE: f64 = 5e-3;
const TOL_NET_F16_ARITH: f64 = 2e-2;

fn device(precision: Precision) -> Option<Arc<Gpu>> {
    common::gpu_with(GpuOptions { precision, ..Default::default() })
}

#[test]
fn f16_convolutions_stay_within_their_tolerance() {
    for (p, tol) in [(Precision::F16Storage, TOL_F16_STORAGE), (Precision::F16, TOL_F16_ARITH)] {
        let Some(gpu) = device(p) else { return };
        let mut variants = vec![ConvVariant::Direct, ConvVariant::Tiled];
        if gpu.subgroup8 {
            variants.push(ConvVariant::Subgroup);
        }
        let mut rng = Rng::new(77);
        // (cin, cout, k, stride, h, w): a 1x1 GEMM, 3x3 with long reductions, the 6x6 stem.
        for &(cin, cout, k, s, h, w) in &[(64, 40, 1, 1, 12, 12), (128, 30, 3, 1, 9, 7), (3, 16, 6, 2, 20, 18)] {
            let fan = (cin * k * k) as f32;
            let wt = HostTensor::new(vec![cout, cin, k, k], rng.vec(cout * cin * k * k, 1.0 / fan.sqrt()));
            let conv = Conv2d::new(wt, Some(rng.vec(cout, 0.5)), s, k / 2, Act::Silu).unwrap();
            let x = Tensor::new(Shape::new(2, cin, h, w), (0..2 * cin * h * w).map(|_| rng.sym() as f64).collect());
            let want = cpu::conv2d(&x, &conv, None);
            for &v in &variants {
                let mut g = Graph::new(v);
                let xi = g.input("x", x.shape);
                let y = g.conv("conv", xi, &conv, None, None).unwrap();
                g.output("y", y);
                let exe = Executable::compile(&gpu, g).unwrap();
                let got = exe.run(&[("x", &x.to_f32())]).unwrap().remove(0).1.data;
                let rel = rel_l2(&got, &want.data);
                eprintln!("{p:?} {v:?} {cin}->{cout} k{k}: rel L2 {rel:.2e}");
                assert!(rel <= tol, "{p:?} {v:?} {cin}->{cout} k{k}: rel L2 {rel:.2e} > {tol:.0e}");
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
    for (p, tol) in [(Precision::F16Storage, TOL_NET_F16_STORAGE), (Precision::F16, TOL_NET_F16_ARITH)] {
        let Some(gpu) = device(p) else { return };
        let mut variants = vec![ConvVariant::Direct, ConvVariant::Tiled];
        if gpu.subgroup8 {
            variants.push(ConvVariant::Subgroup);
        }
        let yw = Weights::open(golden("yolov5n_nc2.weights.safetensors")).unwrap();
        let yr = Weights::open(golden("yolov5n_nc2.ref.safetensors")).unwrap();
        let yolo = models::yolov5::Yolov5::new(&gpu, &yw).unwrap();
        let hw = Weights::open(golden("hrnet_small_k6.weights.safetensors")).unwrap();
        let hr = Weights::open(golden("hrnet_small_k6.ref.safetensors")).unwrap();
        let hrnet = PoseModel::load(&hw, false).unwrap();
        for &v in &variants {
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
                assert!(rel <= tol, "{p:?} {v:?} {name} {output}: rel L2 {rel:.2e} > {tol:.0e}");
            }
        }
    }
}
