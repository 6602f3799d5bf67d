//! A scenario whose numbers are out of range names the field and the value it got.
use hpps_sim::sim::Scenario;
use std::path::PathBuf;

#[test]
fn an_infinite_time_limit_is_reported_as_such() {
    let scenarios = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../scenarios");
    let text = std::fs::read_to_string(scenarios.join("static-hall.toml")).unwrap();
    let dir = std::env::temp_dir().join(format!("hpps-scenario-guard-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let map = scenarios.join("maps/hall.yaml").canonicalize().unwrap();
    let text = text
        .replace("time_limit = 120.0", "time_limit = inf")
        .replace("map = \"maps/hall.yaml\"", &format!("map = {:?}", map.display().to_string()));
    let p = dir.join("inf.toml");
    std::fs::write(&p, text).unwrap();
    let e = Scenario::load(&p).unwrap_err().to_string();
    assert!(e.contains("time_limit") && e.contains("finite") && e.contains("got inf"), "{e}");
    std::fs::remove_dir_all(&dir).ok();
}
