// Gradient normals of the density volume, once per frame (not seven fetches per fragment).

@group(0) @binding(0) var density: texture_3d<f32>;
@group(0) @binding(1) var normals: texture_storage_3d<rgba8snorm, write>;

@compute @workgroup_size(4, 4, 4)
fn volume_gradient(@builtin(global_invocation_id) id: vec3<u32>) {
    let dims = textureDimensions(density);
    if any(id >= dims) {
        return;
    }
    let c = vec3<i32>(id);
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
    textureStore(normals, c, vec4<f32>(n, min(len * 4.0, 1.0)));
}
