//! Compute pipelines, created once per (kernel, entry point) and shared by every layer:
//! dimensions travel in uniforms, so one compiled pipeline serves all shapes. That keeps
//! the number of first-dispatch JIT compiles (0.2-0.7 s each on lavapipe) small.
use crate::ops::Kernel;
use std::collections::HashMap;
use std::sync::{Arc, Mutex};

#[derive(Default)]
pub(crate) struct PipelineCache {
    modules: Mutex<HashMap<Kernel, Arc<wgpu::ShaderModule>>>,
    pipelines: Mutex<HashMap<(Kernel, &'static str), Arc<wgpu::ComputePipeline>>>,
}

impl PipelineCache {
    pub(crate) fn get(&self, device: &wgpu::Device, kernel: Kernel, entry: &'static str) -> Arc<wgpu::ComputePipeline> {
        let mut pipes = self.pipelines.lock().unwrap_or_else(|e| e.into_inner());
        if let Some(p) = pipes.get(&(kernel, entry)) {
            return p.clone();
        }
        let module = {
            let mut mods = self.modules.lock().unwrap_or_else(|e| e.into_inner());
            mods.entry(kernel)
                .or_insert_with(|| {
                    Arc::new(device.create_shader_module(wgpu::ShaderModuleDescriptor {
                        label: Some(&kernel.name()),
                        source: wgpu::ShaderSource::Wgsl(kernel.source().into()),
                    }))
                })
                .clone()
        };
        let constants: Vec<(&str, f64)> = kernel.module.overrides.iter().map(|&(k, v)| (k, f64::from(v))).collect();
        let pipe = Arc::new(device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
            label: Some(entry),
            layout: None,
            module: &module,
            entry_point: Some(entry),
            compilation_options: wgpu::PipelineCompilationOptions { constants: &constants, ..Default::default() },
            cache: None,
        }));
        pipes.insert((kernel, entry), pipe.clone());
        pipe
    }

    pub fn count(&self) -> usize {
        self.pipelines.lock().map(|p| p.len()).unwrap_or(0)
    }
}
