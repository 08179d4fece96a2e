// Stage `obstacles`: the sphere and the floor push beads out; then the clock advances and
// the sphere moves. CPU twin: src/sim/cpu/obstacles.rs (and Simulation::step).

@group(0) @binding(0) var<uniform> params: SimParams;
@group(0) @binding(1) var<storage, read_write> clock: Clock;
@group(0) @binding(4) var<storage, read_write> pos: array<vec4<f32>>;
@group(0) @binding(5) var<storage, read_write> vel: array<vec4<f32>>;

@compute @workgroup_size(WORKGROUP)
fn obstacles(@builtin(global_invocation_id) id: vec3<u32>) {
    let i = id.x;
    if i >= params.beads {
        return;
    }
    var x = pos[i].xyz;
    var v = vel[i].xyz;
    if (params.flags & FLAG_SPHERE) != 0u {
        let c = clock.sphere_center.xyz;
        let radius = params.sphere_velocity.w;
        let d = x - c;
        let r2 = (d.x * d.x + d.y * d.y) + d.z * d.z;
        if r2 <= radius * radius {
            let r = sqrt(r2);
            var n = vec3<f32>(0.0, 1.0, 0.0);
            if r > 0.0 {
                n = d / r;
            }
            x = c + n * radius;
            let rel = v - params.sphere_velocity.xyz;
            let vn = (rel.x * n.x + rel.y * n.y) + rel.z * n.z;
            if vn < 0.0 {
                v -= n * vn;
            }
        }
    }
    if (params.flags & FLAG_FLOOR) != 0u && x.y <= params.floor_height {
        x.y = params.floor_height;
        if v.y < 0.0 {
            let dn = -v.y;
            v.y = 0.0;
            let speed = sqrt(v.x * v.x + v.z * v.z);
            if speed > 0.0 {
                let keep = max(speed - params.floor_friction * dn, 0.0) / speed;
                v.x *= keep;
                v.z *= keep;
            }
        }
    }
    pos[i] = vec4<f32>(x, 0.0);
    vel[i] = vec4<f32>(v, 0.0);
}

@compute @workgroup_size(1)
fn advance() {
    clock.sphere_center = vec4<f32>(clock.sphere_center.xyz + params.sphere_velocity.xyz * params.dt, 0.0);
    clock.step_lo += 1u;
    if clock.step_lo == 0u {
        clock.step_hi += 1u;
    }
    atomicStore(&clock.cuts_this_step, 0u);
}
