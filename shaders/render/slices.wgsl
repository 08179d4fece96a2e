// Axis-aligned slices of the density volume, back to front, premultiplied alpha, shaded with
// the gradient normal; depth-tested against the opaque sphere and floor.

struct SliceUniforms {
    view_proj: mat4x4<f32>,
    // xyz: the volume's lower corner (m), w: slices.
    box_min: vec4<f32>,
    // xyz: the volume's upper corner (m), w: the axis (0, 1, 2).
    box_max: vec4<f32>,
    // xyz: camera position, w: 1 to draw slices from high to low coordinate along the axis.
    eye: vec4<f32>,
    // xyz: direction towards the light, w: opacity scale of material 0.
    light: vec4<f32>,
    color0: vec4<f32>,
    color1: vec4<f32>,
    // x: density at which a voxel reads as solid, y: specular strength, z: shininess,
    // w: opacity scale of material 1.
    transfer: vec4<f32>,
}

@group(0) @binding(0) var<uniform> u: SliceUniforms;
@group(0) @binding(1) var density: texture_3d<f32>;
@group(0) @binding(2) var normals: texture_3d<f32>;
@group(0) @binding(3) var linear: sampler;

struct VsOut {
    @builtin(position) clip: vec4<f32>,
    @location(0) uvw: vec3<f32>,
    @location(1) world: vec3<f32>,
}

@vertex
fn vs_slice(@builtin(vertex_index) v: u32, @builtin(instance_index) k: u32) -> VsOut {
    let slices = u32(u.box_min.w);
    let axis = u32(u.box_max.w);
    // Slice k from the far end: the draw order is back to front.
    var s = (f32(k) + 0.5) / f32(slices);
    if u.eye.w > 0.5 {
        s = 1.0 - s;
    }
    let corners = array<vec2<f32>, 6>(
        vec2<f32>(0.0, 0.0), vec2<f32>(1.0, 0.0), vec2<f32>(1.0, 1.0),
        vec2<f32>(0.0, 0.0), vec2<f32>(1.0, 1.0), vec2<f32>(0.0, 1.0),
    );
    let c = corners[v];
    var uvw: vec3<f32>;
    if axis == 0u {
        uvw = vec3<f32>(s, c.x, c.y);
    } else if axis == 1u {
        uvw = vec3<f32>(c.x, s, c.y);
    } else {
        uvw = vec3<f32>(c.x, c.y, s);
    }
    let world = mix(u.box_min.xyz, u.box_max.xyz, uvw);
    var out: VsOut;
    out.clip = u.view_proj * vec4<f32>(world, 1.0);
    out.uvw = uvw;
    out.world = world;
    return out;
}

@fragment
fn fs_slice(in: VsOut) -> @location(0) vec4<f32> {
    let d = textureSample(density, linear, in.uvw);
    let rho = d.r / u.transfer.x;
    if rho <= 0.02 {
        discard;
    }
    let slices = u.box_min.w;
    // Opacity of one slice so that the stack's total is independent of the slice count.
    let share = clamp(d.g, 0.0, 1.0);
    // Each material absorbs by its own share of the density and its own opacity, and the
    // light a cell sends is each material's colour by what it absorbs: a cell half white,
    // half yolk looks like yolk when the white is nearly clear.
    let w0 = (1.0 - share) * u.light.w;
    let w1 = share * u.transfer.w;
    let opacity = w0 + w1;
    // Density under about half the surface level is the cloud-in-cell fringe a cell past
    // the outermost beads, not body: it fades out, so the silhouette sits at the beads.
    let body = smoothstep(0.5, 1.0, rho);
    let alpha = 1.0 - exp(-opacity * body * rho * 64.0 / slices);
    let base = (u.color0.rgb * w0 + u.color1.rgb * w1) / max(opacity, 1e-6);
    let nrm = textureSample(normals, linear, in.uvw);
    let n = normalize(nrm.xyz + vec3<f32>(0.0, 1e-4, 0.0));
    let l = normalize(u.light.xyz);
    let view = normalize(u.eye.xyz - in.world);
    let h = normalize(l + view);
    let diffuse = 0.35 + 0.65 * max(dot(n, l), 0.0);
    let specular = u.transfer.y * pow(max(dot(n, h), 0.0), u.transfer.z) * nrm.w;
    let rgb = base * diffuse + vec3<f32>(specular);
    return vec4<f32>(rgb * alpha, alpha);
}
