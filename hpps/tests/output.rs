//! The shared output mechanism: up-front checks, atomic writes, and folders that only ever
//! lose the files their own manifest lists.
use hpps::output::{self, AtomicFile, OutputDir, OutputPlan, MANIFEST};
use std::io::Write;
use std::path::PathBuf;

fn scratch(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("hpps-output-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn listing(dir: &std::path::Path) -> Vec<String> {
    let mut v: Vec<String> =
        std::fs::read_dir(dir).unwrap().map(|e| e.unwrap().file_name().to_string_lossy().into_owned()).collect();
    v.sort();
    v
}

#[test]
fn failed_write_keeps_the_previous_file_and_leaves_no_temporary() {
    let d = scratch("atomic");
    let p = d.join("result.bin");
    std::fs::write(&p, b"previous good content").unwrap();
    let err = output::write_atomic(&p, true, |w| {
        w.write_all(b"half of the new")?;
        Err(std::io::Error::other("disk full"))
    })
    .unwrap_err();
    assert!(err.to_string().contains("disk full") && err.to_string().contains("result.bin"), "{err}");
    assert_eq!(std::fs::read(&p).unwrap(), b"previous good content");
    assert_eq!(listing(&d), vec!["result.bin"]);
    output::write_bytes(&p, b"new", true).unwrap();
    assert_eq!(std::fs::read(&p).unwrap(), b"new");
    assert_eq!(listing(&d), vec!["result.bin"]);
    std::fs::remove_dir_all(&d).unwrap();
}

#[test]
fn uncommitted_stream_leaves_nothing() {
    let d = scratch("stream");
    let p = d.join("track.jsonl");
    {
        let mut f = AtomicFile::create(&p, false).unwrap();
        writeln!(f, "{{\"frame\": 1}}").unwrap();
        // A frame fails: the writer is dropped without commit.
    }
    assert!(listing(&d).is_empty(), "{:?}", listing(&d));
    let mut f = AtomicFile::create(&p, false).unwrap();
    writeln!(f, "line").unwrap();
    f.commit().unwrap();
    assert_eq!(std::fs::read_to_string(&p).unwrap(), "line\n");
    std::fs::remove_dir_all(&d).unwrap();
}

#[test]
fn existing_files_directories_and_missing_folders_are_refused() {
    let d = scratch("check");
    let p = d.join("a.png");
    std::fs::write(&p, b"mine").unwrap();
    let e = output::write_bytes(&p, b"x", false).unwrap_err().to_string();
    assert!(e.contains("--force"), "{e}");
    assert_eq!(std::fs::read(&p).unwrap(), b"mine");
    let e = output::write_bytes(&d, b"x", true).unwrap_err().to_string();
    assert!(e.contains("is a directory"), "{e}");
    let e = output::write_bytes(&d.join("no/such/dir/x.json"), b"x", true).unwrap_err().to_string();
    assert!(e.contains("does not exist"), "{e}");
    std::fs::remove_dir_all(&d).unwrap();
}

#[test]
fn outputs_that_are_inputs_or_each_other_are_refused_even_with_force() {
    let d = scratch("plan");
    let input = d.join("in.safetensors");
    std::fs::write(&input, b"input").unwrap();
    let e = OutputPlan::new(true).input("--input", &input).output("--output", &input).unwrap_err().to_string();
    assert!(e.contains("--output is the same file as --input"), "{e}");
    // The same file through another spelling of its path.
    let other = d.join(".").join("in.safetensors");
    let e = OutputPlan::new(true).input("--weights", &input).output("--output", &other).unwrap_err().to_string();
    assert!(e.contains("same file as --weights"), "{e}");
    #[cfg(unix)]
    {
        let link = d.join("link.safetensors");
        std::fs::hard_link(&input, &link).unwrap();
        assert!(OutputPlan::new(true).input("--input", &input).output("--output", &link).is_err());
    }
    // Two outputs that do not exist yet but are the same path.
    let out = d.join("x.json");
    let e = OutputPlan::new(false).output("--json", &out).unwrap().output("--annotate", &out).unwrap_err();
    assert!(e.to_string().contains("--annotate is the same file as --json"), "{e}");
    OutputPlan::new(false)
        .input("--input", &input)
        .output("--json", &out)
        .unwrap()
        .output("--annotate", &d.join("y.png"))
        .unwrap();
    assert_eq!(std::fs::read(&input).unwrap(), b"input");
    std::fs::remove_dir_all(&d).unwrap();
}

#[test]
fn output_dir_removes_only_what_its_manifest_lists() {
    let d = scratch("dir");
    let out = d.join("demo");
    let plan = |n: usize| -> Vec<String> {
        (0..n).map(|k| format!("frames/{k}.png")).chain(["summary.json".into()]).collect()
    };
    // First run writes three frames and a summary.
    let mut o = OutputDir::prepare(&out, "hpps demo", &plan(3)).unwrap();
    for rel in plan(3) {
        output::write_bytes(&o.file(&rel).unwrap(), b"ours", true).unwrap();
    }
    // The user adds files of their own, also inside our subfolder.
    std::fs::write(out.join("notes.txt"), b"mine").unwrap();
    std::fs::write(out.join("frames/keep.txt"), b"mine too").unwrap();
    // A shorter rerun: our old files go (frame 2 too), the user's stay.
    let mut o = OutputDir::prepare(&out, "hpps demo", &plan(2)).unwrap();
    assert!(!out.join("frames/2.png").exists());
    assert_eq!(std::fs::read(out.join("notes.txt")).unwrap(), b"mine");
    assert_eq!(std::fs::read(out.join("frames/keep.txt")).unwrap(), b"mine too");
    for rel in plan(2) {
        output::write_bytes(&o.file(&rel).unwrap(), b"ours", true).unwrap();
    }
    let manifest = std::fs::read_to_string(out.join(MANIFEST)).unwrap();
    assert_eq!(manifest, "# hpps demo\nframes/0.png\nframes/1.png\nsummary.json\n");
    // A user file where the next run would write is refused, and nothing is removed.
    std::fs::write(out.join("frames/2.png"), b"user picture").unwrap();
    let e = OutputDir::prepare(&out, "hpps demo", &plan(3)).err().unwrap().to_string();
    assert!(e.contains("frames/2.png") && e.contains("not written by hpps demo"), "{e}");
    assert!(out.join("frames/0.png").exists());
    std::fs::remove_dir_all(&d).unwrap();
}

#[test]
fn output_dir_refuses_foreign_folders_and_hostile_manifests() {
    let d = scratch("foreign");
    // A folder of the user's, even one holding a file named like our summary.
    let f = d.join("photos");
    std::fs::create_dir_all(&f).unwrap();
    std::fs::write(f.join("demo.json"), b"{}").unwrap();
    std::fs::write(f.join("holiday.png"), b"precious").unwrap();
    let e = OutputDir::prepare(&f, "hpps demo", &["demo.json".into()]).err().unwrap().to_string();
    assert!(e.contains("not empty") && e.contains("choose another --out"), "{e}");
    assert_eq!(listing(&f), vec!["demo.json", "holiday.png"]);
    // A manifest of another command, or one that points outside the folder.
    std::fs::write(f.join(MANIFEST), "# hpps synth\nholiday.png\n").unwrap();
    assert!(OutputDir::prepare(&f, "hpps demo", &[]).is_err());
    std::fs::write(f.join(MANIFEST), "# hpps demo\n../outside.txt\n").unwrap();
    std::fs::write(d.join("outside.txt"), b"x").unwrap();
    let e = OutputDir::prepare(&f, "hpps demo", &[]).err().unwrap().to_string();
    assert!(e.contains("not a plain relative path"), "{e}");
    assert!(d.join("outside.txt").exists());
    assert_eq!(listing(&f), vec![MANIFEST, "demo.json", "holiday.png"]);
    // A file where the folder should be.
    let e = OutputDir::check(&d.join("outside.txt"), "hpps demo", &[]).unwrap_err().to_string();
    assert!(e.contains("not a folder"), "{e}");
    std::fs::remove_dir_all(&d).unwrap();
}
