//! The contact shadow under the body: the floor darkens by the density above it, drawn from
//! the volume into a small map ([`CONTACT_MAP_TEXELS`] a side) that the floor reads.

use glam::Vec3;

use super::{RenderSettings, slice_absorption};
use crate::gpu::stages::{Mirror, mirror};

/// Keep in sync with `ContactUniforms` in shaders/render/contact_shadow.wgsl.
#[repr(C)]
#[derive(Clone, Copy, PartialEq, bytemuck::Pod, bytemuck::Zeroable)]
pub(super) struct ContactUniforms {
    pub(super) map: [f32; 4],
    pub(super) box_min: [f32; 4],
    pub(super) box_max: [f32; 4],
    pub(super) column: [f32; 4],
    pub(super) shadow: [f32; 4],
    pub(super) spread: [f32; 4],
}

/// Texels a side of the contact shadow's map. The shadow is soft (blurred by a cell and a
/// half at least), so a map this coarse over the floor around the body, filtered, shows no
/// texels; and its cost is the same at any window size.
pub(super) const CONTACT_MAP_TEXELS: u32 = 64;
/// The contact map's format: renderable and filterable everywhere (GL too).
pub(super) const CONTACT_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Rgba8Unorm;
/// How far the contact shadow's taps spread sideways per metre of height (45 degrees): a
/// wall of the body shades the floor beside it about as far out as it is high, as the sky
/// it hides would.
const CONTACT_CONE: f32 = 1.0;
/// The share of the way the column above a floor point leans towards the light: mostly
/// under the body (a contact shadow, not a cast one), yet more on the side away from it.
const CONTACT_LEAN: f32 = 0.5;

/// What the contact shadow's map is drawn from: the volume (its box, cells and surface
/// level), the floor's height and the light and opacities of `settings`. The shadow fades
/// to a half a fifth of the body's width above the floor and is blurred by a cell and a
/// half at it: scaled to the body, it reads alike at any size. Past six fade heights
/// (under 3 % left) the column is not followed, which keeps the map close round the body.
pub(super) fn contact_uniforms(
    (box_min, box_max, solid_level): (Vec3, Vec3, f32),
    dims: [u32; 3],
    floor_m: f32,
    settings: &RenderSettings,
) -> ContactUniforms {
    let size = box_max - box_min;
    let cell_m = (0..3)
        .map(|a| size[a] / dims[a].max(1) as f32)
        .fold(0.0, f32::max);
    let fade_m = (0.1 * (size.x + size.z)).max(2.0 * cell_m).max(1e-4);
    let blur_m = 1.5 * cell_m;
    let l = settings.light_dir.normalize_or(Vec3::Y);
    // A low light leans the column no further than one at 45 degrees would.
    let lean = CONTACT_LEAN * Vec3::new(l.x, 0.0, l.z) / l.y.max(std::f32::consts::FRAC_1_SQRT_2);
    let column = lean + Vec3::Y;
    let top_m = (box_max.y - floor_m).clamp(0.0, 6.0 * fade_m);
    let bottom_m = (box_min.y - floor_m).clamp(0.0, top_m);
    // The floor points whose column (and its spread) meets the volume.
    let reach = blur_m + CONTACT_CONE * top_m;
    let lo = Vec3::new(box_min.x, 0.0, box_min.z);
    let hi = Vec3::new(box_max.x, 0.0, box_max.z);
    let (a, b) = (lo - lean * bottom_m, lo - lean * top_m);
    let (c, d) = (hi - lean * bottom_m, hi - lean * top_m);
    let map_lo = a.min(b) - Vec3::splat(reach);
    let map_hi = c.max(d) + Vec3::splat(reach);
    ContactUniforms {
        map: [map_lo.x, map_lo.z, map_hi.x, map_hi.z],
        box_min: box_min.extend(solid_level.max(1e-3)).to_array(),
        box_max: box_max.extend(floor_m).to_array(),
        column: column.extend(top_m).to_array(),
        shadow: [
            settings.opacity * slice_absorption(settings.material_opacity[0]),
            settings.opacity * slice_absorption(settings.material_opacity[1]),
            fade_m,
            blur_m,
        ],
        spread: [CONTACT_MAP_TEXELS as f32, CONTACT_CONE, 0.0, 0.0],
    }
}

pub(super) const CONTACT_UNIFORMS: Mirror = mirror!(
    "ContactUniforms",
    ContactUniforms,
    [map, box_min, box_max, column, shadow, spread]
);
