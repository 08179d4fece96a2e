//! Render passes that clear their targets, and submissions timed to the GPU's finish.

use std::time::Instant;

use glam::Vec3;

use crate::gpu::{GpuContext, GpuError};

/// A render pass that clears `view` to transparent black (a premultiplied layer) and the
/// depth to the far plane.
pub(crate) fn clear_pass_transparent<'e>(
    enc: &'e mut wgpu::CommandEncoder,
    label: &str,
    view: &wgpu::TextureView,
    depth: &wgpu::TextureView,
) -> wgpu::RenderPass<'e> {
    clear_pass_to(
        enc,
        label,
        Some((view, wgpu::Color::TRANSPARENT)),
        Some(depth),
    )
}

/// A render pass that clears `view` to `color` and has no depth (a blit, an overlay, the
/// contact map).
pub(crate) fn color_pass<'e>(
    enc: &'e mut wgpu::CommandEncoder,
    label: &str,
    view: &wgpu::TextureView,
    color: wgpu::Color,
) -> wgpu::RenderPass<'e> {
    clear_pass_to(enc, label, Some((view, color)), None)
}

/// Records `record` into one submission inside an error scope, waits for the GPU, and
/// returns the milliseconds that took.
pub(crate) fn timed_submit(
    ctx: &GpuContext,
    context: &str,
    record: impl FnOnce(&mut wgpu::CommandEncoder),
) -> Result<f64, GpuError> {
    let t = Instant::now();
    ctx.scoped(context, || {
        let mut enc = ctx.device.create_command_encoder(&Default::default());
        record(&mut enc);
        ctx.queue.submit([enc.finish()]);
    })?;
    ctx.wait()?;
    Ok(t.elapsed().as_secs_f64() * 1e3)
}

/// A render pass that clears its colour target (if any) to a linear colour and its depth
/// to the far plane.
pub(crate) fn clear_pass<'e>(
    enc: &'e mut wgpu::CommandEncoder,
    label: &str,
    color: Option<(&wgpu::TextureView, Vec3)>,
    depth: &wgpu::TextureView,
) -> wgpu::RenderPass<'e> {
    let color = color.map(|(view, bg)| {
        let c = wgpu::Color {
            r: bg.x as f64,
            g: bg.y as f64,
            b: bg.z as f64,
            a: 1.0,
        };
        (view, c)
    });
    clear_pass_to(enc, label, color, Some(depth))
}

/// [`clear_pass`] with the colour as given (alpha too), and the depth where given.
fn clear_pass_to<'e>(
    enc: &'e mut wgpu::CommandEncoder,
    label: &str,
    color: Option<(&wgpu::TextureView, wgpu::Color)>,
    depth: Option<&wgpu::TextureView>,
) -> wgpu::RenderPass<'e> {
    let attachment = color.map(|(view, c)| wgpu::RenderPassColorAttachment {
        view,
        depth_slice: None,
        resolve_target: None,
        ops: wgpu::Operations {
            load: wgpu::LoadOp::Clear(c),
            store: wgpu::StoreOp::Store,
        },
    });
    // A depth-only pass (the shadow map) has no colour attachment at all, not a `None` one.
    let n = usize::from(attachment.is_some());
    let attachments = [attachment];
    enc.begin_render_pass(&wgpu::RenderPassDescriptor {
        label: Some(label),
        color_attachments: &attachments[..n],
        depth_stencil_attachment: depth.map(|view| wgpu::RenderPassDepthStencilAttachment {
            view,
            depth_ops: Some(wgpu::Operations {
                load: wgpu::LoadOp::Clear(1.0),
                store: wgpu::StoreOp::Store,
            }),
            stencil_ops: None,
        }),
        timestamp_writes: None,
        occlusion_query_set: None,
        multiview_mask: None,
    })
}
