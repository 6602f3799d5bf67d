//! Turning a [`Graph`] into GPU objects once, and running it.
//!
//! `compile` plans activation memory by liveness (a buffer is reused as soon as the last
//! reader of its tensor has run) in slots of the device's shared `Arena`, uploads the constants, writes every op's uniforms into
//! one buffer, creates all bind groups and pipelines, and runs one warm-up pass so that
//! drivers that compile lazily (lavapipe JIT-compiles on first dispatch) do it at load.
//! `run` then allocates nothing: it writes the inputs, records every dispatch into one
//! compute pass of one command encoder, submits once and reads the outputs back.
use crate::arena::{storage_buffer, Arena};
use crate::device::Gpu;
use crate::error::{Error, Result};
use crate::graph::{Graph, Node};
use crate::ir::{Bind, Dispatch, Shape, TensorId};
use crate::ops::{conv2d, Kernel, WeightFormat};
use crate::plan::{MemoryPlan, Place};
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
    /// The op's label, as the graph named it.
    pub label: String,
    /// Time between the timestamps around its compute pass.
    pub seconds: f64,
    /// Floating-point operations of the op (a multiply-add counts 2), for GFLOP/s.
    pub flops: f64,
}

/// A compiled graph, ready to run.
pub struct Executable {
    gpu: Arc<Gpu>,
    private: Vec<wgpu::Buffer>,
    /// Buffer and root of every tensor.
    tensor_buf: Vec<Loc>,
    tensor_shape: Vec<Shape>,
    /// Constants some op binds (a convolution bound to Winograd leaves its packed weights out).
    consts: Vec<Option<wgpu::Buffer>>,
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
    /// Bytes of the uploaded constants (weights, biases) some op binds.
    pub const_bytes: u64,
    /// Bytes of the largest set of tensors alive at once.
    pub peak_live_bytes: u64,
    /// Floating-point operations of one run, the sum over its ops.
    pub flops: f64,
}

impl Executable {
    /// Compile `graph`: convolutions not bound yet (by [`crate::tune`] or
    /// [`Graph::set_conv_algo`]) get the device's rule; memory is planned, constants uploaded,
    /// pipelines created and every op dispatched once, so the first real run is not slower.
    pub fn compile(gpu: &Arc<Gpu>, graph: Graph) -> Result<Executable> {
        gpu.checked("compiling the graph", || Self::compile_unchecked(gpu, graph))
    }

    fn compile_unchecked(gpu: &Arc<Gpu>, mut graph: Graph) -> Result<Executable> {
        let device = &gpu.device;
        graph.lower(&gpu.options().conv);
        let plan = MemoryPlan::build(&graph);
        plan.check_limit(gpu.limits.max_storage_buffer_binding_size.min(gpu.limits.max_buffer_size))?;
        let ops: Vec<Dispatch> = graph
            .nodes
            .drain(..)
            .map(|n| match n {
                Node::Kernel(d) => d,
                Node::Conv(..) => unreachable!("lowered"),
            })
            .collect();

        let private: Vec<wgpu::Buffer> = graph
            .inputs
            .iter()
            .zip(&plan.inputs)
            .map(|((name, _), &bytes)| storage_buffer(device, &format!("input {name}"), bytes))
            .collect();
        let arena_slot = gpu.arena().lease(device, &plan.slots);
        let tensor_buf: Vec<Loc> = graph
            .tensors
            .iter()
            .map(|t| match plan.roots[t.root] {
                Place::Input(k) => Loc::Private(k),
                Place::Slot(s) => Loc::Arena(arena_slot[s]),
                // Never bound: no op touches it.
                Place::Unused => Loc::Arena(0),
            })
            .collect();

        let kernels: Vec<Kernel> = ops.iter().map(|op| op.kernel.with_weights(gpu.weight_format())).collect();
        let consts = upload_consts(gpu, &graph.consts, &ops, &kernels);
        let const_bytes = consts.iter().flatten().map(|b| b.size()).sum();
        let (uniforms, offsets) = upload_uniforms(gpu, &ops);

        let mut recorded = Vec::with_capacity(ops.len());
        for ((op, &kernel), &offset) in ops.iter().zip(&kernels).zip(&offsets) {
            if kernel.needs_subgroups() && !gpu.subgroup8 {
                return Err(Error::invalid(format!("{}: the subgroup kernel needs subgroups of 8 or more", op.label)));
            }
            if kernel.needs_f16() && !gpu.features.contains(wgpu::Features::SHADER_F16) {
                return Err(Error::invalid(format!("{}: f16 arithmetic needs the shader-f16 feature", op.label)));
            }
            let pipeline = gpu.pipelines.get(device, kernel, op.entry);
            let layout = pipeline.get_bind_group_layout(0);
            recorded.push(Recorded {
                pipeline,
                layout,
                binds: op.binds.clone(),
                params: (offset, op.params.len() as u64 * 4),
                groups: op.groups,
                label: op.label.clone(),
                flops: op.flops,
            });
        }

        let (outputs, staging_size) = readback_plan(&graph, &tensor_buf);
        let staging = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("staging"),
            size: staging_size.max(16),
            usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });

        let input_bytes: u64 = private.iter().map(|b| b.size()).sum();
        let exe = Executable {
            gpu: gpu.clone(),
            private,
            tensor_buf,
            tensor_shape: graph.tensors.iter().map(|t| t.shape).collect(),
            consts,
            dummy: storage_buffer(device, "dummy", 16),
            uniforms,
            ops: recorded,
            bound: Mutex::new((u64::MAX, vec![])),
            inputs: graph.inputs.iter().cloned().collect(),
            outputs,
            staging,
            staging_size,
            activation_bytes: plan.bytes(),
            input_bytes,
            const_bytes,
            peak_live_bytes: plan.peak_live_bytes,
            flops: ops.iter().map(|o| o.flops).sum(),
        };
        // Warm-up: every pipeline is dispatched once now, not on the first frame.
        exe.submit(|_| {}, false)?;
        gpu.wait()?;
        Ok(exe)
    }

    /// The device it was compiled for.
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
                                Bind::Const(c) => {
                                    self.consts[*c].as_ref().expect("bound constants are uploaded").as_entire_binding()
                                }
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

    /// The shape of input `name` (NCHW).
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
        read_back(&self.gpu, &self.staging, self.staging_size.max(16), |view| {
            self.outputs
                .iter()
                .map(|o| {
                    let start = o.staging_offset as usize;
                    let data: Vec<f32> = bytemuck::pod_collect_to_vec(&view[start..start + o.numel * 4]);
                    (o.name.clone(), HostTensor::new(o.shape.clone(), data))
                })
                .collect()
        })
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
        let ticks: Vec<u64> = read_back(&self.gpu, &read, bytes, bytemuck::pod_collect_to_vec)?;
        let period = self.gpu.queue.get_timestamp_period() as f64 * 1e-9;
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

    /// Dispatches per run (a Winograd convolution counts 3).
    pub fn num_ops(&self) -> usize {
        self.ops.len()
    }
}

/// Map `bytes` of `buffer` (a MAP_READ buffer whose copies are submitted), wait, and hand
/// the mapped bytes to `f`.
fn read_back<T>(gpu: &Gpu, buffer: &wgpu::Buffer, bytes: u64, f: impl FnOnce(&[u8]) -> T) -> Result<T> {
    let slice = buffer.slice(..bytes);
    let (tx, rx) = std::sync::mpsc::channel();
    slice.map_async(wgpu::MapMode::Read, move |r| {
        let _ = tx.send(r);
    });
    gpu.wait()?;
    rx.recv().map_err(|e| Error::Gpu(e.to_string()))?.map_err(|e| Error::Gpu(format!("readback failed: {e}")))?;
    let out = {
        let view = slice.get_mapped_range().map_err(|e| Error::Gpu(format!("readback: {e}")))?;
        f(&view)
    };
    buffer.unmap();
    Ok(out)
}

/// Upload every constant some op binds. Convolution kernels take the device's weight
/// format and their weights are converted to match here, so graphs stay precision-agnostic.
fn upload_consts(gpu: &Gpu, consts: &[Vec<f32>], ops: &[Dispatch], kernels: &[Kernel]) -> Vec<Option<wgpu::Buffer>> {
    let mut used = vec![false; consts.len()];
    let mut half = vec![false; consts.len()];
    for (op, k) in ops.iter().zip(kernels) {
        let f16 = k.weight_format().is_some_and(|f| f != WeightFormat::F32);
        for &(binding, bind) in &op.binds {
            if let Bind::Const(c) = bind {
                used[c] = true;
                half[c] |= f16 && binding == conv2d::slot::WEIGHTS;
            }
        }
    }
    consts
        .iter()
        .enumerate()
        .map(|(i, c)| {
            if !used[i] {
                return None;
            }
            let bytes: Vec<u8> = if half[i] {
                c.iter().flat_map(|v| half::f16::from_f32(*v).to_le_bytes()).collect()
            } else {
                bytemuck::cast_slice(c).to_vec()
            };
            let b = storage_buffer(&gpu.device, &format!("const{i}"), bytes.len() as u64);
            gpu.queue.write_buffer(&b, 0, &bytes);
            Some(b)
        })
        .collect()
}

/// One uniform buffer with an aligned slot per op; returns it and each op's offset.
fn upload_uniforms(gpu: &Gpu, ops: &[Dispatch]) -> (wgpu::Buffer, Vec<u64>) {
    let align = gpu.limits.min_uniform_buffer_offset_alignment.max(16) as u64;
    let slot_of = |op: &Dispatch| (op.params.len() as u64 * 4).div_ceil(align) * align;
    let total: u64 = ops.iter().map(slot_of).sum::<u64>().max(align);
    let uniforms = gpu.device.create_buffer(&wgpu::BufferDescriptor {
        label: Some("uniforms"),
        size: total,
        usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
        mapped_at_creation: false,
    });
    let mut offsets = Vec::with_capacity(ops.len());
    let mut off = 0u64;
    let mut bytes = vec![0u8; total as usize];
    for op in ops {
        offsets.push(off);
        let b: &[u8] = bytemuck::cast_slice(&op.params);
        bytes[off as usize..off as usize + b.len()].copy_from_slice(b);
        off += slot_of(op);
    }
    gpu.queue.write_buffer(&uniforms, 0, &bytes);
    (uniforms, offsets)
}

/// How each output is copied into one staging buffer: whole roots in one run, channel
/// views in one run per batch item. Returns the copies and the staging size.
fn readback_plan(graph: &Graph, tensor_buf: &[Loc]) -> (Vec<OutputCopy>, u64) {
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
    (outputs, staging_size)
}

fn flat_shape(s: Shape) -> Vec<usize> {
    // Flat roots: pred [n, a, no] (stored as c = a, h = no) and keypoints [n, k, 3].
    vec![s.n, s.c, s.h]
}
