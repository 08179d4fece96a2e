// Stage `histogram_gradient`: central differences of the integer histogram, or of the
// liquid's state equation where the rest density is above 0; and `cell_flow`, the cells'
// mean velocity for the liquid viscosity (after the gradient, `capacity` cells on).
// CPU twin: src/sim/cpu/histogram_gradient.rs.

@group(0) @binding(0) var<uniform> params: SimParams;
@group(0) @binding(2) var<storage, read_write> grid: Grid;
@group(0) @binding(11) var<storage, read_write> counts: array<atomic<u32>>;
@group(0) @binding(12) var<storage, read_write> gradient: array<vec4<f32>>;

// alpha = (rho - rho0) / (2 (rho + rho0)), beta = alpha rho: see state_terms in the CPU twin.
fn state_terms(c: u32) -> vec2<f32> {
    let rest = params.rest_density;
    let rho = f32(c) * (1.0 / 262144.0);
    let alpha = 0.5 * (rho - rest) / (rho + rest);
    return vec2<f32>(alpha, alpha * rho);
}

fn beta(i: u32) -> f32 {
    return state_terms(atomicLoad(&counts[i])).y;
}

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
    let dn = vec3<f32>(f32(dx), f32(dy), f32(dz)) * params.gradient_scale;
    if params.rest_density > 0.0 {
        let db = vec3<f32>(beta(i + 1u) - beta(i - 1u), beta(i + sy) - beta(i - sy), beta(i + sz) - beta(i - sz)) * params.half_inv_cell;
        gradient[i] = vec4<f32>(dn * state_terms(atomicLoad(&counts[i])).x + db, 0.0);
    } else {
        gradient[i] = vec4<f32>(dn, 0.0);
    }
}

@compute @workgroup_size(WORKGROUP)
fn cell_flow(@builtin(global_invocation_id) id: vec3<u32>) {
    let i = id.x;
    if i >= grid.dims.w || i >= params.capacity {
        return;
    }
    let m = params.capacity + 4u * i;
    let w = atomicLoad(&counts[m + 3u]);
    var u = vec3<f32>(0.0);
    if w != 0u {
        let wf = f32(w);
        u = vec3<f32>(
            f32(bitcast<i32>(atomicLoad(&counts[m]))) / wf,
            f32(bitcast<i32>(atomicLoad(&counts[m + 1u]))) / wf,
            f32(bitcast<i32>(atomicLoad(&counts[m + 2u]))) / wf,
        ) * (1.0 / MOMENTUM_SCALE);
    }
    gradient[params.capacity + i] = vec4<f32>(u, 0.0);
}
