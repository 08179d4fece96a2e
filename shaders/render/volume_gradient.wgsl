// Gradient normals of the density volume, once per frame (not seven fetches per fragment).

@group(0) @binding(0) var density: texture_3d<f32>;
@group(0) @binding(1) var normals: texture_storage_3d<rgba8snorm, write>;
// `volume_gradient_staged` only: the normals as packed RGBA8 snorm texels, rows padded to
// 64 texels (256 bytes, a buffer-to-texture copy's row alignment), copied into the texture.
@group(0) @binding(2) var<storage, read_write> staged: array<u32>;

// Weight of offset `o` (-2..2) along an axis: the binomial blur [1 2 1] / 4 (`deriv`
// false), or its central difference [-1 -2 0 2 1] / 4 (`deriv` true).
fn tap(o: i32, deriv: bool) -> f32 {
    if deriv {
        return array<f32, 5>(-0.25, -0.5, 0.0, 0.5, 0.25)[o + 2];
    }
    return array<f32, 5>(0.0, 0.25, 0.5, 0.25, 0.0)[o + 2];
}

// The normal at cell `c` (xyz, pointing out of the body) and how steep the density is (w):
// the gradient of the density blurred by [1 2 1] / 4 along each axis (a separable blur
// before the central difference), so bead-scale bumps of the density do not shade.
fn gradient_normal(c: vec3<i32>, dims: vec3<u32>) -> vec4<f32> {
    let hi = vec3<i32>(dims) - vec3<i32>(1);
    var g = vec3<f32>(0.0);
    for (var z = -2; z <= 2; z++) {
        for (var y = -2; y <= 2; y++) {
            for (var x = -2; x <= 2; x++) {
                let w = vec3<f32>(
                    tap(x, true) * tap(y, false) * tap(z, false),
                    tap(x, false) * tap(y, true) * tap(z, false),
                    tap(x, false) * tap(y, false) * tap(z, true),
                );
                if all(w == vec3<f32>(0.0)) {
                    continue;
                }
                let d = textureLoad(density, clamp(c + vec3<i32>(x, y, z), vec3<i32>(0), hi), 0).r;
                g += w * d;
            }
        }
    }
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
