//! Autotune: per-shape algorithm choice measured once, cached on disk, reused by the next
//! process, never destroying a cache file it cannot read or other devices' entries.
mod common;

use common::{gpu, rel_l2, tol, ConvCase, Rng};
use hpps_cli::runtime::reference::{self as cpu, Tensor};
use hpps_cli::runtime::{Act, Conv2d, ConvAlgo, Executable, Gpu, Graph, Shape, Tuner};
use std::path::{Path, PathBuf};
use std::sync::Arc;

fn temp_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("hpps-autotune-test-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn tuned_gpu(cache: &Path) -> Arc<Gpu> {
    let mut g = Gpu::new(Default::default()).unwrap();
    let tuner = Tuner::open(&g, Some(cache.to_path_buf()));
    g.set_tuner(tuner);
    Arc::new(g)
}

/// A narrow 1x1 layer and a 3x3 one.
fn layers() -> (Conv2d, Conv2d) {
    let mut rng = Rng::new(5);
    let c1 = ConvCase::new(1, 32, 12, 12, 16).act(Act::Silu).conv_scaled(&mut rng, 0.2, 0.1);
    let c2 = ConvCase::new(1, 16, 12, 12, 40).k(3).pad(1).act(Act::Relu).conv_scaled(&mut rng, 0.1, 0.1);
    (c1, c2)
}

/// The two layers, tuned, compiled and run; returns the output and its error.
fn run(gpu: &Arc<Gpu>) -> (Vec<f32>, f64) {
    let mut rng = Rng::new(6);
    let s = Shape::new(1, 32, 12, 12);
    let (c1, c2) = layers();
    let mut g = Graph::new(gpu.conv_variant());
    let x = g.input("x", s);
    let h = g.conv("c1", x, &c1, None, None).unwrap();
    let y = g.conv("c2", h, &c2, None, None).unwrap();
    g.output("y", y);
    gpu.tune(&mut g).unwrap();
    let exe = Executable::compile(gpu, g).unwrap();
    let xs = rng.vec(s.numel(), 1.0);
    let got = exe.run(&[("x", &xs)]).unwrap().remove(0).1.data;
    let t = Tensor::new(s, xs.iter().map(|&v| v as f64).collect());
    let want = cpu::conv2d(&cpu::conv2d(&t, &c1, None), &c2, None);
    let e = rel_l2(&got, &want.data);
    (got, e)
}

#[test]
fn choices_are_measured_once_and_reused_from_the_cache() {
    if gpu().is_none() {
        return;
    }
    let dir = temp_dir("reuse");
    let cache = dir.join("autotune.json");
    // Another device's entries are already in the file and must survive.
    std::fs::write(
        &cache,
        r#"{"format": "hpps-autotune-1", "devices": {"some other gpu": {"n1 c1 1x1 -> 1 k1x1 s1x1 p0x0 d1x1": "direct"}}}"#,
    )
    .unwrap();
    let first = tuned_gpu(&cache);
    let (a, e) = run(&first);
    assert!(e < tol::KERNEL, "tuned graph is wrong: rel err {e}");
    let stats = first.autotune_stats().unwrap();
    // The layers with more than one algorithm to choose from are timed.
    let mut g = Graph::new(first.conv_variant());
    let x = g.input("x", Shape::new(1, 32, 12, 12));
    let h = g.conv("c1", x, &layers().0, None, None).unwrap();
    g.conv("c2", h, &layers().1, None, None).unwrap();
    let tiled = first.summary.tiled_fits();
    let choices = |k| ConvAlgo::ALL.iter().filter(|a| a.applies(k, first.subgroup8, tiled)).count();
    let multi = g.conv_keys().iter().filter(|k| choices(k) > 1).count();
    assert!(multi > 0, "the 3x3 layer has Winograd and the direct kernel at least");
    assert_eq!((stats.measured, stats.reused, stats.problem), (multi, 0, None));
    let text = std::fs::read_to_string(&cache).unwrap();
    assert!(text.contains("some other gpu"), "another device's entries were lost: {text}");
    if multi > 0 {
        assert!(text.contains("n1 c32 12x12 -> 16 k1x1"), "layer missing from the cache: {text}");
    }

    let second = tuned_gpu(&cache);
    let (b, _) = run(&second);
    assert_eq!(second.autotune_stats().unwrap().measured, 0, "the second process measured again");
    assert_eq!(second.autotune_stats().unwrap().reused, multi);
    assert_eq!(a, b, "same choices must give the same output");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn an_unreadable_cache_is_left_untouched() {
    if gpu().is_none() {
        return;
    }
    let dir = temp_dir("corrupt");
    let cache = dir.join("autotune.json");
    let junk = "{ this is not json\n";
    std::fs::write(&cache, junk).unwrap();
    let g = tuned_gpu(&cache);
    let (_, e) = run(&g);
    assert!(e < tol::KERNEL, "rel err {e}");
    assert_eq!(std::fs::read_to_string(&cache).unwrap(), junk, "a file we could not read was overwritten");
    let problem = g.autotune_stats().unwrap().problem.unwrap();
    assert!(problem.contains("autotune.json") && problem.contains("line 1"), "{problem}");
    let _ = std::fs::remove_dir_all(&dir);
}
