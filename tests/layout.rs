//! Structural promises of the workspace that a refactor could silently break.

/// The CPU layer must build on robots without a GPU stack and without the offline tooling:
/// no GPU crate and no `hpps-sim` (renderer, simulator, evaluation) in `hpps/`.
#[test]
fn cpu_layer_has_no_gpu_dependency() {
    let manifest =
        std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/hpps/Cargo.toml")).expect("hpps/Cargo.toml");
    let mut in_deps = false;
    for line in manifest.lines() {
        let l = line.trim();
        if l.starts_with('[') {
            in_deps = l.contains("dependencies");
            continue;
        }
        if in_deps {
            let name = l.split(['=', '.', ' ']).next().unwrap_or("");
            for gpu in ["wgpu", "naga", "hpps-runtime", "hpps-models", "hpps-sim", "ash", "vulkano"] {
                assert_ne!(name, gpu, "hpps/ depends on {gpu}: {line}");
            }
        }
    }
}

/// The README's first command block names the two commands a newcomer needs, and CI runs
/// exactly the README's test command.
#[test]
fn readme_commands_match_ci() {
    let root = env!("CARGO_MANIFEST_DIR");
    let readme = std::fs::read_to_string(format!("{root}/README.md")).expect("README.md");
    let ci = std::fs::read_to_string(format!("{root}/.ci/run")).expect(".ci/run");
    let block: Vec<&str> =
        readme.split("```sh").nth(1).expect("a sh block").split("```").next().unwrap_or("").lines().collect();
    let cmd = |l: &str| l.split('#').next().unwrap_or("").trim().to_string();
    let run = block.iter().map(|l| cmd(l)).find(|c| c.starts_with("cargo run")).expect("a cargo run line");
    let test = block.iter().map(|l| cmd(l)).find(|c| c.starts_with("cargo test")).expect("a cargo test line");
    assert_eq!(run, "cargo run --release");
    assert!(ci.lines().any(|l| l.trim() == test), "CI does not run `{test}`");
}
