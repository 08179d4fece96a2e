// Stage `blit`: the viewer's one pass to the window. It stretches the part of the frame the
// volume was drawn into (all of it at full quality; the top-left part when the adaptive
// quality draws smaller) over the window, bilinear, and lays the panel's overlay over it
// (premultiplied, in sRGB space, as egui blends). Layered (the `_layered` entry points,
// when the volume is drawn smaller): the frame holds the sphere and the floor at the
// window's resolution, and the volume's layer, stretched, is laid over them (premultiplied,
// in linear space, as the slices blend) where it covers anything; elsewhere (`_sharp`) the
// solids are copied as they are. No CPU twin: it moves pixels only.

struct BlitUniforms {
    // xy: the drawn part's share of the frame's width and height; zw: half a frame texel
    // (in texture coordinates), so that the filter never reads past the drawn part.
    part: vec4<f32>,
    // x: 1 when the frame is read through its sRGB view (linear samples, encoded here);
    // y: 1 when the target is sRGB (it encodes, so it is given linear colour). Both 0
    // where views of plain formats exist: no conversion at all.
    convert: vec4<f32>,
}

@group(0) @binding(0) var<uniform> u: BlitUniforms;
// The frame, sRGB-encoded values (or linear ones through its sRGB view, see `convert.x`).
@group(0) @binding(1) var frame: texture_2d<f32>;
@group(0) @binding(2) var linear: sampler;
// The panel: egui's premultiplied sRGB-space colour, transparent where there is no panel.
@group(0) @binding(3) var overlay: texture_2d<f32>;
// Layered: the volume, premultiplied linear colour over transparent (stored sRGB-encoded),
// read as the frame is (its plain view where there is one).
@group(0) @binding(4) var layer: texture_2d<f32>;

struct Out {
    @builtin(position) pos: vec4<f32>,
    @location(0) uv: vec2<f32>,
};

// One triangle that covers the screen.
@vertex
fn vs(@builtin(vertex_index) i: u32) -> Out {
    let uv = vec2<f32>(f32((i << 1u) & 2u), f32(i & 2u));
    var o: Out;
    o.pos = vec4<f32>(uv * vec2<f32>(2.0, -2.0) + vec2<f32>(-1.0, 1.0), 0.0, 1.0);
    o.uv = uv;
    return o;
}

fn encode(c: vec3<f32>) -> vec3<f32> {
    let lo = c * 12.92;
    let hi = 1.055 * pow(c, vec3<f32>(1.0 / 2.4)) - 0.055;
    return select(hi, lo, c <= vec3<f32>(0.0031308));
}

fn decode(c: vec3<f32>) -> vec3<f32> {
    let lo = c / 12.92;
    let hi = pow((c + 0.055) / 1.055, vec3<f32>(2.4));
    return select(hi, lo, c <= vec3<f32>(0.04045));
}

// The frame's drawn part, in the target's encoding.
fn volume(o: Out) -> vec3<f32> {
    let uv = min(o.uv * u.part.xy, u.part.xy - u.part.zw);
    let c = textureSampleLevel(frame, linear, uv, 0.0).rgb;
    if u.convert.x > 0.5 {
        return encode(c);
    }
    return c;
}

fn finish(c: vec3<f32>) -> vec4<f32> {
    if u.convert.y > 0.5 {
        return vec4<f32>(decode(c), 1.0);
    }
    return vec4<f32>(c, 1.0);
}

// Where the panel is (the viewer draws this part with a scissor): the overlay over the
// frame.
@fragment
fn fs(o: Out) -> @location(0) vec4<f32> {
    let panel = textureLoad(overlay, vec2<i32>(o.pos.xy), 0);
    return finish(panel.rgb + (1.0 - panel.a) * volume(o));
}

// Where nothing of the panel is: the frame alone (a software GPU reads one texture less).
@fragment
fn fs_frame(o: Out) -> @location(0) vec4<f32> {
    return finish(volume(o));
}

// Layered: the volume's layer over the solids, in the target's encoding. Both are read as
// their sRGB-encoded bytes (`convert.x` is 0 where views of plain formats exist) and the
// layer is filtered so, as the frame is. They are laid over each other in linear space, as
// the slices blend, with the sRGB curve taken as a gamma of 2 (a square and a square
// root: a software GPU's pow costs a frame's worth at this resolution); that is exact
// where the layer is clear or opaque, and within a few levels of 255 between.
fn layered(o: Out) -> vec3<f32> {
    let solid = textureLoad(frame, vec2<i32>(o.pos.xy), 0).rgb;
    let uv = min(o.uv * u.part.xy, u.part.xy - u.part.zw);
    let v = textureSampleLevel(layer, linear, uv, 0.0);
    if u.convert.x > 0.5 {
        // Read through sRGB views: linear already.
        return encode(v.rgb + (1.0 - v.a) * solid);
    }
    return sqrt(v.rgb * v.rgb + (1.0 - v.a) * solid * solid);
}

@fragment
fn fs_layered(o: Out) -> @location(0) vec4<f32> {
    let panel = textureLoad(overlay, vec2<i32>(o.pos.xy), 0);
    // Under the opaque panel nothing else shows (a software GPU skips those blocks' reads).
    if panel.a >= 1.0 {
        return finish(panel.rgb);
    }
    return finish(panel.rgb + (1.0 - panel.a) * layered(o));
}

@fragment
fn fs_frame_layered(o: Out) -> @location(0) vec4<f32> {
    return finish(layered(o));
}

// Layered, where the volume's layer is clear: the solids alone.
fn sharp(o: Out) -> vec3<f32> {
    let solid = textureLoad(frame, vec2<i32>(o.pos.xy), 0).rgb;
    if u.convert.x > 0.5 {
        return encode(solid);
    }
    return solid;
}

@fragment
fn fs_sharp(o: Out) -> @location(0) vec4<f32> {
    let panel = textureLoad(overlay, vec2<i32>(o.pos.xy), 0);
    if panel.a >= 1.0 {
        return finish(panel.rgb);
    }
    return finish(panel.rgb + (1.0 - panel.a) * sharp(o));
}

@fragment
fn fs_frame_sharp(o: Out) -> @location(0) vec4<f32> {
    return finish(sharp(o));
}
