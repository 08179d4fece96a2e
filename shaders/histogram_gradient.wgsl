// Stage `histogram_gradient`: central differences of the integer histogram.
// CPU twin: src/sim/cpu/histogram_gradient.rs.

@group(0) @binding(0) var<uniform> params: SimParams;
@group(0) @binding(2) var<storage, read_write> grid: Grid;
@group(0) @binding(11) var<storage, read_write> counts: array<atomic<u32>>;
@group(0) @binding(12) var<storage, read_write> gradient: array<vec4<f32>>;

@compute @workgroup_size(WORKGROUP)
fn histogram_gradient(@builtin(global_invocation_id) id: vec3<u32>) {
    let i = id.x;
    let g = grid;
    if i >= g.dims.w || i >= params.capacity {
        return;
    }
    let nx = g.dims.x;
    let ny = g.dims.y;
    let nz = g.dims.z;
    let x = i % nx;
    let y = (i / nx) % ny;
    let z = i / (nx * ny);
    if x == 0u || y == 0u || z == 0u || x + 1u >= nx || y + 1u >= ny || z + 1u >= nz {
        gradient[i] = vec4<f32>(0.0);
        return;
    }
    let sy = nx;
    let sz = nx * ny;
    let dx = i32(atomicLoad(&counts[i + 1u])) - i32(atomicLoad(&counts[i - 1u]));
    let dy = i32(atomicLoad(&counts[i + sy])) - i32(atomicLoad(&counts[i - sy]));
    let dz = i32(atomicLoad(&counts[i + sz])) - i32(atomicLoad(&counts[i - sz]));
    gradient[i] = vec4<f32>(vec3<f32>(f32(dx), f32(dy), f32(dz)) * params.gradient_scale, 0.0);
}
