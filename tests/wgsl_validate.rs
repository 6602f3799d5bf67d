//! Every WGSL kernel parses and validates with naga, with no GPU needed; every params struct
//! on the host matches its WGSL twin member for member; every file in kernels/ belongs to
//! some kernel, so none is silently left untested.
use hpps_cli::runtime::ir::Mirror;
use hpps_cli::runtime::ops::{Kernel, PARAMS};

#[test]
fn every_kernel_parses_and_validates() {
    for k in Kernel::all() {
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
    for k in Kernel::all().into_iter().filter(|k| !k.needs_subgroups() && !k.needs_f16()) {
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
    let all: String = Kernel::all().iter().map(|k| k.source()).collect();
    assert!(Kernel::all().iter().any(|k| k.needs_f16()), "no kernel exercises the f16 part");
    for entry in std::fs::read_dir(&dir).expect("kernels/ exists") {
        let path = entry.expect("readable").path();
        if path.extension().and_then(|e| e.to_str()) == Some("wgsl") {
            let text = std::fs::read_to_string(&path).expect("readable");
            assert!(all.contains(&text), "{} is not included in any Kernel", path.display());
        }
    }
}

/// The WGSL struct a mirror names, as (member names, offsets, size), or why not.
fn wgsl_struct(m: &Mirror) -> Result<(Vec<String>, Vec<u32>, u32), String> {
    let src = m.kernel.source();
    let module = naga::front::wgsl::parse_str(&src).map_err(|e| e.emit_to_string(&src))?;
    for (_, ty) in module.types.iter() {
        if ty.name.as_deref() == Some(m.wgsl) {
            if let naga::TypeInner::Struct { members, span } = &ty.inner {
                let names = members.iter().map(|x| x.name.clone().unwrap_or_default()).collect();
                return Ok((names, members.iter().map(|x| x.offset).collect(), *span));
            }
        }
    }
    Err(format!("{}: no struct {} in {}", m.rust, m.wgsl, m.kernel.name()))
}

/// Whether the host struct has the WGSL struct's members, in order, at its offsets, and its size.
fn check_mirror(m: &Mirror) -> Result<(), String> {
    let (names, offsets, size) = wgsl_struct(m)?;
    let rust: Vec<String> = m.fields.iter().map(|f| f.to_string()).collect();
    if rust != names {
        return Err(format!("{}: members {rust:?}, WGSL {} has {names:?}", m.rust, m.wgsl));
    }
    let rust_off: Vec<u32> = m.offsets.iter().map(|&o| o as u32).collect();
    if rust_off != offsets {
        return Err(format!("{}: offsets {rust_off:?}, WGSL has {offsets:?}", m.rust));
    }
    if m.size as u32 != size {
        return Err(format!("{}: {} bytes, WGSL {} has {size}", m.rust, m.size, m.wgsl));
    }
    Ok(())
}

#[test]
fn every_params_struct_mirrors_its_wgsl_struct() {
    assert!(PARAMS.len() >= 7, "params structs missing from ops::PARAMS");
    for m in PARAMS {
        check_mirror(m).unwrap_or_else(|e| panic!("{e}"));
    }
}

/// The check itself catches a swapped pair of fields and a missing one.
#[test]
fn a_swapped_or_missing_field_fails_the_mirror_check() {
    for m in PARAMS {
        let mut fields = m.fields.to_vec();
        fields.swap(0, 1);
        let swapped = Mirror { fields: Box::leak(fields.into_boxed_slice()), ..*m };
        assert!(check_mirror(&swapped).is_err(), "{}: swapping two fields went unnoticed", m.rust);
        let last = m.fields.len() - 1;
        let short = Mirror {
            fields: &m.fields[..last],
            offsets: &m.offsets[..last],
            size: m.offsets[last],
            ..*m
        };
        assert!(check_mirror(&short).is_err(), "{}: a missing field went unnoticed", m.rust);
    }
}
