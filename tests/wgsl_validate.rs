//! Every WGSL kernel parses and validates with naga, with no GPU needed. Also checks that
//! every file in kernels/ belongs to some kernel, so none is silently left untested.
use hpps_cli::runtime::kernels::Kernel;

#[test]
fn every_kernel_parses_and_validates() {
    for k in Kernel::ALL {
        let src = k.source();
        let module =
            naga::front::wgsl::parse_str(&src).unwrap_or_else(|e| panic!("{}: {}", k.name(), e.emit_to_string(&src)));
        // pack/unpack2x16float: wgpu grants this on every Vulkan device (a downlevel flag).
        let mut caps = naga::valid::Capabilities::SHADER_FLOAT16_IN_FLOAT32;
        if k.needs_subgroups() {
            caps |= naga::valid::Capabilities::SUBGROUP;
        }
        if k.needs_f16() {
            caps |= naga::valid::Capabilities::SHADER_FLOAT16;
        }
        let mut v = naga::valid::Validator::new(naga::valid::ValidationFlags::all(), caps);
        v.subgroup_stages(naga::valid::ShaderStages::COMPUTE);
        v.subgroup_operations(naga::valid::SubgroupOperationSet::all());
        let info = v.validate(&module).unwrap_or_else(|e| panic!("{}: {}", k.name(), e.emit_to_string(&src)));
        let _ = info;
        for entry in k.entry_points() {
            assert!(module.entry_points.iter().any(|e| e.name == *entry), "{}: no entry point {entry}", k.name());
        }
    }
}

#[test]
fn portable_kernels_need_no_subgroups() {
    for k in Kernel::ALL.into_iter().filter(|k| !k.needs_subgroups() && !k.needs_f16()) {
        let src = k.source();
        let module = naga::front::wgsl::parse_str(&src).expect("parses");
        naga::valid::Validator::new(
            naga::valid::ValidationFlags::all(),
            naga::valid::Capabilities::SHADER_FLOAT16_IN_FLOAT32,
        )
        .validate(&module)
        .unwrap_or_else(|e| panic!("{} must validate without subgroups: {}", k.name(), e.emit_to_string(&src)));
    }
}

#[test]
fn every_wgsl_file_is_part_of_a_kernel() {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("kernels");
    let all: String = Kernel::ALL.iter().map(|k| k.source()).collect();
    assert!(Kernel::ALL.iter().any(|k| k.needs_f16()), "no kernel exercises the f16 part");
    for entry in std::fs::read_dir(&dir).expect("kernels/ exists") {
        let path = entry.expect("readable").path();
        if path.extension().and_then(|e| e.to_str()) == Some("wgsl") {
            let text = std::fs::read_to_string(&path).expect("readable");
            assert!(all.contains(&text), "{} is not included in any Kernel", path.display());
        }
    }
}
