//! Adapter discovery and selection, and the opened device.
//!
//! Order of preference: discrete GPU, integrated GPU, virtual GPU, CPU (lavapipe). A
//! substring of the adapter name ([`GpuOptions::adapter`]) overrides the order.
use crate::error::{Error, Result};
use crate::options::{ConvVariant, GpuOptions, Precision};
use crate::pipelines::PipelineCache;

/// The device features this runtime asks for when the adapter has them.
const WANTED_FEATURES: &[(wgpu::Features, &str)] = &[
    (wgpu::Features::SHADER_F16, "f16"),
    (wgpu::Features::SUBGROUP, "subgroups"),
    (wgpu::Features::TIMESTAMP_QUERY, "timestamps"),
];

/// What `hpps devices` prints for one adapter.
#[derive(Clone, Debug)]
pub struct AdapterSummary {
    /// The adapter's name, as the driver reports it (what `--adapter` matches).
    pub name: String,
    /// The wgpu backend (always `Vulkan` in this build).
    pub backend: String,
    /// `discrete`, `integrated`, `virtual`, `cpu` or `other`.
    pub device_type: String,
    /// The driver's name.
    pub driver: String,
    /// The driver's version string.
    pub driver_info: String,
    /// Which of the features the runtime uses the adapter has: `f16`, `subgroups`, `timestamps`.
    pub features: Vec<&'static str>,
    /// Subgroup size (min, max), in invocations.
    pub subgroup_size: (u32, u32),
    /// `max_storage_buffer_binding_size`, bytes: the largest tensor root a kernel can bind.
    pub max_storage_binding: u64,
    /// `max_buffer_size`, bytes.
    pub max_buffer: u64,
    /// `max_compute_workgroups_per_dimension`.
    pub max_workgroups_per_dim: u32,
    /// `max_compute_invocations_per_workgroup`.
    pub max_invocations: u32,
    /// `max_compute_workgroup_storage_size`, bytes of shared memory per workgroup.
    pub max_workgroup_storage: u32,
    /// Subgroup kernels assume an 8-lane workgroup is one subgroup; true when that holds.
    pub subgroup8: bool,
    kind: wgpu::DeviceType,
}

impl AdapterSummary {
    fn of(adapter: &wgpu::Adapter) -> Self {
        let info = adapter.get_info();
        let feats = adapter.features();
        let limits = adapter.limits();
        AdapterSummary {
            subgroup8: feats.contains(wgpu::Features::SUBGROUP) && info.subgroup_min_size >= 8,
            kind: info.device_type,
            max_workgroup_storage: limits.max_compute_workgroup_storage_size,
            name: info.name.clone(),
            backend: format!("{:?}", info.backend),
            device_type: device_type_name(info.device_type).to_string(),
            driver: info.driver.clone(),
            driver_info: info.driver_info.clone(),
            features: WANTED_FEATURES.iter().filter(|(f, _)| feats.contains(*f)).map(|(_, n)| *n).collect(),
            subgroup_size: (info.subgroup_min_size, info.subgroup_max_size),
            max_storage_binding: limits.max_storage_buffer_binding_size,
            max_buffer: limits.max_buffer_size,
            max_workgroups_per_dim: limits.max_compute_workgroups_per_dimension,
            max_invocations: limits.max_compute_invocations_per_workgroup,
        }
    }

    /// Whether this is a CPU Vulkan driver (lavapipe), for the slow-adapter warning.
    pub fn is_software(&self) -> bool {
        self.device_type == "cpu"
    }

    /// Whether the tiled kernel's workgroup (invocations and shared memory) fits this adapter.
    pub fn tiled_fits(&self) -> bool {
        self.max_invocations >= TILED_INVOCATIONS && self.max_workgroup_storage >= TILED_SHARED_BYTES
    }

    /// The conv kernel family this adapter gets, or `wanted` if it can run it.
    pub fn conv_variant(&self, wanted: Option<ConvVariant>) -> Result<ConvVariant> {
        conv_rule(self.kind, self.subgroup8, self.tiled_fits(), wanted)
    }
}

/// What the tiled conv kernel (kernels/conv2d_tiled.wgsl) asks of the adapter.
const TILED_INVOCATIONS: u32 = 256;
const TILED_SHARED_BYTES: u32 = (256 + 272) * 16;

/// The conv kernel rule, kept free of any device so it can be tested without one.
///
/// GPUs (discrete, integrated, virtual) get the shared-memory tiled kernel: wide subgroups
/// and fast shared memory are what it is built for. CPU adapters (lavapipe) get the subgroup
/// kernel when an 8-lane workgroup is one subgroup (shared memory and barriers cost 3-5x
/// there), else the portable direct kernel; so do adapters of unknown type and adapters whose
/// limits are below the tiled kernel's (`tiled_fits`). `wanted` overrides the rule where the
/// adapter can run it.
pub fn conv_rule(
    device_type: wgpu::DeviceType,
    subgroup8: bool,
    tiled_fits: bool,
    wanted: Option<ConvVariant>,
) -> Result<ConvVariant> {
    use wgpu::DeviceType as T;
    let cpu_rule = if subgroup8 { ConvVariant::Subgroup } else { ConvVariant::Direct };
    match wanted {
        None => Ok(match device_type {
            T::DiscreteGpu | T::IntegratedGpu | T::VirtualGpu if tiled_fits => ConvVariant::Tiled,
            _ => cpu_rule,
        }),
        Some(ConvVariant::Subgroup) if !subgroup8 => Err(Error::invalid(
            "conv kernel subgroup: this adapter has no 8-lane subgroups (the subgroup kernel needs them); \
             use direct or tiled",
        )),
        Some(ConvVariant::Tiled) if !tiled_fits => Err(Error::invalid(format!(
            "conv kernel tiled: this adapter allows fewer than {TILED_INVOCATIONS} invocations or \
             {TILED_SHARED_BYTES} bytes of shared memory per workgroup; use direct"
        ))),
        Some(v) => Ok(v),
    }
}

/// An error with its sources, one per line: wgpu's top-level message alone is just
/// "Validation Error".
pub fn error_chain(e: &dyn std::error::Error) -> String {
    let mut s = e.to_string();
    let mut cur = e.source();
    while let Some(c) = cur {
        s.push_str(&format!("\n  caused by: {c}"));
        cur = c.source();
    }
    s
}

fn device_type_name(t: wgpu::DeviceType) -> &'static str {
    match t {
        wgpu::DeviceType::DiscreteGpu => "discrete",
        wgpu::DeviceType::IntegratedGpu => "integrated",
        wgpu::DeviceType::VirtualGpu => "virtual",
        wgpu::DeviceType::Cpu => "cpu",
        wgpu::DeviceType::Other => "other",
    }
}

fn rank(t: wgpu::DeviceType) -> u32 {
    match t {
        wgpu::DeviceType::DiscreteGpu => 0,
        wgpu::DeviceType::IntegratedGpu => 1,
        wgpu::DeviceType::VirtualGpu => 2,
        wgpu::DeviceType::Cpu => 3,
        wgpu::DeviceType::Other => 4,
    }
}

fn instance() -> wgpu::Instance {
    // Only Vulkan is built in.
    let mut desc = wgpu::InstanceDescriptor::new_without_display_handle();
    desc.backends = wgpu::Backends::VULKAN;
    wgpu::Instance::new(desc)
}

fn adapters() -> Vec<wgpu::Adapter> {
    let mut all = pollster::block_on(instance().enumerate_adapters(wgpu::Backends::VULKAN));
    all.sort_by_key(|a| rank(a.get_info().device_type));
    all
}

/// Every adapter the Vulkan loader reports, best first.
pub fn list_adapters() -> Vec<AdapterSummary> {
    adapters().iter().map(AdapterSummary::of).collect()
}

/// The opened device plus what the kernels need to know about it.
pub struct Gpu {
    /// The wgpu device every buffer and pipeline of the runtime is created on.
    pub device: wgpu::Device,
    /// The device's queue: uploads, and one submit per forward pass.
    pub queue: wgpu::Queue,
    /// The adapter the device was opened on.
    pub summary: AdapterSummary,
    /// The features enabled on the device: f16, subgroups and timestamp queries, where the
    /// adapter has them.
    pub features: wgpu::Features,
    /// The device's limits, the adapter's own (the runtime asks for all it allows).
    pub limits: wgpu::Limits,
    /// Subgroup kernels assume an 8-lane workgroup is one subgroup; true when that holds.
    pub subgroup8: bool,
    options: GpuOptions,
    conv: ConvVariant,
    pub(crate) pipelines: PipelineCache,
    arena: std::sync::Mutex<crate::arena::Arena>,
    tuner: Option<std::sync::Mutex<crate::tune::Tuner>>,
}

/// Which of `names` (in `hpps devices` order) [`Gpu::new`] opens for `wanted`: a number is
/// an index, anything else a case-insensitive name substring; with neither, the first (the
/// best by device type).
pub fn pick_adapter(wanted: Option<&str>, names: &[String]) -> Result<usize> {
    let wanted = wanted.filter(|s| !s.is_empty()).map(str::to_string);
    if names.is_empty() {
        return Err(Error::NoAdapter);
    }
    let Some(w) = wanted else { return Ok(0) };
    let available = || names.iter().enumerate().map(|(i, n)| format!("[{i}] {n:?}")).collect::<Vec<_>>().join(", ");
    if let Ok(i) = w.trim().parse::<usize>() {
        return if i < names.len() {
            Ok(i)
        } else {
            Err(Error::NoMatchingAdapter { wanted: w.clone(), available: available() })
        };
    }
    let lw = w.to_lowercase();
    names
        .iter()
        .position(|n| n.to_lowercase().contains(&lw))
        .ok_or_else(|| Error::NoMatchingAdapter { wanted: w.clone(), available: available() })
}

impl Gpu {
    /// Open the adapter `options.adapter` picks (its index in `hpps devices`, or a
    /// case-insensitive name substring), else the best by device type. A conv family the
    /// adapter cannot run is an error here.
    pub fn new(options: GpuOptions) -> Result<Gpu> {
        let all = adapters();
        let names: Vec<String> = all.iter().map(|a| a.get_info().name).collect();
        let i = pick_adapter(options.adapter.as_deref(), &names)?;
        Self::open(&all[i], options)
    }

    fn open(adapter: &wgpu::Adapter, options: GpuOptions) -> Result<Gpu> {
        let summary = AdapterSummary::of(adapter);
        let available = adapter.features();
        let mut features = wgpu::Features::empty();
        for (f, _) in WANTED_FEATURES {
            if available.contains(*f) {
                features |= *f;
            }
        }
        let limits = adapter.limits();
        let desc = wgpu::DeviceDescriptor {
            label: Some("hpps"),
            required_features: features,
            required_limits: limits.clone(),
            ..Default::default()
        };
        let conv = summary.conv_variant(options.conv.family)?;
        let (device, queue) = pollster::block_on(adapter.request_device(&desc))
            .map_err(|e| Error::Device { adapter: summary.name.clone(), reason: e.to_string() })?;
        device.on_uncaptured_error(std::sync::Arc::new(|e: wgpu::Error| {
            eprintln!("hpps: uncaptured GPU error: {}", error_chain(&e));
        }));
        let subgroup8 = summary.subgroup8 && features.contains(wgpu::Features::SUBGROUP);
        Ok(Gpu {
            device,
            queue,
            summary,
            features,
            limits,
            subgroup8,
            conv,
            options,
            pipelines: PipelineCache::default(),
            arena: std::sync::Mutex::new(crate::arena::Arena::new()),
            tuner: None,
        })
    }

    /// Carry `tuner`, so that [`Gpu::tune`] binds the convolutions of graphs built for this
    /// device to the fastest algorithms measured here.
    pub fn set_tuner(&mut self, tuner: crate::tune::Tuner) {
        self.tuner = Some(std::sync::Mutex::new(tuner));
    }

    /// The autotune step: with a tuner (see [`Gpu::set_tuner`]), time and bind `graph`'s
    /// convolutions; without one, leave them to the rule. Call it before compiling.
    pub fn tune(self: &std::sync::Arc<Self>, graph: &mut crate::Graph) -> Result<()> {
        match &self.tuner {
            Some(t) => t.lock().unwrap_or_else(|e| e.into_inner()).tune(self, graph),
            None => Ok(()),
        }
    }

    /// What the tuner has done, if the device carries one.
    pub fn autotune_stats(&self) -> Option<crate::tune::TuneStats> {
        Some(self.tuner.as_ref()?.lock().unwrap_or_else(|e| e.into_inner()).stats().clone())
    }

    /// The options the device was opened with.
    pub fn options(&self) -> &GpuOptions {
        &self.options
    }

    /// Precision of the convolutions of every executable compiled on this device.
    pub fn precision(&self) -> Precision {
        self.options.precision
    }

    pub(crate) fn arena(&self) -> std::sync::MutexGuard<'_, crate::arena::Arena> {
        self.arena.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// Activation memory shared by all executables on this device (see `arena`).
    pub fn arena_bytes(&self) -> u64 {
        self.arena().bytes()
    }

    /// Compiled pipelines so far (one per kernel entry point, shared by all layers).
    pub fn pipeline_count(&self) -> usize {
        self.pipelines.count()
    }

    /// The conv kernel for this adapter, fixed when it was opened: see [`conv_rule`].
    pub fn conv_variant(&self) -> ConvVariant {
        self.conv
    }

    /// The conv weight format `precision` comes to on this adapter.
    pub fn weight_format(&self) -> crate::ops::WeightFormat {
        use crate::ops::WeightFormat;
        match self.options.precision {
            Precision::F32 => WeightFormat::F32,
            Precision::F16Storage => WeightFormat::F16,
            Precision::F16 if self.features.contains(wgpu::Features::SHADER_F16) => WeightFormat::F16Arith,
            Precision::F16 => WeightFormat::F16,
        }
    }

    /// Whether the device has `Features::TIMESTAMP_QUERY`, which per-op timing needs.
    pub fn has_timestamps(&self) -> bool {
        self.features.contains(wgpu::Features::TIMESTAMP_QUERY)
    }

    /// One line naming the adapter, for every command to print before it runs.
    pub fn describe(&self) -> String {
        let s = &self.summary;
        let mut line = format!(
            "adapter: {} ({}, {}, {}), conv kernel {:?}",
            s.name, s.device_type, s.backend, s.driver_info, self.conv
        );
        if self.precision() != Precision::F32 {
            line.push_str(&format!(
                ", precision {} (conv weights {:?})",
                self.precision().name(),
                self.weight_format()
            ));
        }
        if s.is_software() {
            line.push_str(
                "\nwarning: this is a software (CPU) Vulkan adapter: the networks run on the CPU, far slower than on a GPU",
            );
        }
        line
    }

    /// Run `f` inside a validation error scope, so that a GPU validation error becomes an
    /// `Err` naming `what` instead of a message printed later.
    pub fn checked<T>(&self, what: &str, f: impl FnOnce() -> Result<T>) -> Result<T> {
        let scope = self.device.push_error_scope(wgpu::ErrorFilter::Validation);
        let out = f();
        let err = pollster::block_on(scope.pop());
        match (out, err) {
            (Err(e), _) => Err(e),
            (Ok(_), Some(e)) => Err(Error::Gpu(format!("{what}: {}", error_chain(&e)))),
            (Ok(v), None) => Ok(v),
        }
    }

    /// Wait for all submitted work.
    pub fn wait(&self) -> Result<()> {
        self.device.poll(wgpu::PollType::wait_indefinitely()).map_err(|e| Error::Gpu(e.to_string()))?;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use wgpu::DeviceType as T;

    #[test]
    fn gpus_get_tiled_and_cpus_subgroup_or_direct() {
        for t in [T::DiscreteGpu, T::IntegratedGpu, T::VirtualGpu] {
            for sg in [false, true] {
                assert_eq!(conv_rule(t, sg, true, None).unwrap(), ConvVariant::Tiled, "{t:?} subgroup8={sg}");
                // A GPU whose limits are below the tiled kernel's falls back like a CPU adapter.
                let fallback = if sg { ConvVariant::Subgroup } else { ConvVariant::Direct };
                assert_eq!(conv_rule(t, sg, false, None).unwrap(), fallback, "{t:?} small limits");
            }
        }
        for t in [T::Cpu, T::Other] {
            assert_eq!(conv_rule(t, true, true, None).unwrap(), ConvVariant::Subgroup, "{t:?}");
            assert_eq!(conv_rule(t, false, true, None).unwrap(), ConvVariant::Direct, "{t:?}");
        }
    }

    #[test]
    fn a_wanted_family_overrides_the_rule_unless_it_cannot_run() {
        use ConvVariant as V;
        for t in [T::DiscreteGpu, T::Cpu] {
            for v in [V::Direct, V::Subgroup, V::Tiled] {
                assert_eq!(conv_rule(t, true, true, Some(v)).unwrap(), v);
            }
        }
        let e = conv_rule(T::DiscreteGpu, false, true, Some(V::Subgroup)).unwrap_err().to_string();
        assert!(e.contains("subgroup") && e.contains("8-lane"), "{e}");
        let e = conv_rule(T::Cpu, true, false, Some(V::Tiled)).unwrap_err().to_string();
        assert!(e.contains("tiled") && e.contains("256"), "{e}");
    }
}
