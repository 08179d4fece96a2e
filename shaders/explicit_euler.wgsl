// Forward Euler, the paper's method. CPU twin: src/sim/integrators/explicit_euler.rs.

@group(0) @binding(0) var<uniform> params: SimParams;
@group(0) @binding(4) var<storage, read_write> pos: array<vec4<f32>>;
@group(0) @binding(5) var<storage, read_write> vel: array<vec4<f32>>;
@group(0) @binding(7) var<storage, read_write> acc: array<vec4<f32>>;

@compute @workgroup_size(WORKGROUP)
fn explicit_euler(@builtin(global_invocation_id) id: vec3<u32>) {
    let i = id.x;
    if i >= params.beads {
        return;
    }
    let h = params.dt;
    let v = vel[i].xyz;
    pos[i] = vec4<f32>(pos[i].xyz + v * h, 0.0);
    vel[i] = vec4<f32>(v + acc[i].xyz * h, 0.0);
}
