//! The GPU backend against its CPU twin (on lavapipe in CI). Without any adapter these tests
//! say so loudly and pass, except under CI (the `CI` variable set), where they must not skip.
//! Each run prints what it did and how long it took (shown for a failing test, or for all
//! with `-- --nocapture`).

use std::sync::Arc;
use std::time::Instant;

use glam::Vec3A;
use springbead::body::{self, Body, NO_PARTNER};
use springbead::scene::registry;
use springbead::sim::cpu::Histogram;
use springbead::sim::gpu::{GpuContext, GpuSolver};
use springbead::sim::{IntegratorKind, Params, Simulation};

fn gpu() -> Option<Arc<GpuContext>> {
    match GpuContext::new() {
        Ok(ctx) => {
            eprintln!(
                "GPU tests on {} ({}, {})",
                ctx.adapter.name, ctx.adapter.backend, ctx.adapter.device_type
            );
            Some(Arc::new(ctx))
        }
        Err(e) => {
            assert!(
                std::env::var_os("CI").is_none(),
                "CI must have a GPU adapter (lavapipe): {e}"
            );
            eprintln!(
                "\n*** SKIPPED: no GPU adapter ({e}); GPU parity is NOT tested on this machine ***\n"
            );
            None
        }
    }
}

fn bunny(beads: u32) -> (Body, Params) {
    let mut scene = registry::scene("bunny").expect("bunny");
    scene.beads = beads;
    let b = body::build(&scene).expect("builds");
    let mut p = Params::from_scene(&scene, &b);
    p.dt_s = 3.5e-4;
    (b, p)
}

fn size(b: &Body) -> f32 {
    let (lo, hi) = springbead::model::grid::bounds(&b.positions);
    (hi - lo).max_element()
}

#[test]
fn gpu_histogram_is_bit_identical_to_the_cpu_one() {
    let Some(ctx) = gpu() else { return };
    let (b, p) = bunny(20_000);
    let sim = Simulation::new(&b, p, IntegratorKind::ExplicitEuler).expect("valid");
    let mut solver = GpuSolver::new(ctx, &sim).expect("GPU solver");
    solver.run_histogram().expect("histogram");
    let (grid, counts) = solver.download_histogram().expect("readback");
    let mut h = Histogram::default();
    h.update(&sim.state.pos, p.cell_m);
    assert_eq!(grid.dims[..3], h.grid.dims[..], "grid dims");
    assert_eq!(
        Vec3A::new(grid.origin[0], grid.origin[1], grid.origin[2]),
        h.grid.origin_m
    );
    assert_eq!(counts.len(), h.counts.len());
    assert!(counts == h.counts, "histogram counts differ");
}

/// Beads of the parity runs. On lavapipe (a software GPU) the time goes to the per-bead
/// passes (cut, springs; then the histogram): measured on a busy 2-core machine, a step took
/// 20-30 ms at 2000 beads against about 57 ms at 5000, which these tests had (then about
/// 4 minutes of GPU work, 2.5 of them in one silent test). The number of steps, which is
/// what lets small differences grow, is kept.
const PARITY_BEADS: u32 = 2000;

/// GPU and CPU after `steps` steps: the largest position difference over the body size.
fn divergence(
    kind: IntegratorKind,
    steps: u64,
    tweak: impl Fn(&mut Params, &Body),
) -> Option<(f32, Simulation, Simulation)> {
    let ctx = gpu()?;
    let (b, mut p) = bunny(PARITY_BEADS);
    tweak(&mut p, &b);
    let mut cpu = Simulation::new(&b, p, kind).expect("valid");
    cpu.guard.enabled = false;
    let mut on_gpu = Simulation::new(&b, p, kind).expect("valid");
    let mut solver = GpuSolver::new(ctx, &on_gpu).expect("GPU solver");
    let t = Instant::now();
    cpu.run(steps);
    eprintln!(
        "{kind}: {steps} CPU steps of {} beads in {:.1} s",
        b.positions.len(),
        t.elapsed().as_secs_f64()
    );
    let t = Instant::now();
    solver.run(steps).expect("GPU steps");
    solver.download_into(&mut on_gpu).expect("readback");
    eprintln!(
        "{kind}: {steps} GPU steps in {:.1} s",
        t.elapsed().as_secs_f64()
    );
    let worst = cpu
        .state
        .pos
        .iter()
        .zip(&on_gpu.state.pos)
        .map(|(a, g)| (*a - *g).abs().max_element())
        .fold(0.0f32, f32::max);
    let rel = worst / size(&b);
    eprintln!("{kind}: GPU and CPU differ by {rel:e} of the body size");
    Some((rel, cpu, on_gpu))
}

/// 1000 steps of `kind` on the GPU and on the CPU end in the same place.
fn gpu_matches_cpu_after_1000_steps(kind: IntegratorKind) {
    let Some((rel, cpu, g)) = divergence(kind, 1000, |_, _| {}) else {
        return;
    };
    // The shaders do the CPU's operations in the CPU's order, but WGSL allows sqrt and
    // division within 2.5 ulp and may fuse multiply-adds: each step differs by a few ulp,
    // which 1000 steps of a damped, non-chaotic sag grow to well under 1e-5 of the body.
    assert!(
        rel <= 1e-5,
        "{kind}: GPU and CPU differ by {rel:e} of the body size"
    );
    assert!(g.finite() && cpu.finite());
    assert_eq!(g.steps, 1000);
}

/// The liquid terms (the state equation at the body's density and the viscosity) on the GPU
/// and on the CPU: the same histogram, bit for bit, and after 1000 steps the same place, for
/// the GPU's integrators (velocity Verlet splats its estimated velocities for its second
/// force, as the CPU passes them).
#[test]
fn gpu_matches_cpu_with_the_liquid_terms() {
    let liquid = |p: &mut Params, b: &Body| {
        let sim = Simulation::new(b, *p, IntegratorKind::ExplicitEuler).expect("valid");
        p.rest_density = sim.body_density();
        p.materials[0].viscosity_n_s_per_m = 0.05;
    };
    for kind in [
        IntegratorKind::ExplicitEuler,
        IntegratorKind::SymplecticEuler,
        IntegratorKind::VelocityVerlet,
    ] {
        let Some((rel, cpu, g)) = divergence(kind, 1000, liquid) else {
            return;
        };
        assert!(cpu.params.rest_density > 1.0 && cpu.params.has_viscosity());
        // As for the plain terms above: the same operations in the same order, a few ulp
        // apart per step where WGSL's sqrt and division differ.
        assert!(
            rel <= 1e-5,
            "{kind}: GPU and CPU differ by {rel:e} of the body size with the liquid terms"
        );
        assert!(g.finite() && cpu.finite());
    }
}

/// The liquid's pair pressure (stage liquid_pairs: the hash table's counting sort, the
/// densities and the pair forces) on the GPU and on the CPU: after 400 steps the same place,
/// for the GPU's integrators (on lavapipe, bit for bit: 0 apart; 400 steps, not 1000, as a
/// pair step costs lavapipe about 45 ms at 2000 beads).
#[test]
fn gpu_matches_cpu_with_the_pair_pressure() {
    let liquid = |p: &mut Params, b: &Body| {
        let sim = Simulation::new(b, *p, IntegratorKind::ExplicitEuler).expect("valid");
        let rest = sim.liquid_body_density()[0];
        let m = &mut p.materials[0];
        m.liquid_pressure_n = 2.0;
        m.liquid_near_pressure_n = 2.0;
        m.liquid_rest_density = rest;
    };
    for kind in [
        IntegratorKind::ExplicitEuler,
        IntegratorKind::SymplecticEuler,
        IntegratorKind::VelocityVerlet,
    ] {
        let Some((rel, cpu, g)) = divergence(kind, 400, liquid) else {
            return;
        };
        assert!(cpu.params.has_liquid_pairs() && cpu.params.materials[0].liquid_rest_density > 1.0);
        // As for the plain terms above: the same operations in the same order, a few ulp
        // apart per step where WGSL's sqrt and division differ.
        assert!(
            rel <= 1e-5,
            "{kind}: GPU and CPU differ by {rel:e} of the body size with the pair pressure"
        );
        // The pairs moved the body: the same run without them ends elsewhere.
        let (b, mut p) = bunny(PARITY_BEADS);
        liquid(&mut p, &b);
        p.materials[0].liquid_pressure_n = 0.0;
        p.materials[0].liquid_near_pressure_n = 0.0;
        let mut plain = Simulation::new(&b, p, kind).expect("valid");
        plain.run(400);
        let apart = plain
            .state
            .pos
            .iter()
            .zip(&cpu.state.pos)
            .map(|(a, c)| (*a - *c).abs().max_element())
            .fold(0.0f32, f32::max)
            / size(&b);
        assert!(
            apart > 1e-3,
            "{kind}: the pair pressure moved the body by only {apart:e}"
        );
        assert!(g.finite() && cpu.finite());
    }
}

#[test]
fn gpu_matches_cpu_after_1000_steps_of_explicit_euler() {
    gpu_matches_cpu_after_1000_steps(IntegratorKind::ExplicitEuler);
}

#[test]
fn gpu_matches_cpu_after_1000_steps_of_symplectic_euler() {
    gpu_matches_cpu_after_1000_steps(IntegratorKind::SymplecticEuler);
}

#[test]
fn gpu_matches_cpu_after_1000_steps_of_velocity_verlet() {
    gpu_matches_cpu_after_1000_steps(IntegratorKind::VelocityVerlet);
}

#[test]
fn gpu_cuts_the_same_springs_as_the_cpu() {
    let push = |p: &mut Params, b: &Body| {
        let s = p.sphere.as_mut().expect("sphere");
        s.velocity_m_per_s = springbead::session::push_velocity(s.center_m, &b.positions, 2.0);
    };
    let Some((rel, cpu, g)) = divergence(IntegratorKind::ExplicitEuler, 1200, push) else {
        return;
    };
    eprintln!(
        "the sphere cut {} springs on the CPU, {} on the GPU",
        cpu.springs_cut, g.springs_cut
    );
    assert!(
        cpu.springs_cut > 50,
        "the sphere cut only {} springs",
        cpu.springs_cut
    );
    let cut = |s: &Simulation| -> Vec<usize> {
        s.table()
            .partner
            .iter()
            .enumerate()
            .filter(|(_, j)| **j == NO_PARTNER)
            .map(|(i, _)| i)
            .collect()
    };
    assert_eq!(
        g.springs_cut, cpu.springs_cut,
        "cut counts differ (positions differ by {rel:e})"
    );
    assert!(cut(&g) == cut(&cpu), "cut-spring sets differ");
    assert!(g.table().is_symmetric());
}

#[test]
fn two_gpu_runs_are_bit_identical() {
    let Some(ctx) = gpu() else { return };
    let (b, p) = bunny(PARITY_BEADS);
    let mut p = p;
    p.melt_rate_per_s = 1.0;
    let run = |k: u32| {
        let t = Instant::now();
        let mut sim = Simulation::new(&b, p, IntegratorKind::SymplecticEuler).expect("valid");
        let mut solver = GpuSolver::new(ctx.clone(), &sim).expect("GPU solver");
        solver.run(300).expect("steps");
        solver.download_into(&mut sim).expect("readback");
        eprintln!(
            "run {k}: 300 GPU steps of {} melting beads in {:.1} s, {} springs cut",
            b.positions.len(),
            t.elapsed().as_secs_f64(),
            sim.springs_cut
        );
        sim
    };
    let (a, c) = (run(1), run(2));
    assert!(a.state == c.state, "two GPU runs differ");
    assert_eq!(a.table(), c.table());
}

#[test]
fn an_error_outside_any_scope_comes_back_as_one_gpu_error_not_a_panic() {
    let Some(ctx) = gpu() else { return };
    // MAP_READ goes only with COPY_DST: a validation error on every backend, raised here
    // outside any error scope, where wgpu's default handler would panic.
    let bad = || {
        ctx.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("not mappable with storage"),
            size: 16,
            usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::STORAGE,
            mapped_at_creation: false,
        })
    };
    let _ = bad();
    let err = ctx
        .check_lost()
        .expect_err("the error is kept for the next check");
    let line = err.to_string();
    assert!(!line.contains('\n'), "not one line: {line:?}");
    assert!(line.contains("create_buffer"), "names the call: {line}");
    // Returned once; the device goes on working.
    ctx.check_lost().expect("the error was returned already");
    ctx.scoped("a valid call", || ())
        .expect("the device still works");
    // The next scoped call returns it too, and a wait.
    let _ = bad();
    assert!(ctx.scoped("a valid call", || ()).is_err());
    let _ = bad();
    assert!(ctx.wait().is_err());
    ctx.wait().expect("nothing left");
}

#[test]
fn a_missing_downlevel_flag_or_limit_is_named() {
    use springbead::sim::gpu::Needs;
    let Some(ctx) = gpu() else { return };
    // This adapter (lavapipe, or Mesa's GL) runs every part.
    for n in Needs::ALL {
        ctx.require(&n)
            .unwrap_or_else(|e| panic!("{} on {}: {e}", n.what, ctx.adapter.name));
    }
    let features = |f| ctx.format_features(f);
    // WebGL2-like capabilities: no compute shaders, no storage in vertex shaders.
    let gles30 = wgpu::DownlevelCapabilities {
        flags: wgpu::DownlevelFlags::empty(),
        ..Default::default()
    };
    let missing = Needs::SLICES.missing(&gles30, &ctx.limits, features);
    let text = missing.join(", ");
    assert!(text.contains("COMPUTE_SHADERS"), "{text}");
    assert!(text.contains("VERTEX_STORAGE"), "{text}");
    let few = wgpu::Limits {
        max_storage_buffers_per_shader_stage: 4,
        ..ctx.limits.clone()
    };
    let missing = Needs::SOLVER.missing(&ctx.downlevel, &few, features);
    assert_eq!(
        missing,
        ["max_storage_buffers_per_shader_stage >= 13 (it has 4)"],
        "the solver binds thirteen storage buffers"
    );
    let no_filtering = |f| wgpu::TextureFormatFeatures {
        flags: wgpu::TextureFormatFeatureFlags::empty(),
        ..ctx.format_features(f)
    };
    let missing = Needs::SLICES.missing(&ctx.downlevel, &ctx.limits, no_filtering);
    assert!(
        missing
            .iter()
            .any(|m| m.contains("Rgba8Snorm") && m.contains("FILTERABLE")),
        "{missing:?}"
    );
}

#[test]
fn vulkan_metal_and_dx12_adapters_come_before_gl() {
    use springbead::sim::gpu::adapter_rank;
    use wgpu::{Backend, DeviceType};
    let rank = adapter_rank;
    for primary in [Backend::Vulkan, Backend::Metal, Backend::Dx12] {
        assert!(rank(primary, DeviceType::Cpu, true) > rank(Backend::Gl, DeviceType::Cpu, true));
        assert!(
            rank(primary, DeviceType::Cpu, true) > rank(Backend::Gl, DeviceType::DiscreteGpu, true)
        );
    }
    assert!(
        rank(Backend::Gl, DeviceType::Cpu, true)
            > rank(Backend::Vulkan, DeviceType::DiscreteGpu, false)
    );
    assert!(
        rank(Backend::Vulkan, DeviceType::DiscreteGpu, true)
            > rank(Backend::Vulkan, DeviceType::Cpu, true)
    );
    // On this machine: with both lavapipe and Mesa's GL installed and no WGPU_BACKEND, the
    // context opens on Vulkan.
    if std::env::var_os("WGPU_BACKEND").is_none() && std::env::var_os("WGPU_ADAPTER_NAME").is_none()
    {
        let instance = wgpu::Instance::new(wgpu::InstanceDescriptor::new_without_display_handle());
        let found = pollster::block_on(instance.enumerate_adapters(wgpu::Backends::all()));
        let has = |b| found.iter().any(|a| a.get_info().backend == b);
        if has(Backend::Vulkan) && has(Backend::Gl) {
            let Some(ctx) = gpu() else { return };
            assert_eq!(ctx.adapter.backend, "vulkan");
        } else {
            eprintln!("only one of Vulkan and GL here: the live preference is not tested");
        }
    }
}

#[test]
fn each_integrator_times_its_own_kernels() {
    let Some(ctx) = gpu() else { return };
    let (b, p) = bunny(500);
    for (kind, springs, integrate) in [
        (
            IntegratorKind::ExplicitEuler,
            &["forces"][..],
            &["explicit_euler"][..],
        ),
        (
            IntegratorKind::SymplecticEuler,
            &["forces"],
            &["symplectic_euler"],
        ),
        (
            IntegratorKind::VelocityVerlet,
            &["forces_if_cut", "forces_estimated"],
            &["kick_drift", "kick"],
        ),
    ] {
        let sim = Simulation::new(&b, p, kind).expect("valid");
        let mut solver = GpuSolver::new(ctx.clone(), &sim).expect("GPU solver");
        assert_eq!(solver.stage_kernels("springs"), springs, "{kind:?}");
        assert_eq!(solver.stage_kernels("integrate"), integrate, "{kind:?}");
        let stages: Vec<&str> = solver
            .time_stages(1)
            .expect("timed")
            .iter()
            .map(|(s, _)| *s)
            .collect();
        assert_eq!(
            stages,
            ["histogram", "cut", "springs", "integrate", "obstacles"]
        );
    }
}
