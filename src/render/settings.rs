//! What a user tunes of a picture ([`RenderSettings`]), the colour rule of a material's
//! opacity ([`slice_absorption`]), the solids besides the body ([`Solids`]) and the frame's
//! stage times.

use glam::Vec3;

/// Render settings a user tunes.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RenderSettings {
    /// Slices through the volume. Default 128.
    pub slices: u32,
    /// Opacity scale of the transfer function. Default 1.
    pub opacity: f32,
    /// Opacity of each material, 0 (clear) to 1 (opaque), the scene's `opacity`: the slices
    /// absorb [`slice_absorption`] of it, the offline meshes blend by it. Default [1, 1].
    pub material_opacity: [f32; 2],
    /// Direction towards the light. Default (0.4, 1, 0.3).
    pub light_dir: Vec3,
    /// Colour of material 0 and of material 1 (linear RGB).
    pub colors: [Vec3; 2],
    /// Specular strength. Default 0.35.
    pub specular: f32,
    /// How dark the contact shadow under the body makes the floor at most, 0 (none) to 1
    /// (black). Default 0.7.
    pub contact_shadow: f32,
    /// Background colour (linear RGB).
    pub background: Vec3,
    /// Horizontal shift of the picture in clip space (-1 moves the centre half a frame
    /// left): the viewer centres the body in the part of the window its panel leaves free.
    /// Default 0.
    pub view_shift: f32,
    /// Share of the target's width and height the frame is drawn into, from its top-left
    /// corner (0.25 to 1): the viewer's adaptive quality draws smaller and upscales that
    /// part (the viewer's blit). Default 1.
    pub render_scale: f32,
}

impl Default for RenderSettings {
    fn default() -> Self {
        Self {
            slices: 128,
            opacity: 1.0,
            material_opacity: [1.0; 2],
            light_dir: Vec3::new(0.4, 1.0, 0.3),
            colors: [Vec3::new(0.85, 0.62, 0.45), Vec3::new(0.95, 0.6, 0.1)],
            specular: 0.35,
            contact_shadow: 0.7,
            background: Vec3::new(0.06, 0.07, 0.09),
            view_shift: 0.0,
            render_scale: 1.0,
        }
    }
}

impl RenderSettings {
    /// The defaults in the scene's material colours (a scene of one material: both its).
    pub fn for_scene(scene: &crate::scene::Scene) -> Self {
        let color = |i: usize| Vec3::from(scene.material_color(i));
        Self {
            colors: [color(0), color(1)],
            material_opacity: [scene.material_opacity(0), scene.material_opacity(1)],
            ..Default::default()
        }
    }
}

/// The slices' absorption scale of a material of `opacity` (0..1): 1 for an opaque one, as
/// before opacities, and the cube below, so that a low opacity lets most of the light
/// through the depth of a body (the slices absorb along the whole depth, where an offline
/// mesh blends once per front face).
pub fn slice_absorption(opacity: f32) -> f32 {
    opacity.clamp(0.0, 1.0).powi(3)
}

/// What is in the picture besides the body.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Solids {
    pub sphere: Option<(Vec3, f32)>,
    pub floor: Option<f32>,
}

impl Solids {
    /// The sphere and the floor of `params`.
    pub fn of(params: &crate::model::Params) -> Self {
        Self {
            sphere: params.sphere.map(|s| (Vec3::from(s.center_m), s.radius_m)),
            floor: params.floor.map(|f| f.height_m),
        }
    }
}

/// Milliseconds of one frame's stages.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct FrameTimes {
    pub upload_ms: f64,
    pub gradient_ms: f64,
    pub slices_ms: f64,
    pub readback_ms: f64,
}
