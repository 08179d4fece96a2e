//! Every WGSL file parses and validates with naga (no GPU needed) and matches the stage
//! tables (`sim::gpu::STAGES`, `render::stages::STAGES`) that the pipelines, layouts and bind
//! groups are made from: the same entry points, and every `@group/@binding` with the
//! table's name, kind and visibility (and, where a `#[repr(C)]` struct mirrors its type,
//! the struct's size, alignment and field offsets).

use std::collections::BTreeSet;

use naga::valid::{Capabilities, ModuleInfo, ValidationFlags, Validator};
use springbead::gpu::stages::{Binding, BindingKind, Form, Mirror, Stage};
use springbead::sim::gpu::stages::{MIRRORS, SOLVER_BINDINGS};

const SHADERS: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/shaders");

fn all_stages() -> impl Iterator<Item = &'static Stage> {
    springbead::sim::gpu::STAGES
        .iter()
        .chain(springbead::render::stages::STAGES)
}

fn all_mirrors() -> impl Iterator<Item = &'static &'static Mirror> {
    MIRRORS.iter().chain(springbead::render::stages::MIRRORS)
}

/// The stage's module and its validation info.
fn parse(stage: &Stage) -> (naga::Module, ModuleInfo) {
    let source = stage.full_source();
    let m = naga::front::wgsl::parse_str(&source)
        .unwrap_or_else(|e| panic!("{}: {}", stage.file, e.emit_to_string(&source)));
    let info = Validator::new(ValidationFlags::all(), Capabilities::all())
        .validate(&m)
        .unwrap_or_else(|e| panic!("{}: {}", stage.file, e.emit_to_string(&source)));
    (m, info)
}

fn wgsl_files(dir: &str) -> BTreeSet<String> {
    std::fs::read_dir(format!("{SHADERS}/{dir}"))
        .expect("shaders folder")
        .filter_map(|e| e.ok())
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .filter(|n| n.ends_with(".wgsl") && n != "common.wgsl")
        .map(|n| format!("{dir}{n}"))
        .collect()
}

#[test]
fn every_wgsl_file_is_one_stage_of_a_table() {
    let mut files = wgsl_files("");
    files.extend(wgsl_files("render/"));
    let stages: BTreeSet<String> = all_stages().map(|s| s.file.to_string()).collect();
    assert_eq!(files, stages, "shaders/ against the stage tables");
    assert_eq!(stages.len(), all_stages().count(), "a file in two stages");
    for s in all_stages() {
        let on_disk = std::fs::read_to_string(format!("{SHADERS}/{}", s.file)).expect("file");
        assert_eq!(
            on_disk, s.source,
            "{}: the table's source is another file",
            s.file
        );
    }
}

#[test]
fn every_shader_parses_and_validates() {
    for s in all_stages() {
        parse(s);
    }
}

/// The kind naga reads from a global's declaration, in the tables' terms.
fn kind_of(m: &naga::Module, var: &naga::GlobalVariable) -> BindingKind {
    let float = |dim: naga::ImageDimension| match dim {
        naga::ImageDimension::D2 => wgpu::TextureViewDimension::D2,
        naga::ImageDimension::D3 => wgpu::TextureViewDimension::D3,
        other => panic!("a {other:?} texture"),
    };
    match var.space {
        naga::AddressSpace::Uniform => BindingKind::Uniform,
        naga::AddressSpace::Storage { access } if access.contains(naga::StorageAccess::STORE) => {
            BindingKind::StorageReadWrite
        }
        naga::AddressSpace::Storage { .. } => BindingKind::StorageRead,
        naga::AddressSpace::Handle => match &m.types[var.ty].inner {
            naga::TypeInner::Sampler { comparison: false } => BindingKind::Sampler,
            naga::TypeInner::Sampler { comparison: true } => BindingKind::ComparisonSampler,
            naga::TypeInner::Image {
                dim,
                arrayed: false,
                class,
            } => match class {
                naga::ImageClass::Sampled {
                    kind: naga::ScalarKind::Float,
                    multi: false,
                } => BindingKind::Texture {
                    // WGSL does not say; the table does (checked by wgpu at run time).
                    filterable: false,
                    dim: float(*dim),
                },
                naga::ImageClass::Depth { multi: false } if *dim == naga::ImageDimension::D2 => {
                    BindingKind::DepthTexture
                }
                naga::ImageClass::Storage { format, access } => {
                    assert_eq!(*access, naga::StorageAccess::STORE, "write-only storage");
                    BindingKind::StorageTexture {
                        format: match format {
                            naga::StorageFormat::Rgba8Unorm => wgpu::TextureFormat::Rgba8Unorm,
                            naga::StorageFormat::Rgba8Snorm => wgpu::TextureFormat::Rgba8Snorm,
                            other => panic!("storage format {other:?} not in the tables"),
                        },
                        dim: float(*dim),
                    }
                }
                other => panic!("image class {other:?} not in the tables"),
            },
            other => panic!("handle type {other:?} not in the tables"),
        },
        other => panic!("address space {other:?} for a binding"),
    }
}

/// The kind with what WGSL cannot say (a texture's filterability) left out.
fn as_declared(kind: BindingKind) -> BindingKind {
    match kind {
        BindingKind::Texture { dim, .. } => BindingKind::Texture {
            filterable: false,
            dim,
        },
        k => k,
    }
}

/// Checks `mirror` against the WGSL type `ty`: its name, size, alignment (the Rust size a
/// multiple of it, so arrays have one stride) and members' names and offsets.
fn check_mirror(
    m: &naga::Module,
    layouter: &naga::proc::Layouter,
    ty: naga::Handle<naga::Type>,
    mirror: &Mirror,
    what: &str,
) {
    let t = &m.types[ty];
    let layout = &layouter[ty];
    let name = match (&t.name, &t.inner) {
        (Some(n), _) => n.clone(),
        (
            None,
            naga::TypeInner::Vector {
                size: naga::VectorSize::Quad,
                scalar,
            },
        ) if *scalar == naga::Scalar::F32 => "vec4<f32>".into(),
        (None, other) => format!("{other:?}"),
    };
    assert_eq!(
        name, mirror.wgsl,
        "{what}: the type the Rust struct mirrors"
    );
    assert_eq!(layout.size as usize, mirror.size, "{what}: size of {name}");
    assert!(
        layout.alignment.is_aligned(mirror.size as u32),
        "{what}: {name}'s Rust size {} is not a multiple of its WGSL alignment {}",
        mirror.size,
        layout.alignment
    );
    let members = match &t.inner {
        naga::TypeInner::Struct { members, .. } => members
            .iter()
            .map(|mb| (mb.name.clone().expect("a named member"), mb.offset as usize))
            .collect(),
        _ => Vec::new(),
    };
    let rust: Vec<(String, usize)> = mirror
        .fields
        .iter()
        .map(|(n, o)| (n.to_string(), *o))
        .collect();
    assert_eq!(members, rust, "{what}: members and offsets of {name}");
}

/// The type a binding's mirror describes: the variable's, or its element's for an array.
fn mirrored_type(m: &naga::Module, ty: naga::Handle<naga::Type>) -> naga::Handle<naga::Type> {
    match m.types[ty].inner {
        naga::TypeInner::Array { base, .. } => base,
        _ => ty,
    }
}

fn shader_stage(s: naga::ShaderStage) -> wgpu::ShaderStages {
    match s {
        naga::ShaderStage::Vertex => wgpu::ShaderStages::VERTEX,
        naga::ShaderStage::Fragment => wgpu::ShaderStages::FRAGMENT,
        naga::ShaderStage::Compute => wgpu::ShaderStages::COMPUTE,
        other => panic!("{other:?} entry point"),
    }
}

/// Returns the number of bindings checked.
fn check_stage(stage: &Stage, declared_solver: &mut BTreeSet<&'static str>) -> usize {
    let (m, info) = parse(stage);
    let mut layouter = naga::proc::Layouter::default();
    layouter.update(m.to_ctx()).expect("layout");
    let file = stage.file;

    // The same entry points.
    let wgsl: BTreeSet<&str> = m.entry_points.iter().map(|e| e.name.as_str()).collect();
    let table: BTreeSet<&str> = stage.entries.iter().map(|e| e.name).collect();
    assert_eq!(wgsl, table, "{file}: entry points against the table");

    let mut checked = 0;
    let mut seen: BTreeSet<(usize, u32)> = BTreeSet::new();
    for (handle, var) in m.global_variables.iter() {
        let Some(rb) = &var.binding else { continue };
        let name = var.name.as_deref().expect("a named binding");
        let at = format!(
            "{file}: @group({}) @binding({}) {name}",
            rb.group, rb.binding
        );
        let group = stage
            .groups
            .get(rb.group as usize)
            .unwrap_or_else(|| panic!("{at}: the table has no group {}", rb.group));
        let b: &Binding = group
            .iter()
            .find(|b| b.binding == rb.binding)
            .unwrap_or_else(|| panic!("{at}: not in the table"));
        assert_eq!(b.name, name, "{at}: the table's name");
        assert_eq!(as_declared(b.kind), kind_of(&m, var), "{at}: kind");
        // A stage on common.wgsl that binds one of the solver's buffers (the GPU-made
        // volume) names it as the solver does and has its type: the solver's mirror.
        let solver_mirror = || {
            SOLVER_BINDINGS
                .iter()
                .find(|s| s.name == b.name)
                .and_then(|s| s.mirror)
        };
        let mirror = b.mirror.or_else(|| {
            (stage.common && !stage.shared_layout)
                .then(solver_mirror)
                .flatten()
        });
        if let Some(mirror) = mirror {
            check_mirror(&m, &layouter, mirrored_type(&m, var.ty), mirror, &at);
        }
        // Every entry point using it is in its visibility and has its form.
        for (i, ep) in m.entry_points.iter().enumerate() {
            if info.get_entry_point(i)[handle].is_empty() {
                continue;
            }
            let vis = shader_stage(ep.stage);
            assert!(
                b.visibility.contains(vis),
                "{at}: used by {} ({vis:?}) but visible to {:?}",
                ep.name,
                b.visibility
            );
            let form = stage
                .entries
                .iter()
                .find(|e| e.name == ep.name)
                .map(|e| e.form)
                .expect("entry");
            assert!(
                b.form == Form::Both || b.form == form,
                "{at}: a {:?} binding used by the {form:?} entry point {}",
                b.form,
                ep.name
            );
        }
        if stage.shared_layout {
            declared_solver.insert(b.name);
        }
        seen.insert((rb.group as usize, rb.binding));
        checked += 1;
    }
    if !stage.shared_layout {
        // A stage with its own layout declares every binding of it.
        for (g, group) in stage.groups.iter().enumerate() {
            for b in group.iter() {
                assert!(
                    seen.contains(&(g, b.binding)),
                    "{file}: the table's @group({g}) @binding({}) {} is not declared",
                    b.binding,
                    b.name
                );
            }
        }
    }
    // Names are unique within a group: bind groups find resources by name.
    for group in stage.groups {
        let names: BTreeSet<&str> = group.iter().map(|b| b.name).collect();
        assert_eq!(names.len(), group.len(), "{file}: a name twice in a group");
    }
    checked
}

#[test]
fn every_binding_matches_its_table() {
    let mut declared_solver = BTreeSet::new();
    let mut checked = 0;
    for s in all_stages() {
        checked += check_stage(s, &mut declared_solver);
    }
    let solver: BTreeSet<&str> = SOLVER_BINDINGS.iter().map(|b| b.name).collect();
    assert_eq!(
        declared_solver, solver,
        "every solver binding is declared by some stage"
    );
    // 50 declarations in the solver's files (the liquid pairs' stage declares four, and the
    // springs read its forces), 31 in the renderer's (the blit reads the frame, its sampler,
    // the panel's overlay, the volume's layer and a uniform; the contact shadow a uniform,
    // the density and a sampler, the solids its map and a sampler).
    assert_eq!(checked, 81, "bindings checked");
}

#[test]
fn every_mirror_matches_its_wgsl_struct() {
    for mirror in all_mirrors() {
        let mut found = 0;
        for s in all_stages() {
            let (m, _) = parse(s);
            let mut layouter = naga::proc::Layouter::default();
            layouter.update(m.to_ctx()).expect("layout");
            for (ty, t) in m.types.iter() {
                if t.name.as_deref() == Some(mirror.wgsl)
                    && matches!(t.inner, naga::TypeInner::Struct { .. })
                {
                    check_mirror(&m, &layouter, ty, mirror, s.file);
                    found += 1;
                }
            }
        }
        assert!(found > 0, "no WGSL struct {}", mirror.wgsl);
    }
}

#[test]
fn a_missing_stage_entry_or_binding_is_an_error() {
    use springbead::gpu::GpuError;
    let stages = springbead::render::stages::STAGES;
    let e = Stage::find(stages, "nope").expect_err("no such stage");
    assert!(matches!(e, GpuError::Stage { .. }), "{e}");
    assert!(e.to_string().contains("slices"), "{e}");
    let slices = Stage::find(stages, "slices").expect("slices");
    assert!(slices.entry("vs_nope", false).is_err());
    assert!(slices.bindings(1, false).is_err());
    let gradient = Stage::find(stages, "volume_gradient").expect("volume_gradient");
    // An entry point of the other form.
    assert!(gradient.entry("volume_gradient_staged", false).is_err());
    assert!(gradient.entry("volume_gradient_staged", true).is_ok());
    let names = |staged| -> Vec<&str> {
        gradient
            .bindings(0, staged)
            .expect("group 0")
            .map(|b| b.name)
            .collect()
    };
    assert_eq!(names(false), ["density", "normals"]);
    assert_eq!(names(true), ["density", "staged"]);
}
