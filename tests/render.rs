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
use springbead::scene::{Scene, registry};
use springbead::sim::gpu::GpuContext;
use springbead::sim::{IntegratorKind, Simulation};

const WIDTH: u32 = 320;
const HEIGHT: u32 = 180;
const SLICES: u32 = 64;
/// Mean absolute error per channel (0..255) a frame may have against its reference.
/// lavapipe renders the same frame to the byte every time; other adapters filter and blend
/// a little differently, which costs well under one level on average. Moving the camera by
/// 8 degrees or a much fainter transfer function costs several levels (tested below).
///
/// tests/run.sh runs these tests a second time with `WGPU_BACKEND=gl` (Mesa's llvmpipe
/// through EGL) against the same references made on Vulkan. There the target has no
/// linear view (GL has no view formats) and the normals go through a buffer copied into
/// their 3D texture (wgpu's GL binds one layer of a 3D storage texture): neither changes the
/// arithmetic, and GL's rasteriser and filtering are llvmpipe's as on Vulkan, so the same
/// tolerance holds (measured: 0.000 on both, the references made on Vulkan with the floor's
/// contact shadow). Losing the normals' other layers on GL cost 2.3 levels (bunny) and drew the
/// GPU-made volume 5.1 levels away from the CPU's, both caught here.
const TOLERANCE: f64 = 1.0;

/// A built-in scene, its body as built and its simulation at step 0.
fn built(scene: &str) -> (Scene, body::Body, Simulation) {
    let scene = registry::scene(scene).expect("scene");
    let b = body::build(&scene).expect("builds");
    let sim = Simulation::new(
        &b,
        springbead::sim::Params::from_scene(&scene, &b),
        IntegratorKind::ExplicitEuler,
    )
    .expect("valid");
    (scene, b, sim)
}

/// A frame of a built-in scene as built (step 0), with `tweak` applied to the capture.
fn frame(ctx: &GpuContext, scene: &str, tweak: impl Fn(&mut Capture)) -> image::RgbaImage {
    let (scene, b, sim) = built(scene);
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
    // The body is opaque a few slices in, so only a faint transfer function shows through.
    let fainter = frame(&ctx, "bunny", |c| c.settings.opacity *= 0.05);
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
        .update(&ctx, &v, &cpu_cap.camera, &solids, &cpu_cap.settings)
        .expect("upload");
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
    // And it shows the egg at all: the egg covers a tenth of the frame and its white is
    // mostly clear (measured 0.9 levels from an empty frame, where the two volumes agree to
    // under a tenth of that).
    let blank = mae(
        &from_gpu,
        &frame(&ctx, "egg", |c| c.settings.opacity = 1e-6),
    );
    eprintln!("GPU against CPU volume: {err:.3}; against an empty frame: {blank:.3}");
    assert!(
        blank > 0.5 && blank > 5.0 * err,
        "the GPU volume drew nothing ({blank:.3})"
    );
}

/// The bunny without its sphere, lifted `lift_m` off the floor, with a contact shadow of
/// `strength`: the picture's luminance.
fn bunny_over_the_floor(ctx: &GpuContext, lift_m: f32, strength: f32) -> Vec<f32> {
    let scene = registry::scene("bunny").expect("scene");
    let mut b = body::build(&scene).expect("builds");
    for x in &mut b.positions {
        x.y += lift_m;
    }
    let mut p = springbead::sim::Params::from_scene(&scene, &b);
    p.sphere = None;
    let sim = Simulation::new(&b, p, IntegratorKind::ExplicitEuler).expect("valid");
    let mut cap = Capture::new(ctx, &scene, WIDTH, HEIGHT, SLICES).expect("renderer");
    cap.settings.contact_shadow = strength;
    luminance(&cap.frame(ctx, &sim, b.spacing_m).expect("frame").0)
}

#[test]
fn the_floor_darkens_under_the_body_and_less_as_it_rises() {
    let Some(ctx) = gpu() else { return };
    // The luminance the shadow takes from each pixel: the most, the least (negative: a
    // pixel got lighter), and how many pixels lost more than 4 levels.
    let darkening = |lift_m: f32| {
        let (without, with) = (
            bunny_over_the_floor(&ctx, lift_m, 0.0),
            bunny_over_the_floor(&ctx, lift_m, 0.6),
        );
        let lost: Vec<f32> = without.iter().zip(&with).map(|(a, b)| a - b).collect();
        let most = lost.iter().fold(0.0f32, |m, &d| m.max(d));
        let least = lost.iter().fold(0.0f32, |m, &d| m.min(d));
        let dark = lost.iter().filter(|&&d| d > 4.0).count();
        (most, least, dark)
    };
    let (resting, least, dark) = darkening(0.0);
    let (lifted, _, lifted_dark) = darkening(0.5);
    eprintln!(
        "contact shadow: at rest at most {resting:.1} levels, {dark} pixels over 4; lifted 0.5 m {lifted:.1}, {lifted_dark} pixels"
    );
    // Nothing gets lighter (the body and the background stay as they were); at rest the
    // shadow darkens a patch of the floor beside the body, by a third of its light or more.
    assert!(least > -0.5, "a pixel got {least} levels lighter");
    assert!(dark > 300, "the shadow darkens only {dark} pixels");
    assert!(
        resting > 40.0,
        "the shadow takes at most {resting:.1} levels"
    );
    // Lifted half a metre (two and a half fade heights), the shadow is a faint one.
    assert!(
        lifted < 0.4 * resting,
        "lifted, the shadow takes {lifted:.1} levels, at rest {resting:.1}"
    );
}

/// The backend `WGPU_BACKEND` asks for, as `AdapterDesc::backend` names it (None: unset, or
/// a list this check does not read).
fn requested_backend() -> Option<&'static str> {
    match std::env::var("WGPU_BACKEND").ok()?.to_lowercase().as_str() {
        "gl" | "gles" | "opengl" => Some("gl"),
        "vulkan" | "vk" => Some("vulkan"),
        _ => None,
    }
}

#[test]
fn the_frames_are_drawn_on_the_backend_asked_for() {
    // Asked for a backend (tests/run.sh's GL pass), the tests must not skip for want of it.
    let ctx = match requested_backend() {
        Some(want) => std::sync::Arc::new(GpuContext::new().unwrap_or_else(|e| {
            panic!("WGPU_BACKEND asks for {want}, and there is no such adapter: {e}")
        })),
        None => match gpu() {
            Some(ctx) => ctx,
            None => return,
        },
    };
    eprintln!(
        "render tests on {} ({}, {})",
        ctx.adapter.name, ctx.adapter.backend, ctx.adapter.device_type
    );
    if let Some(want) = requested_backend() {
        assert_eq!(
            ctx.adapter.backend, want,
            "WGPU_BACKEND is not what was tested"
        );
    }
    // The target has a linear view exactly where the adapter has view formats (never on
    // GL), and the frame code runs either way.
    let scene = registry::scene("egg").expect("scene");
    let cap = Capture::new(&ctx, &scene, 32, 32, 4).expect("renderer");
    let view_formats = ctx.has(wgpu::DownlevelFlags::VIEW_FORMATS);
    assert_eq!(cap.target.linear_view.is_some(), view_formats);
    if ctx.adapter.backend == "gl" {
        assert!(
            !view_formats,
            "GL without view formats is the path under test"
        );
    }
}

#[test]
fn an_unknown_adapter_name_is_one_error_line_not_a_panic() {
    let dir = std::env::temp_dir().join(format!("springbead-noadapter-{}", std::process::id()));
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_springbead"))
        .args(["render", "--scene", "egg", "--frames", "1", "--width", "32"])
        .args(["--height", "32", "--out"])
        .arg(&dir)
        .env("WGPU_ADAPTER_NAME", "no such adapter 42")
        .env("RUST_LOG", "error")
        .output()
        .expect("springbead runs");
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(!err.contains("panicked"), "{err}");
    assert_eq!(err.trim().lines().count(), 1, "{err}");
    assert!(err.contains("WGPU_ADAPTER_NAME"), "{err}");
    assert!(!dir.join("frame_00000.png").exists());
}

/// The bunny scene with its body replaced by a ball of `beads` beads, radius 0.3 m, at rest.
fn ball_scene(beads: u32) -> springbead::scene::Scene {
    use springbead::scene::{BodyDesc, ShapeDesc};
    let mut s = registry::scene("bunny").expect("bunny scene");
    s.beads = beads;
    s.bodies = vec![BodyDesc {
        material: s.materials[0].name.clone(),
        shape: ShapeDesc::Sphere { radius_m: 0.3 },
        center_m: [0.0, 0.5, 0.0],
    }];
    s
}

/// Luminance (Rec. 709 weights on the sRGB bytes, 0..255) of every pixel, row by row.
fn luminance(img: &image::RgbaImage) -> Vec<f32> {
    img.pixels()
        .map(|p| 0.2126 * p[0] as f32 + 0.7152 * p[1] as f32 + 0.0722 * p[2] as f32)
        .collect()
}

/// The shading noise of a picture: the RMS of the luminance minus its Gaussian blur
/// (sigma 3 px), over the pixels whose whole blur footprint (3 sigma) lies inside the
/// silhouette (pixels more than 8 levels from the background), so the silhouette's own edge
/// is not counted as noise.
fn shading_noise(img: &image::RgbaImage, background: [i32; 3]) -> (f64, usize) {
    let (w, h) = (img.width() as usize, img.height() as usize);
    let lum = luminance(img);
    let inside: Vec<bool> = img
        .pixels()
        .map(|p| (0..3).any(|c| (p[c] as i32 - background[c]).abs() > 8))
        .collect();
    let sigma = 3.0f32;
    let r = (3.0 * sigma) as i64;
    let kernel: Vec<f32> = (-r..=r)
        .map(|i| (-(i * i) as f32 / (2.0 * sigma * sigma)).exp())
        .collect();
    let total: f32 = kernel.iter().sum();
    let blur_axis = |src: &[f32], dx: i64, dy: i64| -> Vec<f32> {
        let mut out = vec![0.0f32; w * h];
        for y in 0..h as i64 {
            for x in 0..w as i64 {
                let mut acc = 0.0;
                for (k, wt) in kernel.iter().enumerate() {
                    let o = k as i64 - r;
                    let (sx, sy) = (
                        (x + o * dx).clamp(0, w as i64 - 1),
                        (y + o * dy).clamp(0, h as i64 - 1),
                    );
                    acc += wt * src[(sy as usize) * w + sx as usize];
                }
                out[y as usize * w + x as usize] = acc / total;
            }
        }
        out
    };
    let blurred = blur_axis(&blur_axis(&lum, 1, 0), 0, 1);
    // A pixel counts when the square of half-width r around it is all inside.
    let inside_f: Vec<f32> = inside.iter().map(|&b| if b { 1.0 } else { 0.0 }).collect();
    let (mut sum, mut n) = (0.0f64, 0usize);
    for y in r..h as i64 - r {
        for x in r..w as i64 - r {
            let all = (-r..=r).all(|oy| {
                (-r..=r).all(|ox| inside_f[((y + oy) as usize) * w + (x + ox) as usize] > 0.5)
            });
            if all {
                let i = y as usize * w + x as usize;
                let d = (lum[i] - blurred[i]) as f64;
                sum += d * d;
                n += 1;
            }
        }
    }
    ((sum / n.max(1) as f64).sqrt(), n)
}

/// The 8-bit sRGB colour the background clears to.
fn background8(settings: &springbead::render::RenderSettings) -> [i32; 3] {
    let bg = settings.background;
    [bg.x, bg.y, bg.z].map(|c| {
        let s = if c <= 0.0031308 {
            12.92 * c
        } else {
            1.055 * c.powf(1.0 / 2.4) - 0.055
        };
        (s * 255.0).round() as i32
    })
}

/// The shading noise of a 20k-bead ball at rest in a `width` × `height` slice render.
fn ball_noise(ctx: &GpuContext, width: u32, height: u32) -> (f64, usize) {
    let scene = ball_scene(20_000);
    let b = body::build(&scene).expect("builds");
    let mut p = springbead::sim::Params::from_scene(&scene, &b);
    // Only the ball in the picture, filling about half the frame's height.
    p.sphere = None;
    p.floor = None;
    let sim = Simulation::new(&b, p, IntegratorKind::ExplicitEuler).expect("valid");
    let mut cap = Capture::new(ctx, &scene, width, height, 128).expect("renderer");
    cap.camera.target = glam::Vec3::new(0.0, 0.5, 0.0);
    cap.camera.distance_m = 1.4;
    let (img, _) = cap.frame(ctx, &sim, b.spacing_m).expect("frame");
    if let Ok(dir) = std::env::var("SPRINGBEAD_NOISE_PNG") {
        springbead::render::save_png(&img, std::path::Path::new(&dir)).expect("png");
    }
    shading_noise(&img, background8(&cap.settings))
}

#[test]
fn a_ball_at_rest_shades_smoothly() {
    let Some(ctx) = gpu() else { return };
    let (noise, pixels) = ball_noise(&ctx, WIDTH, HEIGHT);
    eprintln!(
        "ball shading noise at {WIDTH}x{HEIGHT}: {noise:.2} grey levels over {pixels} pixels"
    );
    assert!(pixels > 1000, "too few pixels inside the ball: {pixels}");
    assert!(noise < 2.0, "shading noise {noise:.2} grey levels");
}

/// The figure at 640 × 360 (run with `--ignored`; slow on lavapipe).
#[test]
#[ignore = "measurement at 640x360, recorded in doc/decisions.md"]
fn measure_ball_noise_at_640x360() {
    let Some(ctx) = gpu() else { return };
    let (noise, pixels) = ball_noise(&ctx, 640, 360);
    eprintln!("ball shading noise at 640x360: {noise:.2} grey levels over {pixels} pixels");
}

/// The egg scene of `beads` beads after its drop (45 frames on the CPU), drawn as `kind`
/// at `width` × `height` with the floor left out, so that every pixel off the background is
/// the egg's.
fn egg_after_drop(
    ctx: &std::sync::Arc<GpuContext>,
    beads: u32,
    kinds: &[springbead::session::picture::PictureKind],
    width: u32,
    height: u32,
) -> Vec<image::RgbaImage> {
    use springbead::session::picture::Picture;
    use springbead::session::{Session, Setup};
    let mut setup = Setup::for_scene("egg");
    setup.beads = Some(beads);
    let mut s = Session::new(&setup, None, None).expect("egg session");
    for _ in 0..45 {
        s.step_frame().expect("frame");
    }
    s.sim.params.floor = None;
    let target = springbead::render::Offscreen::new(ctx, width, height).expect("target");
    let settings = springbead::render::RenderSettings::for_scene(&s.scene);
    kinds
        .iter()
        .map(|&kind| {
            let pic = Picture::new(ctx.clone(), kind, width, height).expect("picture");
            s.set_picture(Some(pic));
            s.draw_image(&target, &settings).expect("draw").0
        })
        .collect()
}

/// How yolk-like a colour's hue is: the share of its red missing from its blue (the egg
/// white's 0.03, the yolk's 0.64 in the egg scene's colours).
fn tint(rgb: [f32; 3]) -> f32 {
    (rgb[0] - rgb[2]) / rgb[0].max(1.0)
}

/// The sRGB byte of a linear colour channel.
fn srgb8(c: f32) -> f32 {
    let s = if c <= 0.0031308 {
        12.92 * c
    } else {
        1.055 * c.powf(1.0 / 2.4) - 0.055
    };
    (s * 255.0).round()
}

/// The share of the egg's pixels (those more than 8 levels off the background) that show
/// the yolk's colour, and the egg's pixel count. A pixel shows the yolk where its hue is
/// nearer the yolk's than the white's ([`tint`] past the two's midpoint): light and shade
/// scale a colour, which keeps its tint, and the white's grey highlight lowers it.
fn yolk_share(img: &image::RgbaImage, background: [i32; 3], scene: &Scene) -> (f64, usize) {
    let [white, yolk] = [0, 1].map(|i| tint(scene.material_color(i).map(srgb8)));
    let midpoint = 0.5 * (white + yolk);
    let (mut egg, mut yolky) = (0usize, 0usize);
    for p in img.pixels() {
        if (0..3).any(|c| (p[c] as i32 - background[c]).abs() > 8) {
            egg += 1;
            if tint([p[0] as f32, p[1] as f32, p[2] as f32]) >= midpoint {
                yolky += 1;
            }
        }
    }
    (yolky as f64 / egg.max(1) as f64, egg)
}

fn check_yolk_shows(ctx: &std::sync::Arc<GpuContext>, beads: u32, width: u32, height: u32) {
    use springbead::session::picture::PictureKind;
    let bg = background8(&springbead::render::RenderSettings::default());
    let kinds = [PictureKind::Slices, PictureKind::Meshes];
    let frames = egg_after_drop(ctx, beads, &kinds, width, height);
    if let Ok(dir) = std::env::var("SPRINGBEAD_EGG_PNG") {
        for (img, name) in frames.iter().zip(["slices", "meshes"]) {
            let path = format!("{dir}_{name}_{width}x{height}.png");
            springbead::render::save_png(img, std::path::Path::new(&path)).expect("png");
        }
    }
    let scene = registry::scene("egg").expect("egg");
    let shares: Vec<(f64, usize)> = frames
        .iter()
        .map(|img| yolk_share(img, bg, &scene))
        .collect();
    for (&(share, egg), kind) in shares.iter().zip(kinds) {
        eprintln!(
            "egg of {beads} beads after its drop, {kind:?} at {width}x{height}: yolk {:.1} % of {egg} egg pixels",
            100.0 * share
        );
    }
    // The yolk's share of the egg's pixels: 10 % was the bound while the 20k-bead egg was
    // a heavier, stiffer material than its 2000-bead preview; in physical units (#37) the
    // 20k egg is the preview's material, its white spreads wider around the yolk (the yolk
    // 7.4 % of 3405 pixels in the meshes at 320x180, 24 % in the slices), so the bound is
    // 5 % and at least 150 yolk pixels: a yolk of about 14 pixels across.
    for (&(share, egg), kind) in shares.iter().zip(kinds) {
        assert!(egg > 500, "{kind:?}: the egg has only {egg} pixels");
        assert!(
            share >= 0.05 && share * egg as f64 >= 150.0,
            "{kind:?}: the yolk is {:.1} % of the egg's {egg} pixels",
            100.0 * share
        );
    }
}

#[test]
fn the_yolk_shows_through_the_white_after_the_drop() {
    let Some(ctx) = gpu() else { return };
    check_yolk_shows(&ctx, 20_000, WIDTH, HEIGHT);
}

/// The figure at 640 × 360 (run with `--ignored`).
#[test]
#[ignore = "measurement at 640x360, recorded in doc/decisions.md"]
fn measure_the_yolk_at_640x360() {
    let Some(ctx) = gpu() else { return };
    check_yolk_shows(&ctx, 20_000, 640, 360);
}

#[test]
fn an_opacity_out_of_range_is_one_line_naming_the_file_field_and_range() {
    let text = include_str!("../assets/scenes/egg.toml").replace("opacity = 0.2", "opacity = 1.5");
    assert_ne!(text, include_str!("../assets/scenes/egg.toml"));
    let err = Scene::from_toml(&text, "my_egg.toml")
        .expect_err("opacity 1.5 is refused")
        .to_string();
    assert_eq!(err.lines().count(), 1, "{err}");
    for part in ["my_egg.toml", "materials[0].opacity", "1.5", "0 to 1"] {
        assert!(err.contains(part), "{err:?} lacks {part:?}");
    }
}

#[test]
fn the_cpu_volume_gradient_is_the_gradient_pass_twin() {
    use springbead::render::volume::volume_gradient;
    use springbead::render::{Capture, Volume};
    let Some(ctx) = gpu() else { return };
    // The egg: two materials, a surface all round; and its volume as built.
    let scene = registry::scene("egg").expect("scene");
    let b = body::build(&scene).expect("builds");
    let p = springbead::sim::Params::from_scene(&scene, &b);
    let sim = Simulation::new(&b, p, IntegratorKind::ExplicitEuler).expect("valid");
    let per_cell = (p.cell_m / b.spacing_m).powi(3);
    let v = Volume::from_beads(&sim.state.pos, &sim.material, p.cell_m, per_cell);
    let mut cap = Capture::new(&ctx, &scene, WIDTH, HEIGHT, SLICES).expect("renderer");
    cap.renderer.upload_volume(&ctx, &v).expect("upload");
    let from_gpu = cap.renderer.read_normals(&ctx).expect("read back");
    let from_cpu = volume_gradient(&v);
    assert_eq!(from_gpu.len(), from_cpu.len());
    // wgpu's GL backend reads a 3D texture back as zeros (measured: every normal channel
    // of the egg's volume 0, where its frames, drawn from the same texture, match Vulkan's
    // references): on GL only the drawn frames below compare the two.
    let compared = if ctx.backend() == wgpu::Backend::Gl {
        0
    } else {
        from_cpu.len()
    };
    // Sums in another order (separable on the CPU): one step of 1/127 at most, on few
    // texels.
    let mut off = 0usize;
    for (i, (g, c)) in from_gpu[..compared]
        .iter()
        .zip(&from_cpu[..compared])
        .enumerate()
    {
        let d = (*g as i8 as i32 - *c as i8 as i32).abs();
        assert!(
            d <= 1,
            "texel {} channel {}: GPU {} CPU {}",
            i / 4,
            i % 4,
            *g as i8,
            *c as i8
        );
        off += usize::from(d > 0);
    }
    let steep = from_cpu.chunks(4).filter(|t| t[3] as i8 > 32).count();
    eprintln!("{off} of {compared} normal channels compared one step apart; {steep} steep texels");
    assert!(off * 100 <= compared, "{off} channels differ");
    assert!(
        steep > 100,
        "the egg's volume has only {steep} steep texels"
    );
    if compared > 0 {
        assert!(
            from_gpu.chunks(4).filter(|t| t[3] as i8 > 32).count() > 100,
            "the gradient pass made no steep texel"
        );
    }
    // Uploaded instead of made on the GPU, they draw the same frame.
    let drawn_gpu = {
        cap.renderer
            .update_view(&ctx, &cap.camera, &Default::default(), &cap.settings);
        cap.renderer
            .render(&ctx, &cap.target.view, &cap.settings)
            .expect("render");
        cap.target.read(&ctx).expect("read")
    };
    cap.renderer
        .upload_volume_with_normals(&ctx, &v, &from_cpu)
        .expect("upload");
    let times = cap
        .renderer
        .render(&ctx, &cap.target.view, &cap.settings)
        .expect("render");
    assert_eq!(
        times.gradient_ms, 0.0,
        "the uploaded normals were made again"
    );
    let drawn_cpu = cap.target.read(&ctx).expect("read");
    let err = mae(&drawn_gpu, &drawn_cpu);
    assert!(err < 0.05, "the twin's normals draw {err:.3} levels apart");
}

/// The viewer's frame with the volume drawn smaller (the adaptive quality on a slow GPU):
/// the sphere and the floor at the target's full resolution, exactly as a full-resolution
/// frame shows them wherever the volume and its contact shadow do not cover, and the
/// volume's layer only inside the smaller viewport.
#[test]
fn drawn_smaller_the_volume_leaves_the_sphere_and_the_floor_at_full_resolution() {
    let Some(ctx) = gpu() else { return };
    let (scene, b, sim) = built("bunny");
    let mut full = Capture::new(&ctx, &scene, WIDTH, HEIGHT, SLICES).expect("renderer");
    full.settings.contact_shadow = 0.0;
    let (reference, _) = full.frame(&ctx, &sim, b.spacing_m).expect("frame");
    let mut small = Capture::new(&ctx, &scene, WIDTH, HEIGHT, SLICES).expect("renderer");
    small.settings.render_scale = 0.25;
    let (solids, layer) = small
        .frame_layered(&ctx, &sim, b.spacing_m)
        .expect("layered frame");
    let (qw, qh) = (
        (WIDTH as f32 * 0.25).round() as u32,
        (HEIGHT as f32 * 0.25).round() as u32,
    );
    // The layer's texels inside its viewport, and outside it (which must be clear).
    let covered = layer.pixels().filter(|p| p[3] > 0).count();
    let outside = layer
        .enumerate_pixels()
        .filter(|&(x, y, p)| p[3] > 0 && (x >= qw || y >= qh))
        .count();
    // A window pixel is clear where the layer's texels its stretched filter reads are.
    let texel_clear = |x: i64, y: i64| {
        let (x, y) = (x.clamp(0, qw as i64 - 1), y.clamp(0, qh as i64 - 1));
        layer.get_pixel(x as u32, y as u32)[3] == 0
    };
    let (mut clear, mut off) = (0usize, 0usize);
    for (x, y, a) in solids.enumerate_pixels() {
        let (fx, fy) = ((x * qw / WIDTH) as i64, (y * qh / HEIGHT) as i64);
        if (-1..=1).all(|dx| (-1..=1).all(|dy| texel_clear(fx + dx, fy + dy))) {
            clear += 1;
            let r = reference.get_pixel(x, y);
            if (0..3).any(|c| (a[c] as i32 - r[c] as i32).abs() > 1) {
                off += 1;
            }
        }
    }
    eprintln!(
        "layered: {clear} clear pixels, {off} of them unlike the full frame; {covered} covered, {outside} outside the viewport"
    );
    // Where the layer is clear the window shows `solids` alone: the full frame's pixels
    // (lavapipe: all 45 648 of them to the level; another adapter's rasteriser may differ
    // along an edge, hence the 1 %; the sphere's and the checker's edges drawn at a quarter
    // and stretched differ along every edge, 7.8 % of these pixels).
    assert!(
        clear > (WIDTH * HEIGHT / 2) as usize,
        "{clear} clear pixels"
    );
    assert!(off * 100 < clear, "{off} of {clear} pixels differ");
    // The volume and its shadow are in the layer, and only in its quarter.
    assert!(covered > 100, "the layer covers {covered} pixels");
    assert_eq!(outside, 0, "{outside} layer pixels outside its viewport");
}
