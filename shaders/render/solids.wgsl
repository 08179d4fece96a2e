// The opaque sphere and floor, drawn first with depth; the floor darkened under the body by
// its contact shadow (contact_shadow.wgsl's map). In the viewer's layered frame the sphere
// and the floor are drawn sharp at the window's resolution and the shadow goes with the
// volume, smaller (`fs_solid_sharp`, `fs_solid_shadow`).

struct SolidUniforms {
    view_proj: mat4x4<f32>,
    // xyz: direction towards the light, w: the contact shadow's strength (0: none, 1: black).
    light: vec4<f32>,
    // The floor the contact shadow's map covers: xy its lower corner (x, z in m), zw its
    // upper corner.
    map: vec4<f32>,
}

struct Instance {
    // xyz: translation, w: uniform scale.
    place: vec4<f32>,
    // rgb: colour, w: 1 for the floor (the checker and the contact shadow), 0 otherwise.
    color: vec4<f32>,
}

@group(0) @binding(0) var<uniform> u: SolidUniforms;
@group(0) @binding(1) var<storage, read> instances: array<Instance>;
@group(0) @binding(2) var contact: texture_2d<f32>;
@group(0) @binding(3) var linear: sampler;

struct VsOut {
    @builtin(position) clip: vec4<f32>,
    @location(0) normal: vec3<f32>,
    @location(1) color: vec4<f32>,
    @location(2) world: vec3<f32>,
}

@vertex
fn vs_solid(@location(0) position: vec3<f32>, @location(1) normal: vec3<f32>, @builtin(instance_index) k: u32) -> VsOut {
    let inst = instances[k];
    let world = inst.place.xyz + position * inst.place.w;
    var out: VsOut;
    out.clip = u.view_proj * vec4<f32>(world, 1.0);
    out.normal = normal;
    out.color = inst.color;
    out.world = world;
    return out;
}

// The solid's colour; `shadowed`: the floor darkened by the contact shadow.
fn shade(in: VsOut, shadowed: bool) -> vec4<f32> {
    let l = normalize(u.light.xyz);
    let diffuse = 0.3 + 0.7 * max(dot(normalize(in.normal), l), 0.0);
    var c = in.color.rgb;
    // Sampled by every fragment (uniform control flow), used by the floor's.
    let uv = (in.world.xz - u.map.xy) / max(u.map.zw - u.map.xy, vec2<f32>(1e-6));
    let shade = textureSample(contact, linear, uv).r;
    if in.color.w > 0.5 {
        // A checker on the floor, so depth reads in still frames.
        let cell = floor(in.world.xz * 4.0);
        if (i32(cell.x + cell.y) & 1) == 1 {
            c = c * 0.85;
        }
        if shadowed {
            c = c * (1.0 - darkness(in, uv, shade));
        }
    }
    return vec4<f32>(c * diffuse, 1.0);
}

// The share of the light the contact shadow takes from a floor fragment (0 elsewhere).
fn darkness(in: VsOut, uv: vec2<f32>, shade: f32) -> f32 {
    if in.color.w > 0.5 && all(uv >= vec2<f32>(0.0)) && all(uv <= vec2<f32>(1.0)) {
        return u.light.w * shade;
    }
    return 0.0;
}

@fragment
fn fs_solid(in: VsOut) -> @location(0) vec4<f32> {
    return shade(in, true);
}

// The solids drawn apart at the window's resolution (the viewer's layered frame): without
// the contact shadow, which changes with every state and goes into the volume's layer.
@fragment
fn fs_solid_sharp(in: VsOut) -> @location(0) vec4<f32> {
    // `shade(in, false)` without the contact map's sample it would not use (a software
    // GPU pays for every full-resolution fragment's sample).
    let l = normalize(u.light.xyz);
    let diffuse = 0.3 + 0.7 * max(dot(normalize(in.normal), l), 0.0);
    var c = in.color.rgb;
    if in.color.w > 0.5 {
        let cell = floor(in.world.xz * 4.0);
        if (i32(cell.x + cell.y) & 1) == 1 {
            c = c * 0.85;
        }
    }
    return vec4<f32>(c * diffuse, 1.0);
}

// The solids in the volume's layer: their depth, and the contact shadow as premultiplied
// black of the darkness's opacity, so that the layer laid over the sharp solids darkens the
// floor as `fs_solid` does (transparent on the sphere).
@fragment
fn fs_solid_shadow(in: VsOut) -> @location(0) vec4<f32> {
    let uv = (in.world.xz - u.map.xy) / max(u.map.zw - u.map.xy, vec2<f32>(1e-6));
    let shade = textureSample(contact, linear, uv).r;
    return vec4<f32>(0.0, 0.0, 0.0, darkness(in, uv, shade));
}
