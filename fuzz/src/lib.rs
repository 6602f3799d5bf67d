//! Fuzzing every parser of user input with a seeded mutation loop (stable Rust, no
//! instrumentation): each [`Target`] takes arbitrary bytes, writes them where the real command
//! would read them, and runs the same code path. A target may return any error; it must never
//! panic, and never take longer than the time limit. Inputs that give a new kind of outcome
//! (the error message with its numbers removed) join the pool, a cheap stand-in for coverage.
//!
//! `cargo run --release -p hpps-fuzz -- all --iters 1000000` (see fuzz/README.md); the tests
//! replay the committed corpora (`fuzz/corpus/<target>/`) plus a few thousand mutations.
use std::collections::HashSet;
use std::panic::AssertUnwindSafe;
use std::path::{Path, PathBuf};

/// A parser under test: `run(bytes, scratch)` returns "ok" or the error message.
pub struct Target {
    pub name: &'static str,
    pub run: fn(&[u8], &Path) -> Result<(), String>,
}

fn write(dir: &Path, name: &str, bytes: &[u8]) -> PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, bytes).expect("scratch folder writable");
    p
}

fn text(bytes: &[u8]) -> String {
    String::from_utf8_lossy(bytes).into_owned()
}

fn e(x: impl std::fmt::Display) -> String {
    x.to_string()
}

/// Safetensors header, offsets, dtypes and shapes: every tensor of whatever opens.
fn safetensors(data: &[u8], dir: &Path) -> Result<(), String> {
    let p = write(dir, "w.safetensors", data);
    let w = hpps_runtime::Weights::open(&p).map_err(e)?;
    for n in w.names().to_vec() {
        let _ = w.shape(&n);
        let _ = w.get(&n);
    }
    Ok(())
}

/// The model builders (YOLOv5, HRNet, HRNet + MEBOW head) on small but complete networks.
fn models(data: &[u8], dir: &Path) -> Result<(), String> {
    let p = write(dir, "model.safetensors", data);
    let w = hpps_runtime::Weights::open(&p).map_err(e)?;
    let _ = hpps_models::yolov5::load::load(&w);
    let _ = hpps_models::hrnet::PoseModel::load(&w, true);
    let _ = hpps_models::hrnet::PoseModel::load(&w, false);
    Ok(())
}

/// The image decode path of `detect`, `keypoints` and `track` (format from the content).
fn image(data: &[u8], dir: &Path) -> Result<(), String> {
    let p = write(dir, "frame.png", data);
    let (w, h) = hpps_cli::annotate::dimensions(&p).map_err(e)?;
    let img = hpps_cli::annotate::load_rgba(&p).map_err(e)?;
    if (img.width(), img.height()) != (w, h) {
        return Err(format!("header says {w}x{h}, decoded {}x{}", img.width(), img.height()));
    }
    hpps_cli::annotate::to_runtime(&img).map_err(e)?;
    Ok(())
}

/// The camera TOML, optionally with the ROS CameraInfo YAML it may name: the input is
/// `toml NUL yaml`, written as `camera.toml` and `calib.yaml`. The YAML part also goes straight
/// through `Camera::from_camera_info` and both conversions of `CameraInfo`.
fn camera(data: &[u8], dir: &Path) -> Result<(), String> {
    let cut = data.iter().position(|&b| b == 0).unwrap_or(data.len());
    let yaml = data.get(cut + 1..).unwrap_or_default();
    if let Ok(info) = hpps::CameraInfo::parse(&text(yaml), Path::new("calib.yaml")) {
        let _ = info.to_camera(hpps::IntrinsicsFrom::CameraMatrix);
        let _ = info.to_camera(hpps::IntrinsicsFrom::ProjectionMatrix);
    }
    let _ = hpps::Camera::from_camera_info(&text(yaml), Path::new("calib.yaml"));
    write(dir, "calib.yaml", yaml);
    let p = write(dir, "camera.toml", &data[..cut]);
    // Without the scratch folder in messages, so the outcome's first 80 characters tell errors apart.
    let short = |x: hpps::Error| e(x).replace(&format!("{}/", dir.display()), "");
    let s = hpps::CameraSetup::from_toml_str(&text(&data[..cut]), &p).map_err(short)?;
    // What loads must save and load back to the same numbers.
    let back = hpps::CameraSetup::from_toml_str(&s.to_toml_string(), Path::new("saved.toml"));
    assert!(back.as_ref().is_ok_and(|b| *b == s), "camera does not round-trip: {back:?}");
    Ok(())
}

fn trolley(data: &[u8], _: &Path) -> Result<(), String> {
    let m = hpps::TrolleyModel::from_toml_str(&text(data), Path::new("trolley.toml")).map_err(e)?;
    let back = hpps::TrolleyModel::from_toml_str(&m.to_toml_string(), Path::new("saved.toml"));
    assert!(back.as_ref().is_ok_and(|b| *b == m), "trolley model does not round-trip: {back:?}");
    Ok(())
}

/// A scenario file next to a small valid map (its `map` may name anything).
fn scenario(data: &[u8], dir: &Path) -> Result<(), String> {
    write(dir, "map.yaml", MAP_YAML.as_bytes());
    write(dir, "map.pgm", &small_pgm());
    let p = write(dir, "scenario.toml", data);
    hpps_sim::sim::Scenario::load(&p).map_err(e)?;
    Ok(())
}

/// `kp.json` through `hpps locate`'s whole path.
fn keypoints(data: &[u8], _: &Path) -> Result<(), String> {
    let kp = hpps::kpfile::KpFile::from_json_str(&text(data), Path::new("kp.json")).map_err(e)?;
    let setup = hpps::CameraSetup::example();
    hpps::kpfile::locate_file(&setup, &hpps::TrolleyModel::default(), &kp, &Default::default()).map_err(e)?;
    Ok(())
}

/// `hpps track --odometry` with its stamps: the input is `odometry NUL stamps`.
fn odometry(data: &[u8], dir: &Path) -> Result<(), String> {
    let cut = data.iter().position(|&b| b == 0).unwrap_or(data.len());
    let p = write(dir, "odom.jsonl", &data[..cut]);
    write(dir, "stamps.jsonl", data.get(cut + 1..).unwrap_or_default());
    let lines = text(&data[..cut]).lines().filter(|l| !l.trim().is_empty()).count();
    let frames: Vec<PathBuf> = (0..lines.min(64)).map(|k| dir.join(format!("{k:06}.png"))).collect();
    let _ = hpps::odometry::read_stamps(&dir.join("stamps.jsonl"));
    let stamps: Vec<f64> = (0..frames.len()).map(|k| k as f64 * 0.1).collect();
    hpps_cli::cmd::track::odometry(&p, &frames, &stamps).map_err(|e| e.to_string())?;
    Ok(())
}

/// Map YAML and its image: the input is `yaml NUL image`.
fn map(data: &[u8], dir: &Path) -> Result<(), String> {
    let cut = data.iter().position(|&b| b == 0).unwrap_or(data.len());
    write(dir, "map.yaml", &data[..cut]);
    write(dir, "map.pgm", data.get(cut + 1..).unwrap_or_default());
    let m = hpps::planner::map::OccupancyMap::load(&dir.join("map.yaml")).map_err(e)?;
    let b = m.bounds();
    let _ = m.clearance(0.5 * (b[0] + b[2]), 0.5 * (b[1] + b[3]));
    Ok(())
}

/// Every target, by name.
pub const TARGETS: &[Target] = &[
    Target { name: "safetensors", run: safetensors },
    Target { name: "models", run: models },
    Target { name: "image", run: image },
    Target { name: "camera", run: camera },
    Target { name: "trolley", run: trolley },
    Target { name: "scenario", run: scenario },
    Target { name: "keypoints", run: keypoints },
    Target { name: "odometry", run: odometry },
    Target { name: "map", run: map },
];

pub fn target(name: &str) -> Option<&'static Target> {
    TARGETS.iter().find(|t| t.name == name)
}

pub const MAP_YAML: &str =
    "image: map.pgm\nresolution: 0.5\norigin: [0.0, 0.0, 0.0]\nnegate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.196\n";

/// A 40 x 12 binary PGM, free inside a wall (20 m x 6 m at 0.5 m).
pub fn small_pgm() -> Vec<u8> {
    let (w, h) = (40, 12);
    let mut v = format!("P5\n# fuzz seed\n{w} {h}\n255\n").into_bytes();
    for r in 0..h {
        for c in 0..w {
            v.push(if r == 0 || c == 0 || r == h - 1 || c == w - 1 { 0 } else { 254 });
        }
    }
    v
}

/// SplitMix64.
pub struct Rng(pub u64);

impl Rng {
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    pub fn below(&mut self, n: usize) -> usize {
        if n == 0 {
            0
        } else {
            (self.next_u64() % n as u64) as usize
        }
    }
}

const TOKENS: &[&[u8]] = &[
    b"0",
    b"-1",
    b"1e308",
    b"-1e308",
    b"1e-320",
    b"nan",
    b"inf",
    b"-inf",
    b"NaN",
    b"1e999",
    b"4294967295",
    b"18446744073709551616",
    b"9007199254740993",
    b"\"",
    b"[",
    b"]",
    b"{",
    b"}",
    b"=",
    b",",
    b":",
    b"\n",
    b"[[",
    b"null",
    b"true",
    b"\"a\"",
    b"[]",
    b"{}",
    b"\xff\xfe",
    b"\x00",
    b"# c\n",
    b"\"F16\"",
    b"\"BF16\"",
    b"\"I64\"",
    b"\"F64\"",
    b"\"U8\"",
    b"\"shape\"",
    b"\"data_offsets\"",
    b"\"dtype\"",
    b"\"__metadata__\"",
];

const INTS: &[u64] = &[0, 1, 2, 7, 8, 255, 256, 65535, 0x7fff_ffff, 0xffff_ffff, 0x1_0000_0000, u64::MAX, 1 << 40];

/// One to four stacked mutations of `input`, with `other` for splicing; at most `max_len` bytes.
pub fn mutate(rng: &mut Rng, input: &[u8], other: &[u8], max_len: usize) -> Vec<u8> {
    let mut v = input.to_vec();
    for _ in 0..1 + rng.below(4) {
        let len = v.len();
        match rng.below(10) {
            0 if len > 0 => {
                let i = rng.below(len);
                v[i] ^= 1 << rng.below(8);
            }
            1 if len > 0 => {
                let i = rng.below(len);
                v[i] = rng.next_u64() as u8;
            }
            2 if len > 0 => {
                let (a, n) = (rng.below(len), 1 + rng.below(16.min(len)));
                v.drain(a..(a + n).min(len));
            }
            3 => {
                let a = rng.below(len + 1);
                let n = 1 + rng.below(8);
                let bytes: Vec<u8> = (0..n).map(|_| rng.next_u64() as u8).collect();
                v.splice(a..a, bytes);
            }
            4 if len > 0 => {
                let (a, n) = (rng.below(len), 1 + rng.below(64));
                let chunk = v[a..(a + n).min(len)].to_vec();
                let at = rng.below(len + 1);
                v.splice(at..at, chunk);
            }
            5 if !other.is_empty() => {
                let (a, n) = (rng.below(other.len()), 1 + rng.below(256));
                let chunk = other[a..(a + n).min(other.len())].to_vec();
                let at = rng.below(len + 1);
                let cut = (at + rng.below(chunk.len() + 1)).min(len);
                v.splice(at..cut, chunk);
            }
            6 | 7 => {
                // Replace a number (or any spot) by an interesting token.
                let tok = TOKENS[rng.below(TOKENS.len())];
                let at = rng.below(len + 1);
                let mut end = at;
                while end < len && (v[end].is_ascii_digit() || b".-+eE".contains(&v[end])) {
                    end += 1;
                }
                v.splice(at..end, tok.iter().copied());
            }
            8 if len >= 8 => {
                // An interesting little-endian integer (lengths, offsets).
                let x = INTS[rng.below(INTS.len())].wrapping_add(rng.below(3) as u64).wrapping_sub(1);
                let w = [1usize, 2, 4, 8][rng.below(4)];
                let at = rng.below(len - w + 1);
                v[at..at + w].copy_from_slice(&x.to_le_bytes()[..w]);
            }
            _ if len > 1 => {
                let cut = rng.below(len);
                v.truncate(cut.max(1));
            }
            _ => v.push(rng.next_u64() as u8),
        }
    }
    v.truncate(max_len);
    v
}

/// An error message with its numbers and paths blurred: the "kind" of outcome.
pub fn signature(r: &Result<(), String>) -> String {
    match r {
        Ok(()) => "ok".into(),
        Err(m) => m.chars().filter(|c| !c.is_ascii_digit()).take(80).collect(),
    }
}

/// The seed inputs of a target: the files of its corpus folder, sorted by name.
pub fn corpus(dir: &Path) -> Vec<(String, Vec<u8>)> {
    let mut v: Vec<(String, Vec<u8>)> = std::fs::read_dir(dir)
        .map(|rd| {
            rd.filter_map(|e| e.ok())
                .filter(|e| e.path().is_file())
                .map(|e| (e.file_name().to_string_lossy().into_owned(), std::fs::read(e.path()).unwrap_or_default()))
                .collect()
        })
        .unwrap_or_default();
    v.sort();
    v
}

/// CPU time of the calling thread, ns, at the kernel's 10 ms tick (Linux /proc; wall time
/// elsewhere). The machine the campaigns run on is shared, so a slow execution is judged by its
/// own CPU time, not by how long it waited for a core.
pub fn thread_cpu_ns() -> u64 {
    let ticks = std::fs::read_to_string("/proc/thread-self/stat").ok().and_then(|s| {
        let rest = &s[s.rfind(')')? + 1..];
        let f: Vec<&str> = rest.split_whitespace().collect();
        Some(f.get(11)?.parse::<u64>().ok()? + f.get(12)?.parse::<u64>().ok()?)
    });
    match ticks {
        Some(t) => t * 10_000_000,
        None => {
            static EPOCH: std::sync::OnceLock<std::time::Instant> = std::sync::OnceLock::new();
            EPOCH.get_or_init(std::time::Instant::now).elapsed().as_nanos() as u64
        }
    }
}

/// A scratch folder in memory where there is one (/dev/shm), else in the temporary folder.
pub fn scratch_dir(tag: &str) -> PathBuf {
    let shm = Path::new("/dev/shm");
    let base = if shm.is_dir() { shm.to_path_buf() } else { std::env::temp_dir() };
    let d = base.join(format!("hpps-fuzz-{tag}-{}", std::process::id()));
    std::fs::create_dir_all(&d).expect("scratch folder");
    d
}

/// What a campaign found.
#[derive(Debug, Default)]
pub struct Report {
    pub execs: u64,
    pub crashes: Vec<(String, Vec<u8>)>,
    /// CPU time of the slowest execution, ms.
    pub slowest_ms: f64,
    pub slowest: Vec<u8>,
    pub pool: usize,
    pub outcomes: usize,
}

/// Runs `target` on every seed, then `iters` mutations; `on_exec(input)` is called before each
/// execution (the watchdog uses it); `progress` prints a line every 25,000. Panics are caught
/// and recorded with their input.
pub fn campaign(
    target: &Target,
    seeds: &[Vec<u8>],
    iters: u64,
    seed: u64,
    scratch: &Path,
    progress: bool,
    on_exec: &mut dyn FnMut(&[u8]),
) -> Report {
    let mut rng = Rng(seed ^ 0x5EED);
    let max_len = seeds.iter().map(Vec::len).max().unwrap_or(64).saturating_mul(2).clamp(256, 1 << 20);
    let mut pool: Vec<Vec<u8>> = if seeds.is_empty() { vec![vec![]] } else { seeds.to_vec() };
    let mut seen: HashSet<String> = HashSet::new();
    let mut report = Report::default();
    let mut exec = |data: &[u8], report: &mut Report| -> Option<String> {
        on_exec(data);
        let t = thread_cpu_ns();
        let r = std::panic::catch_unwind(AssertUnwindSafe(|| (target.run)(data, scratch)));
        let ms = thread_cpu_ns().saturating_sub(t) as f64 * 1e-6;
        report.execs += 1;
        if ms > report.slowest_ms {
            report.slowest_ms = ms;
            report.slowest = data.to_vec();
        }
        match r {
            Ok(r) => Some(signature(&r)),
            Err(p) => {
                let msg = p
                    .downcast_ref::<String>()
                    .cloned()
                    .or_else(|| p.downcast_ref::<&str>().map(|s| s.to_string()))
                    .unwrap_or_default();
                report.crashes.push((msg, data.to_vec()));
                None
            }
        }
    };
    for s in seeds {
        if let Some(sig) = exec(s, &mut report) {
            seen.insert(sig);
        }
    }
    let t0 = std::time::Instant::now();
    for k in 0..iters {
        if progress && k > 0 && k % 25_000 == 0 {
            eprintln!(
                "{}: {} execs, {:.0} s, {} crashes, slowest {:.1} ms CPU, pool {}",
                target.name,
                report.execs,
                t0.elapsed().as_secs_f64(),
                report.crashes.len(),
                report.slowest_ms,
                pool.len()
            );
        }
        let a = &pool[rng.below(pool.len())];
        let b = &pool[rng.below(pool.len())];
        let input = mutate(&mut rng, a, b, max_len);
        if let Some(sig) = exec(&input, &mut report) {
            if seen.insert(sig) && pool.len() < 4096 {
                pool.push(input);
            }
        }
    }
    report.pool = pool.len();
    report.outcomes = seen.len();
    report
}
