//! Compiled executables per input shape, and batch splitting.
//!
//! A network's graph depends on the batch and the input size, so the runner compiles one
//! [`Executable`] per (N, H, W) on first use and keeps it: later calls with the same shape
//! allocate nothing. When a batch needs a tensor larger than the adapter's largest storage
//! binding, the runner splits the batch and concatenates the results, so big batches work
//! on devices with small limits; a single image that does not fit is a clear error.
use hpps_runtime::{Error, Executable, Gpu, Graph, HostTensor, Result, Shape};
use std::collections::HashMap;
use std::sync::Arc;

/// Builds the graph for an input shape; `intermediates` adds the named activations as outputs.
pub type BuildFn = Box<dyn Fn(Shape, bool) -> Result<Graph>>;

/// Runs a network's graph on input batches of any shape: compiles and caches one
/// [`Executable`] per shape and splits batches that do not fit the device.
pub struct Runner {
    gpu: Arc<Gpu>,
    build: BuildFn,
    cache: HashMap<(usize, usize, usize, bool), Executable>,
    input: &'static str,
}

impl Runner {
    /// A runner for graphs from `build`, whose input tensor is named `input`.
    pub fn new(gpu: &Arc<Gpu>, input: &'static str, build: BuildFn) -> Runner {
        Runner { gpu: gpu.clone(), build, cache: HashMap::new(), input }
    }

    /// The device it runs on.
    pub fn gpu(&self) -> &Arc<Gpu> {
        &self.gpu
    }

    /// The executable for this shape, compiled (and warmed up) on first use.
    pub fn executable(&mut self, s: Shape, intermediates: bool) -> Result<&Executable> {
        let key = (s.n, s.h, s.w, intermediates);
        if !self.cache.contains_key(&key) {
            let mut graph = (self.build)(s, intermediates)?;
            self.gpu.tune(&mut graph)?;
            let exe = Executable::compile(&self.gpu, graph)?;
            self.cache.insert(key, exe);
        }
        Ok(&self.cache[&key])
    }

    /// Run on a [N, C, H, W] batch; returns each output by name with the batch concatenated.
    pub fn run(&mut self, images: &HostTensor, intermediates: bool) -> Result<Vec<(String, HostTensor)>> {
        if images.shape.len() != 4 {
            return Err(Error::invalid(format!("`{}` must be [N, C, H, W], got shape {:?}", self.input, images.shape)));
        }
        let s = Shape::new(images.shape[0], images.shape[1], images.shape[2], images.shape[3]);
        if s.n == 0 {
            return Err(Error::invalid(format!("`{}` has an empty batch", self.input)));
        }
        let input = self.input;
        match self.executable(s, intermediates) {
            Ok(exe) => exe.run(&[(input, &images.data)]),
            Err(Error::LimitExceeded { .. }) if s.n > 1 => {
                let half = s.n / 2;
                let per = images.data.len() / s.n;
                let a = HostTensor::new(vec![half, s.c, s.h, s.w], images.data[..half * per].to_vec());
                let b = HostTensor::new(vec![s.n - half, s.c, s.h, s.w], images.data[half * per..].to_vec());
                let ra = self.run(&a, intermediates)?;
                let rb = self.run(&b, intermediates)?;
                Ok(concat_batches(ra, rb))
            }
            Err(e) => Err(e),
        }
    }
}

/// Concatenate two runs' outputs along dimension 0.
pub fn concat_batches(a: Vec<(String, HostTensor)>, b: Vec<(String, HostTensor)>) -> Vec<(String, HostTensor)> {
    a.into_iter()
        .zip(b)
        .map(|((name, mut ta), (_, tb))| {
            ta.shape[0] += tb.shape[0];
            ta.data.extend_from_slice(&tb.data);
            (name, ta)
        })
        .collect()
}
