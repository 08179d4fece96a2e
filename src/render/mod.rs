//! The slice-based volume renderer (Tamura et al. 2006): the bead density in a 3D texture,
//! axis-aligned slices drawn back to front with premultiplied alpha, shaded with the density
//! gradient as the normal, over the opaque sphere and floor; the floor darkens under the
//! body by the density above it (a soft contact shadow, from the same volume texture).
//!
//! Frame code renders into a `wgpu::TextureView` and never sees a window: the headless
//! capture here and a window share it.

pub mod camera;
mod capture;
mod contact;
mod geometry;
pub mod gpu_volume;
mod layered;
pub mod mesh;
mod offscreen;
mod passes;
mod renderer;
mod settings;
pub mod stages;
mod textures;
mod uniforms;
pub mod volume;
mod volume_upload;

pub use camera::Camera;
pub use capture::Capture;
pub use offscreen::{Offscreen, save_png};
pub use renderer::{VolumeRenderer, VolumeTarget};
pub use settings::{FrameTimes, RenderSettings, Solids, slice_absorption};
pub use uniforms::BlitUniforms;
pub use volume::{BeadView, Volume};

pub(crate) use geometry::{Vertex, geometry_buffers, meshes};
pub(crate) use passes::{clear_pass, color_pass, timed_submit};
pub(crate) use textures::{copy_staged, depth_view, staged_3d_writes, staged_buffer, texture_2d};

/// Colour format of every render target.
pub use crate::gpu::FORMAT;
/// [`FORMAT`] without the sRGB encoding (a view format of every target on adapters with
/// `DownlevelFlags::VIEW_FORMATS`; GL has none).
pub const LINEAR_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Rgba8Unorm;
pub(crate) const DEPTH: wgpu::TextureFormat = wgpu::TextureFormat::Depth32Float;

/// The smallest [`RenderSettings::render_scale`]: a quarter of the width and the height.
pub const MIN_RENDER_SCALE: f32 = 0.25;
