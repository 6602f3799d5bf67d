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
        let per = images.data.len() / s.n;
        let index: Vec<usize> = (0..s.n).collect();
        halve_on_limit(
            &index,
            &mut |part| {
                let (lo, hi) = (part[0], part[part.len() - 1] + 1);
                let exe = self.executable(Shape { n: hi - lo, ..s }, intermediates)?;
                exe.run(&[(input, &images.data[lo * per..hi * per])])
            },
            &concat_batches,
        )
    }
}

/// Runs `run` on the whole of `items`; when the device refuses it as too large
/// ([`Error::LimitExceeded`]), runs each half (recursively, down to single items, whose error
/// is then the answer) and joins the results in order. The one batch-splitting rule of every
/// network: image batches here, crops in the keypoint network, images in the detector.
pub fn halve_on_limit<T, R>(
    items: &[T],
    run: &mut dyn FnMut(&[T]) -> Result<R>,
    join: &dyn Fn(R, R) -> R,
) -> Result<R> {
    match run(items) {
        Err(Error::LimitExceeded { .. }) if items.len() > 1 => {
            let (a, b) = items.split_at(items.len() / 2);
            let ra = halve_on_limit(a, run, join)?;
            let rb = halve_on_limit(b, run, join)?;
            Ok(join(ra, rb))
        }
        r => r,
    }
}

/// Appends `b` to `a`: the join of per-item results for [`halve_on_limit`].
pub fn extend<R>(mut a: Vec<R>, b: Vec<R>) -> Vec<R> {
    a.extend(b);
    a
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

#[cfg(test)]
mod tests {
    use super::*;

    /// A fake device that takes at most 3 items per run: 7 items run as 1+2, 2, 2 in order, and
    /// one item over the limit is the error itself.
    #[test]
    fn batches_halve_until_they_fit_and_keep_their_order() {
        let items: Vec<u32> = (0..7).collect();
        let mut calls = vec![];
        let mut run = |part: &[u32]| -> Result<Vec<u32>> {
            calls.push(part.len());
            if part.len() > 3 {
                return Err(Error::LimitExceeded { bytes: part.len() as u64, limit: 3 });
            }
            Ok(part.iter().map(|x| x * 10).collect())
        };
        let out = halve_on_limit(&items, &mut run, &extend).unwrap();
        assert_eq!(out, vec![0, 10, 20, 30, 40, 50, 60]);
        assert_eq!(calls, vec![7, 3, 4, 2, 2]);
        let mut never = |_: &[u32]| -> Result<Vec<u32>> { Err(Error::LimitExceeded { bytes: 9, limit: 3 }) };
        assert!(matches!(halve_on_limit(&items[..1], &mut never, &extend), Err(Error::LimitExceeded { .. })));
        let mut other = |_: &[u32]| -> Result<Vec<u32>> { Err(Error::invalid("bad")) };
        assert!(halve_on_limit(&items, &mut other, &extend).is_err());
    }
}
