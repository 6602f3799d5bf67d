//! `hpps bench`: min/median/mean/p90/max and the hpps version in the JSON, a multi-model sweep
//! in one call, `--size` as WxH, and the network a `--weights` file actually holds.
mod common;

use std::process::Command;

fn bench(args: &[&str]) -> (bool, String, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_hpps")).arg("bench").args(args).output().unwrap();
    (out.status.success(), String::from_utf8_lossy(&out.stdout).into(), String::from_utf8_lossy(&out.stderr).into())
}

#[test]
fn sweep_reports_spread_version_and_loaded_network() {
    if common::gpu().is_none() {
        return;
    }
    let (ok, stdout, stderr) = bench(&["--model", "yolov5n,yolov5s", "--size", "96x64", "--runs", "3", "--json"]);
    assert!(ok, "{stderr}");
    let v: serde_json::Value = serde_json::from_str(&stdout).unwrap();
    let reports = v.as_array().expect("a sweep prints one report per model");
    assert_eq!(reports.len(), 2);
    for (r, m) in reports.iter().zip(["yolov5n", "yolov5s"]) {
        assert_eq!(r["model"], m);
        assert_eq!(r["networks"][0], format!("{m} 96x64 b1"), "--size is WxH");
        let s = |k: &str| r[k].as_f64().unwrap_or_else(|| panic!("{k} missing in {r}"));
        assert!(s("min_s") <= s("median_s") && s("median_s") <= s("p90_s") && s("p90_s") <= s("max_s"), "{r}");
        assert!(s("min_s") <= s("mean_s") && s("mean_s") <= s("max_s"), "{r}");
        assert_eq!(r["hpps"]["version"], env!("CARGO_PKG_VERSION"));
        assert!(r["hpps"].get("commit").is_some());
    }
    // A yolov5n file benchmarked as --model yolov5s is reported as what it is.
    let w = common::golden("yolov5n_nc2.weights.safetensors");
    let (ok, stdout, stderr) =
        bench(&["--model", "yolov5s", "--weights", w.to_str().unwrap(), "--size", "64", "--runs", "1", "--json"]);
    assert!(ok, "{stderr}");
    let r: serde_json::Value = serde_json::from_str(&stdout).unwrap();
    assert_eq!(r["networks"][0], "yolov5n 64x64 b1", "{r}");
    assert!(stderr.contains("holds a yolov5n"), "{stderr}");
}

#[test]
fn bad_sweeps_are_refused_before_the_gpu() {
    let (ok, _, e) = bench(&["--model", "yolov5n,yolov9"]);
    assert!(!ok && e.contains("unknown `yolov9`"), "{e}");
    let (ok, _, e) = bench(&["--size", "64x0"]);
    assert!(!ok && e.contains("WxH"), "{e}");
}
