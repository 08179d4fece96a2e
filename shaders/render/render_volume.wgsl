// The density volume made on the GPU from the GPU backend's positions and grid, when the GPU
// simulates: clear → splat (integer cloud-in-cell, density and second-material weight) →
// write (RGBA8 texels, as render::Volume makes them on the CPU). Compiled after common.wgsl.

struct VolumeUniforms {
    // Beads per cell that the texture's full range stands for.
    full: f32,
    _pad0: f32,
    _pad1: f32,
    _pad2: f32,
}

@group(0) @binding(0) var<uniform> params: SimParams;
@group(0) @binding(1) var<storage, read> grid: Grid;
@group(0) @binding(2) var<storage, read> pos: array<vec4<f32>>;
@group(0) @binding(3) var<storage, read> material: array<u32>;
@group(0) @binding(4) var<storage, read_write> accum: array<atomic<u32>>;
@group(0) @binding(5) var volume: texture_storage_3d<rgba8unorm, write>;
@group(0) @binding(6) var<uniform> vol: VolumeUniforms;
// `volume_write_staged` only: the texels packed as RGBA8 unorm, rows padded to 64 texels
// (256 bytes, a buffer-to-texture copy's row alignment), copied into the texture.
@group(0) @binding(7) var<storage, read_write> staged: array<u32>;

@compute @workgroup_size(WORKGROUP)
fn volume_clear(@builtin(global_invocation_id) id: vec3<u32>) {
    if id.x < 2u * grid.dims.w {
        atomicStore(&accum[id.x], 0u);
    }
}

@compute @workgroup_size(WORKGROUP)
fn volume_splat(@builtin(global_invocation_id) id: vec3<u32>) {
    let i = id.x;
    if i >= params.beads {
        return;
    }
    let g = grid;
    let l = locate(pos[i].xyz, g, params.inv_cell);
    if !l.inside {
        return;
    }
    let second = material[i] >= 1u;
    for (var k = 0u; k < 8u; k++) {
        let c = splat_corner(l, k, g.dims);
        atomicAdd(&accum[2u * c.x], c.y);
        if second {
            atomicAdd(&accum[2u * c.x + 1u], c.y);
        }
    }
}

// The texel of cell `id`: density over the texture's range, second-material share.
fn volume_texel(id: vec3<u32>, g: Grid) -> vec4<f32> {
    let cell = id.x + g.dims.x * (id.y + g.dims.y * id.z);
    let one = f32(SPLAT_AXIS * SPLAT_AXIS * SPLAT_AXIS);
    let rho = f32(atomicLoad(&accum[2u * cell])) / one;
    let second = f32(atomicLoad(&accum[2u * cell + 1u])) / one;
    var share = 0.0;
    if rho > 0.0 {
        share = second / rho;
    }
    return vec4<f32>(clamp(rho / vol.full, 0.0, 1.0), clamp(share, 0.0, 1.0), 0.0, 0.0);
}

@compute @workgroup_size(4, 4, 4)
fn volume_write(@builtin(global_invocation_id) id: vec3<u32>) {
    let g = grid;
    if any(id >= g.dims.xyz) {
        return;
    }
    textureStore(volume, id, volume_texel(id, g));
}

// For backends whose 3D storage textures keep only their first layer's writes (wgpu's GL).
@compute @workgroup_size(4, 4, 4)
fn volume_write_staged(@builtin(global_invocation_id) id: vec3<u32>) {
    let g = grid;
    if any(id >= g.dims.xyz) {
        return;
    }
    let row = (g.dims.x + 63u) / 64u * 64u;
    staged[id.x + row * (id.y + g.dims.y * id.z)] = pack4x8unorm(volume_texel(id, g));
}
