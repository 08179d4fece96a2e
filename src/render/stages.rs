//! The renderer's GPU stages, declared once (see [`crate::gpu::stages`]): each file of
//! `shaders/render/` with its entry points and bindings. The renderer's pipelines, bind
//! group layouts and bind groups are made from this table; `tests/shaders.rs` checks the
//! WGSL against it.

use crate::gpu::stages::{Binding, BindingKind, Entry, Form, Mirror, Stage, VEC4};

use BindingKind::{StorageRead as Read, StorageReadWrite as ReadWrite, Uniform};
use wgpu::ShaderStages as S;
use wgpu::TextureViewDimension::{D2, D3};

const C: S = S::COMPUTE;
const V: S = S::VERTEX;
const F: S = S::FRAGMENT;
const VF: S = S::VERTEX.union(S::FRAGMENT);

/// Every `#[repr(C)]` struct of the renderer that mirrors a WGSL struct.
pub const MIRRORS: &[&Mirror] = &[
    &super::uniforms::SLICE_UNIFORMS,
    &super::uniforms::SOLID_UNIFORMS,
    &super::uniforms::SOLID_INSTANCE,
    &super::contact::CONTACT_UNIFORMS,
    &super::mesh::MESH_UNIFORMS,
    &super::mesh::MESH_INSTANCE,
    &super::gpu_volume::VOLUME_UNIFORMS,
    &super::uniforms::BLIT_UNIFORMS,
];

macro_rules! render {
    ($name:literal, common: $common:literal, [$($entry:expr),* $(,)?], [$($group:expr),* $(,)?]) => {
        Stage {
            name: $name,
            file: concat!("render/", $name, ".wgsl"),
            source: include_str!(concat!("../../shaders/render/", $name, ".wgsl")),
            common: $common,
            entries: &[$($entry),*],
            groups: &[$($group),*],
            shared_layout: false,
        }
    };
}

/// Every render stage (a file `shaders/render/<name>.wgsl` each).
pub const STAGES: &[Stage] = &[
    // The normals of the density volume, from its gradient.
    render!(
        "volume_gradient",
        common: false,
        [
            Entry::only("volume_gradient", Form::Direct),
            Entry::only("volume_gradient_staged", Form::Staged),
        ],
        [&[
            Binding::new(
                "density",
                0,
                BindingKind::Texture {
                    filterable: false,
                    dim: D3
                },
                C
            ),
            Binding::new(
                "normals",
                1,
                BindingKind::StorageTexture {
                    format: wgpu::TextureFormat::Rgba8Snorm,
                    dim: D3
                },
                C
            )
            .only(Form::Direct),
            Binding::new("staged", 2, ReadWrite, C).only(Form::Staged),
        ]]
    ),
    // The slices through the volume.
    render!(
        "slices",
        common: false,
        [Entry::new("vs_slice"), Entry::new("fs_slice")],
        [&[
            Binding::new("u", 0, Uniform, VF).mirrors(&super::uniforms::SLICE_UNIFORMS),
            Binding::new(
                "density",
                1,
                BindingKind::Texture {
                    filterable: true,
                    dim: D3
                },
                F.union(C)
            ),
            Binding::new(
                "normals",
                2,
                BindingKind::Texture {
                    filterable: true,
                    dim: D3
                },
                F.union(C)
            ),
            Binding::new("linear", 3, BindingKind::Sampler, F),
        ]]
    ),
    // The sphere and the floor under the slices, the floor with the body's contact shadow.
    render!(
        "solids",
        common: false,
        [
            Entry::new("vs_solid"),
            Entry::new("fs_solid"),
            Entry::new("fs_solid_sharp"),
            Entry::new("fs_solid_shadow"),
        ],
        [&[
            Binding::new("u", 0, Uniform, VF).mirrors(&super::uniforms::SOLID_UNIFORMS),
            Binding::new("instances", 1, Read, V).mirrors(&super::uniforms::SOLID_INSTANCE),
            Binding::new(
                "contact",
                2,
                BindingKind::Texture {
                    filterable: true,
                    dim: D2
                },
                F
            ),
            Binding::new("linear", 3, BindingKind::Sampler, F),
        ]]
    ),
    // The floor's contact shadow: a map of what the density above each floor point hides
    // of the light, read by the floor in `solids`.
    render!(
        "contact_shadow",
        common: false,
        [Entry::new("vs_contact"), Entry::new("fs_contact")],
        [&[
            Binding::new("u", 0, Uniform, F).mirrors(&super::contact::CONTACT_UNIFORMS),
            Binding::new(
                "density",
                1,
                BindingKind::Texture {
                    filterable: true,
                    dim: D3
                },
                F
            ),
            Binding::new("linear", 2, BindingKind::Sampler, F),
        ]]
    ),
    // The viewer's one pass to the window: the drawn part of the frame stretched over it
    // (layered: the volume's layer stretched over the solids), the panel's overlay on top.
    render!(
        "blit",
        common: false,
        [
            Entry::new("vs"),
            Entry::new("fs"),
            Entry::new("fs_frame"),
            Entry::new("fs_layered"),
            Entry::new("fs_frame_layered"),
            Entry::new("fs_sharp"),
            Entry::new("fs_frame_sharp"),
        ],
        [&[
            Binding::new("u", 0, Uniform, F).mirrors(&super::uniforms::BLIT_UNIFORMS),
            Binding::new(
                "frame",
                1,
                BindingKind::Texture {
                    filterable: true,
                    dim: D2
                },
                F
            ),
            Binding::new("linear", 2, BindingKind::Sampler, F),
            Binding::new(
                "overlay",
                3,
                BindingKind::Texture {
                    filterable: false,
                    dim: D2
                },
                F
            ),
            Binding::new(
                "layer",
                4,
                BindingKind::Texture {
                    filterable: true,
                    dim: D2
                },
                F
            ),
        ]]
    ),
    // The density volume made from the GPU solver's buffers: `params`, `grid` and `pos` are
    // the solver's, in its layout (common.wgsl); their Rust mirrors are the solver's, which
    // tests/shaders.rs checks these bindings against by name (the renderer does not name
    // the solver).
    render!(
        "render_volume",
        common: true,
        [
            Entry::new("volume_clear"),
            Entry::new("volume_splat"),
            Entry::only("volume_write", Form::Direct),
            Entry::only("volume_write_staged", Form::Staged),
        ],
        [&[
            Binding::new("params", 0, Uniform, C),
            Binding::new("grid", 1, Read, C),
            Binding::new("pos", 2, Read, C).mirrors(&VEC4),
            Binding::new("material", 3, Read, C),
            Binding::new("accum", 4, ReadWrite, C),
            Binding::new(
                "volume",
                5,
                BindingKind::StorageTexture {
                    format: wgpu::TextureFormat::Rgba8Unorm,
                    dim: D3
                },
                C
            )
            .only(Form::Direct),
            Binding::new("vol", 6, Uniform, C).mirrors(&super::gpu_volume::VOLUME_UNIFORMS),
            Binding::new("staged", 7, ReadWrite, C).only(Form::Staged),
        ]]
    ),
    // The offline renderer: group 0 the scene, group 1 the shadow map (the shadow pass,
    // which renders into that map, binds group 0 only).
    render!(
        "mesh",
        common: false,
        [
            Entry::new("vs_shadow"),
            Entry::new("vs_mesh"),
            Entry::new("fs_mesh"),
        ],
        [
            &[
                Binding::new("u", 0, Uniform, VF).mirrors(&super::mesh::MESH_UNIFORMS),
                Binding::new("instances", 1, Read, VF).mirrors(&super::mesh::MESH_INSTANCE),
            ],
            &[
                Binding::new("shadow_map", 0, BindingKind::DepthTexture, F),
                Binding::new("shadow_sampler", 1, BindingKind::ComparisonSampler, F),
            ],
        ]
    ),
];
