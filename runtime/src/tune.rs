//! Optional one-time autotune of each convolution layer's algorithm, cached on disk.
//!
//! The rule in `conv_algo` is right for the adapters it was measured on; a user's device may
//! differ. With autotune on (`--autotune`, `HPPS_AUTOTUNE=1`), compiling a graph times every
//! algorithm that applies to each new layer shape on this adapter (timestamp queries,
//! median of 3), keeps the fastest, and records it in a JSON file keyed by adapter, driver
//! and hpps version, so the cost is paid once per device. A file that cannot be read is
//! left untouched: tuning then lives in memory for this process only, with a warning.
use crate::conv_algo::{self, ConvAlgo, ConvKey, ConvOp};
use crate::device::Gpu;
use crate::error::Result;
use crate::executor::Executable;
use crate::graph::{Graph, Shape};
use serde_json::{json, Map, Value};
use std::collections::HashMap;
use std::path::{Path, PathBuf};

const FORMAT: &str = "hpps-autotune-1";

pub struct Tuner {
    path: PathBuf,
    device: String,
    table: HashMap<String, ConvAlgo>,
    /// False when the file exists but is not ours to rewrite (unreadable or malformed).
    writable: bool,
    pub(crate) measured: usize,
    pub(crate) reused: usize,
}

/// `$HPPS_CACHE_DIR`, else `$XDG_CACHE_HOME/hpps`, else `~/.cache/hpps`, else the temp dir.
pub fn default_path() -> PathBuf {
    let env = |k: &str| std::env::var_os(k).filter(|v| !v.is_empty()).map(PathBuf::from);
    let dir = env("HPPS_CACHE_DIR")
        .or_else(|| env("XDG_CACHE_HOME").map(|d| d.join("hpps")))
        .or_else(|| env("HOME").map(|d| d.join(".cache").join("hpps")))
        .unwrap_or_else(|| std::env::temp_dir().join("hpps"));
    dir.join("autotune.json")
}

fn read(path: &Path) -> std::result::Result<Option<Value>, String> {
    match std::fs::read_to_string(path) {
        Ok(text) => match serde_json::from_str::<Value>(&text) {
            Ok(v) if v.get("format").and_then(Value::as_str) == Some(FORMAT) => Ok(Some(v)),
            Ok(_) => Err(format!("{}: not an hpps autotune file (no \"format\": \"{FORMAT}\")", path.display())),
            Err(e) => Err(format!("{}: line {}, column {}: {e}", path.display(), e.line(), e.column())),
        },
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(None),
        Err(e) => Err(format!("{}: {e}", path.display())),
    }
}

impl Tuner {
    pub fn open(path: PathBuf, device: String) -> Tuner {
        let mut t = Tuner { path, device, table: HashMap::new(), writable: true, measured: 0, reused: 0 };
        match read(&t.path) {
            Ok(Some(v)) => {
                if let Some(Value::Object(m)) = v.get("devices").and_then(|d| d.get(&t.device)) {
                    for (k, a) in m {
                        if let Some(a) = a.as_str().and_then(ConvAlgo::parse) {
                            t.table.insert(k.clone(), a);
                        }
                    }
                }
            }
            Ok(None) => {}
            Err(e) => {
                eprintln!("hpps: autotune cache {e}; leaving it as it is and tuning in memory only");
                t.writable = false;
            }
        }
        t
    }

    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Write this device's choices, keeping every other device's entries in the file.
    fn save(&self) -> std::result::Result<(), String> {
        if !self.writable {
            return Ok(());
        }
        let mut root = match read(&self.path)? {
            Some(v) => v,
            None => json!({"format": FORMAT, "devices": {}}),
        };
        let mine: Map<String, Value> =
            self.table.iter().map(|(k, a)| (k.clone(), Value::String(a.name().to_string()))).collect();
        if let Some(Value::Object(devs)) = root.get_mut("devices") {
            devs.insert(self.device.clone(), Value::Object(mine));
        }
        if let Some(dir) = self.path.parent() {
            std::fs::create_dir_all(dir).map_err(|e| format!("{}: {e}", dir.display()))?;
        }
        let tmp = self.path.with_extension(format!("json.tmp{}", std::process::id()));
        let text = serde_json::to_string_pretty(&root).map_err(|e| e.to_string())?;
        std::fs::write(&tmp, text).map_err(|e| format!("{}: {e}", tmp.display()))?;
        std::fs::rename(&tmp, &self.path).map_err(|e| format!("{}: {e}", self.path.display()))
    }
}

/// The key that separates one device's entries from another's.
pub(crate) fn device_id(gpu: &Gpu) -> String {
    let s = &gpu.summary;
    format!("{} | {} | {} | hpps {}", s.name, s.backend, s.driver_info, env!("CARGO_PKG_VERSION"))
}

/// Seconds one dispatch of `algo` takes on layer `key` (median of 3).
fn time(gpu: &std::sync::Arc<Gpu>, key: &ConvKey, algo: ConvAlgo) -> Result<f64> {
    let (oh, ow) = key.out_size();
    let s = |n, c, h, w| Shape::new(n as usize, c as usize, h as usize, w as usize);
    let mut g = Graph::new(gpu.conv_variant());
    let x = g.input("x", s(key.n, key.cin, key.h, key.w));
    let y = g.tensor(s(key.n, key.cout, oh, ow));
    let cout4 = key.cout.div_ceil(4) as usize;
    let k = (key.cin * key.kh * key.kw) as usize;
    let op = ConvOp {
        key: *key,
        params: vec![
            key.n, key.cin, key.h, key.w, key.cout, oh, ow, k as u32, key.kh, key.kw, key.sh, key.sw, key.ph, key.pw,
            key.dh, key.dw, key.cin, 0, key.cout, 0, 0, 0, 2, 0,
        ],
        x,
        y,
        res: None,
        weights: g.add_const(vec![0.01; cout4 * k * 4]),
        bias: g.add_const(vec![0.0; cout4 * 4]),
        flops: 0.0,
    };
    g.ops.push(conv_algo::dispatch("tune", &op, algo));
    g.output("y", y);
    let exe = Executable::compile_as_is(gpu, g)?;
    let mut t = vec![];
    for _ in 0..3 {
        t.push(match exe.profile()? {
            Some(ops) => ops[0].seconds,
            None => {
                let t0 = std::time::Instant::now();
                exe.run(&[])?;
                t0.elapsed().as_secs_f64()
            }
        });
    }
    t.sort_by(f64::total_cmp);
    Ok(t[1])
}

/// Rebind every convolution of `graph` to the fastest algorithm for its shape on `gpu`.
pub(crate) fn apply(gpu: &std::sync::Arc<Gpu>, graph: &mut Graph) -> Result<()> {
    let Some(tuner) = gpu.tuner() else { return Ok(()) };
    let mut measured = 0;
    let convs = std::mem::take(&mut graph.conv_ops);
    for (i, op) in &convs {
        let cands: Vec<ConvAlgo> = ConvAlgo::ALL.into_iter().filter(|a| a.applies(&op.key, gpu.subgroup8, gpu.summary.tiled_fits())).collect();
        if cands.len() < 2 {
            continue;
        }
        let id = op.key.id();
        let known = tuner.lock().unwrap_or_else(|e| e.into_inner()).table.get(&id).copied();
        let best = match known {
            Some(a) if cands.contains(&a) => {
                tuner.lock().unwrap_or_else(|e| e.into_inner()).reused += 1;
                a
            }
            _ => {
                let mut best = (f64::INFINITY, cands[0]);
                for &a in &cands {
                    let t = time(gpu, &op.key, a)?;
                    if t < best.0 {
                        best = (t, a);
                    }
                }
                let mut tu = tuner.lock().unwrap_or_else(|e| e.into_inner());
                tu.table.insert(id, best.1);
                tu.measured += 1;
                measured += 1;
                best.1
            }
        };
        let label = graph.ops[*i].label.clone();
        graph.ops[*i] = conv_algo::dispatch(&label, op, best);
    }
    graph.conv_ops = convs;
    if measured > 0 {
        let tu = tuner.lock().unwrap_or_else(|e| e.into_inner());
        match tu.save() {
            Ok(()) if tu.writable => {
                eprintln!("autotune: {measured} new layer shapes measured, saved to {}", tu.path.display())
            }
            Ok(()) => eprintln!("autotune: {measured} new layer shapes measured (kept in memory)"),
            Err(e) => eprintln!("hpps: could not save the autotune cache: {e}"),
        }
    }
    Ok(())
}
