//! CI's share of the fuzzing: every committed corpus input, then a few thousand seeded
//! mutations of them, through every target; none may panic. The long campaigns are run by
//! hand (fuzz/README.md).
use hpps_fuzz::{campaign, corpus, TARGETS};
use std::path::Path;

#[test]
fn every_corpus_replays_without_a_panic() {
    std::panic::set_hook(Box::new(|_| {}));
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("corpus");
    let mut failures = vec![];
    for t in TARGETS {
        let seeds: Vec<Vec<u8>> = corpus(&root.join(t.name)).into_iter().map(|(_, b)| b).collect();
        assert!(!seeds.is_empty(), "no corpus for target {}", t.name);
        let scratch = hpps_fuzz::scratch_dir(&format!("replay-{}", t.name));
        let iters = if t.name == "models" { 100 } else { 2000 };
        let r = campaign(t, &seeds, iters, 7, &scratch, false, &mut |_| {});
        std::fs::remove_dir_all(&scratch).ok();
        for (msg, data) in r.crashes.iter().take(3) {
            failures.push(format!(
                "{}: panic `{msg}` on {} bytes: {:?}",
                t.name,
                data.len(),
                String::from_utf8_lossy(&data[..data.len().min(200)])
            ));
        }
    }
    let _ = std::panic::take_hook();
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}
