// The offline renderer: the iso-surface meshes, the sphere and the floor, lit by one
// directional light with diffuse and Blinn-Phong specular terms and shadowed through a
// shadow map drawn from the light (vs_shadow, depth only) before the shaded pass.

struct MeshUniforms {
    view_proj: mat4x4<f32>,
    // Clip space of the light's orthographic view (depth 0..1), the shadow map's space.
    light_view_proj: mat4x4<f32>,
    // xyz: camera position, w: specular strength.
    eye: vec4<f32>,
    // xyz: direction towards the light, w: shininess.
    light: vec4<f32>,
    // x: one shadow-map texel in uv, y: depth bias, z: ambient share, w: unused.
    shadow: vec4<f32>,
}

struct Instance {
    // xyz: translation, w: uniform scale.
    place: vec4<f32>,
    // rgb: linear colour, a: opacity (1: opaque; under 1: drawn blended after the opaque).
    color: vec4<f32>,
}

// The floor's instance (the sphere is 0, the meshes follow): it alone has the checker.
const FLOOR_INSTANCE: u32 = 1u;

@group(0) @binding(0) var<uniform> u: MeshUniforms;
@group(0) @binding(1) var<storage, read> instances: array<Instance>;
@group(1) @binding(0) var shadow_map: texture_depth_2d;
@group(1) @binding(1) var shadow_sampler: sampler_comparison;

fn world_of(position: vec3<f32>, k: u32) -> vec3<f32> {
    let inst = instances[k];
    return inst.place.xyz + position * inst.place.w;
}

@vertex
fn vs_shadow(@location(0) position: vec3<f32>, @location(1) normal: vec3<f32>, @builtin(instance_index) k: u32) -> @builtin(position) vec4<f32> {
    return u.light_view_proj * vec4<f32>(world_of(position, k), 1.0);
}

struct VsOut {
    @builtin(position) clip: vec4<f32>,
    @location(0) normal: vec3<f32>,
    @location(1) world: vec3<f32>,
    @location(2) @interpolate(flat) k: u32,
}

@vertex
fn vs_mesh(@location(0) position: vec3<f32>, @location(1) normal: vec3<f32>, @builtin(instance_index) k: u32) -> VsOut {
    let world = world_of(position, k);
    var out: VsOut;
    out.clip = u.view_proj * vec4<f32>(world, 1.0);
    out.normal = normal;
    out.world = world;
    out.k = k;
    return out;
}

// The lit share of a point: 3 × 3 comparison taps (each filtered 2 × 2 by the sampler)
// soften the shadow's edge; points outside the light's view are lit.
fn lit(world: vec3<f32>) -> f32 {
    let c = u.light_view_proj * vec4<f32>(world, 1.0);
    let ndc = c.xyz / c.w;
    let uv = vec2<f32>(ndc.x * 0.5 + 0.5, 0.5 - ndc.y * 0.5);
    if any(uv < vec2<f32>(0.0)) || any(uv > vec2<f32>(1.0)) || ndc.z > 1.0 {
        return 1.0;
    }
    var sum = 0.0;
    for (var dy = -1; dy <= 1; dy++) {
        for (var dx = -1; dx <= 1; dx++) {
            let offset = vec2<f32>(f32(dx), f32(dy)) * u.shadow.x;
            sum += textureSampleCompareLevel(shadow_map, shadow_sampler, uv + offset, ndc.z - u.shadow.y);
        }
    }
    return sum / 9.0;
}

@fragment
fn fs_mesh(in: VsOut) -> @location(0) vec4<f32> {
    let inst = instances[in.k];
    var n = normalize(in.normal);
    let v = normalize(u.eye.xyz - in.world);
    let opacity = inst.color.a;
    if dot(n, v) < 0.0 {
        // A translucent mesh blends its front faces only (the normals point out of it).
        if opacity < 1.0 {
            discard;
        }
        // A face seen from behind (a cut-open mesh, the floor from below) is lit as its front.
        n = -n;
    }
    let l = normalize(u.light.xyz);
    var c = inst.color.rgb;
    if in.k == FLOOR_INSTANCE {
        let cell = floor(in.world.xz * 4.0);
        if (i32(cell.x + cell.y) & 1) == 1 {
            c = c * 0.85;
        }
    }
    let shade = lit(in.world);
    let diffuse = max(dot(n, l), 0.0);
    let h = normalize(l + v);
    let specular = u.eye.w * pow(max(dot(n, h), 0.0), u.light.w) * step(0.0, dot(n, l));
    let ambient = u.shadow.z;
    // Premultiplied: the body's colour by its opacity, the highlight on its surface whole.
    let rgb = c * (ambient + (1.0 - ambient) * diffuse * shade) * opacity + vec3<f32>(specular * shade);
    return vec4<f32>(rgb, opacity);
}
