//! The GPU layer, between the model and the solver: the opened device ([`GpuContext`]) and
//! the adapter choice, what each part needs of the adapter ([`Needs`]), the errors GPU work
//! returns ([`GpuError`]), the stage, binding and mirror machinery that the solver's and the
//! renderer's stage tables are made of ([`stages`]), and what the renderer reads of a body
//! that lives on the GPU ([`GpuBody`]). Neither the solver (`sim::gpu`) nor the renderer
//! (`render`) is named here: both build on it, and the renderer never names the solver.

pub mod body;
pub mod context;
pub mod needs;
pub mod stages;

pub use body::{BodyGrid, GpuBody};
pub use context::{AdapterDesc, GpuContext, adapter_rank};
pub use needs::{FormatNeed, GpuError, Needs};
pub use stages::{COMMON, Stage};

/// Colour format of every render target (the adapter checks in [`Needs`] name it, so it
/// lives here, below the renderer).
pub const FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Rgba8UnormSrgb;

/// Side of the offline renderer's shadow map, texels. 2048 keeps the shadow's edge under a
/// bead spacing for bodies a metre across.
pub const SHADOW_SIZE: u32 = 2048;
