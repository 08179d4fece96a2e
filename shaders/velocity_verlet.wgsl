// Velocity Verlet (kick, drift, estimate; forces; kick). CPU twin:
// src/sim/integrators/velocity_verlet.rs.

@group(0) @binding(0) var<uniform> params: SimParams;
@group(0) @binding(4) var<storage, read_write> pos: array<vec4<f32>>;
@group(0) @binding(5) var<storage, read_write> vel: array<vec4<f32>>;
@group(0) @binding(6) var<storage, read_write> vel_est: array<vec4<f32>>;
@group(0) @binding(7) var<storage, read_write> acc: array<vec4<f32>>;

@compute @workgroup_size(WORKGROUP)
fn kick_drift(@builtin(global_invocation_id) id: vec3<u32>) {
    let i = id.x;
    if i >= params.beads {
        return;
    }
    let h = params.dt;
    let half = 0.5 * h;
    let a = acc[i].xyz;
    let v = vel[i].xyz + a * half;
    vel[i] = vec4<f32>(v, 0.0);
    pos[i] = vec4<f32>(pos[i].xyz + v * h, 0.0);
    vel_est[i] = vec4<f32>(v + a * half, 0.0);
}

@compute @workgroup_size(WORKGROUP)
fn kick(@builtin(global_invocation_id) id: vec3<u32>) {
    let i = id.x;
    if i >= params.beads {
        return;
    }
    vel[i] = vec4<f32>(vel[i].xyz + acc[i].xyz * (0.5 * params.dt), 0.0);
}
