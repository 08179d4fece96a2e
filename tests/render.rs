//! The slice renderer: small image snapshots scored by mean absolute error, and a property
//! that needs no reference (the silhouette sits where the camera puts the beads).
//!
//! References live in `tests/snapshots/` with the adapter that made each; new and diff
//! images go to `tests/snapshots/new/` (ignored by git); `UPDATE_SNAPSHOTS=1` rewrites the
//! references. Like the GPU tests these need an adapter and must not skip under CI.

mod common;

use common::{gpu, mae};

use springbead::body;
use springbead::render::Capture;
use springbead::scene::registry;
use springbead::sim::gpu::GpuContext;
use springbead::sim::{IntegratorKind, Simulation};

const WIDTH: u32 = 320;
const HEIGHT: u32 = 180;
const SLICES: u32 = 64;
/// Mean absolute error per channel (0..255) a frame may have against its reference.
/// lavapipe renders the same frame to the byte every time; other adapters filter and blend
/// a little differently, which costs well under one level on average. Moving the camera by
/// 8 degrees or halving the opacity costs several levels (tested below).
const TOLERANCE: f64 = 1.0;

/// A frame of a built-in scene as built (step 0), with `tweak` applied to the capture.
fn frame(ctx: &GpuContext, scene: &str, tweak: impl Fn(&mut Capture)) -> image::RgbaImage {
    let scene = registry::scene(scene).expect("scene");
    let b = body::build(&scene).expect("builds");
    let sim = Simulation::new(
        &b,
        springbead::sim::Params::from_scene(&scene, &b),
        IntegratorKind::ExplicitEuler,
    )
    .expect("valid");
    let mut cap = Capture::new(ctx, &scene, WIDTH, HEIGHT, SLICES).expect("renderer");
    tweak(&mut cap);
    cap.frame(ctx, &sim, b.spacing_m).expect("frame").0
}

#[test]
fn snapshots_of_the_bunny_at_rest_and_the_egg() {
    let Some(ctx) = gpu() else { return };
    common::check_snapshot(&ctx, "bunny_rest", &frame(&ctx, "bunny", |_| {}), TOLERANCE);
    common::check_snapshot(&ctx, "egg", &frame(&ctx, "egg", |_| {}), TOLERANCE);
}

#[test]
fn a_changed_camera_or_transfer_function_fails_the_snapshot() {
    let Some(ctx) = gpu() else { return };
    let base = frame(&ctx, "bunny", |_| {});
    let turned = frame(&ctx, "bunny", |c| c.camera.yaw_deg += 8.0);
    let fainter = frame(&ctx, "bunny", |c| c.settings.opacity *= 0.25);
    let recoloured = frame(&ctx, "bunny", |c| c.settings.colors[0] *= 0.8);
    for (what, img) in [
        ("camera", &turned),
        ("opacity", &fainter),
        ("colour", &recoloured),
    ] {
        let err = mae(&base, img);
        assert!(
            err > TOLERANCE,
            "changing the {what} moved the image by only {err:.3}"
        );
    }
}

#[test]
fn the_silhouette_sits_where_the_camera_projects_the_beads() {
    let Some(ctx) = gpu() else { return };
    let scene = registry::scene("bunny").expect("scene");
    let b = body::build(&scene).expect("builds");
    let mut p = springbead::sim::Params::from_scene(&scene, &b);
    p.sphere = None;
    p.floor = None;
    let sim = Simulation::new(&b, p, IntegratorKind::ExplicitEuler).expect("valid");
    let mut cap = Capture::new(&ctx, &scene, WIDTH, HEIGHT, SLICES).expect("renderer");
    let (img, _) = cap.frame(&ctx, &sim, b.spacing_m).expect("frame");
    let bg = cap.settings.background;
    let bg8 = [bg.x, bg.y, bg.z].map(|c| {
        // sRGB encoding of the linear clear colour.
        let s = if c <= 0.0031308 {
            12.92 * c
        } else {
            1.055 * c.powf(1.0 / 2.4) - 0.055
        };
        (s * 255.0).round() as i32
    });
    let (mut lo, mut hi) = ((u32::MAX, u32::MAX), (0u32, 0u32));
    for (x, y, p) in img.enumerate_pixels() {
        if (0..3).any(|c| (p[c] as i32 - bg8[c]).abs() > 8) {
            lo = (lo.0.min(x), lo.1.min(y));
            hi = (hi.0.max(x), hi.1.max(y));
        }
    }
    assert!(hi.0 > lo.0 && hi.1 > lo.1, "nothing was drawn");
    let (mut plo, mut phi) = ((f32::MAX, f32::MAX), (f32::MIN, f32::MIN));
    for x in &b.positions {
        let (u, v) = cap
            .camera
            .project(glam::Vec3::from(*x), WIDTH, HEIGHT)
            .expect("in front of the camera");
        plo = (plo.0.min(u), plo.1.min(v));
        phi = (phi.0.max(u), phi.1.max(v));
    }
    // The density reaches about one bead spacing past the outermost beads (cloud-in-cell),
    // and a spacing is about 2 pixels here: the boxes agree to 4 pixels.
    for (got, want) in [
        (lo.0 as f32, plo.0),
        (lo.1 as f32, plo.1),
        (hi.0 as f32, phi.0),
        (hi.1 as f32, phi.1),
    ] {
        assert!(
            (got - want).abs() <= 4.0,
            "silhouette box {lo:?}..{hi:?} against projected beads {plo:?}..{phi:?}"
        );
    }
}

#[test]
fn the_gpu_made_volume_renders_like_the_cpu_one_on_the_same_grid() {
    use springbead::render::{Solids, Volume, gpu_volume::GpuVolume};
    use springbead::sim::gpu::GpuSolver;
    let Some(ctx) = gpu() else { return };
    let scene = registry::scene("egg").expect("scene");
    let b = body::build(&scene).expect("builds");
    let p = springbead::sim::Params::from_scene(&scene, &b);
    let sim = Simulation::new(&b, p, IntegratorKind::ExplicitEuler).expect("valid");
    let solver = GpuSolver::new(ctx.clone(), &sim).expect("GPU solver");
    let volume = GpuVolume::new(&ctx, &solver).expect("GPU volume");
    let mut gpu_cap = Capture::new(&ctx, &scene, WIDTH, HEIGHT, SLICES).expect("renderer");
    let (from_gpu, _) = gpu_cap
        .frame_gpu(&ctx, &solver, &volume, b.spacing_m)
        .expect("frame");
    // The CPU's volume on the same cells (the simulation's histogram cells).
    let mut cpu_cap = Capture::new(&ctx, &scene, WIDTH, HEIGHT, SLICES).expect("renderer");
    let per_cell = (p.cell_m / b.spacing_m).powi(3);
    let v = Volume::from_beads(&sim.state.pos, &sim.material, p.cell_m, per_cell);
    let solids = Solids {
        sphere: p.sphere.map(|s| (glam::Vec3::from(s.center_m), s.radius_m)),
        floor: p.floor.map(|f| f.height_m),
    };
    cpu_cap
        .renderer
        .update(&ctx, &v, &cpu_cap.camera, &solids, &cpu_cap.settings);
    cpu_cap
        .renderer
        .render(&ctx, &cpu_cap.target.view, &cpu_cap.settings)
        .expect("render");
    let from_cpu = cpu_cap.target.read(&ctx).expect("read");
    // The GPU quantises cloud-in-cell weights to 1/64 of a cell, the CPU does not: a level or
    // so on a few texels, well under one level on average in the picture.
    let err = mae(&from_gpu, &from_cpu);
    assert!(
        err < 0.5,
        "GPU-made and CPU-made volumes render {err:.3} apart"
    );
    // And it shows the egg at all.
    let blank = mae(
        &from_gpu,
        &frame(&ctx, "egg", |c| c.settings.opacity = 1e-6),
    );
    assert!(blank > 2.0, "the GPU volume drew nothing ({blank:.3})");
}
