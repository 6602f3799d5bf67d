//! Adapters by the index `hpps devices` prints, and `devices` marking the one chosen.
mod common;

use hpps_cli::runtime::pick_adapter;
use std::process::Command;

#[test]
fn index_or_substring_picks_the_adapter() {
    let names: Vec<String> = ["NVIDIA RTX 4060", "Intel(R) UHD 770", "llvmpipe (LLVM 15)"].map(String::from).into();
    if std::env::var_os("HPPS_ADAPTER").is_none() {
        assert_eq!(pick_adapter(None, &names).unwrap(), 0);
    }
    assert_eq!(pick_adapter(Some("2"), &names).unwrap(), 2);
    assert_eq!(pick_adapter(Some("intel"), &names).unwrap(), 1);
    let e = pick_adapter(Some("3"), &names).unwrap_err().to_string();
    assert!(e.contains("[2] \"llvmpipe (LLVM 15)\""), "{e}");
    assert!(pick_adapter(Some("amd"), &names).is_err());
}

#[test]
fn devices_marks_the_chosen_adapter() {
    if common::gpu().is_none() {
        return;
    }
    let run = |extra: &[&str]| {
        let out = Command::new(env!("CARGO_BIN_EXE_hpps"))
            .arg("devices")
            .args(extra)
            .env_remove("HPPS_ADAPTER")
            .output()
            .unwrap();
        (
            out.status.success(),
            String::from_utf8_lossy(&out.stdout).to_string(),
            String::from_utf8_lossy(&out.stderr).to_string(),
        )
    };
    let (ok, stdout, e) = run(&["--json"]);
    assert!(ok, "{e}");
    let v: serde_json::Value = serde_json::from_str(&stdout).unwrap();
    let list = v.as_array().unwrap();
    assert_eq!(list.iter().filter(|a| a["chosen"] == true).count(), 1);
    assert_eq!(list[0]["chosen"], true, "without a selection the first is opened");
    let last = list.len() - 1;
    let (ok, stdout, e) = run(&["--json", "--adapter", &last.to_string()]);
    assert!(ok, "{e}");
    let v: serde_json::Value = serde_json::from_str(&stdout).unwrap();
    assert_eq!(v[last]["chosen"], true);
    let (ok, text, _) = run(&["--adapter", &last.to_string()]);
    assert!(ok && text.contains(&format!("[{last}]")) && text.contains("<- chosen (--adapter"), "{text}");
    let (ok, _, e) = run(&["--adapter", "99"]);
    assert!(!ok && e.contains("[0]"), "{e}");
}
