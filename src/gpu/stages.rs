//! The GPU stages' machinery: a [`Stage`] is one WGSL file with its entry points and its
//! bindings by name, kind and visibility, declared once in a table (the solver's in
//! `sim::gpu::stages`, the renderer's in `render::stages`). Pipelines, bind group layouts and
//! bind groups are made from those tables, and `tests/shaders.rs` checks every
//! `@group/@binding` of every WGSL file against them with naga. A stage, entry point or
//! binding missing from a table is a [`GpuError::Stage`]. A [`Mirror`] is a Rust struct's
//! layout, checked against the WGSL struct it mirrors.

use std::borrow::Cow;
use std::mem::size_of;

use super::GpuError;

/// What a binding is, as the bind group layout and the WGSL declaration say it.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum BindingKind {
    /// `var<uniform>`.
    Uniform,
    /// `var<storage, read>`.
    StorageRead,
    /// `var<storage, read_write>`.
    StorageReadWrite,
    /// A sampled float texture (`texture_2d<f32>`, `texture_3d<f32>`).
    Texture {
        filterable: bool,
        dim: wgpu::TextureViewDimension,
    },
    /// `texture_depth_2d`.
    DepthTexture,
    /// A write-only storage texture (`texture_storage_3d<format, write>`).
    StorageTexture {
        format: wgpu::TextureFormat,
        dim: wgpu::TextureViewDimension,
    },
    /// `sampler` (filtering).
    Sampler,
    /// `sampler_comparison`.
    ComparisonSampler,
}

impl BindingKind {
    /// Whether it takes a storage buffer slot of a shader stage.
    pub const fn is_storage_buffer(self) -> bool {
        matches!(self, Self::StorageRead | Self::StorageReadWrite)
    }

    fn layout(self) -> wgpu::BindingType {
        let buffer = |ty| wgpu::BindingType::Buffer {
            ty,
            has_dynamic_offset: false,
            min_binding_size: None,
        };
        match self {
            Self::Uniform => buffer(wgpu::BufferBindingType::Uniform),
            Self::StorageRead => buffer(wgpu::BufferBindingType::Storage { read_only: true }),
            Self::StorageReadWrite => buffer(wgpu::BufferBindingType::Storage { read_only: false }),
            Self::Texture { filterable, dim } => wgpu::BindingType::Texture {
                sample_type: wgpu::TextureSampleType::Float { filterable },
                view_dimension: dim,
                multisampled: false,
            },
            Self::DepthTexture => wgpu::BindingType::Texture {
                sample_type: wgpu::TextureSampleType::Depth,
                view_dimension: wgpu::TextureViewDimension::D2,
                multisampled: false,
            },
            Self::StorageTexture { format, dim } => wgpu::BindingType::StorageTexture {
                access: wgpu::StorageTextureAccess::WriteOnly,
                format,
                view_dimension: dim,
            },
            Self::Sampler => wgpu::BindingType::Sampler(wgpu::SamplerBindingType::Filtering),
            Self::ComparisonSampler => {
                wgpu::BindingType::Sampler(wgpu::SamplerBindingType::Comparison)
            }
        }
    }
}

/// Which form of a stage a binding or entry point belongs to. Where 3D storage textures
/// cannot be written (`render::staged_3d_writes`: GL) a stage writes a buffer instead,
/// through its own entry point and binding.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Form {
    Both,
    /// Writes the 3D storage texture itself.
    Direct,
    /// Writes a buffer that is then copied into the texture.
    Staged,
}

impl Form {
    /// Whether it is part of the stage in its staged (`true`) or direct form.
    pub fn in_form(self, staged: bool) -> bool {
        match self {
            Form::Both => true,
            Form::Direct => !staged,
            Form::Staged => staged,
        }
    }
}

/// A `#[repr(C)]` Rust struct that mirrors a WGSL struct: its size and field offsets, which
/// `tests/shaders.rs` compares with naga's layout (made with `mirror!`).
#[derive(Debug)]
pub struct Mirror {
    /// The WGSL struct's name.
    pub wgsl: &'static str,
    pub size: usize,
    /// The fields in order, with their offsets.
    pub fields: &'static [(&'static str, usize)],
}

/// A [`Mirror`] of the Rust struct `$ty` for the WGSL struct `$wgsl`, listing every field.
macro_rules! mirror {
    ($wgsl:literal, $ty:ty, [$($field:ident),* $(,)?]) => {
        $crate::gpu::stages::Mirror {
            wgsl: $wgsl,
            size: ::std::mem::size_of::<$ty>(),
            fields: &[$((stringify!($field), ::std::mem::offset_of!($ty, $field))),*],
        }
    };
}
pub(crate) use mirror;

/// One `@group(g) @binding(b)` of a bind group layout.
#[derive(Debug)]
pub struct Binding {
    /// The WGSL variable's name; bind groups name their resources by it.
    pub name: &'static str,
    pub binding: u32,
    pub kind: BindingKind,
    pub visibility: wgpu::ShaderStages,
    pub form: Form,
    /// The Rust struct that mirrors the variable's type (its element's, for an array).
    pub mirror: Option<&'static Mirror>,
}

impl Binding {
    /// A binding in both forms, with no mirrored struct.
    pub const fn new(
        name: &'static str,
        binding: u32,
        kind: BindingKind,
        visibility: wgpu::ShaderStages,
    ) -> Self {
        Self {
            name,
            binding,
            kind,
            visibility,
            form: Form::Both,
            mirror: None,
        }
    }

    pub const fn mirrors(self, mirror: &'static Mirror) -> Self {
        Self {
            mirror: Some(mirror),
            ..self
        }
    }

    pub const fn only(self, form: Form) -> Self {
        Self { form, ..self }
    }
}

/// An entry point of a stage.
#[derive(Debug)]
pub struct Entry {
    pub name: &'static str,
    pub form: Form,
}

impl Entry {
    pub const fn new(name: &'static str) -> Self {
        Self {
            name,
            form: Form::Both,
        }
    }

    pub const fn only(name: &'static str, form: Form) -> Self {
        Self { name, form }
    }
}

/// One WGSL file: its entry points and its bind group layouts.
#[derive(Debug)]
pub struct Stage {
    pub name: &'static str,
    /// The file, relative to `shaders/`.
    pub file: &'static str,
    pub source: &'static str,
    /// Whether `shaders/common.wgsl` is compiled first.
    pub common: bool,
    pub entries: &'static [Entry],
    /// The bindings of each bind group, by group index.
    pub groups: &'static [&'static [Binding]],
    /// Whether its layout is shared with other stages, so that the file declares only
    /// some of its bindings (the solver's stages); otherwise it declares them all.
    pub shared_layout: bool,
}

/// `shaders/common.wgsl`, compiled before the solver's stages and the GPU-made volume.
pub const COMMON: &str = include_str!("../../shaders/common.wgsl");

impl Stage {
    fn error(&self, problem: String) -> GpuError {
        GpuError::Stage {
            stage: self.name.to_string(),
            problem,
        }
    }

    /// The stage named `name` in `table`.
    pub fn find(table: &'static [Stage], name: &str) -> Result<&'static Stage, GpuError> {
        Ok(&table[index(table, name)?])
    }

    /// The full WGSL source (common definitions first, where it uses them).
    pub fn full_source(&self) -> Cow<'static, str> {
        if self.common {
            Cow::Owned(format!("{COMMON}\n{}", self.source))
        } else {
            Cow::Borrowed(self.source)
        }
    }

    pub fn module(&self, device: &wgpu::Device) -> wgpu::ShaderModule {
        device.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some(self.name),
            source: wgpu::ShaderSource::Wgsl(self.full_source()),
        })
    }

    /// The entry point `name`, when the stage has it in this form.
    pub fn entry(&self, name: &str, staged: bool) -> Result<&'static str, GpuError> {
        match self.entries.iter().find(|e| e.name == name) {
            Some(e) if e.form.in_form(staged) => Ok(e.name),
            Some(e) => Err(self.error(format!(
                "the entry point {name} is only in the {:?} form",
                e.form
            ))),
            None => Err(self.error(format!("no entry point {name}"))),
        }
    }

    /// The bindings of `group` in this form.
    pub fn bindings(
        &self,
        group: usize,
        staged: bool,
    ) -> Result<impl Iterator<Item = &'static Binding>, GpuError> {
        let bindings = self.groups.get(group).ok_or_else(|| {
            self.error(format!(
                "no bind group {group} (it has {})",
                self.groups.len()
            ))
        })?;
        Ok(bindings.iter().filter(move |b| b.form.in_form(staged)))
    }

    /// The layout of bind group `group` in this form.
    pub fn bind_group_layout(
        &self,
        device: &wgpu::Device,
        group: usize,
        staged: bool,
    ) -> Result<wgpu::BindGroupLayout, GpuError> {
        let entries: Vec<wgpu::BindGroupLayoutEntry> = self
            .bindings(group, staged)?
            .map(|b| wgpu::BindGroupLayoutEntry {
                binding: b.binding,
                visibility: b.visibility,
                ty: b.kind.layout(),
                count: None,
            })
            .collect();
        Ok(
            device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
                label: Some(self.name),
                entries: &entries,
            }),
        )
    }

    /// A bind group of `group` in this form, each binding given its resource by name: a
    /// binding without one, or a name the group lacks, is an error.
    pub fn bind_group(
        &self,
        device: &wgpu::Device,
        group: usize,
        staged: bool,
        layout: &wgpu::BindGroupLayout,
        resources: &[(&str, wgpu::BindingResource<'_>)],
    ) -> Result<wgpu::BindGroup, GpuError> {
        let bindings: Vec<&Binding> = self.bindings(group, staged)?.collect();
        if let Some((name, _)) = resources
            .iter()
            .find(|(n, _)| !bindings.iter().any(|b| b.name == *n))
        {
            return Err(self.error(format!(
                "bind group {group} has no binding {name} in this form"
            )));
        }
        let mut entries = Vec::with_capacity(bindings.len());
        for b in bindings {
            let resource = resources
                .iter()
                .find(|(n, _)| *n == b.name)
                .map(|(_, r)| r.clone())
                .ok_or_else(|| {
                    self.error(format!(
                        "no resource for the binding {} of bind group {group}",
                        b.name
                    ))
                })?;
            entries.push(wgpu::BindGroupEntry {
                binding: b.binding,
                resource,
            });
        }
        Ok(device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some(self.name),
            layout,
            entries: &entries,
        }))
    }

    /// The compute pipeline of the entry point `entry`.
    pub fn compute_pipeline(
        &self,
        device: &wgpu::Device,
        layout: &wgpu::PipelineLayout,
        module: &wgpu::ShaderModule,
        entry: &str,
        staged: bool,
    ) -> Result<wgpu::ComputePipeline, GpuError> {
        let entry = self.entry(entry, staged)?;
        Ok(
            device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
                label: Some(entry),
                layout: Some(layout),
                module,
                entry_point: Some(entry),
                compilation_options: Default::default(),
                cache: None,
            }),
        )
    }
}

/// Where the stage named `name` is in `table`.
pub fn index(table: &[Stage], name: &str) -> Result<usize, GpuError> {
    table
        .iter()
        .position(|s| s.name == name)
        .ok_or_else(|| GpuError::Stage {
            stage: name.to_string(),
            problem: format!(
                "no such stage (the table has {})",
                table.iter().map(|s| s.name).collect::<Vec<_>>().join(", ")
            ),
        })
}

/// A pipeline layout of `groups`.
pub fn pipeline_layout(
    device: &wgpu::Device,
    label: &str,
    groups: &[&wgpu::BindGroupLayout],
) -> wgpu::PipelineLayout {
    let groups: Vec<Option<&wgpu::BindGroupLayout>> = groups.iter().map(|g| Some(*g)).collect();
    device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
        label: Some(label),
        bind_group_layouts: &groups,
        immediate_size: 0,
    })
}

/// The storage buffers of `bindings` (the slots a stage binding them all takes).
pub const fn storage_buffers(bindings: &[Binding]) -> u32 {
    let mut n = 0;
    let mut i = 0;
    while i < bindings.len() {
        if bindings[i].kind.is_storage_buffer() {
            n += 1;
        }
        i += 1;
    }
    n
}

/// A `vec4<f32>` element of the per-bead arrays.
pub const VEC4: Mirror = Mirror {
    wgsl: "vec4<f32>",
    size: size_of::<[f32; 4]>(),
    fields: &[],
};
