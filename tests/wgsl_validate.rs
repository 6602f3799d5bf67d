//! Every WGSL kernel parses and validates with naga, with no GPU needed; every params struct
//! on the host matches its WGSL twin member for member; every file in kernels/ belongs to
//! some kernel, so none is silently left untested.
use hpps_cli::runtime::ir::Mirror;
use hpps_cli::runtime::ops::{Kernel, PARAMS};

#[test]
fn every_kernel_parses_and_validates() {
    for k in Kernel::all() {
        let (module, _) = parse_and_validate(k);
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

fn parse_and_validate(k: Kernel) -> (naga::Module, naga::valid::ModuleInfo) {
    let src = k.source();
    let module =
        naga::front::wgsl::parse_str(&src).unwrap_or_else(|e| panic!("{}: {}", k.name(), e.emit_to_string(&src)));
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
    (module, info)
}

/// Every `override` a shader declares gets its value from the host, and the host sets
/// nothing the shader does not declare: a renamed or forgotten constant fails here.
#[test]
fn every_wgsl_override_has_a_host_value() {
    let mut seen = 0;
    for k in Kernel::all() {
        let (module, _) = parse_and_validate(k);
        let mut wgsl: Vec<String> = module.overrides.iter().filter_map(|(_, o)| o.name.clone()).collect();
        let mut host: Vec<String> = k.module.overrides.iter().map(|(n, _)| n.to_string()).collect();
        wgsl.sort();
        host.sort();
        assert_eq!(wgsl, host, "{}: WGSL overrides vs ShaderModule::overrides", k.name());
        seen += host.len();
    }
    assert!(seen >= 8, "only {seen} overrides: the workgroup sizes are meant to come from the host");
}

/// With the host's values, every entry point that uses `WG` gets a workgroup of exactly that
/// many invocations, as wgpu resolves it (naga's pipeline-constant pass).
#[test]
fn host_constants_become_the_workgroup_size() {
    for k in Kernel::all().into_iter().filter(|k| !k.module.overrides.is_empty()) {
        let (module, info) = parse_and_validate(k);
        let mut constants = naga::back::PipelineConstants::default();
        for &(name, v) in k.module.overrides {
            constants.insert(name.to_string(), f64::from(v));
        }
        let (resolved, _) = naga::back::pipeline_constants::process_overrides(&module, &info, None, &constants)
            .unwrap_or_else(|e| panic!("{}: {e}", k.name()));
        let wg = k.module.overrides.iter().find(|(n, _)| *n == "WG").map(|&(_, v)| v);
        let mut checked = 0;
        for ep in resolved.entry_points.iter() {
            let uses_wg = module.entry_points.iter().any(|e| e.name == ep.name && e.workgroup_size_overrides.is_some());
            if uses_wg {
                assert_eq!(Some(ep.workgroup_size[0]), wg, "{}::{}", k.name(), ep.name);
                checked += 1;
            }
        }
        assert!(checked > 0, "{}: no entry point takes its workgroup size from the host", k.name());
        // Without the host's values the pipeline cannot be built at all (no silent default).
        let empty = naga::back::PipelineConstants::default();
        assert!(
            naga::back::pipeline_constants::process_overrides(&module, &info, None, &empty).is_err(),
            "{}: compiles without its host constants",
            k.name()
        );
    }
}

/// Where a shader's unrolled code fixes a tile shape, the WGSL `const` has the value the
/// host's grid arithmetic uses: a tile changed on one side only fails here, not on a GPU.
#[test]
fn fixed_tile_shapes_match_the_host() {
    let mut seen = 0;
    for k in Kernel::all() {
        let (module, _) = parse_and_validate(k);
        for &(name, host) in k.module.shape {
            let (_, c) = module.constants.iter().find(|(_, c)| c.name.as_deref() == Some(name)).unwrap_or_else(|| {
                panic!("{}: ShaderModule::shape names {name}, the WGSL declares no such const", k.name())
            });
            match module.global_expressions[c.init] {
                naga::Expression::Literal(naga::Literal::U32(wgsl)) => {
                    assert_eq!(wgsl, host, "{}: const {name} is {wgsl} in WGSL, {host} on the host", k.name())
                }
                ref e => panic!("{}: const {name} is not a u32 literal: {e:?}", k.name()),
            }
            seen += 1;
        }
    }
    assert!(seen >= 10, "only {seen} fixed tile constants checked");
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
