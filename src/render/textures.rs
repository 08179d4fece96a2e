//! Textures and their copies: 2D targets and depth, 3D textures written through a staged
//! buffer where the backend cannot write them as storage ([`staged_3d_writes`]), and texel
//! uploads and readbacks.

use super::DEPTH;
use crate::gpu::{GpuContext, GpuError};

/// Whether compute passes write 3D textures through a buffer copied into them instead of
/// as storage textures. wgpu 30's GL backend binds a 3D storage texture as one layer
/// (wgpu-hal's GLES `create_bind_group` gives a D3 view an `array_layer`, so
/// `glBindImageTexture` gets `layered = false`): every write outside the first layer is
/// lost, and the volume's normals (and a GPU-made density) come out empty. Elsewhere the
/// storage texture is written directly, as before.
pub(crate) fn staged_3d_writes(ctx: &GpuContext) -> bool {
    ctx.backend() == wgpu::Backend::Gl
}

/// Bytes per row of a staged 3D texture `width` RGBA8 texels wide: rows padded to a
/// buffer-to-texture copy's alignment (256 bytes, 64 texels; the shaders pad alike).
pub(crate) fn staged_row_bytes(width: u32) -> u32 {
    (4 * width).div_ceil(wgpu::COPY_BYTES_PER_ROW_ALIGNMENT) * wgpu::COPY_BYTES_PER_ROW_ALIGNMENT
}

/// A storage buffer holding a staged RGBA8 3D texture of `dims`, or the error naming the
/// limit it passes.
pub(crate) fn staged_buffer(
    ctx: &GpuContext,
    what: &str,
    dims: [u32; 3],
) -> Result<wgpu::Buffer, GpuError> {
    let size = staged_row_bytes(dims[0]) as u64 * dims[1] as u64 * dims[2] as u64;
    let limit = ctx.limits.max_storage_buffer_binding_size;
    if size > limit {
        return Err(ctx.missing(
            what,
            &format!(
                "a {size}-byte storage buffer for a {} × {} × {} volume (max_storage_buffer_binding_size is {limit})",
                dims[0], dims[1], dims[2]
            ),
        ));
    }
    Ok(ctx.device.create_buffer(&wgpu::BufferDescriptor {
        label: Some(what),
        size: size.max(4),
        usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_SRC,
        mapped_at_creation: false,
    }))
}

/// Records the copy of a staged buffer (see [`staged_3d_writes`]) into `texture`.
pub(crate) fn copy_staged(
    enc: &mut wgpu::CommandEncoder,
    staged: &wgpu::Buffer,
    texture: &wgpu::Texture,
    dims: [u32; 3],
) {
    enc.copy_buffer_to_texture(
        wgpu::TexelCopyBufferInfo {
            buffer: staged,
            layout: wgpu::TexelCopyBufferLayout {
                offset: 0,
                bytes_per_row: Some(staged_row_bytes(dims[0])),
                rows_per_image: Some(dims[1]),
            },
        },
        wgpu::TexelCopyTextureInfo {
            texture,
            mip_level: 0,
            origin: wgpu::Origin3d::ZERO,
            aspect: wgpu::TextureAspect::All,
        },
        wgpu::Extent3d {
            width: dims[0],
            height: dims[1],
            depth_or_array_layers: dims[2],
        },
    );
}

/// A 2D texture of one mip level and one sample.
pub(crate) fn texture_2d(
    device: &wgpu::Device,
    label: &str,
    (width, height): (u32, u32),
    format: wgpu::TextureFormat,
    usage: wgpu::TextureUsages,
    view_formats: &[wgpu::TextureFormat],
) -> wgpu::Texture {
    device.create_texture(&wgpu::TextureDescriptor {
        label: Some(label),
        size: wgpu::Extent3d {
            width,
            height,
            depth_or_array_layers: 1,
        },
        mip_level_count: 1,
        sample_count: 1,
        dimension: wgpu::TextureDimension::D2,
        format,
        usage,
        view_formats,
    })
}

pub(crate) fn depth_view(device: &wgpu::Device, width: u32, height: u32) -> wgpu::TextureView {
    texture_2d(
        device,
        "depth",
        (width, height),
        DEPTH,
        wgpu::TextureUsages::RENDER_ATTACHMENT,
        &[],
    )
    .create_view(&Default::default())
}

/// Writes `texels` (4 bytes each, x fastest, rows unpadded) into a texture of `dims`.
pub(crate) fn write_texels(
    ctx: &GpuContext,
    texture: &wgpu::Texture,
    dims: [u32; 3],
    texels: &[u8],
) {
    ctx.queue.write_texture(
        wgpu::TexelCopyTextureInfo {
            texture,
            mip_level: 0,
            origin: wgpu::Origin3d::ZERO,
            aspect: wgpu::TextureAspect::All,
        },
        texels,
        wgpu::TexelCopyBufferLayout {
            offset: 0,
            bytes_per_row: Some(4 * dims[0]),
            rows_per_image: Some(dims[1]),
        },
        wgpu::Extent3d {
            width: dims[0],
            height: dims[1],
            depth_or_array_layers: dims[2],
        },
    );
}

/// The texels of a 4-byte-per-texel texture of `dims` (x fastest, rows unpadded), read back
/// through a buffer.
pub(crate) fn read_texels(
    ctx: &GpuContext,
    texture: &wgpu::Texture,
    dims: [u32; 3],
    context: &str,
) -> Result<Vec<u8>, GpuError> {
    let [w, h, d] = dims;
    let row = staged_row_bytes(w);
    let buffer = ctx.scoped(context, || {
        let buffer = ctx.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("readback"),
            size: (row as u64 * h as u64 * d as u64).max(4),
            usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let mut enc = ctx.device.create_command_encoder(&Default::default());
        enc.copy_texture_to_buffer(
            wgpu::TexelCopyTextureInfo {
                texture,
                mip_level: 0,
                origin: wgpu::Origin3d::ZERO,
                aspect: wgpu::TextureAspect::All,
            },
            wgpu::TexelCopyBufferInfo {
                buffer: &buffer,
                layout: wgpu::TexelCopyBufferLayout {
                    offset: 0,
                    bytes_per_row: Some(row),
                    rows_per_image: Some(h),
                },
            },
            wgpu::Extent3d {
                width: w,
                height: h,
                depth_or_array_layers: d,
            },
        );
        ctx.queue.submit([enc.finish()]);
        buffer
    })?;
    let bytes = ctx.map_read(&buffer)?;
    let mut out = Vec::with_capacity(4 * (w * h * d) as usize);
    for r in 0..(h * d) as usize {
        let start = r * row as usize;
        out.extend_from_slice(&bytes[start..start + 4 * w as usize]);
    }
    Ok(out)
}
