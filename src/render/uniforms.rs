//! The `#[repr(C)]` uniforms and instances of the slice renderer's shaders and of the
//! viewer's blit, each the mirror of a WGSL struct (`tests/shaders.rs` checks them).

use super::MIN_RENDER_SCALE;
use crate::gpu::stages::{Mirror, mirror};

/// Keep in sync with `SliceUniforms` in shaders/render/slices.wgsl.
#[repr(C)]
#[derive(Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
pub(super) struct SliceUniforms {
    pub(super) view_proj: [[f32; 4]; 4],
    pub(super) box_min: [f32; 4],
    pub(super) box_max: [f32; 4],
    pub(super) eye: [f32; 4],
    pub(super) light: [f32; 4],
    pub(super) color0: [f32; 4],
    pub(super) color1: [f32; 4],
    pub(super) transfer: [f32; 4],
}

/// Keep in sync with `SolidUniforms` in shaders/render/solids.wgsl.
#[repr(C)]
#[derive(Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
pub(super) struct SolidUniforms {
    pub(super) view_proj: [[f32; 4]; 4],
    pub(super) light: [f32; 4],
    pub(super) map: [f32; 4],
}

/// Keep in sync with `Instance` in shaders/render/solids.wgsl.
#[repr(C)]
#[derive(Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
pub(super) struct SolidInstance {
    pub(super) place: [f32; 4],
    pub(super) color: [f32; 4],
}

pub(super) const SLICE_UNIFORMS: Mirror = mirror!(
    "SliceUniforms",
    SliceUniforms,
    [
        view_proj, box_min, box_max, eye, light, color0, color1, transfer
    ]
);
pub(super) const SOLID_UNIFORMS: Mirror =
    mirror!("SolidUniforms", SolidUniforms, [view_proj, light, map]);
pub(super) const SOLID_INSTANCE: Mirror = mirror!("Instance", SolidInstance, [place, color]);

/// Keep in sync with `BlitUniforms` in shaders/render/blit.wgsl.
#[repr(C)]
#[derive(Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
pub struct BlitUniforms {
    pub part: [f32; 4],
    pub convert: [f32; 4],
}

impl BlitUniforms {
    /// For a frame of `width` × `height` drawn at `scale` (its top-left part, a whole
    /// number of pixels as the viewport rounds it); `srgb_source`: the frame is read
    /// through its sRGB view; `srgb_target`: the target is sRGB.
    pub fn new(width: u32, height: u32, scale: f32, srgb_source: bool, srgb_target: bool) -> Self {
        let scale = scale.clamp(MIN_RENDER_SCALE, 1.0);
        let (w, h) = (width.max(1) as f32, height.max(1) as f32);
        Self {
            part: [
                (w * scale).round().max(1.0) / w,
                (h * scale).round().max(1.0) / h,
                0.5 / w,
                0.5 / h,
            ],
            convert: [
                f32::from(u8::from(srgb_source)),
                f32::from(u8::from(srgb_target)),
                0.0,
                0.0,
            ],
        }
    }
}

pub(super) const BLIT_UNIFORMS: Mirror = mirror!("BlitUniforms", BlitUniforms, [part, convert]);
