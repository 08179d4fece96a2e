//! An offscreen colour target and its readback, and PNG files of what it read.

use super::textures::{read_texels, texture_2d};
use super::{FORMAT, LINEAR_FORMAT};
use crate::gpu::{GpuContext, GpuError};

/// An offscreen colour target and its readback, for headless frames and tests.
pub struct Offscreen {
    pub width: u32,
    pub height: u32,
    texture: wgpu::Texture,
    pub view: wgpu::TextureView,
    /// The same pixels seen as plain (non-sRGB) RGBA8: egui paints through it, and the
    /// viewer copies the frame to a non-sRGB window through it. `None` on adapters without
    /// `DownlevelFlags::VIEW_FORMATS` (GL): a texture there has its one format only.
    pub linear_view: Option<wgpu::TextureView>,
}

impl Offscreen {
    /// A target of `width` × `height` in [`FORMAT`], with a [`LINEAR_FORMAT`] view where
    /// the adapter has view formats. The sRGB view is the same either way, so the frame
    /// code's pixels do not depend on it.
    pub fn new(ctx: &GpuContext, width: u32, height: u32) -> Result<Self, GpuError> {
        let side = ctx.limits.max_texture_dimension_2d;
        if width.max(height) > side {
            return Err(ctx.missing(
                "the renderer",
                &format!(
                    "frames of {width} × {height} pixels (max_texture_dimension_2d is {side})"
                ),
            ));
        }
        let linear = ctx.has(wgpu::DownlevelFlags::VIEW_FORMATS);
        let view_formats: &[wgpu::TextureFormat] = if linear { &[LINEAR_FORMAT] } else { &[] };
        ctx.scoped("creating the frame target", || {
            Self::create(ctx, width, height, view_formats)
        })
    }

    fn create(
        ctx: &GpuContext,
        width: u32,
        height: u32,
        view_formats: &[wgpu::TextureFormat],
    ) -> Self {
        let texture = texture_2d(
            &ctx.device,
            "offscreen",
            (width, height),
            FORMAT,
            wgpu::TextureUsages::RENDER_ATTACHMENT
                | wgpu::TextureUsages::COPY_SRC
                | wgpu::TextureUsages::TEXTURE_BINDING,
            view_formats,
        );
        let view = texture.create_view(&Default::default());
        let linear_view = (!view_formats.is_empty()).then(|| {
            texture.create_view(&wgpu::TextureViewDescriptor {
                format: Some(LINEAR_FORMAT),
                ..Default::default()
            })
        });
        Self {
            width,
            height,
            texture,
            view,
            linear_view,
        }
    }

    /// The view that egui (or any overlay) paints through, and its format: the
    /// [`LINEAR_FORMAT`] view where there is one (egui blends in sRGB space, as it expects),
    /// else the sRGB view itself (egui then outputs linear colour and the target encodes it;
    /// its translucent edges blend a little differently).
    pub fn paint_target(&self) -> (&wgpu::TextureView, wgpu::TextureFormat) {
        match &self.linear_view {
            Some(v) => (v, LINEAR_FORMAT),
            None => (&self.view, FORMAT),
        }
    }

    /// The target's pixels, RGBA8 (sRGB), top row first, opaque.
    pub fn read(&self, ctx: &GpuContext) -> Result<image::RgbaImage, GpuError> {
        let mut img = self.read_with_alpha(ctx)?;
        for px in img.pixels_mut() {
            px[3] = 255;
        }
        Ok(img)
    }

    /// [`Offscreen::read`] with the alpha the target holds (a layer's coverage).
    pub fn read_with_alpha(&self, ctx: &GpuContext) -> Result<image::RgbaImage, GpuError> {
        let bytes = read_texels(
            ctx,
            &self.texture,
            [self.width, self.height, 1],
            "reading the frame",
        )?;
        image::RgbaImage::from_raw(self.width, self.height, bytes).ok_or_else(|| GpuError::Wgpu {
            context: "reading the frame".into(),
            message: "fewer texels than the frame's size".into(),
        })
    }
}

/// Writes a PNG under a temporary name and renames it when complete.
pub fn save_png(img: &image::RgbaImage, path: &std::path::Path) -> anyhow::Result<()> {
    crate::output::write_with(path, |w| {
        img.write_to(w, image::ImageFormat::Png)
            .map_err(std::io::Error::other)
    })?;
    Ok(())
}
