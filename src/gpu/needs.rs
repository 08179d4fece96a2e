//! What each part of springbead needs of the GPU adapter ([`Needs`]) and the errors GPU
//! work returns ([`GpuError`]) instead of panicking.

use super::{FORMAT, SHADOW_SIZE};
use crate::model::IntegratorKind;

#[derive(Debug, thiserror::Error)]
pub enum GpuError {
    #[error("no GPU adapter: {0}")]
    NoAdapter(String),
    #[error("cannot open the GPU device: {0}")]
    Device(String),
    #[error("GPU {context}: {message}")]
    Wgpu { context: String, message: String },
    #[error("the GPU device was lost: {0}")]
    Lost(String),
    #[error(
        "{integrator} has no GPU implementation (GPU integrators: explicit-euler, symplectic-euler, velocity-verlet)"
    )]
    Unsupported { integrator: IntegratorKind },
    #[error(
        "the body needs {needed} bytes in one GPU buffer ({what}); this adapter allows {limit}"
    )]
    TooLarge {
        what: &'static str,
        needed: u64,
        limit: u64,
    },
    /// A stage, entry point or binding that the stage tables (see [`super::stages`]) lack: a
    /// programming error, reported before anything runs.
    #[error("GPU stage {stage}: {problem}")]
    Stage { stage: String, problem: String },
    /// The adapter lacks a capability (a downlevel flag, a limit, a texture format's use)
    /// that a part of springbead needs; nothing was created on the GPU for it.
    #[error("{what} cannot run on the GPU adapter {adapter}: it lacks {missing}")]
    Missing {
        what: String,
        adapter: String,
        missing: String,
    },
}

/// How a texture format is used, checked against the adapter's format features.
#[derive(Clone, Copy, Debug)]
pub struct FormatNeed {
    pub format: wgpu::TextureFormat,
    pub usages: wgpu::TextureUsages,
    /// Sampled with linear filtering, written as a storage texture, blended...
    pub flags: wgpu::TextureFormatFeatureFlags,
}

/// What one part of springbead needs from the adapter beyond WebGPU's downlevel baseline
/// (which GL and old drivers may not reach): checked with [`super::GpuContext::require`]
/// before the part creates anything, so a missing capability is one [`GpuError::Missing`]
/// line, never a wgpu validation panic.
#[derive(Clone, Copy, Debug)]
pub struct Needs {
    /// The part, as the error names it.
    pub what: &'static str,
    pub flags: wgpu::DownlevelFlags,
    /// Storage buffers one shader stage binds at once.
    pub storage_buffers: u32,
    /// Storage textures one shader stage binds at once.
    pub storage_textures: u32,
    /// Threads in one compute workgroup (along x, and in all).
    pub workgroup: u32,
    /// Side of the largest 2D texture it makes whatever the picture's size.
    pub texture_2d: u32,
    pub formats: &'static [FormatNeed],
}

const F_BIND: wgpu::TextureUsages = wgpu::TextureUsages::TEXTURE_BINDING;
const F_STORE: wgpu::TextureUsages = wgpu::TextureUsages::STORAGE_BINDING;
const F_FILTER: wgpu::TextureFormatFeatureFlags = wgpu::TextureFormatFeatureFlags::FILTERABLE;
const F_WRITE: wgpu::TextureFormatFeatureFlags =
    wgpu::TextureFormatFeatureFlags::STORAGE_WRITE_ONLY;

impl Needs {
    /// The GPU backend: the bindings of the solver's `SOLVER_BINDINGS` (one uniform,
    /// thirteen storage buffers) in every compute stage, workgroups of its `WORKGROUP`
    /// (`sim::gpu::stages` asserts both at compile time: this layer is below the solver).
    pub const SOLVER: Needs = Needs {
        what: "the GPU solver",
        flags: wgpu::DownlevelFlags::COMPUTE_SHADERS,
        storage_buffers: 13,
        storage_textures: 0,
        workgroup: 64,
        texture_2d: 0,
        formats: &[],
    };
    /// The slice renderer: the gradient pass writes the normals' 3D storage texture, the
    /// solids read their instances from a storage buffer in the vertex shader, the slices
    /// sample both 3D textures with linear filtering and blend into the sRGB target.
    pub const SLICES: Needs = Needs {
        what: "the slice renderer",
        flags: wgpu::DownlevelFlags::COMPUTE_SHADERS.union(wgpu::DownlevelFlags::VERTEX_STORAGE),
        storage_buffers: 1,
        storage_textures: 1,
        workgroup: 64,
        texture_2d: 0,
        formats: &[
            FormatNeed {
                format: wgpu::TextureFormat::Rgba8Unorm,
                // Storage too: the GPU-made volume writes the same texture.
                usages: F_BIND.union(wgpu::TextureUsages::COPY_DST).union(F_STORE),
                flags: F_FILTER,
            },
            FormatNeed {
                format: wgpu::TextureFormat::Rgba8Snorm,
                usages: F_BIND.union(F_STORE),
                flags: F_FILTER.union(F_WRITE),
            },
            FormatNeed {
                format: FORMAT,
                usages: wgpu::TextureUsages::RENDER_ATTACHMENT.union(wgpu::TextureUsages::COPY_SRC),
                flags: wgpu::TextureFormatFeatureFlags::BLENDABLE,
            },
        ],
    };
    /// The volume made on the GPU: four storage buffers and the density as a write-only
    /// 3D storage texture (or a fifth buffer copied into it, on GL).
    pub const GPU_VOLUME: Needs = Needs {
        what: "the GPU-made volume",
        flags: wgpu::DownlevelFlags::COMPUTE_SHADERS,
        storage_buffers: 5,
        storage_textures: 1,
        workgroup: 64,
        texture_2d: 0,
        formats: &[FormatNeed {
            format: wgpu::TextureFormat::Rgba8Unorm,
            usages: F_STORE,
            flags: F_WRITE,
        }],
    };
    /// The offline renderer: instances from a storage buffer in the vertex shader, a
    /// depth-compare sampler over the 2048² shadow map.
    pub const MESH: Needs = Needs {
        what: "the offline renderer",
        flags: wgpu::DownlevelFlags::VERTEX_STORAGE
            .union(wgpu::DownlevelFlags::COMPARISON_SAMPLERS),
        storage_buffers: 1,
        storage_textures: 0,
        workgroup: 0,
        texture_2d: SHADOW_SIZE,
        formats: &[
            FormatNeed {
                format: wgpu::TextureFormat::Depth32Float,
                usages: F_BIND.union(wgpu::TextureUsages::RENDER_ATTACHMENT),
                flags: wgpu::TextureFormatFeatureFlags::empty(),
            },
            FormatNeed {
                format: FORMAT,
                usages: wgpu::TextureUsages::RENDER_ATTACHMENT.union(wgpu::TextureUsages::COPY_SRC),
                flags: wgpu::TextureFormatFeatureFlags::empty(),
            },
        ],
    };
    /// Every part: the adapter choice prefers adapters that run them all.
    pub const ALL: [Needs; 4] = [Self::SOLVER, Self::SLICES, Self::GPU_VOLUME, Self::MESH];

    /// What of these needs an adapter with `caps`, `limits` and `formats` (the features of
    /// a format) lacks, one phrase each; empty when it has everything.
    pub fn missing(
        &self,
        caps: &wgpu::DownlevelCapabilities,
        limits: &wgpu::Limits,
        formats: impl Fn(wgpu::TextureFormat) -> wgpu::TextureFormatFeatures,
    ) -> Vec<String> {
        let mut out = Vec::new();
        let missing_flags = self.flags.difference(caps.flags);
        for (name, _) in missing_flags.iter_names() {
            out.push(format!("the downlevel flag {name}"));
        }
        let mut limit = |name: &str, needed: u32, has: u32| {
            if has < needed {
                out.push(format!("{name} >= {needed} (it has {has})"));
            }
        };
        limit(
            "max_storage_buffers_per_shader_stage",
            self.storage_buffers,
            limits.max_storage_buffers_per_shader_stage,
        );
        limit(
            "max_storage_textures_per_shader_stage",
            self.storage_textures,
            limits.max_storage_textures_per_shader_stage,
        );
        limit(
            "max_compute_workgroup_size_x",
            self.workgroup,
            limits.max_compute_workgroup_size_x,
        );
        limit(
            "max_compute_invocations_per_workgroup",
            self.workgroup,
            limits.max_compute_invocations_per_workgroup,
        );
        limit(
            "max_texture_dimension_2d",
            self.texture_2d,
            limits.max_texture_dimension_2d,
        );
        for f in self.formats {
            let has = formats(f.format);
            let usages = f.usages.difference(has.allowed_usages);
            let flags = f.flags.difference(has.flags);
            if !usages.is_empty() || !flags.is_empty() {
                out.push(format!("{:?} textures with {usages:?} {flags:?}", f.format));
            }
        }
        out
    }
}
