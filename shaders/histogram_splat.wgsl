// Stage `histogram_splat`: integer cloud-in-cell. CPU twin: src/sim/cpu/histogram_splat.rs.
// Integer atomics make the grid the same in every run, whatever order beads land in.
// Where the liquid viscosity is on, `momentum_splat` adds each bead's viscosity-weighted
// momentum and weight (fixed point, four words per cell after the counts) the same way.

@group(0) @binding(0) var<uniform> params: SimParams;
@group(0) @binding(2) var<storage, read_write> grid: Grid;
@group(0) @binding(4) var<storage, read_write> pos: array<vec4<f32>>;
@group(0) @binding(5) var<storage, read_write> vel: array<vec4<f32>>;
@group(0) @binding(6) var<storage, read_write> vel_est: array<vec4<f32>>;
@group(0) @binding(10) var<storage, read> material: array<u32>;
@group(0) @binding(11) var<storage, read_write> counts: array<atomic<u32>>;

@compute @workgroup_size(WORKGROUP)
fn histogram_splat(@builtin(global_invocation_id) id: vec3<u32>) {
    let i = id.x;
    if i >= params.beads {
        return;
    }
    let g = grid;
    let l = locate(pos[i].xyz, g, params.inv_cell);
    if !l.inside {
        return;
    }
    for (var k = 0u; k < 8u; k++) {
        let c = splat_corner(l, k, g.dims);
        atomicAdd(&counts[c.x], c.y);
    }
}

// round(v w / 256) as a wrapping i32, NaN as zero: see momentum_count in the CPU twin.
fn momentum_count(v: f32, w: u32) -> u32 {
    var x = 0.0;
    if v == v {
        x = clamp(v, -MOMENTUM_MAX_M_S, MOMENTUM_MAX_M_S);
    }
    return bitcast<u32>(i32(floor(x * f32(w) * MOMENTUM_SCALE + 0.5)));
}

fn momentum_of(i: u32, v: vec3<f32>) {
    let wm = params.viscosity_weight[material[i]];
    if wm == 0u {
        return;
    }
    let g = grid;
    let l = locate(pos[i].xyz, g, params.inv_cell);
    if !l.inside {
        return;
    }
    for (var k = 0u; k < 8u; k++) {
        let c = splat_corner(l, k, g.dims);
        let w = c.y * wm;
        let m = params.capacity + 4u * c.x;
        atomicAdd(&counts[m], momentum_count(v.x, w));
        atomicAdd(&counts[m + 1u], momentum_count(v.y, w));
        atomicAdd(&counts[m + 2u], momentum_count(v.z, w));
        atomicAdd(&counts[m + 3u], w);
    }
}

// The momentum at (pos, vel).
@compute @workgroup_size(WORKGROUP)
fn momentum_splat(@builtin(global_invocation_id) id: vec3<u32>) {
    if id.x < params.beads {
        momentum_of(id.x, vel[id.x].xyz);
    }
}

// The momentum at (pos, vel_est): velocity Verlet's end-of-step force.
@compute @workgroup_size(WORKGROUP)
fn momentum_splat_estimated(@builtin(global_invocation_id) id: vec3<u32>) {
    if id.x < params.beads {
        momentum_of(id.x, vel_est[id.x].xyz);
    }
}
