//! `hpps devices`: every Vulkan adapter, with what decides how this runtime uses it.
use super::CliResult;
use hpps_runtime::{list_adapters, pick_adapter, AdapterSummary, Error};

/// `hpps devices` options.
#[derive(clap::Args, Default)]
pub struct Args {
    /// Print JSON instead of a table.
    #[arg(long)]
    pub json: bool,
    /// Show what this conv kernel family override would do on each adapter.
    #[arg(long = "conv", env = "HPPS_CONV", value_enum)]
    pub conv: Option<super::ConvArg>,
    /// Mark the adapter this selection picks (index or name substring), as the GPU commands
    /// would open it.
    #[arg(long, env = "HPPS_ADAPTER")]
    pub adapter: Option<String>,
}

/// Runs `hpps devices`.
pub fn run(args: Args) -> CliResult {
    super::quiet_headless_vulkan();
    let wanted = super::DeviceArgs { conv: args.conv, ..Default::default() }.options().conv.family;
    let adapters = list_adapters();
    if adapters.is_empty() {
        return Err(Error::NoAdapter.into());
    }
    // The one a GPU command would open with the same --adapter / HPPS_ADAPTER.
    let names: Vec<String> = adapters.iter().map(|a| a.name.clone()).collect();
    let chosen = pick_adapter(args.adapter.as_deref(), &names)?;
    if args.json {
        let list: Vec<serde_json::Value> = adapters
            .iter()
            .enumerate()
            .map(|(i, a)| {
                serde_json::json!({
                    "index": i, "chosen": i == chosen, "name": a.name, "backend": a.backend, "type": a.device_type,
                    "driver": a.driver, "driver_info": a.driver_info, "features": a.features,
                    "subgroup_size": [a.subgroup_size.0, a.subgroup_size.1],
                    "max_storage_buffer_binding_size": a.max_storage_binding,
                    "max_buffer_size": a.max_buffer,
                    "max_compute_workgroups_per_dimension": a.max_workgroups_per_dim,
                    "max_compute_invocations_per_workgroup": a.max_invocations,
                    "max_compute_workgroup_storage_size": a.max_workgroup_storage,
                    "conv_kernel": conv_kernel(a, wanted),
                })
            })
            .collect();
        println!("{}", serde_json::to_string_pretty(&list)?);
        return Ok(());
    }
    for (i, a) in adapters.iter().enumerate() {
        let pick = match (i == chosen, &args.adapter) {
            (true, Some(_)) => "  <- chosen (--adapter / HPPS_ADAPTER)",
            (true, None) => "  <- chosen (default)",
            _ => "",
        };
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
        println!("    conv kernel: {}", conv_kernel(a, wanted));
        if a.is_software() {
            println!("    note: software adapter (runs on the CPU)");
        }
    }
    println!("Pick one with --adapter INDEX|SUBSTRING or HPPS_ADAPTER=INDEX|SUBSTRING; the conv kernel with --conv or HPPS_CONV=direct|subgroup|tiled.");
    Ok(())
}

/// The conv kernel `a` would run, or why the `--conv` override cannot run there.
fn conv_kernel(a: &AdapterSummary, wanted: Option<hpps_runtime::ConvVariant>) -> String {
    match a.conv_variant(wanted) {
        Ok(v) => format!("{v:?}"),
        Err(e) => format!("error: {e}"),
    }
}
