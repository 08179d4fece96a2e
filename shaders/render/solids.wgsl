// The opaque sphere and floor, drawn first with depth.

struct SolidUniforms {
    view_proj: mat4x4<f32>,
    // xyz: direction towards the light.
    light: vec4<f32>,
}

struct Instance {
    // xyz: translation, w: uniform scale.
    place: vec4<f32>,
    color: vec4<f32>,
}

@group(0) @binding(0) var<uniform> u: SolidUniforms;
@group(0) @binding(1) var<storage, read> instances: array<Instance>;

struct VsOut {
    @builtin(position) clip: vec4<f32>,
    @location(0) normal: vec3<f32>,
    @location(1) color: vec3<f32>,
    @location(2) world: vec3<f32>,
}

@vertex
fn vs_solid(@location(0) position: vec3<f32>, @location(1) normal: vec3<f32>, @builtin(instance_index) k: u32) -> VsOut {
    let inst = instances[k];
    let world = inst.place.xyz + position * inst.place.w;
    var out: VsOut;
    out.clip = u.view_proj * vec4<f32>(world, 1.0);
    out.normal = normal;
    out.color = inst.color.rgb;
    out.world = world;
    return out;
}

@fragment
fn fs_solid(in: VsOut) -> @location(0) vec4<f32> {
    let l = normalize(u.light.xyz);
    let diffuse = 0.3 + 0.7 * max(dot(normalize(in.normal), l), 0.0);
    // A checker on the floor, so depth reads in still frames.
    var c = in.color;
    if in.normal.y > 0.99 && in.world.y < 1e-3 {
        let cell = floor(in.world.xz * 4.0);
        if (i32(cell.x + cell.y) & 1) == 1 {
            c = c * 0.85;
        }
    }
    return vec4<f32>(c * diffuse, 1.0);
}
