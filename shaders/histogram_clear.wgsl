// Stage `histogram_clear`. CPU twin: src/sim/cpu/histogram_clear.rs (the CPU's momentum
// splat clears its own cells, see src/sim/cpu/histogram_splat.rs).

@group(0) @binding(0) var<uniform> params: SimParams;
@group(0) @binding(11) var<storage, read_write> counts: array<atomic<u32>>;

@compute @workgroup_size(WORKGROUP)
fn histogram_clear(@builtin(global_invocation_id) id: vec3<u32>) {
    if id.x < params.capacity {
        atomicStore(&counts[id.x], 0u);
        // The liquid viscosity's momentum and weight, four words per cell after the counts.
        if (params.flags & FLAG_VISCOSITY) != 0u {
            let m = params.capacity + 4u * id.x;
            for (var k = 0u; k < 4u; k++) {
                atomicStore(&counts[m + k], 0u);
            }
        }
    }
}
