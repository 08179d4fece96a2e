// Gradient normals of the density volume, once per frame (not seven fetches per fragment).

@group(0) @binding(0) var density: texture_3d<f32>;
@group(0) @binding(1) var normals: texture_storage_3d<rgba8snorm, write>;
// `volume_gradient_staged` only: the normals as packed RGBA8 snorm texels, rows padded to
// 64 texels (256 bytes, a buffer-to-texture copy's row alignment), copied into the texture.
@group(0) @binding(2) var<storage, read_write> staged: array<u32>;

// The normal at cell `c` (xyz, pointing out of the body) and how steep the density is (w).
fn gradient_normal(c: vec3<i32>, dims: vec3<u32>) -> vec4<f32> {
    let hi = vec3<i32>(dims) - vec3<i32>(1);
    let dx = textureLoad(density, min(c + vec3<i32>(1, 0, 0), hi), 0).r - textureLoad(density, max(c - vec3<i32>(1, 0, 0), vec3<i32>(0)), 0).r;
    let dy = textureLoad(density, min(c + vec3<i32>(0, 1, 0), hi), 0).r - textureLoad(density, max(c - vec3<i32>(0, 1, 0), vec3<i32>(0)), 0).r;
    let dz = textureLoad(density, min(c + vec3<i32>(0, 0, 1), hi), 0).r - textureLoad(density, max(c - vec3<i32>(0, 0, 1), vec3<i32>(0)), 0).r;
    let g = vec3<f32>(dx, dy, dz);
    let len = length(g);
    var n = vec3<f32>(0.0, 1.0, 0.0);
    if len > 1e-6 {
        // The normal points out of the body: down the density gradient.
        n = -g / len;
    }
    return vec4<f32>(n, min(len * 4.0, 1.0));
}

@compute @workgroup_size(4, 4, 4)
fn volume_gradient(@builtin(global_invocation_id) id: vec3<u32>) {
    let dims = textureDimensions(density);
    if any(id >= dims) {
        return;
    }
    textureStore(normals, vec3<i32>(id), gradient_normal(vec3<i32>(id), dims));
}

// For backends whose 3D storage textures keep only their first layer's writes (wgpu's GL).
@compute @workgroup_size(4, 4, 4)
fn volume_gradient_staged(@builtin(global_invocation_id) id: vec3<u32>) {
    let dims = textureDimensions(density);
    if any(id >= dims) {
        return;
    }
    let row = (dims.x + 63u) / 64u * 64u;
    staged[id.x + row * (id.y + dims.y * id.z)] = pack4x8snorm(gradient_normal(vec3<i32>(id), dims));
}
