// Stage `histogram_clear`. CPU twin: src/sim/cpu/histogram_clear.rs.

@group(0) @binding(0) var<uniform> params: SimParams;
@group(0) @binding(11) var<storage, read_write> counts: array<atomic<u32>>;

@compute @workgroup_size(WORKGROUP)
fn histogram_clear(@builtin(global_invocation_id) id: vec3<u32>) {
    if id.x < params.capacity {
        atomicStore(&counts[id.x], 0u);
    }
}
