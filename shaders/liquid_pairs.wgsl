// Stage `liquid_pairs`: the liquid's pressure between pairs of beads (Clavet, Beaudoin and
// Poulin 2005, double density relaxation in force form). CPU twin:
// src/sim/cpu/liquid_pairs.rs, which has the model.
//
// The beads are binned by a hash of their cell (edge h) with a counting sort: counts, one
// prefix sum, a scatter, and a sort of each bucket by bead index, so every bead visits its
// neighbours in the CPU's order (cells in z, y, x order, beads in index order) and the sums
// are the CPU's, bit for bit.
//
// `liquid` holds, in u32 words (see liquid_layout in src/sim/gpu/mod.rs): the buckets'
// starts (B + 1), their cursors (B), the sorted bead indices (n), each bead's cell (4 n),
// its densities (2 n) and its pair force (4 n), B = liquid_mask + 1.

@group(0) @binding(0) var<uniform> params: SimParams;
@group(0) @binding(4) var<storage, read_write> pos: array<vec4<f32>>;
@group(0) @binding(10) var<storage, read> material: array<u32>;
@group(0) @binding(13) var<storage, read_write> liquid: array<atomic<u32>>;

const SCAN_THREADS: u32 = 64u;

fn buckets() -> u32 {
    return params.liquid_mask + 1u;
}
fn order_at() -> u32 {
    return liquid_order_at(params.liquid_mask);
}
fn cell_at() -> u32 {
    return liquid_cell_at(params.liquid_mask, params.beads);
}
fn density_at() -> u32 {
    return cell_at() + 4u * params.beads;
}

// The same hash as cell_hash in the CPU twin.
fn cell_hash(c: vec3<i32>) -> u32 {
    let u = bitcast<vec3<u32>>(c) * vec3<u32>(0x8da6b343u, 0xd8163841u, 0xcb1ab31fu);
    return (u.x ^ u.y ^ u.z) & params.liquid_mask;
}

fn cell_of_bead(i: u32) -> vec3<i32> {
    let a = cell_at() + 4u * i;
    return vec3<i32>(
        bitcast<i32>(atomicLoad(&liquid[a])),
        bitcast<i32>(atomicLoad(&liquid[a + 1u])),
        bitcast<i32>(atomicLoad(&liquid[a + 2u])),
    );
}

// A grid-stride loop's stride: every thread of the dispatch.
fn stride(groups: vec3<u32>) -> u32 {
    return groups.x * WORKGROUP;
}

// Clears the buckets' counts.
@compute @workgroup_size(WORKGROUP)
fn pair_clear(@builtin(global_invocation_id) id: vec3<u32>, @builtin(num_workgroups) g: vec3<u32>) {
    for (var b = id.x; b < buckets() + 1u; b += stride(g)) {
        atomicStore(&liquid[b], 0u);
    }
}

// Each bead's cell, counted in its bucket (at start[bucket + 1], as the CPU does).
@compute @workgroup_size(WORKGROUP)
fn pair_count(@builtin(global_invocation_id) id: vec3<u32>) {
    let i = id.x;
    if i >= params.beads {
        return;
    }
    let c = vec3<i32>(floor(pos[i].xyz * params.liquid_inv_h));
    let a = cell_at() + 4u * i;
    atomicStore(&liquid[a], bitcast<u32>(c.x));
    atomicStore(&liquid[a + 1u], bitcast<u32>(c.y));
    atomicStore(&liquid[a + 2u], bitcast<u32>(c.z));
    atomicAdd(&liquid[cell_hash(c) + 1u], 1u);
}

var<workgroup> chunk_sums: array<u32, SCAN_THREADS>;

// The inclusive prefix sum of the counts (one workgroup: each thread a run of buckets),
// which makes them the buckets' starts; each bucket's cursor starts at its start.
@compute @workgroup_size(SCAN_THREADS)
fn pair_scan(@builtin(local_invocation_id) lid: vec3<u32>) {
    let t = lid.x;
    let n = buckets() + 1u;
    let run = (n + SCAN_THREADS - 1u) / SCAN_THREADS;
    let lo = min(t * run, n);
    let hi = min(lo + run, n);
    var sum = 0u;
    for (var b = lo; b < hi; b++) {
        sum += atomicLoad(&liquid[b]);
        atomicStore(&liquid[b], sum);
    }
    chunk_sums[t] = sum;
    workgroupBarrier();
    var before = 0u;
    for (var k = 0u; k < t; k++) {
        before += chunk_sums[k];
    }
    for (var b = lo; b < hi; b++) {
        let s = atomicLoad(&liquid[b]) + before;
        atomicStore(&liquid[b], s);
        if b < n - 1u {
            atomicStore(&liquid[n + b], s);
        }
    }
}

// Each bead into its bucket, in any order (pair_sort orders them).
@compute @workgroup_size(WORKGROUP)
fn pair_scatter(@builtin(global_invocation_id) id: vec3<u32>) {
    let i = id.x;
    if i >= params.beads {
        return;
    }
    let b = cell_hash(cell_of_bead(i));
    let slot = atomicAdd(&liquid[buckets() + 1u + b], 1u);
    atomicStore(&liquid[order_at() + slot], i);
}

// Each bucket's beads in index order (a bucket holds a few beads: an insertion sort).
@compute @workgroup_size(WORKGROUP)
fn pair_sort(@builtin(global_invocation_id) id: vec3<u32>, @builtin(num_workgroups) g: vec3<u32>) {
    let o = order_at();
    for (var b = id.x; b < buckets(); b += stride(g)) {
        let lo = atomicLoad(&liquid[b]);
        let hi = atomicLoad(&liquid[b + 1u]);
        for (var k = lo + 1u; k < hi; k++) {
            let v = atomicLoad(&liquid[o + k]);
            var m = k;
            while m > lo && atomicLoad(&liquid[o + m - 1u]) > v {
                atomicStore(&liquid[o + m], atomicLoad(&liquid[o + m - 1u]));
                m -= 1u;
            }
            atomicStore(&liquid[o + m], v);
        }
    }
}

// The neighbour loop of bead i: what the CPU's `neighbours` visits, in its order. WGSL has
// no closures, so the two passes below repeat it around their own sums.
fn dot3(r: vec3<f32>) -> f32 {
    return (r.x * r.x + r.y * r.y) + r.z * r.z;
}

fn density_of(j: u32) -> vec2<f32> {
    let a = density_at() + 2u * j;
    return vec2<f32>(bitcast<f32>(atomicLoad(&liquid[a])), bitcast<f32>(atomicLoad(&liquid[a + 1u])));
}

// Each bead's densities ρ = Σ (1 - r/h)², ρⁿ = Σ (1 - r/h)³.
@compute @workgroup_size(WORKGROUP)
fn pair_density(@builtin(global_invocation_id) id: vec3<u32>) {
    let i = id.x;
    if i >= params.beads {
        return;
    }
    let ci = cell_of_bead(i);
    let xi = pos[i].xyz;
    let h = params.liquid_h;
    let o = order_at();
    var rho = 0.0;
    var near = 0.0;
    for (var dz = -1; dz <= 1; dz++) {
        for (var dy = -1; dy <= 1; dy++) {
            for (var dx = -1; dx <= 1; dx++) {
                let c = ci + vec3<i32>(dx, dy, dz);
                let b = cell_hash(c);
                let hi = atomicLoad(&liquid[b + 1u]);
                for (var k = atomicLoad(&liquid[b]); k < hi; k++) {
                    let j = atomicLoad(&liquid[o + k]);
                    if j == i || any(cell_of_bead(j) != c) {
                        continue;
                    }
                    let r = xi - pos[j].xyz;
                    if dot3(r) < h * h {
                        let q = 1.0 - sqrt(dot3(r)) * params.liquid_inv_h;
                        let q2 = q * q;
                        rho += q2;
                        near += q2 * q;
                    }
                }
            }
        }
    }
    let a = density_at() + 2u * i;
    atomicStore(&liquid[a], bitcast<u32>(rho));
    atomicStore(&liquid[a + 1u], bitcast<u32>(near));
}

// A bead's pressure and near-pressure from its densities and its material.
fn pressures(j: u32) -> vec2<f32> {
    let m = material[j];
    let d = density_of(j);
    return vec2<f32>(params.liquid_pressure[m] * (d.x - params.liquid_rest[m]), params.liquid_near[m] * d.y);
}

// Each bead's pair force, N.
@compute @workgroup_size(WORKGROUP)
fn pair_force(@builtin(global_invocation_id) id: vec3<u32>) {
    let i = id.x;
    if i >= params.beads {
        return;
    }
    let ci = cell_of_bead(i);
    let xi = pos[i].xyz;
    let h = params.liquid_h;
    let o = order_at();
    let own = pressures(i);
    var sum = vec3<f32>(0.0);
    for (var dz = -1; dz <= 1; dz++) {
        for (var dy = -1; dy <= 1; dy++) {
            for (var dx = -1; dx <= 1; dx++) {
                let c = ci + vec3<i32>(dx, dy, dz);
                let b = cell_hash(c);
                let hi = atomicLoad(&liquid[b + 1u]);
                for (var k = atomicLoad(&liquid[b]); k < hi; k++) {
                    let j = atomicLoad(&liquid[o + k]);
                    if j == i || any(cell_of_bead(j) != c) {
                        continue;
                    }
                    let r = xi - pos[j].xyz;
                    if dot3(r) < h * h {
                        let len = sqrt(dot3(r));
                        if len > 0.0 {
                            let other = pressures(j);
                            let inv_len = 1.0 / len;
                            let q = 1.0 - len * params.liquid_inv_h;
                            let push = 0.5 * (own.x + other.x) * q + 0.5 * (own.y + other.y) * (q * q);
                            sum += r * (push * inv_len);
                        }
                    }
                }
            }
        }
    }
    let a = liquid_force_at(params.liquid_mask, params.beads) + 4u * i;
    atomicStore(&liquid[a], bitcast<u32>(sum.x));
    atomicStore(&liquid[a + 1u], bitcast<u32>(sum.y));
    atomicStore(&liquid[a + 2u], bitcast<u32>(sum.z));
}
