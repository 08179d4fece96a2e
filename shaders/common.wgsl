// Shared by every compute stage: prepended to each stage's source before compilation.
// Keep in sync with src/sim/gpu/layout.rs (one #[repr(C)] struct per struct here).

const NO_PARTNER: u32 = 0xffffffffu;
const GROUP: u32 = 4u;
const SPLAT_AXIS: u32 = 64u;
const WORKGROUP: u32 = 64u;
const FLAG_CUTTING: u32 = 1u;
const FLAG_SPHERE: u32 = 2u;
const FLAG_FLOOR: u32 = 4u;
const FLAG_PRESSURE: u32 = 8u;
const FLAG_VISCOSITY: u32 = 16u;
const FLAG_PAIRS: u32 = 32u;
// Fixed-point scale of the momentum splat (MOMENTUM_SCALE in src/sim/cpu/histogram_splat.rs).
const MOMENTUM_SCALE: f32 = 0.00390625;
const MOMENTUM_MAX_M_S: f32 = 100.0;

struct Pair {
    stiffness: f32,
    damping: f32,
    strain_threshold: f32,
    _pad: f32,
}

struct SimParams {
    gravity: vec4<f32>,
    // xyz: velocity of the sphere, w: its radius.
    sphere_velocity: vec4<f32>,
    beads: u32,
    width: u32,
    capacity: u32,
    flags: u32,
    dt: f32,
    pressure: f32,
    drag: f32,
    cell: f32,
    inv_cell: f32,
    floor_height: f32,
    floor_friction: f32,
    melt_threshold: u32,
    max_cells: u32,
    gradient_scale: f32,
    rest_density: f32,
    half_inv_cell: f32,
    mass: vec4<f32>,
    inv_mass: vec4<f32>,
    viscosity: vec4<f32>,
    viscosity_weight: vec4<u32>,
    // The liquid's pair pressure per material (k, kⁿ, ρ₀) and its kernel's reach.
    liquid_pressure: vec4<f32>,
    liquid_near: vec4<f32>,
    liquid_rest: vec4<f32>,
    liquid_h: f32,
    liquid_inv_h: f32,
    // The pair stage's hash table has liquid_mask + 1 buckets.
    liquid_mask: u32,
    liquid_pad: u32,
    pairs: array<Pair, 16>,
}

struct Clock {
    step_lo: u32,
    step_hi: u32,
    springs_cut: atomic<u32>,
    cuts_this_step: atomic<u32>,
    sphere_center: vec4<f32>,
}

struct Grid {
    origin: vec4<f32>,
    // xyz: cells per axis, w: cells in all.
    dims: vec4<u32>,
    first: vec4<i32>,
}

// Where the pair stage's parts start in its buffer, in u32 words (liquid_layout in
// src/sim/gpu/buffers.rs): starts (B + 1), cursors (B), order (n), cells (4 n, from a multiple
// of 4), densities (2 n), forces (4 n).
fn liquid_order_at(mask: u32) -> u32 {
    return 2u * (mask + 1u) + 1u;
}
fn liquid_cell_at(mask: u32, beads: u32) -> u32 {
    return (liquid_order_at(mask) + beads + 3u) & ~3u;
}
fn liquid_force_at(mask: u32, beads: u32) -> u32 {
    return liquid_cell_at(mask, beads) + 6u * beads;
}

// Index of slot s of bead i in the interleaved neighbour table.
fn slot_index(i: u32, s: u32, width: u32) -> u32 {
    return (i / GROUP) * GROUP * width + s * GROUP + i % GROUP;
}

struct Located {
    inside: bool,
    base: u32,
    // The 1/64 quantised fractions, for the splat.
    q: vec3<u32>,
    // The same fractions in cells, for sampling (a bead gathers with the weights it
    // deposits with, so it feels no force from its own deposit).
    f: vec3<f32>,
}

// Where a bead falls in the grid: see GridSpec::locate in src/sim/grid.rs.
fn locate(p: vec3<f32>, grid: Grid, inv_cell: f32) -> Located {
    var out: Located;
    out.inside = false;
    let u = (p - grid.origin.xyz) * inv_cell;
    if !(all(u == u) && all(abs(u) < vec3<f32>(1e6))) {
        return out;
    }
    let vi = vec3<i32>(floor(u * 64.0)) - vec3<i32>(32);
    let c = vi >> vec3<u32>(6u);
    let dims = vec3<i32>(grid.dims.xyz);
    if !(all(c >= vec3<i32>(1)) && all(c < dims - vec3<i32>(2))) {
        return out;
    }
    out.inside = true;
    let cu = vec3<u32>(c);
    out.base = cu.x + grid.dims.x * (cu.y + grid.dims.y * cu.z);
    out.q = vec3<u32>(vi & vec3<i32>(63));
    out.f = vec3<f32>(out.q) * (1.0 / f32(SPLAT_AXIS));
    return out;
}

// Corner k (0..8) of a located bead's cloud-in-cell stencil: (cell, integer weight); the
// 8 weights add up to SPLAT_AXIS^3. See corner_weights in src/sim/cpu/histogram_splat.rs.
fn splat_corner(l: Located, k: u32, dims: vec4<u32>) -> vec2<u32> {
    let dx = k & 1u;
    let dy = (k >> 1u) & 1u;
    let dz = (k >> 2u) & 1u;
    let wx = select(SPLAT_AXIS - l.q.x, l.q.x, dx == 1u);
    let wy = select(SPLAT_AXIS - l.q.y, l.q.y, dy == 1u);
    let wz = select(SPLAT_AXIS - l.q.z, l.q.z, dz == 1u);
    return vec2<u32>(l.base + dx + dy * dims.x + dz * dims.x * dims.y, wx * (wy * wz));
}

// lowbias32 (Wellons): the melt hash, identical to springs::hash32.
fn hash32(x0: u32) -> u32 {
    var x = x0;
    x = x ^ (x >> 16u);
    x = x * 0x7feb352du;
    x = x ^ (x >> 15u);
    x = x * 0x846ca68bu;
    x = x ^ (x >> 16u);
    return x;
}

fn melt_cut(i: u32, j: u32, step_lo: u32, step_hi: u32, threshold: u32) -> bool {
    if threshold == 0u {
        return false;
    }
    let a = min(i, j);
    let b = max(i, j);
    let h = hash32(a ^ hash32(b ^ hash32(step_lo ^ hash32(step_hi + 0x9e3779b9u))));
    return h < threshold;
}
