//! Drawing a frame: the view's uniforms, then the solids and the slices into the target, or
//! (layered, at a render scale below 1) the solids at full resolution into the target and
//! the volume, smaller, into a layer that the viewer's blit lays over them.

use glam::{Mat4, Vec3};

use super::contact::contact_uniforms;
use super::passes::{clear_pass, clear_pass_transparent, color_pass, timed_submit};
use super::uniforms::{SliceUniforms, SolidInstance, SolidUniforms};
use super::{
    Camera, FrameTimes, MIN_RENDER_SCALE, RenderSettings, Solids, Volume, VolumeRenderer,
    slice_absorption,
};
use crate::gpu::{GpuContext, GpuError};

impl VolumeRenderer {
    /// Uploads the volume, the camera and the solids for the next frame.
    pub fn update(
        &mut self,
        ctx: &GpuContext,
        volume: &Volume,
        camera: &Camera,
        solids: &Solids,
        settings: &RenderSettings,
    ) -> Result<(), GpuError> {
        self.upload_volume(ctx, volume)?;
        self.update_view(ctx, camera, solids, settings);
        Ok(())
    }

    /// The camera, the solids and the settings for the next frame.
    pub fn update_view(
        &mut self,
        ctx: &GpuContext,
        camera: &Camera,
        solids: &Solids,
        settings: &RenderSettings,
    ) {
        let (box_min, box_max, solid_level) = self.volume_box;
        let center = (box_min + box_max) * 0.5;
        let aspect = self.width as f32 / self.height.max(1) as f32;
        let view_proj: Mat4 = Mat4::from_translation(Vec3::new(settings.view_shift, 0.0, 0.0))
            * camera.view_proj(aspect);
        let view = view_proj.to_cols_array();
        self.view_still = self.last_view.is_none_or(|v| v == view);
        self.last_view = Some(view);
        let eye = camera.eye();
        let dir = (center - eye).normalize_or_zero();
        let axis = (0..3)
            .max_by(|&a, &b| dir[a].abs().total_cmp(&dir[b].abs()))
            .unwrap_or(2);
        // Viewed along +axis, the far end is the high coordinate: draw from high to low.
        let from_high = dir[axis] > 0.0;
        let su = SliceUniforms {
            view_proj: view_proj.to_cols_array_2d(),
            box_min: box_min.extend(settings.slices.max(1) as f32).to_array(),
            box_max: box_max.extend(axis as f32).to_array(),
            eye: eye.extend(if from_high { 1.0 } else { 0.0 }).to_array(),
            light: settings
                .light_dir
                .extend(settings.opacity * slice_absorption(settings.material_opacity[0]))
                .to_array(),
            color0: settings.colors[0].extend(1.0).to_array(),
            color1: settings.colors[1].extend(1.0).to_array(),
            transfer: [
                solid_level,
                settings.specular,
                24.0,
                settings.opacity * slice_absorption(settings.material_opacity[1]),
            ],
        };
        ctx.queue
            .write_buffer(&self.slice_uniforms, 0, bytemuck::bytes_of(&su));
        self.contact_next = contact_uniforms(
            (box_min, box_max, solid_level),
            self.volume.as_ref().map_or([1; 3], |v| v.dims),
            solids.floor.unwrap_or(0.0),
            settings,
        );
        let sol = SolidUniforms {
            view_proj: view_proj.to_cols_array_2d(),
            light: settings
                .light_dir
                .extend(settings.contact_shadow.clamp(0.0, 1.0))
                .to_array(),
            map: self.contact_next.map,
        };
        ctx.queue
            .write_buffer(&self.solid_uniforms, 0, bytemuck::bytes_of(&sol));
        let sphere = solids.sphere.map_or(
            SolidInstance {
                place: [0.0; 4],
                color: [0.0; 4],
            },
            |(c, r)| SolidInstance {
                place: c.extend(r).to_array(),
                color: [0.55, 0.6, 0.7, 0.0],
            },
        );
        let floor = SolidInstance {
            place: Vec3::new(0.0, solids.floor.unwrap_or(0.0), 0.0)
                .extend(6.0)
                .to_array(),
            // w: the floor (its checker and the contact shadow).
            color: [0.42, 0.44, 0.47, 1.0],
        };
        ctx.queue
            .write_buffer(&self.instances, 0, bytemuck::cast_slice(&[sphere, floor]));
        self.draw_solids = [solids.sphere.is_some(), solids.floor.is_some()];
        self.cover = cover(
            view_proj,
            (box_min, box_max),
            solids.floor.map(|y| (y, self.contact_next.map)),
            (self.width, self.height),
        );
        // The sharp solids' inputs: the contact shadow's map and strength are not theirs.
        let sharp_uniforms = SolidUniforms {
            light: settings.light_dir.extend(0.0).to_array(),
            map: [0.0; 4],
            ..sol
        };
        self.sharp_next.clear();
        self.sharp_next
            .extend_from_slice(bytemuck::bytes_of(&sharp_uniforms));
        self.sharp_next
            .extend_from_slice(bytemuck::cast_slice(&[sphere, floor]));
        self.sharp_next
            .extend_from_slice(bytemuck::cast_slice(&settings.background.to_array()));
        self.sharp_next.extend(self.draw_solids.map(u8::from));
    }

    /// Renders the frame into `target` (a view of a [`super::FORMAT`] texture of the renderer's
    /// size); returns the gradient and slice times (each stage waits for the GPU).
    pub fn render(
        &self,
        ctx: &GpuContext,
        target: &wgpu::TextureView,
        settings: &RenderSettings,
    ) -> Result<FrameTimes, GpuError> {
        self.render_layered(ctx, target, None, settings)
    }

    /// [`VolumeRenderer::render`]; with a `layer` (a second [`super::FORMAT`] target of the same
    /// size) and a render scale below 1, the sphere and the floor go into `target` at its
    /// full resolution and the volume, smaller, into the layer's top-left part as
    /// premultiplied colour over transparent, tested against the solids' depth at its own
    /// resolution: the viewer's blit lays the layer over the solids, so their edges stay
    /// sharp while the volume is drawn small.
    pub fn render_layered(
        &self,
        ctx: &GpuContext,
        target: &wgpu::TextureView,
        layer: Option<&wgpu::TextureView>,
        settings: &RenderSettings,
    ) -> Result<FrameTimes, GpuError> {
        let mut times = FrameTimes {
            gradient_ms: self.update_normals(ctx)?,
            ..Default::default()
        };
        let Some(v) = &self.volume else {
            return Ok(times);
        };
        let scale = settings.render_scale.clamp(MIN_RENDER_SCALE, 1.0);
        // The contact shadow's map, when what it shows changed (the floor reads it).
        let contact = self.draw_solids[1]
            && settings.contact_shadow > 0.0
            && self.contact_drawn.get() != Some(self.contact_next);
        if contact {
            ctx.queue.write_buffer(
                &self.contact_uniforms,
                0,
                bytemuck::bytes_of(&self.contact_next),
            );
            self.contact_drawn.set(Some(self.contact_next));
        }
        times.slices_ms = timed_submit(ctx, "drawing the slices", |enc| {
            if contact {
                let mut pass =
                    color_pass(enc, "contact shadow", &self.contact_map, wgpu::Color::BLACK);
                pass.set_pipeline(&self.contact_pipeline);
                pass.set_bind_group(0, &v.contact_bind, &[]);
                pass.draw(0..3, 0..1);
            }
            let layered = layer.filter(|_| scale < 1.0 && self.view_still);
            self.layered_last.set(layered.is_some());
            let mut sharp = self.sharp_drawn.borrow_mut();
            if layered.is_none() {
                *sharp = None;
            } else if sharp.as_deref() != Some(&self.sharp_next[..]) {
                // The solids at the target's own resolution, with their own depth, when
                // they moved (the camera, the sphere) or the target was drawn over.
                let mut pass = clear_pass(
                    enc,
                    "solids",
                    Some((target, settings.background)),
                    &self.depth,
                );
                self.draw_solids_into(&mut pass, &self.sharp_pipeline);
                *sharp = Some(self.sharp_next.clone());
            }
            // The volume: into the layer (transparent where it is not, the solids' depth
            // only) or over the solids in the target, in its top-left part when smaller.
            let mut pass = match layered {
                Some(l) => clear_pass_transparent(enc, "volume layer", l, &self.depth),
                None => clear_pass(
                    enc,
                    "frame",
                    Some((target, settings.background)),
                    &self.depth,
                ),
            };
            if scale < 1.0 {
                pass.set_viewport(
                    0.0,
                    0.0,
                    (self.width as f32 * scale).round().max(1.0),
                    (self.height as f32 * scale).round().max(1.0),
                    0.0,
                    1.0,
                );
            }
            let solids = if layered.is_some() {
                &self.shadow_pipeline
            } else {
                &self.solid_pipeline
            };
            self.draw_solids_into(&mut pass, solids);
            pass.set_pipeline(&self.slice_pipeline);
            pass.set_bind_group(0, &v.slice_bind, &[]);
            pass.draw(0..6, 0..settings.slices.max(1));
        })?;
        Ok(times)
    }
}

/// The pixels of a `size` target that the volume's box and the contact shadow's floor
/// rectangle (its height and x0, z0, x1, z1) cover under `view_proj`, with a margin for the
/// stretched layer's filter; the whole target where a corner is behind the eye.
fn cover(
    view_proj: Mat4,
    (lo, hi): (Vec3, Vec3),
    floor: Option<(f32, [f32; 4])>,
    size: (u32, u32),
) -> [u32; 4] {
    let whole = [0, 0, size.0, size.1];
    let mut corners: Vec<Vec3> = (0..8)
        .map(|i| {
            Vec3::new(
                if i & 1 == 0 { lo.x } else { hi.x },
                if i & 2 == 0 { lo.y } else { hi.y },
                if i & 4 == 0 { lo.z } else { hi.z },
            )
        })
        .collect();
    if let Some((y, m)) = floor {
        corners.extend([
            Vec3::new(m[0], y, m[1]),
            Vec3::new(m[2], y, m[1]),
            Vec3::new(m[0], y, m[3]),
            Vec3::new(m[2], y, m[3]),
        ]);
    }
    let (mut x0, mut y0, mut x1, mut y1) = (f32::MAX, f32::MAX, f32::MIN, f32::MIN);
    for c in corners {
        let clip = view_proj * c.extend(1.0);
        if clip.w <= 1e-6 || !clip.is_finite() {
            return whole;
        }
        let (x, y) = (clip.x / clip.w, clip.y / clip.w);
        let (px, py) = (
            (x + 1.0) * 0.5 * size.0 as f32,
            (1.0 - y) * 0.5 * size.1 as f32,
        );
        (x0, y0, x1, y1) = (x0.min(px), y0.min(py), x1.max(px), y1.max(py));
    }
    // The filter reads a texel of the smaller layer beyond its edge: a few window pixels.
    const MARGIN: f32 = 8.0 / MIN_RENDER_SCALE;
    let clamp = |v: f32, max: u32| (v.max(0.0) as u32).min(max);
    [
        clamp((x0 - MARGIN).floor(), size.0),
        clamp((y0 - MARGIN).floor(), size.1),
        clamp((x1 + MARGIN).ceil(), size.0),
        clamp((y1 + MARGIN).ceil(), size.1),
    ]
}

impl VolumeRenderer {
    /// The pixels the volume and its contact shadow may cover in the last frame, where it
    /// was drawn layered (x0, y0, x1, y1): elsewhere the layer is clear, and the window
    /// shows the solids. `None`: the last frame is all in the target.
    pub fn cover(&self) -> Option<[u32; 4]> {
        self.layered_last.get().then_some(self.cover)
    }

    /// The sphere and the floor of the last [`VolumeRenderer::update_view`], with `pipeline`.
    fn draw_solids_into(&self, pass: &mut wgpu::RenderPass<'_>, pipeline: &wgpu::RenderPipeline) {
        pass.set_pipeline(pipeline);
        pass.set_bind_group(0, &self.solid_bind, &[]);
        pass.set_vertex_buffer(0, self.vertices.slice(..));
        pass.set_index_buffer(self.indices.slice(..), wgpu::IndexFormat::Uint32);
        if self.draw_solids[0] {
            pass.draw_indexed(self.sphere_range.clone(), 0, 0..1);
        }
        if self.draw_solids[1] {
            pass.draw_indexed(self.floor_range.clone(), 0, 1..2);
        }
    }
}
