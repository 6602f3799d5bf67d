//! Optional one-time autotune of each convolution layer's algorithm, cached on disk.
//!
//! The rule in `conv_algo` is right for the adapters it was measured on; a user's device may
//! differ. With autotune on (`--autotune`, `HPPS_AUTOTUNE=1`), compiling a graph times every
//! algorithm that applies to each new layer shape on this adapter (timestamp queries,
//! median of 3), keeps the fastest, and records it in a JSON file keyed by adapter, driver
//! and hpps version, so the cost is paid once per device. A file that cannot be read is
//! left untouched: tuning then lives in memory for this process only, with a warning.
use crate::conv_algo::{self, ConvAlgo, ConvKey};
use crate::device::Gpu;
use crate::error::{Error, Result};
use crate::executor::Executable;
use crate::graph::{Graph, Shape};
use crate::layers::{Act, Conv2d};
use crate::weights::HostTensor;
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
        let mut t = Tuner {
            path,
            device,
            table: HashMap::new(),
            writable: true,
            measured: 0,
            reused: 0,
        };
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

/// Seconds one dispatch of `algo` takes on layer `key` (median of 3), on a one-layer graph
/// built by `Graph::conv` (zero weights: speed does not depend on values) and rebound to `algo`.
fn time(gpu: &std::sync::Arc<Gpu>, key: &ConvKey, algo: ConvAlgo) -> Result<f64> {
    let u = |v: u32| v as usize;
    let conv = Conv2d {
        weight: HostTensor::new(
            vec![u(key.cout), u(key.cin), u(key.kh), u(key.kw)],
            vec![0.0; u(key.cout * key.cin * key.kh * key.kw)],
        ),
        bias: vec![0.0; u(key.cout)],
        stride: (u(key.sh), u(key.sw)),
        pad: (u(key.ph), u(key.pw)),
        dilation: (u(key.dh), u(key.dw)),
        act: Act::Silu,
    };
    let mut g = Graph::new(gpu.conv_variant());
    let x = g.input("x", Shape::new(u(key.n), u(key.cin), u(key.h), u(key.w)));
    let y = g.conv("tune", x, &conv, None, None)?;
    g.output("y", y);
    let (i, op) = g.conv_ops.first().cloned().ok_or_else(|| Error::invalid("internal: autotune graph has no conv"))?;
    g.ops[i] = conv_algo::dispatch("tune", &op, algo);
    let exe = Executable::compile_as_is(gpu, g)?;
    let mut t = vec![];
    for _ in 0..3 {
        t.push(match exe.profile()? {
            Some(ops) => ops[i].seconds,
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
    let lock = || tuner.lock().unwrap_or_else(|e| e.into_inner());
    let tiled_fits = gpu.summary.tiled_fits();
    let mut measured = 0;
    for (i, op) in &graph.conv_ops {
        let cands: Vec<ConvAlgo> =
            ConvAlgo::ALL.into_iter().filter(|a| a.applies(&op.key, gpu.subgroup8, tiled_fits)).collect();
        if cands.len() < 2 {
            continue;
        }
        let id = op.key.id();
        let known = {
            let mut t = lock();
            let a = t.table.get(&id).copied().filter(|a| cands.contains(a));
            t.reused += a.is_some() as usize;
            a
        };
        let best = match known {
            Some(a) => a,
            None => {
                let mut best = (f64::INFINITY, cands[0]);
                for &a in &cands {
                    let t = time(gpu, &op.key, a)?;
                    if t < best.0 {
                        best = (t, a);
                    }
                }
                let mut t = lock();
                t.table.insert(id, best.1);
                t.measured += 1;
                measured += 1;
                best.1
            }
        };
        let label = graph.ops[*i].label.clone();
        graph.ops[*i] = conv_algo::dispatch(&label, op, best);
    }
    if measured > 0 {
        let t = lock();
        match t.save() {
            Ok(()) if t.writable => {
                eprintln!("autotune: {measured} new layer shapes measured, saved to {}", t.path.display())
            }
            Ok(()) => eprintln!("autotune: {measured} new layer shapes measured (kept in memory)"),
            Err(e) => eprintln!("hpps: could not save the autotune cache: {e}"),
        }
    }
    Ok(())
}
