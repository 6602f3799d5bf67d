//! `hpps devices`: every Vulkan adapter, with what decides how this runtime uses it.
use super::CliResult;
use hpps_runtime::{list_adapters, AdapterSummary, Error};

/// `hpps devices` options.
#[derive(clap::Args, Default)]
pub struct Args {
    /// Print JSON instead of a table.
    #[arg(long)]
    pub json: bool,
}

/// Runs `hpps devices`.
pub fn run(args: Args) -> CliResult {
    let adapters = list_adapters();
    if adapters.is_empty() {
        return Err(Error::NoAdapter.into());
    }
    if args.json {
        let list: Vec<serde_json::Value> = adapters
            .iter()
            .map(|a| {
                serde_json::json!({
                    "name": a.name, "backend": a.backend, "type": a.device_type,
                    "driver": a.driver, "driver_info": a.driver_info, "features": a.features,
                    "subgroup_size": [a.subgroup_size.0, a.subgroup_size.1],
                    "max_storage_buffer_binding_size": a.max_storage_binding,
                    "max_buffer_size": a.max_buffer,
                    "max_compute_workgroups_per_dimension": a.max_workgroups_per_dim,
                    "max_compute_invocations_per_workgroup": a.max_invocations,
                    "max_compute_workgroup_storage_size": a.max_workgroup_storage,
                    "conv_kernel": conv_kernel(a),
                })
            })
            .collect();
        println!("{}", serde_json::to_string_pretty(&list)?);
        return Ok(());
    }
    for (i, a) in adapters.iter().enumerate() {
        let pick = if i == 0 { "  (default)" } else { "" };
        println!("[{i}] {}{pick}", a.name);
        println!("    backend {}, type {}, driver {} ({})", a.backend, a.device_type, a.driver, a.driver_info);
        let feats = if a.features.is_empty() { "none".to_string() } else { a.features.join(", ") };
        println!("    features: {feats}; subgroup size {}..{}", a.subgroup_size.0, a.subgroup_size.1);
        println!(
            "    limits: storage binding {} MiB, buffer {} MiB, {} workgroups per dimension, {} invocations per workgroup",
            a.max_storage_binding >> 20,
            a.max_buffer >> 20,
            a.max_workgroups_per_dim,
            a.max_invocations
        );
        println!("    conv kernel: {}", conv_kernel(a));
        if a.is_software() {
            println!("    note: software adapter (runs on the CPU)");
        }
    }
    println!("Pick one with --adapter SUBSTRING or HPPS_ADAPTER=SUBSTRING; the conv kernel with HPPS_CONV=direct|subgroup|tiled.");
    Ok(())
}

/// The conv kernel `a` would run, or why the `HPPS_CONV` override cannot run there.
fn conv_kernel(a: &AdapterSummary) -> String {
    match a.conv_variant() {
        Ok(v) => format!("{v:?}"),
        Err(e) => format!("error: {e}"),
    }
}
