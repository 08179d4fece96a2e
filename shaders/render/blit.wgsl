// Stage `blit`: the viewer copies its finished frame (slices and panel) to the window's
// surface, whatever the surface's format. No CPU twin: it moves pixels only.

@group(0) @binding(0) var frame: texture_2d<f32>;

struct Out {
    @builtin(position) pos: vec4<f32>,
};

// One triangle that covers the screen.
@vertex
fn vs(@builtin(vertex_index) i: u32) -> Out {
    let uv = vec2<f32>(f32((i << 1u) & 2u), f32(i & 2u));
    var o: Out;
    o.pos = vec4<f32>(uv * vec2<f32>(2.0, -2.0) + vec2<f32>(-1.0, 1.0), 0.0, 1.0);
    return o;
}

@fragment
fn fs(o: Out) -> @location(0) vec4<f32> {
    // Same size as the surface: one texel per pixel, no filtering.
    return textureLoad(frame, vec2<i32>(o.pos.xy), 0);
}

// For a non-sRGB surface on adapters without view formats (GL): the frame can be read only
// through its sRGB view, which decodes to linear, so encode it again (the sRGB curve;
// decoding then encoding gives back each 8-bit level).
@fragment
fn fs_encode(o: Out) -> @location(0) vec4<f32> {
    let c = textureLoad(frame, vec2<i32>(o.pos.xy), 0);
    let lo = c.rgb * 12.92;
    let hi = 1.055 * pow(c.rgb, vec3<f32>(1.0 / 2.4)) - 0.055;
    return vec4<f32>(select(hi, lo, c.rgb <= vec3<f32>(0.0031308)), c.a);
}
