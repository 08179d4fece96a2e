//! The solids' geometry: a unit sphere and a floor quad, in vertex and index buffers.

use wgpu::util::DeviceExt as _;

#[repr(C)]
#[derive(Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
pub(crate) struct Vertex {
    pub(crate) position: [f32; 3],
    pub(crate) normal: [f32; 3],
}

/// A unit UV sphere (positions double as normals) followed by a floor quad.
pub(crate) fn meshes() -> (
    Vec<Vertex>,
    Vec<u32>,
    std::ops::Range<u32>,
    std::ops::Range<u32>,
) {
    let (rings, segments) = (24u32, 48u32);
    let mut v = Vec::new();
    let mut idx = Vec::new();
    for r in 0..=rings {
        let theta = std::f32::consts::PI * r as f32 / rings as f32;
        for s in 0..=segments {
            let phi = 2.0 * std::f32::consts::PI * s as f32 / segments as f32;
            let p = [
                theta.sin() * phi.cos(),
                theta.cos(),
                theta.sin() * phi.sin(),
            ];
            v.push(Vertex {
                position: p,
                normal: p,
            });
        }
    }
    for r in 0..rings {
        for s in 0..segments {
            let a = r * (segments + 1) + s;
            let b = a + segments + 1;
            idx.extend_from_slice(&[a, b, a + 1, a + 1, b, b + 1]);
        }
    }
    let sphere = 0..idx.len() as u32;
    let base = v.len() as u32;
    for (x, z) in [(-1.0, -1.0), (1.0, -1.0), (1.0, 1.0), (-1.0, 1.0)] {
        v.push(Vertex {
            position: [x, 0.0, z],
            normal: [0.0, 1.0, 0.0],
        });
    }
    let start = idx.len() as u32;
    idx.extend_from_slice(&[base, base + 2, base + 1, base, base + 3, base + 2]);
    let floor = start..idx.len() as u32;
    (v, idx, sphere, floor)
}

/// A vertex and an index buffer holding `verts` and `idx`.
pub(crate) fn geometry_buffers(
    d: &wgpu::Device,
    label: &str,
    verts: &[Vertex],
    idx: &[u32],
) -> (wgpu::Buffer, wgpu::Buffer) {
    let vertices = d.create_buffer_init(&wgpu::util::BufferInitDescriptor {
        label: Some(&format!("{label} vertices")),
        contents: bytemuck::cast_slice(verts),
        usage: wgpu::BufferUsages::VERTEX,
    });
    let indices = d.create_buffer_init(&wgpu::util::BufferInitDescriptor {
        label: Some(&format!("{label} indices")),
        contents: bytemuck::cast_slice(idx),
        usage: wgpu::BufferUsages::INDEX,
    });
    (vertices, indices)
}
