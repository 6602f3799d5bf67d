//! Autotune: each convolution layer's algorithm measured on this adapter, once per shape,
//! and cached on disk.
//!
//! The rule in `conv_algo` is right for the adapters it was measured on; a user's device may
//! differ. [`Tuner::tune`] times every algorithm that applies to each new layer shape of a
//! graph (timestamp queries, median of 3), Winograd included, binds the fastest, and records
//! it in a JSON file keyed by adapter, driver and hpps version, so the cost is paid once per
//! device. It is a step of its own, before `Executable::compile`; a device can carry a tuner
//! ([`Gpu::set_tuner`]) so that every graph built for it can be tuned with [`Gpu::tune`].
//! A file that cannot be read is left untouched: tuning then lives in memory, and
//! [`TuneStats::problem`] says why.
use crate::conv_algo::{ConvAlgo, ConvKey};
use crate::device::Gpu;
use crate::error::Result;
use crate::executor::Executable;
use crate::graph::Graph;
use crate::ir::Shape;
use crate::layers::{Act, Conv2d};
use crate::weights::HostTensor;
use serde_json::{json, Map, Value};
use std::collections::HashMap;
use std::path::{Path, PathBuf};

const FORMAT: &str = "hpps-autotune-1";

/// The autotune table of one adapter and the cache file it is kept in.
pub struct Tuner {
    /// The cache file; `None` keeps the choices in memory.
    path: Option<PathBuf>,
    device: String,
    table: HashMap<String, ConvAlgo>,
    /// False when the file exists but is not ours to rewrite (unreadable or malformed).
    writable: bool,
    stats: TuneStats,
}

/// What a tuner has done so far.
#[derive(Clone, Debug, Default)]
pub struct TuneStats {
    /// The cache file, if the tuner has one.
    pub path: Option<PathBuf>,
    /// Layer shapes timed.
    pub measured: usize,
    /// Layers whose algorithm came from the cache.
    pub reused: usize,
    /// Why the cache file is not used or could not be written, if it is not or could not.
    pub problem: Option<String>,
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
    /// A tuner for `gpu`'s adapter, reading and updating the cache file `path` if given.
    pub fn open(gpu: &Gpu, path: Option<PathBuf>) -> Tuner {
        let mut t = Tuner {
            device: device_id(gpu),
            table: HashMap::new(),
            writable: true,
            stats: TuneStats { path: path.clone(), ..Default::default() },
            path,
        };
        let Some(path) = &t.path else { return t };
        match read(path) {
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
                t.stats.problem = Some(format!("autotune cache {e}; left as it is, tuning in memory only"));
                t.writable = false;
            }
        }
        t
    }

    /// What it has done so far.
    pub fn stats(&self) -> &TuneStats {
        &self.stats
    }

    /// Write this device's choices, keeping every other device's entries in the file.
    fn save(&self) -> std::result::Result<(), String> {
        let Some(path) = self.path.as_ref().filter(|_| self.writable) else { return Ok(()) };
        let mut root = match read(path)? {
            Some(v) => v,
            None => json!({"format": FORMAT, "devices": {}}),
        };
        let mine: Map<String, Value> =
            self.table.iter().map(|(k, a)| (k.clone(), Value::String(a.name().to_string()))).collect();
        if let Some(Value::Object(devs)) = root.get_mut("devices") {
            devs.insert(self.device.clone(), Value::Object(mine));
        }
        if let Some(dir) = path.parent() {
            std::fs::create_dir_all(dir).map_err(|e| format!("{}: {e}", dir.display()))?;
        }
        let tmp = path.with_extension(format!("json.tmp{}", std::process::id()));
        let text = serde_json::to_string_pretty(&root).map_err(|e| e.to_string())?;
        std::fs::write(&tmp, text).map_err(|e| format!("{}: {e}", tmp.display()))?;
        std::fs::rename(&tmp, path).map_err(|e| format!("{}: {e}", path.display()))
    }

    /// Bind every convolution of `graph` to the fastest algorithm for its shape on `gpu`,
    /// timing the shapes not in the cache, and save the cache if anything was timed.
    pub fn tune(&mut self, gpu: &std::sync::Arc<Gpu>, graph: &mut Graph) -> Result<()> {
        let tiled_fits = gpu.summary.tiled_fits();
        let mut measured = 0;
        for (i, key) in graph.conv_keys().iter().enumerate() {
            let cands: Vec<ConvAlgo> =
                ConvAlgo::ALL.into_iter().filter(|a| a.applies(key, gpu.subgroup8, tiled_fits)).collect();
            if cands.len() < 2 {
                continue;
            }
            let id = key.id();
            let best = match self.table.get(&id).copied().filter(|a| cands.contains(a)) {
                Some(a) => {
                    self.stats.reused += 1;
                    a
                }
                None => {
                    let mut best = (f64::INFINITY, cands[0]);
                    for &a in &cands {
                        let t = time(gpu, key, a)?;
                        if t < best.0 {
                            best = (t, a);
                        }
                    }
                    self.table.insert(id, best.1);
                    self.stats.measured += 1;
                    measured += 1;
                    best.1
                }
            };
            graph.set_conv_algo(i, best)?;
        }
        if measured > 0 {
            if let Err(e) = self.save() {
                self.stats.problem = Some(format!("could not save the autotune cache: {e}"));
            }
        }
        Ok(())
    }
}

/// The key that separates one device's entries from another's.
pub(crate) fn device_id(gpu: &Gpu) -> String {
    let s = &gpu.summary;
    format!("{} | {} | {} | hpps {}", s.name, s.backend, s.driver_info, env!("CARGO_PKG_VERSION"))
}

/// Seconds `algo` takes on layer `key` (median of 3), on a one-layer graph built by
/// `Graph::conv` (zero weights: speed does not depend on values) and bound to `algo`.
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
    g.set_conv_algo(0, algo)?;
    let exe = Executable::compile(gpu, g)?;
    let mut t = vec![];
    for _ in 0..3 {
        t.push(match exe.profile()? {
            // Every dispatch of the layer (Winograd has three).
            Some(ops) => ops.iter().map(|o| o.seconds).sum(),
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
