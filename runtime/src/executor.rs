//! Turning a [`Graph`] into GPU objects once, and running it.
//!
//! `compile` plans activation memory by liveness (a buffer is reused as soon as the last
//! reader of its tensor has run) in slots of the device's shared [`Arena`], uploads the constants, writes every op's uniforms into
//! one buffer, creates all bind groups and pipelines, and runs one warm-up pass so that
//! drivers that compile lazily (lavapipe JIT-compiles on first dispatch) do it at load.
//! `run` then allocates nothing: it writes the inputs, records every dispatch into one
//! compute pass of one command encoder, submits once and reads the outputs back.
use crate::arena::{storage_buffer, Arena};
use crate::device::Gpu;
use crate::error::{Error, Result};
use crate::graph::{Bind, Graph, Shape, TensorId};
use crate::kernels::{Kernel, WeightFormat};
use crate::weights::HostTensor;
use std::collections::HashMap;
use std::sync::{Arc, Mutex};

struct Recorded {
    pipeline: Arc<wgpu::ComputePipeline>,
    layout: wgpu::BindGroupLayout,
    binds: Vec<(u32, Bind)>,
    /// Byte range of this op's parameters in the uniform buffer.
    params: (u64, u64),
    groups: [u32; 3],
    label: String,
    flops: f64,
}

/// Where a tensor lives: an arena slot, or a buffer of this executable's own (inputs).
#[derive(Clone, Copy)]
enum Loc {
    Arena(usize),
    Private(usize),
}

struct OutputCopy {
    name: String,
    shape: Vec<usize>,
    /// (source buffer, source offset, staging offset, bytes) per contiguous run.
    runs: Vec<(Loc, u64, u64, u64)>,
    staging_offset: u64,
    numel: usize,
}

/// GPU time of one op from timestamp queries.
#[derive(Clone, Debug)]
pub struct OpTiming {
    pub label: String,
    pub seconds: f64,
    pub flops: f64,
}

/// A compiled graph, ready to run.
pub struct Executable {
    gpu: Arc<Gpu>,
    private: Vec<wgpu::Buffer>,
    /// Buffer and root of every tensor.
    tensor_buf: Vec<Loc>,
    tensor_shape: Vec<Shape>,
    consts: Vec<wgpu::Buffer>,
    dummy: wgpu::Buffer,
    uniforms: wgpu::Buffer,
    ops: Vec<Recorded>,
    /// Bind groups for the arena generation they were made for.
    bound: Mutex<(u64, Vec<wgpu::BindGroup>)>,
    inputs: HashMap<String, TensorId>,
    outputs: Vec<OutputCopy>,
    staging: wgpu::Buffer,
    staging_size: u64,
    /// Bytes of the activation slots this graph needs (its share of the arena, plus its
    /// inputs) and of constants (weights).
    pub activation_bytes: u64,
    /// Bytes of the input buffers (the part of `activation_bytes` outside the arena).
    pub input_bytes: u64,
    pub const_bytes: u64,
    /// Bytes of the largest set of tensors alive at once.
    pub peak_live_bytes: u64,
    pub flops: f64,
}

impl Executable {
    /// Compile `graph`; with autotune on, its convolutions first get the fastest algorithm
    /// for their shapes on this adapter.
    pub fn compile(gpu: &Arc<Gpu>, mut graph: Graph) -> Result<Executable> {
        crate::tune::apply(gpu, &mut graph)?;
        Self::compile_as_is(gpu, graph)
    }

    /// Compile with the algorithms the graph already has.
    pub(crate) fn compile_as_is(gpu: &Arc<Gpu>, graph: Graph) -> Result<Executable> {
        gpu.checked("compiling the graph", || Self::compile_unchecked(gpu, graph))
    }

    fn compile_unchecked(gpu: &Arc<Gpu>, graph: Graph) -> Result<Executable> {
        let device = &gpu.device;
        let limit = gpu.limits.max_storage_buffer_binding_size.min(gpu.limits.max_buffer_size);
        let nops = graph.ops.len();

        // Liveness of each root: first and last op that touches it.
        let nroots = graph.roots.len();
        let mut first = vec![usize::MAX; nroots];
        let mut last = vec![0usize; nroots];
        for (i, op) in graph.ops.iter().enumerate() {
            for t in op.reads.iter().chain(&op.writes) {
                let r = graph.tensors[t.0].root;
                first[r] = first[r].min(i);
                last[r] = last[r].max(i);
            }
        }
        for (_, t) in &graph.inputs {
            first[graph.tensors[t.0].root] = 0;
        }
        for (_, t) in &graph.outputs {
            let r = graph.tensors[t.0].root;
            last[r] = nops;
            first[r] = first[r].min(nops);
        }
        for (r, root) in graph.roots.iter().enumerate() {
            let bytes = root.numel() as u64 * 4;
            if first[r] != usize::MAX && bytes > limit {
                return Err(Error::LimitExceeded { bytes, limit });
            }
        }

        // Inputs get buffers of their own; the rest are assigned to slots greedily (best
        // fit, in op order).
        let mut private_of = vec![usize::MAX; nroots];
        let mut private = vec![];
        for (name, t) in &graph.inputs {
            let r = graph.tensors[t.0].root;
            if private_of[r] == usize::MAX {
                private_of[r] = private.len();
                private.push(storage_buffer(device, &format!("input {name}"), graph.roots[r].numel() as u64 * 4));
            }
        }
        let mut slot_size: Vec<u64> = vec![];
        let mut free: Vec<usize> = vec![];
        let mut root_slot = vec![usize::MAX; nroots];
        let mut by_first: Vec<Vec<usize>> = vec![vec![]; nops + 1];
        let mut by_last: Vec<Vec<usize>> = vec![vec![]; nops + 1];
        for r in 0..nroots {
            if first[r] != usize::MAX {
                by_first[first[r]].push(r);
                by_last[last[r]].push(r);
            }
        }
        let (mut live, mut peak) = (0u64, 0u64);
        for i in 0..=nops {
            for &r in &by_first[i] {
                let need = graph.roots[r].numel() as u64 * 4;
                live += need;
                if private_of[r] != usize::MAX {
                    continue;
                }
                let fit = free
                    .iter()
                    .enumerate()
                    .filter(|(_, &s)| slot_size[s] >= need)
                    .min_by_key(|(_, &s)| slot_size[s])
                    .map(|(k, _)| k)
                    .or_else(|| free.iter().enumerate().max_by_key(|(_, &s)| slot_size[s]).map(|(k, _)| k));
                let slot = match fit {
                    Some(k) => free.swap_remove(k),
                    None => {
                        slot_size.push(0);
                        slot_size.len() - 1
                    }
                };
                slot_size[slot] = slot_size[slot].max(need);
                root_slot[r] = slot;
            }
            peak = peak.max(live);
            for &r in &by_last[i] {
                live -= graph.roots[r].numel() as u64 * 4;
                if private_of[r] == usize::MAX {
                    free.push(root_slot[r]);
                }
            }
        }
        let arena_slot = gpu.arena().lease(device, &slot_size);
        let input_bytes: u64 = private.iter().map(|b| b.size()).sum();
        let activation_bytes = slot_size.iter().map(|s| s.max(&16).div_ceil(16) * 16).sum::<u64>() + input_bytes;

        // Convolution kernels take the device's weight format; their weights (binding 1)
        // are converted to match here, so graphs stay precision-agnostic.
        let wfmt = gpu.weight_format();
        let mut half = vec![false; graph.consts.len()];
        let kernels: Vec<Kernel> = graph
            .ops
            .iter()
            .map(|op| {
                let k = op.kernel.with_weights(wfmt);
                if k.weight_format().is_some_and(|f| f != WeightFormat::F32) {
                    for (b, bind) in &op.binds {
                        if let (1, Bind::Const(c)) = (b, bind) {
                            half[*c] = true;
                        }
                    }
                }
                k
            })
            .collect();
        let consts: Vec<wgpu::Buffer> = graph
            .consts
            .iter()
            .enumerate()
            .map(|(i, c)| {
                let bytes: Vec<u8> = if half[i] {
                    c.iter().flat_map(|v| half::f16::from_f32(*v).to_le_bytes()).collect()
                } else {
                    bytemuck::cast_slice(c).to_vec()
                };
                let b = storage_buffer(device, &format!("const{i}"), bytes.len() as u64);
                gpu.queue.write_buffer(&b, 0, &bytes);
                b
            })
            .collect();
        let const_bytes = consts.iter().map(|b| b.size()).sum();
        let dummy = storage_buffer(device, "dummy", 16);

        // One uniform buffer, one aligned slot per op.
        let align = gpu.limits.min_uniform_buffer_offset_alignment.max(16) as u64;
        let slot_of = |op: &crate::graph::Dispatch| (op.params.len() as u64 * 4).div_ceil(align) * align;
        let total: u64 = graph.ops.iter().map(slot_of).sum::<u64>().max(align);
        let uniforms = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("uniforms"),
            size: total,
            usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let mut offsets = Vec::with_capacity(nops);
        let mut off = 0u64;
        let mut bytes = vec![0u8; total as usize];
        for op in &graph.ops {
            offsets.push(off);
            let b: &[u8] = bytemuck::cast_slice(&op.params);
            bytes[off as usize..off as usize + b.len()].copy_from_slice(b);
            off += slot_of(op);
        }
        gpu.queue.write_buffer(&uniforms, 0, &bytes);

        let tensor_buf: Vec<Loc> = graph
            .tensors
            .iter()
            .map(|t| match private_of[t.root] {
                usize::MAX => Loc::Arena(arena_slot.get(root_slot[t.root]).copied().unwrap_or(0)),
                k => Loc::Private(k),
            })
            .collect();
        let mut ops = Vec::with_capacity(nops);
        for (i, (op, &kernel)) in graph.ops.iter().zip(&kernels).enumerate() {
            if kernel.needs_subgroups() && !gpu.subgroup8 {
                return Err(Error::invalid(format!("{}: the subgroup kernel needs subgroups of 8 or more", op.label)));
            }
            if kernel.needs_f16() && !gpu.features.contains(wgpu::Features::SHADER_F16) {
                return Err(Error::invalid(format!("{}: f16 arithmetic needs the shader-f16 feature", op.label)));
            }
            let pipeline = gpu.pipelines.get(device, kernel, op.entry);
            let layout = pipeline.get_bind_group_layout(0);
            ops.push(Recorded {
                pipeline,
                layout,
                binds: op.binds.clone(),
                params: (offsets[i], op.params.len() as u64 * 4),
                groups: op.groups,
                label: op.label.clone(),
                flops: op.flops,
            });
        }

        // Output readback plan: one staging buffer for all outputs.
        let mut outputs = vec![];
        let mut staging_size = 0u64;
        for (name, t) in &graph.outputs {
            let info = &graph.tensors[t.0];
            let root = &graph.roots[info.root];
            let s = info.shape;
            let numel = if root.flat > 0 { root.flat } else { s.numel() };
            let shape = if root.flat > 0 { flat_shape(s) } else { s.dims() };
            let mut runs = vec![];
            let start = staging_size;
            if root.flat > 0 || (info.coff == 0 && s.c == root.ctot) {
                runs.push((tensor_buf[t.0], 0, start, numel as u64 * 4));
            } else {
                let plane = (s.h * s.w) as u64 * 4;
                for b in 0..s.n {
                    let src = ((b * root.ctot + info.coff) as u64) * plane;
                    runs.push((tensor_buf[t.0], src, start + b as u64 * s.c as u64 * plane, s.c as u64 * plane));
                }
            }
            staging_size += numel as u64 * 4;
            outputs.push(OutputCopy {
                name: name.clone(),
                shape,
                runs,
                staging_offset: start,
                numel,
            });
        }
        let staging = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("staging"),
            size: staging_size.max(16),
            usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });

        let exe = Executable {
            gpu: gpu.clone(),
            private,
            tensor_buf,
            tensor_shape: graph.tensors.iter().map(|t| t.shape).collect(),
            consts,
            dummy,
            uniforms,
            ops,
            bound: Mutex::new((u64::MAX, vec![])),
            inputs: graph.inputs.iter().cloned().collect(),
            outputs,
            staging,
            staging_size,
            activation_bytes,
            input_bytes,
            const_bytes,
            peak_live_bytes: peak,
            flops: graph.flops(),
        };
        // Warm-up: every pipeline is dispatched once now, not on the first frame.
        exe.submit(|_| {}, false)?;
        gpu.wait()?;
        Ok(exe)
    }

    pub fn gpu(&self) -> &Arc<Gpu> {
        &self.gpu
    }

    /// The buffer behind input `name`, for pre-processing kernels that write into it.
    pub fn input_buffer(&self, name: &str) -> Result<&wgpu::Buffer> {
        let t = self.input_id(name)?;
        match self.tensor_buf[t.0] {
            Loc::Private(k) => Ok(&self.private[k]),
            Loc::Arena(_) => Err(Error::invalid(format!("internal: input `{name}` is not in its own buffer"))),
        }
    }

    fn buffer<'a>(&'a self, arena: &'a Arena, loc: Loc) -> &'a wgpu::Buffer {
        match loc {
            Loc::Arena(k) => arena.buffer(k),
            Loc::Private(k) => &self.private[k],
        }
    }

    /// Bind groups for the arena as it is now (made again only after the arena grew).
    fn bind_groups<'a>(&self, arena: &Arena, bound: &'a mut (u64, Vec<wgpu::BindGroup>)) -> &'a [wgpu::BindGroup] {
        if bound.0 != arena.generation {
            bound.1 = self
                .ops
                .iter()
                .map(|op| {
                    let entries: Vec<wgpu::BindGroupEntry> = op
                        .binds
                        .iter()
                        .map(|(binding, b)| {
                            let resource = match b {
                                Bind::Tensor(t) => self.buffer(arena, self.tensor_buf[t.0]).as_entire_binding(),
                                Bind::Const(c) => self.consts[*c].as_entire_binding(),
                                Bind::Dummy => self.dummy.as_entire_binding(),
                                Bind::Params => wgpu::BindingResource::Buffer(wgpu::BufferBinding {
                                    buffer: &self.uniforms,
                                    offset: op.params.0,
                                    size: wgpu::BufferSize::new(op.params.1),
                                }),
                            };
                            wgpu::BindGroupEntry { binding: *binding, resource }
                        })
                        .collect();
                    self.gpu.device.create_bind_group(&wgpu::BindGroupDescriptor {
                        label: Some(&op.label),
                        layout: &op.layout,
                        entries: &entries,
                    })
                })
                .collect();
            bound.0 = arena.generation;
        }
        &bound.1
    }

    fn input_id(&self, name: &str) -> Result<TensorId> {
        self.inputs.get(name).copied().ok_or_else(|| Error::invalid(format!("the graph has no input `{name}`")))
    }

    pub fn input_shape(&self, name: &str) -> Result<Shape> {
        Ok(self.tensor_shape[self.input_id(name)?.0])
    }

    /// Copy host data into input `name`.
    pub fn write_input(&self, name: &str, data: &[f32]) -> Result<()> {
        let t = self.input_id(name)?;
        let s = self.tensor_shape[t.0];
        if data.len() != s.numel() {
            return Err(Error::invalid(format!(
                "input `{name}` needs {} values for shape {:?}, got {}",
                s.numel(),
                s.dims(),
                data.len()
            )));
        }
        self.gpu.queue.write_buffer(self.input_buffer(name)?, 0, bytemuck::cast_slice(data));
        Ok(())
    }

    fn record(&self, pass: &mut wgpu::ComputePass<'_>, op: &Recorded, group: &wgpu::BindGroup) {
        pass.set_pipeline(&op.pipeline);
        pass.set_bind_group(0, group, &[]);
        pass.dispatch_workgroups(op.groups[0], op.groups[1], op.groups[2]);
    }

    fn submit(&self, prelude: impl FnOnce(&mut wgpu::CommandEncoder), readback: bool) -> Result<()> {
        let arena = self.gpu.arena();
        let mut bound = self.bound.lock().unwrap_or_else(|e| e.into_inner());
        let groups = self.bind_groups(&arena, &mut bound);
        let mut enc =
            self.gpu.device.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("forward") });
        prelude(&mut enc);
        {
            let mut pass =
                enc.begin_compute_pass(&wgpu::ComputePassDescriptor { label: Some("forward"), timestamp_writes: None });
            for (op, g) in self.ops.iter().zip(groups) {
                self.record(&mut pass, op, g);
            }
        }
        if readback {
            for o in &self.outputs {
                for &(loc, src, dst, bytes) in &o.runs {
                    enc.copy_buffer_to_buffer(self.buffer(&arena, loc), src, &self.staging, dst, bytes);
                }
            }
        }
        self.gpu.queue.submit([enc.finish()]);
        Ok(())
    }

    fn read_staging(&self) -> Result<Vec<(String, HostTensor)>> {
        let slice = self.staging.slice(..self.staging_size.max(16));
        let (tx, rx) = std::sync::mpsc::channel();
        slice.map_async(wgpu::MapMode::Read, move |r| {
            let _ = tx.send(r);
        });
        self.gpu.wait()?;
        rx.recv().map_err(|e| Error::Gpu(e.to_string()))?.map_err(|e| Error::Gpu(format!("readback failed: {e}")))?;
        let mut out = Vec::with_capacity(self.outputs.len());
        {
            let view = slice.get_mapped_range().map_err(|e| Error::Gpu(format!("readback: {e}")))?;
            for o in &self.outputs {
                let start = o.staging_offset as usize;
                let bytes = &view[start..start + o.numel * 4];
                let data: Vec<f32> = bytemuck::pod_collect_to_vec(bytes);
                out.push((o.name.clone(), HostTensor::new(o.shape.clone(), data)));
            }
        }
        self.staging.unmap();
        Ok(out)
    }

    /// Run once with the given inputs; returns every output, by name.
    pub fn run(&self, inputs: &[(&str, &[f32])]) -> Result<Vec<(String, HostTensor)>> {
        for (name, data) in inputs {
            self.write_input(name, data)?;
        }
        self.run_with(|_| {})
    }

    /// Run with a prelude recorded first into the same encoder (GPU pre-processing that
    /// fills the inputs), then read the outputs.
    pub fn run_with(&self, prelude: impl FnOnce(&mut wgpu::CommandEncoder)) -> Result<Vec<(String, HostTensor)>> {
        self.gpu.checked("running the graph", || self.submit(prelude, true))?;
        self.read_staging()
    }

    /// Run once with one compute pass per op and timestamp queries around each; the
    /// outputs are not read back. `None` when the adapter has no timestamp queries.
    pub fn profile(&self) -> Result<Option<Vec<OpTiming>>> {
        if !self.gpu.has_timestamps() || self.ops.is_empty() {
            return Ok(None);
        }
        let device = &self.gpu.device;
        let n = self.ops.len().min(2048);
        let qs = device.create_query_set(&wgpu::QuerySetDescriptor {
            label: Some("op timestamps"),
            ty: wgpu::QueryType::Timestamp,
            count: (2 * n) as u32,
        });
        let bytes = (2 * n * 8) as u64;
        let resolve = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("ts resolve"),
            size: bytes,
            usage: wgpu::BufferUsages::QUERY_RESOLVE | wgpu::BufferUsages::COPY_SRC,
            mapped_at_creation: false,
        });
        let read = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("ts read"),
            size: bytes,
            usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let arena = self.gpu.arena();
        let mut bound = self.bound.lock().unwrap_or_else(|e| e.into_inner());
        let groups = self.bind_groups(&arena, &mut bound);
        let mut enc = device.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("profile") });
        for (i, (op, g)) in self.ops.iter().zip(groups).enumerate() {
            let tw = (i < n).then(|| wgpu::ComputePassTimestampWrites {
                query_set: &qs,
                beginning_of_pass_write_index: Some((2 * i) as u32),
                end_of_pass_write_index: Some((2 * i + 1) as u32),
            });
            let mut pass =
                enc.begin_compute_pass(&wgpu::ComputePassDescriptor { label: Some(&op.label), timestamp_writes: tw });
            self.record(&mut pass, op, g);
        }
        enc.resolve_query_set(&qs, 0..(2 * n) as u32, &resolve, 0);
        enc.copy_buffer_to_buffer(&resolve, 0, &read, 0, bytes);
        self.gpu.queue.submit([enc.finish()]);
        drop((bound, arena));
        let slice = read.slice(..);
        let (tx, rx) = std::sync::mpsc::channel();
        slice.map_async(wgpu::MapMode::Read, move |r| {
            let _ = tx.send(r);
        });
        self.gpu.wait()?;
        rx.recv().map_err(|e| Error::Gpu(e.to_string()))?.map_err(|e| Error::Gpu(e.to_string()))?;
        let period = self.gpu.queue.get_timestamp_period() as f64 * 1e-9;
        let ticks: Vec<u64> = bytemuck::pod_collect_to_vec(
            &slice.get_mapped_range().map_err(|e| Error::Gpu(format!("timestamps: {e}")))?,
        );
        read.unmap();
        Ok(Some(
            self.ops[..n]
                .iter()
                .enumerate()
                .map(|(i, op)| OpTiming {
                    label: op.label.clone(),
                    seconds: ticks[2 * i + 1].saturating_sub(ticks[2 * i]) as f64 * period,
                    flops: op.flops,
                })
                .collect(),
        ))
    }

    pub fn num_ops(&self) -> usize {
        self.ops.len()
    }
}

fn flat_shape(s: Shape) -> Vec<usize> {
    // Flat roots: pred [n, a, no] (stored as c = a, h = no) and keypoints [n, k, 3].
    vec![s.n, s.c, s.h]
}
