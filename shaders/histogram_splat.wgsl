// Stage `histogram_splat`: integer cloud-in-cell. CPU twin: src/sim/cpu/histogram_splat.rs.
// Integer atomics make the grid the same in every run, whatever order beads land in.

@group(0) @binding(0) var<uniform> params: SimParams;
@group(0) @binding(2) var<storage, read_write> grid: Grid;
@group(0) @binding(4) var<storage, read_write> pos: array<vec4<f32>>;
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
