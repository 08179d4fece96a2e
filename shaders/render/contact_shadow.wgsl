// The floor's contact shadow: a small map over the floor around the body, each texel the
// share of the light the density above it takes. Drawn (one triangle over the map) only
// when the density, the light or the materials' opacity changed; the floor then reads it
// with one filtered sample a pixel, so its cost does not grow with the window.

struct ContactUniforms {
    // The floor the map covers: xy its lower corner (x, z in m), zw its upper corner.
    map: vec4<f32>,
    // xyz: the volume's lower corner (m), w: density at which a voxel reads as solid.
    box_min: vec4<f32>,
    // xyz: the volume's upper corner (m), w: the floor's height (m).
    box_max: vec4<f32>,
    // xyz: the column over a floor point, rising one metre per unit and leaning towards the
    // light; w: how high above the floor it is followed (m).
    column: vec4<f32>,
    // x, y: how much material 0 and material 1 absorb (the slices' opacity scales),
    // z: the height above the floor (m) at which the shadow falls to a half,
    // w: the blur radius (m) at the floor.
    shadow: vec4<f32>,
    // x: the map's texels a side, y: how far the taps spread sideways per metre of height.
    spread: vec4<f32>,
}

@group(0) @binding(0) var<uniform> u: ContactUniforms;
@group(0) @binding(1) var density: texture_3d<f32>;
@group(0) @binding(2) var linear: sampler;

// Heights sampled up the column above a map texel, and taps around it at each height.
const STEPS: i32 = 12;
const TAPS: i32 = 4;
// Optical depth of the body's rest density over one fade height.
const ABSORPTION: f32 = 6.0;

@vertex
fn vs_contact(@builtin(vertex_index) v: u32) -> @builtin(position) vec4<f32> {
    // One triangle over the whole map.
    let x = f32(v & 1u) * 4.0 - 1.0;
    let y = f32(v >> 1u) * 4.0 - 1.0;
    return vec4<f32>(x, y, 0.0, 1.0);
}

@fragment
fn fs_contact(@builtin(position) pixel: vec4<f32>) -> @location(0) vec4<f32> {
    let f = pixel.xy / u.spread.x;
    let p = vec3<f32>(mix(u.map.x, u.map.z, f.x), u.box_max.w, mix(u.map.y, u.map.w, f.y));
    let lo = u.box_min.xyz;
    let hi = u.box_max.xyz;
    let dir = u.column.xyz;
    let cone = u.spread.y;
    let blur0 = u.shadow.w;
    let fade = u.shadow.z;
    // The heights where the column, widened by its widest spread, is in the volume.
    let reach = blur0 + cone * u.column.w;
    let inv = 1.0 / select(dir, vec3<f32>(1e-6), abs(dir) < vec3<f32>(1e-6));
    let pad = vec3<f32>(reach, 0.0, reach);
    let t_lo = (lo - pad - p) * inv;
    let t_hi = (hi + pad - p) * inv;
    let t0 = max(max(min(t_lo.x, t_hi.x), min(t_lo.y, t_hi.y)), max(min(t_lo.z, t_hi.z), 0.0));
    let t1 = min(min(max(t_lo.x, t_hi.x), max(t_lo.y, t_hi.y)), min(max(t_lo.z, t_hi.z), u.column.w));
    if t1 <= t0 {
        return vec4<f32>(0.0, 0.0, 0.0, 1.0);
    }
    let size = hi - lo;
    // The light left along the column, and the shadow: where the column is taken, by how
    // near the floor that is. A body resting on the floor shades it fully, one a fade
    // height up by a half, whatever its thickness.
    var light = 1.0;
    var shade = 0.0;
    for (var i = 0; i < STEPS; i = i + 1) {
        // Denser near the floor, where the contact is: heights at the squares of even steps.
        let s0 = f32(i) / f32(STEPS);
        let s1 = f32(i + 1) / f32(STEPS);
        let s = 0.5 * (s0 + s1);
        let t = t0 + (t1 - t0) * s * s;
        let dt = (t1 - t0) * (s1 * s1 - s0 * s0);
        let q = p + dir * t;
        let h = max(q.y - p.y, 0.0);
        // Taps on a ring turning by the golden angle from one height to the next: over the
        // column they cover a disc, so the shadow's edge is blurred, not repeated.
        let r = blur0 + cone * h;
        var rho = 0.0;
        for (var k = 0; k < TAPS; k = k + 1) {
            let a = 2.39996 * f32(i) + 6.28319 * f32(k) / f32(TAPS);
            let ring = r * sqrt((f32(k) + 0.5) / f32(TAPS));
            let uvw = (q + vec3<f32>(cos(a), 0.0, sin(a)) * ring - lo) / size;
            if all(uvw >= vec3<f32>(0.0)) && all(uvw <= vec3<f32>(1.0)) {
                // Level 0 (the only one), no derivatives: this is not uniform control flow.
                let d = textureSampleLevel(density, linear, uvw, 0.0);
                let share = clamp(d.g, 0.0, 1.0);
                let absorb = (1.0 - share) * u.shadow.x + share * u.shadow.y;
                rho += absorb * d.r / u.box_min.w;
            }
        }
        // The rest density reads 2 (the surface level is half of it).
        let taken = 1.0 - exp(-ABSORPTION * 0.5 * rho / f32(TAPS) * dt / fade);
        let near = 1.0 / (1.0 + (h / fade) * (h / fade));
        shade += light * taken * near;
        light *= 1.0 - taken;
    }
    return vec4<f32>(shade, 0.0, 0.0, 1.0);
}
