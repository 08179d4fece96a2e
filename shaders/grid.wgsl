// Stage `grid`: the histogram grid follows the bodies. CPU twin: src/sim/grid.rs.
// bounds_reset (1 thread) → bounds (per bead, integer atomics) → grid_finish (1 thread).

@group(0) @binding(0) var<uniform> params: SimParams;
@group(0) @binding(2) var<storage, read_write> grid: Grid;
@group(0) @binding(3) var<storage, read_write> bounds: array<atomic<i32>, 6>;
@group(0) @binding(4) var<storage, read_write> pos: array<vec4<f32>>;

const PAD: i32 = 2;

@compute @workgroup_size(1)
fn bounds_reset() {
    for (var a = 0u; a < 3u; a++) {
        atomicStore(&bounds[a], 0x7fffffff);
        atomicStore(&bounds[a + 3u], -0x7fffffff - 1);
    }
}

@compute @workgroup_size(WORKGROUP)
fn bounds_beads(@builtin(global_invocation_id) id: vec3<u32>) {
    let i = id.x;
    if i >= params.beads {
        return;
    }
    let p = pos[i].xyz;
    let c = p * params.inv_cell;
    // Non-finite or absurd positions are left out, as on the CPU.
    if !(all(c == c) && all(abs(c) < vec3<f32>(1e6))) {
        return;
    }
    let cell = vec3<i32>(floor(c));
    atomicMin(&bounds[0], cell.x);
    atomicMin(&bounds[1], cell.y);
    atomicMin(&bounds[2], cell.z);
    atomicMax(&bounds[3], cell.x);
    atomicMax(&bounds[4], cell.y);
    atomicMax(&bounds[5], cell.z);
}

@compute @workgroup_size(1)
fn grid_finish() {
    var first: array<i32, 3>;
    var dims: array<u32, 3>;
    for (var a = 0u; a < 3u; a++) {
        var lo = atomicLoad(&bounds[a]);
        var hi = atomicLoad(&bounds[a + 3u]);
        if lo > hi {
            lo = 0;
            hi = 0;
        }
        first[a] = lo - PAD;
        dims[a] = u32(max(hi - lo + 1 + 2 * PAD, 1));
    }
    // Shrink around the middle, the longest axis first (the last one on ties), until the
    // grid fits its budget.
    loop {
        let cells = dims[0] * dims[1] * dims[2];
        if cells <= params.max_cells {
            break;
        }
        var a = 0u;
        for (var b = 1u; b < 3u; b++) {
            if dims[b] >= dims[a] {
                a = b;
            }
        }
        let cut = dims[a] / 4u;
        first[a] += i32(cut / 2u);
        dims[a] -= cut;
    }
    grid.first = vec4<i32>(first[0], first[1], first[2], 0);
    grid.dims = vec4<u32>(dims[0], dims[1], dims[2], dims[0] * dims[1] * dims[2]);
    grid.origin = vec4<f32>(f32(first[0]) * params.cell, f32(first[1]) * params.cell, f32(first[2]) * params.cell, 0.0);
}
