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
    let wx = array<u32, 2>(SPLAT_AXIS - l.q.x, l.q.x);
    let wy = array<u32, 2>(SPLAT_AXIS - l.q.y, l.q.y);
    let wz = array<u32, 2>(SPLAT_AXIS - l.q.z, l.q.z);
    let sy = g.dims.x;
    let sz = g.dims.x * g.dims.y;
    for (var k = 0u; k < 8u; k++) {
        let dx = k & 1u;
        let dy = (k >> 1u) & 1u;
        let dz = (k >> 2u) & 1u;
        let cell = l.base + dx + dy * sy + dz * sz;
        atomicAdd(&counts[cell], wx[dx] * (wy[dy] * wz[dz]));
    }
}
