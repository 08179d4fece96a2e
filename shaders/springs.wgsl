// Stage `springs`: Hooke springs with a dashpot along each, gathered per bead over its slots
// of the neighbour table, plus the liquid's pair force, pressure, gravity and drag. CPU twin: src/sim/cpu/springs.rs
// (and histogram_pressure.rs, mod.rs::acceleration_from_spring_force).
// Both ends of a spring test the same strain from the same two positions, so a spring is
// always cut on both sides in the same step.

@group(0) @binding(0) var<uniform> params: SimParams;
@group(0) @binding(1) var<storage, read_write> clock: Clock;
@group(0) @binding(2) var<storage, read_write> grid: Grid;
@group(0) @binding(4) var<storage, read_write> pos: array<vec4<f32>>;
@group(0) @binding(5) var<storage, read_write> vel: array<vec4<f32>>;
@group(0) @binding(6) var<storage, read_write> vel_est: array<vec4<f32>>;
@group(0) @binding(7) var<storage, read_write> acc: array<vec4<f32>>;
@group(0) @binding(8) var<storage, read_write> partner: array<u32>;
@group(0) @binding(9) var<storage, read> rest: array<f32>;
@group(0) @binding(10) var<storage, read> material: array<u32>;
@group(0) @binding(12) var<storage, read_write> gradient: array<vec4<f32>>;
@group(0) @binding(13) var<storage, read_write> liquid: array<u32>;

const MIN_LENGTH_M: f32 = 1e-9;

fn pair_of(mi: u32, mj: u32) -> Pair {
    return params.pairs[mi * 4u + mj];
}

@compute @workgroup_size(WORKGROUP)
fn cut(@builtin(global_invocation_id) id: vec3<u32>) {
    let i = id.x;
    if i >= params.beads {
        return;
    }
    let cutting = (params.flags & FLAG_CUTTING) != 0u;
    let xi = pos[i].xyz;
    let mi = material[i];
    var cuts = 0u;
    for (var s = 0u; s < params.width; s++) {
        let slot = slot_index(i, s, params.width);
        let j = partner[slot];
        if j == NO_PARTNER {
            continue;
        }
        let d = pos[j].xyz - xi;
        let len = sqrt((d.x * d.x + d.y * d.y) + d.z * d.z);
        let pc = pair_of(mi, material[j]);
        let over = cutting && len > rest[slot] * (1.0 + pc.strain_threshold);
        if over || melt_cut(i, j, clock.step_lo, clock.step_hi, params.melt_threshold) {
            partner[slot] = NO_PARTNER;
            cuts += 1u;
        }
    }
    if cuts > 0u {
        // Slots: each spring counts twice, once from each end.
        atomicAdd(&clock.springs_cut, cuts);
        atomicAdd(&clock.cuts_this_step, cuts);
    }
}

// The trilinear sample of the vec4 field that starts at `offset` of `gradient`.
fn sample(l: Located, offset: u32) -> vec3<f32> {
    let g = grid;
    let sy = g.dims.x;
    let sz = g.dims.x * g.dims.y;
    let b = l.base + offset;
    let x00 = mix(gradient[b].xyz, gradient[b + 1u].xyz, l.f.x);
    let x10 = mix(gradient[b + sy].xyz, gradient[b + sy + 1u].xyz, l.f.x);
    let x01 = mix(gradient[b + sz].xyz, gradient[b + sz + 1u].xyz, l.f.x);
    let x11 = mix(gradient[b + sz + sy].xyz, gradient[b + sz + sy + 1u].xyz, l.f.x);
    let y0 = mix(x00, x10, l.f.y);
    let y1 = mix(x01, x11, l.f.y);
    return mix(y0, y1, l.f.z);
}

// The pressure force, and the liquid viscosity's where it is on (zero outside the grid):
// see acceleration_from_spring_force in src/sim/cpu/mod.rs.
fn histogram_force(p: vec3<f32>, vi: vec3<f32>, mi: u32) -> vec3<f32> {
    let l = locate(p, grid, params.inv_cell);
    if !l.inside {
        return vec3<f32>(0.0);
    }
    var f = sample(l, 0u) * -params.pressure;
    let mu = params.viscosity[mi];
    if (params.flags & FLAG_VISCOSITY) != 0u && mu != 0.0 {
        f = f + (sample(l, params.capacity) - vi) * mu;
    }
    return f;
}

fn acceleration(i: u32, v_of: u32) -> vec3<f32> {
    let xi = pos[i].xyz;
    var vi: vec3<f32>;
    if v_of == 0u {
        vi = vel[i].xyz;
    } else {
        vi = vel_est[i].xyz;
    }
    let mi = material[i];
    var f = vec3<f32>(0.0);
    for (var s = 0u; s < params.width; s++) {
        let slot = slot_index(i, s, params.width);
        let j = partner[slot];
        if j == NO_PARTNER {
            continue;
        }
        let d = pos[j].xyz - xi;
        let len = sqrt((d.x * d.x + d.y * d.y) + d.z * d.z);
        if len <= MIN_LENGTH_M {
            continue;
        }
        var vj: vec3<f32>;
        if v_of == 0u {
            vj = vel[j].xyz;
        } else {
            vj = vel_est[j].xyz;
        }
        let pc = pair_of(mi, material[j]);
        let inv = 1.0 / len;
        let dv = vj - vi;
        let magnitude = pc.stiffness * (len - rest[slot]) + pc.damping * (((dv.x * d.x + dv.y * d.y) + dv.z * d.z) * inv);
        f += d * (magnitude * inv);
    }
    // The liquid's pair force (stage liquid_pairs), added to the springs' as on the CPU.
    if (params.flags & FLAG_PAIRS) != 0u {
        let a = liquid_force_at(params.liquid_mask, params.beads) + 4u * i;
        f += vec3<f32>(bitcast<f32>(liquid[a]), bitcast<f32>(liquid[a + 1u]), bitcast<f32>(liquid[a + 2u]));
    }
    if (params.flags & FLAG_PRESSURE) != 0u {
        f += histogram_force(xi, vi, mi);
    }
    f += params.gravity.xyz * params.mass[mi];
    f -= vi * params.drag;
    return f * params.inv_mass[mi];
}

// Accelerations at (pos, vel).
@compute @workgroup_size(WORKGROUP)
fn forces(@builtin(global_invocation_id) id: vec3<u32>) {
    if id.x < params.beads {
        acc[id.x] = vec4<f32>(acceleration(id.x, 0u), 0.0);
    }
}

// Accelerations at (pos, vel_est): velocity Verlet's end-of-step force.
@compute @workgroup_size(WORKGROUP)
fn forces_estimated(@builtin(global_invocation_id) id: vec3<u32>) {
    if id.x < params.beads {
        acc[id.x] = vec4<f32>(acceleration(id.x, 1u), 0.0);
    }
}

// Accelerations at (pos, vel), only in a step whose cut pass cut something: velocity
// Verlet's cached acceleration is stale then (the CPU twin invalidates it).
@compute @workgroup_size(WORKGROUP)
fn forces_if_cut(@builtin(global_invocation_id) id: vec3<u32>) {
    if id.x < params.beads && atomicLoad(&clock.cuts_this_step) > 0u {
        acc[id.x] = vec4<f32>(acceleration(id.x, 0u), 0.0);
    }
}
