//! `hpps eval-localization`: writes under `out/eval-localization/` by default, and `--json`
//! prints the table as one JSON document (the same one it writes as localization.json).
use std::path::PathBuf;
use std::process::Command;

#[test]
fn json_table_and_default_folder_under_out() {
    let cwd = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("eval-localization-cli");
    let _ = std::fs::remove_dir_all(&cwd);
    std::fs::create_dir_all(&cwd).unwrap();
    let run = |args: &[&str]| Command::new(env!("CARGO_BIN_EXE_hpps")).current_dir(&cwd).args(args).output().unwrap();
    let out = run(&["eval-localization", "--frames", "30", "--json"]);
    let (stdout, stderr) = (String::from_utf8_lossy(&out.stdout), String::from_utf8_lossy(&out.stderr));
    assert!(out.status.success(), "{stderr}");
    let doc: serde_json::Value = serde_json::from_str(&stdout).expect("stdout is one JSON document");
    assert_eq!(doc["frames_per_condition"], 30);
    assert_eq!(doc["seed"], 2024);
    let rows = doc["localization"].as_array().unwrap();
    let conditions: std::collections::BTreeSet<&str> = rows.iter().map(|r| r["condition"].as_str().unwrap()).collect();
    assert_eq!(conditions.into_iter().collect::<Vec<_>>(), ["no_occlusion", "occupied_trolley", "static_obstacles"]);
    assert!(rows.len() >= 6, "at least HPPS and the EPnP baseline per condition: {}", rows.len());
    for r in rows {
        assert!(r["method"].is_string(), "{r}");
        let (n, with) = (r["frames"].as_u64().unwrap(), r["with_pose"].as_u64().unwrap());
        assert_eq!(n, 30, "{r}");
        assert!(with <= n, "{r}");
        for k in ["x_m", "y_m", "theta_rad"] {
            match r["mean_abs_err"][k].as_f64() {
                Some(v) => assert!(v.is_finite() && v >= 0.0 && with > 0, "{r}"),
                None => assert_eq!(with, 0, "no mean only without poses: {r}"),
            }
        }
    }
    // Without poses there is no error; HPPS locates the unoccluded trolley in most frames,
    // to well under a metre.
    let hpps = rows.iter().find(|r| r["condition"] == "no_occlusion" && r["method"].as_str().unwrap().contains("HPPS"));
    let hpps = hpps.expect("an HPPS row");
    assert!(hpps["with_pose"].as_u64().unwrap() >= 15 && hpps["mean_abs_err"]["x_m"].as_f64().unwrap() < 1.0, "{hpps}");
    assert!(doc["approach"].as_array().is_some_and(|a| !a.is_empty()), "{doc}");
    // Outputs under out/eval-localization/ of the working folder; the file is the printed document.
    let dir = cwd.join("out").join("eval-localization");
    let file: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("localization.json")).unwrap()).unwrap();
    assert_eq!(file, doc);
    assert!(std::fs::read_dir(&dir).unwrap().any(|e| e.unwrap().path().extension().is_some_and(|x| x == "png")));
    assert!(stderr.contains("wrote ") && !stdout.contains("wrote "), "{stderr}");
    // A second run refuses the folder without --force.
    let again = run(&["eval-localization", "--frames", "30", "--json"]);
    assert!(!again.status.success());
    assert!(String::from_utf8_lossy(&again.stderr).contains("use --force"));
}
