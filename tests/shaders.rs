//! Every WGSL stage parses and validates with naga (no GPU needed), and every
//! `#[repr(C)]` mirror in `sim::gpu::layout` matches naga's layout of its WGSL struct.

use std::mem::{offset_of, size_of};

use springbead::sim::gpu::{STAGES, layout, stage_source};

fn module(stage: &str) -> naga::Module {
    let source = stage_source(stage).expect("a known stage");
    naga::front::wgsl::parse_str(&source)
        .unwrap_or_else(|e| panic!("{stage}.wgsl: {}", e.emit_to_string(&source)))
}

#[test]
fn every_shader_parses_and_validates() {
    let files: Vec<String> = std::fs::read_dir(concat!(env!("CARGO_MANIFEST_DIR"), "/shaders"))
        .expect("shaders folder")
        .filter_map(|e| e.ok())
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .filter(|n| n.ends_with(".wgsl") && n != "common.wgsl")
        .collect();
    // Every file in shaders/ is a registered stage, and every stage validates.
    for f in &files {
        let name = f.trim_end_matches(".wgsl");
        assert!(
            STAGES.iter().any(|(n, _)| *n == name),
            "shaders/{f} is not in sim::gpu::STAGES"
        );
    }
    assert_eq!(files.len(), STAGES.len());
    for (name, _) in STAGES {
        let m = module(name);
        let source = stage_source(name).expect("stage");
        naga::valid::Validator::new(
            naga::valid::ValidationFlags::all(),
            naga::valid::Capabilities::all(),
        )
        .validate(&m)
        .unwrap_or_else(|e| panic!("{name}.wgsl: {}", e.emit_to_string(&source)));
    }
}

/// (size, [(member, offset)]) of a WGSL struct, from naga's layouter.
fn wgsl_layout(m: &naga::Module, name: &str) -> (u32, Vec<(String, u32)>) {
    let mut layouter = naga::proc::Layouter::default();
    layouter.update(m.to_ctx()).expect("layout");
    let (handle, ty) = m
        .types
        .iter()
        .find(|(_, t)| t.name.as_deref() == Some(name))
        .unwrap_or_else(|| panic!("no struct {name}"));
    let naga::TypeInner::Struct { members, span } = &ty.inner else {
        panic!("{name} is not a struct")
    };
    let _ = handle;
    (
        *span,
        members
            .iter()
            .map(|mb| (mb.name.clone().unwrap_or_default(), mb.offset))
            .collect(),
    )
}

macro_rules! check_struct {
    ($m:expr, $name:literal, $ty:ty, [$($field:ident),* $(,)?]) => {{
        let (size, members) = wgsl_layout(&$m, $name);
        assert_eq!(size as usize, size_of::<$ty>(), "size of {}", $name);
        let rust = [$((stringify!($field), offset_of!($ty, $field))),*];
        assert_eq!(members.len(), rust.len(), "member count of {}", $name);
        for ((wname, woff), (rname, roff)) in members.iter().zip(rust) {
            assert_eq!(wname, rname, "{}: member order", $name);
            assert_eq!(*woff as usize, roff, "{}.{}: offset", $name, rname);
        }
    }};
}

#[test]
fn pod_structs_match_the_wgsl_layout() {
    let m = module("springs");
    check_struct!(
        m,
        "Pair",
        layout::Pair,
        [stiffness, damping, strain_threshold, _pad]
    );
    check_struct!(
        m,
        "SimParams",
        layout::SimParams,
        [
            gravity,
            sphere_velocity,
            beads,
            width,
            capacity,
            flags,
            dt,
            pressure,
            drag,
            cell,
            inv_cell,
            floor_height,
            floor_friction,
            melt_threshold,
            max_cells,
            gradient_scale,
            _pad0,
            _pad1,
            mass,
            inv_mass,
            pairs,
        ]
    );
    check_struct!(
        m,
        "Clock",
        layout::Clock,
        [step_lo, step_hi, springs_cut, cuts_this_step, sphere_center]
    );
    check_struct!(m, "Grid", layout::Grid, [origin, dims, first]);
}

#[test]
fn render_shaders_parse_and_validate() {
    let files = std::fs::read_dir(concat!(env!("CARGO_MANIFEST_DIR"), "/shaders/render"))
        .expect("shaders/render folder")
        .filter_map(|e| e.ok())
        .filter(|e| e.file_name().to_string_lossy().ends_with(".wgsl"))
        .count();
    assert_eq!(files, springbead::render::SHADERS.len());
    for (name, source, common) in springbead::render::SHADERS {
        let full = if *common {
            format!("{}\n{source}", springbead::sim::gpu::COMMON)
        } else {
            source.to_string()
        };
        let source = &full;
        let m = naga::front::wgsl::parse_str(source)
            .unwrap_or_else(|e| panic!("render/{name}.wgsl: {}", e.emit_to_string(source)));
        naga::valid::Validator::new(
            naga::valid::ValidationFlags::all(),
            naga::valid::Capabilities::all(),
        )
        .validate(&m)
        .unwrap_or_else(|e| panic!("render/{name}.wgsl: {}", e.emit_to_string(source)));
    }
}
