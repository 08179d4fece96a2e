"""The bunny's full step written the way a Taichi or NVIDIA Warp user would write it, on the
very beads and springs springbead builds, for the CPU speed comparison (issue: CPU speed).

One step: clear the density grid, splat the beads into it (cloud-in-cell, atomic adds),
its central-difference gradient, then per bead the Hooke + dashpot springs over its row of
the neighbour table, the pressure force (-k_p times the gradient sampled trilinearly),
gravity, explicit Euler into a second buffer, and the floor. Positions ping-pong between two
buffers. f32 throughout. The grid is fixed (the body's box with a margin), which is less
work than springbead's grid that follows the body every step.

    springbead build --scene bunny --beads 20000 --raw-out /tmp/body20k
    python peer_step.py --framework taichi --body /tmp/body20k --threads 2
    python peer_step.py --framework warp --body /tmp/body20k

Prints one JSON line: framework, beads, median / min / max ms per step over the repeats.
"""

import argparse
import json
import os
import statistics
import time

import numpy as np


def load(body):
    meta = json.load(open(os.path.join(body, "body.json")))
    n, k = meta["beads"], meta["connections"]
    pos = np.fromfile(os.path.join(body, "pos.f32"), dtype=np.float32).reshape(n, 3)
    partner = np.fromfile(os.path.join(body, "partner.u32"), dtype=np.uint32).reshape(n, k)
    rest = np.fromfile(os.path.join(body, "rest.f32"), dtype=np.float32).reshape(n, k)
    # Empty slots become -1 (int32), which both kernels skip.
    partner = np.where(partner == 0xFFFFFFFF, -1, partner.astype(np.int64)).astype(np.int32)
    cell = meta["cell_m"]
    lo, hi = pos.min(axis=0), pos.max(axis=0)
    # A margin of a quarter of the body's size on every side, as a fixed grid needs.
    margin = 0.25 * (hi - lo).max()
    origin = (np.floor((lo - margin) / cell) * cell).astype(np.float32)
    dims = np.ceil((hi + margin - origin) / cell).astype(np.int32) + 1
    return meta, pos, partner, rest, origin, dims


def run_taichi(meta, pos0, partner0, rest0, origin, dims, threads, steps, repeats):
    import taichi as ti

    ti.init(arch=ti.cpu, cpu_max_num_threads=threads, default_fp=ti.f32, log_level=ti.WARN)
    n, k = partner0.shape
    vec3 = ti.math.vec3
    pa, va = vec3.field(shape=n), vec3.field(shape=n)
    pb, vb = vec3.field(shape=n), vec3.field(shape=n)
    partner = ti.field(ti.i32, shape=(n, k))
    rest = ti.field(ti.f32, shape=(n, k))
    counts = ti.field(ti.f32, shape=tuple(int(d) for d in dims))
    grad = vec3.field(shape=tuple(int(d) for d in dims))
    pa.from_numpy(pos0)
    va.fill(0.0)
    partner.from_numpy(partner0)
    rest.from_numpy(rest0)
    o = vec3(*origin.tolist())
    inv_cell = 1.0 / meta["cell_m"]
    dt, kp = meta["dt_s"], meta["pressure_n_m"]
    stiff, damp, mass = meta["stiffness_n_per_m"], meta["damping_n_s_per_m"], meta["mass_kg"]
    g = vec3(*meta["gravity_m_s2"])
    floor_y = meta["floor_height_m"] if meta["floor_height_m"] is not None else -1e30
    dx, dy, dz = (int(d) for d in dims)

    @ti.kernel
    def clear():
        for I in ti.grouped(counts):
            counts[I] = 0.0

    @ti.kernel
    def splat(p: ti.template()):
        for i in p:
            u = (p[i] - o) * inv_cell - 0.5
            c = ti.floor(u, ti.i32)
            f = u - c
            for a, b, e in ti.static(ti.ndrange(2, 2, 2)):
                w = (f.x if a else 1.0 - f.x) * (f.y if b else 1.0 - f.y) * (f.z if e else 1.0 - f.z)
                counts[c.x + a, c.y + b, c.z + e] += w

    @ti.kernel
    def gradient():
        s = 0.5 * inv_cell
        for x, y, z in ti.ndrange((1, dx - 1), (1, dy - 1), (1, dz - 1)):
            grad[x, y, z] = vec3(
                counts[x + 1, y, z] - counts[x - 1, y, z],
                counts[x, y + 1, z] - counts[x, y - 1, z],
                counts[x, y, z + 1] - counts[x, y, z - 1],
            ) * s

    @ti.kernel
    def springs_euler(p: ti.template(), v: ti.template(), p2: ti.template(), v2: ti.template()):
        for i in p:
            xi, vi = p[i], v[i]
            f = vec3(0.0)
            for s in range(k):
                j = partner[i, s]
                if j >= 0:
                    d = p[j] - xi
                    ln = d.norm()
                    if ln > 1e-9:
                        inv = 1.0 / ln
                        m = stiff * (ln - rest[i, s]) + damp * (v[j] - vi).dot(d) * inv
                        f += d * (m * inv)
            u = (xi - o) * inv_cell - 0.5
            c = ti.floor(u, ti.i32)
            t = u - c
            gp = vec3(0.0)
            for a, b, e in ti.static(ti.ndrange(2, 2, 2)):
                w = (t.x if a else 1.0 - t.x) * (t.y if b else 1.0 - t.y) * (t.z if e else 1.0 - t.z)
                gp += w * grad[c.x + a, c.y + b, c.z + e]
            f += -kp * gp + g * mass
            x = xi + vi * dt
            vn = vi + f * (dt / mass)
            if x.y < floor_y:
                x.y = floor_y
                if vn.y < 0.0:
                    vn.y = 0.0
            p2[i] = x
            v2[i] = vn

    def step(flip):
        src, dst = ((pa, va), (pb, vb)) if flip else ((pb, vb), (pa, va))
        clear()
        splat(src[0])
        gradient()
        springs_euler(src[0], src[1], dst[0], dst[1])

    return timed(lambda s: step(s % 2 == 0), ti.sync, steps, repeats)


def run_warp(meta, pos0, partner0, rest0, origin, dims, steps, repeats):
    import warp as wp

    wp.config.quiet = True
    wp.init()
    dev = "cpu"
    n, k = partner0.shape
    o = wp.vec3(*origin.tolist())
    inv_cell = float(1.0 / meta["cell_m"])
    dt, kp = float(meta["dt_s"]), float(meta["pressure_n_m"])
    stiff, damp, mass = (float(meta[x]) for x in ("stiffness_n_per_m", "damping_n_s_per_m", "mass_kg"))
    g = wp.vec3(*meta["gravity_m_s2"])
    floor_y = float(meta["floor_height_m"]) if meta["floor_height_m"] is not None else -1e30
    shape = tuple(int(d) for d in dims)

    @wp.kernel
    def splat(p: wp.array(dtype=wp.vec3), counts: wp.array3d(dtype=float), o: wp.vec3, inv_cell: float):
        i = wp.tid()
        u = (p[i] - o) * inv_cell - wp.vec3(0.5)
        cx, cy, cz = int(wp.floor(u[0])), int(wp.floor(u[1])), int(wp.floor(u[2]))
        fx, fy, fz = u[0] - float(cx), u[1] - float(cy), u[2] - float(cz)
        for a in range(2):
            wa = wp.where(a == 1, fx, 1.0 - fx)
            for b in range(2):
                wb = wp.where(b == 1, fy, 1.0 - fy)
                for e in range(2):
                    we = wp.where(e == 1, fz, 1.0 - fz)
                    wp.atomic_add(counts, cx + a, cy + b, cz + e, wa * wb * we)

    @wp.kernel
    def gradient(counts: wp.array3d(dtype=float), grad: wp.array3d(dtype=wp.vec3), s: float):
        x, y, z = wp.tid()
        if x < 1 or y < 1 or z < 1 or x >= counts.shape[0] - 1 or y >= counts.shape[1] - 1 or z >= counts.shape[2] - 1:
            return
        grad[x, y, z] = wp.vec3(
            counts[x + 1, y, z] - counts[x - 1, y, z],
            counts[x, y + 1, z] - counts[x, y - 1, z],
            counts[x, y, z + 1] - counts[x, y, z - 1],
        ) * s

    @wp.kernel
    def springs_euler(
        p: wp.array(dtype=wp.vec3), v: wp.array(dtype=wp.vec3),
        p2: wp.array(dtype=wp.vec3), v2: wp.array(dtype=wp.vec3),
        partner: wp.array2d(dtype=int), rest: wp.array2d(dtype=float),
        grad: wp.array3d(dtype=wp.vec3), o: wp.vec3, inv_cell: float,
        stiff: float, damp: float, mass: float, kp: float, g: wp.vec3, dt: float, floor_y: float,
    ):
        i = wp.tid()
        xi = p[i]
        vi = v[i]
        f = wp.vec3(0.0)
        for s in range(partner.shape[1]):
            j = partner[i, s]
            if j >= 0:
                d = p[j] - xi
                ln = wp.length(d)
                if ln > 1e-9:
                    inv = 1.0 / ln
                    m = stiff * (ln - rest[i, s]) + damp * wp.dot(v[j] - vi, d) * inv
                    f = f + d * (m * inv)
        u = (xi - o) * inv_cell - wp.vec3(0.5)
        cx, cy, cz = int(wp.floor(u[0])), int(wp.floor(u[1])), int(wp.floor(u[2]))
        tx, ty, tz = u[0] - float(cx), u[1] - float(cy), u[2] - float(cz)
        gp = wp.vec3(0.0)
        for a in range(2):
            wa = wp.where(a == 1, tx, 1.0 - tx)
            for b in range(2):
                wb = wp.where(b == 1, ty, 1.0 - ty)
                for e in range(2):
                    we = wp.where(e == 1, tz, 1.0 - tz)
                    gp = gp + (wa * wb * we) * grad[cx + a, cy + b, cz + e]
        f = f - kp * gp + g * mass
        x = xi + vi * dt
        vn = vi + f * (dt / mass)
        if x[1] < floor_y:
            x = wp.vec3(x[0], floor_y, x[2])
            if vn[1] < 0.0:
                vn = wp.vec3(vn[0], 0.0, vn[2])
        p2[i] = x
        v2[i] = vn

    pa = wp.array(pos0, dtype=wp.vec3, device=dev)
    va = wp.zeros(n, dtype=wp.vec3, device=dev)
    pb = wp.zeros(n, dtype=wp.vec3, device=dev)
    vb = wp.zeros(n, dtype=wp.vec3, device=dev)
    partner = wp.array(partner0, dtype=int, device=dev)
    rest = wp.array(rest0, dtype=float, device=dev)
    counts = wp.zeros(shape, dtype=float, device=dev)
    grad = wp.zeros(shape, dtype=wp.vec3, device=dev)

    def step(flip):
        src, dst = ((pa, va), (pb, vb)) if flip else ((pb, vb), (pa, va))
        counts.zero_()
        wp.launch(splat, dim=n, inputs=[src[0], counts, o, inv_cell], device=dev)
        wp.launch(gradient, dim=shape, inputs=[counts, grad, 0.5 * inv_cell], device=dev)
        wp.launch(
            springs_euler, dim=n,
            inputs=[src[0], src[1], dst[0], dst[1], partner, rest, grad, o, inv_cell,
                    stiff, damp, mass, kp, g, dt, floor_y],
            device=dev,
        )

    return timed(lambda s: step(s % 2 == 0), wp.synchronize, steps, repeats)


def timed(step, sync, steps, repeats):
    for s in range(10):  # compiles the kernels and warms the caches
        step(s)
    sync()
    per_step = []
    for _ in range(repeats):
        t = time.perf_counter()
        for s in range(steps):
            step(s)
        sync()
        per_step.append((time.perf_counter() - t) * 1e3 / steps)
    return per_step


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--framework", choices=["taichi", "warp"], required=True)
    ap.add_argument("--body", required=True, help="a folder from `springbead build --raw-out`")
    ap.add_argument("--threads", type=int, default=2, help="Taichi's CPU threads")
    ap.add_argument("--steps", type=int, default=30)
    ap.add_argument("--repeats", type=int, default=7)
    a = ap.parse_args()
    meta, pos, partner, rest, origin, dims = load(a.body)
    if a.framework == "taichi":
        ms = run_taichi(meta, pos, partner, rest, origin, dims, a.threads, a.steps, a.repeats)
    else:
        ms = run_warp(meta, pos, partner, rest, origin, dims, a.steps, a.repeats)
    print(json.dumps({
        "framework": a.framework, "beads": meta["beads"], "connections": meta["connections"],
        "threads": a.threads if a.framework == "taichi" else None,
        "ms_median": statistics.median(ms), "ms_min": min(ms), "ms_max": max(ms),
    }))


if __name__ == "__main__":
    main()
