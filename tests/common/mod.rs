//! Helpers shared by the image tests: the adapter (or a loud skip), the error metric and
//! the snapshot check against `tests/snapshots/`.

use std::path::PathBuf;
use std::sync::Arc;

use springbead::render::save_png;
use springbead::sim::gpu::GpuContext;

/// The GPU, or `None` after a loud notice when there is none (never under `CI`).
pub fn gpu() -> Option<Arc<GpuContext>> {
    match GpuContext::new() {
        Ok(ctx) => Some(Arc::new(ctx)),
        Err(e) => {
            assert!(
                std::env::var_os("CI").is_none(),
                "CI must have a GPU adapter (lavapipe): {e}"
            );
            eprintln!(
                "\n*** SKIPPED: no GPU adapter ({e}); the renderer is NOT tested on this machine ***\n"
            );
            None
        }
    }
}

pub fn snapshots() -> PathBuf {
    PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/tests/snapshots"))
}

/// Mean absolute error per channel (0..255) of two pictures of the same size.
pub fn mae(a: &image::RgbaImage, b: &image::RgbaImage) -> f64 {
    assert_eq!(a.dimensions(), b.dimensions());
    let sum: u64 = a
        .pixels()
        .zip(b.pixels())
        .map(|(p, q)| {
            (0..3)
                .map(|c| (p[c] as i32 - q[c] as i32).unsigned_abs() as u64)
                .sum::<u64>()
        })
        .sum();
    sum as f64 / (3.0 * a.width() as f64 * a.height() as f64)
}

/// Compares `img` with `tests/snapshots/NAME.png` (mean absolute error at most `tolerance`
/// per channel, 0..255), or writes the reference under `UPDATE_SNAPSHOTS`.
pub fn check_snapshot(ctx: &GpuContext, name: &str, img: &image::RgbaImage, tolerance: f64) {
    let reference = snapshots().join(format!("{name}.png"));
    let record = snapshots().join(format!("{name}.adapter.txt"));
    if std::env::var_os("UPDATE_SNAPSHOTS").is_some() || !reference.exists() {
        assert!(
            std::env::var_os("UPDATE_SNAPSHOTS").is_some(),
            "no reference {}: run with UPDATE_SNAPSHOTS=1 to make it",
            reference.display()
        );
        save_png(img, &reference).expect("write reference");
        std::fs::write(
            &record,
            format!(
                "{} ({}, {})\n",
                ctx.adapter.name, ctx.adapter.backend, ctx.adapter.device_type
            ),
        )
        .expect("write record");
        return;
    }
    let want = image::open(&reference).expect("reference PNG").to_rgba8();
    let err = mae(img, &want);
    eprintln!(
        "{name}: mean error {err:.3} (tolerance {tolerance}) on {} ({})",
        ctx.adapter.name, ctx.adapter.backend
    );
    if err > tolerance {
        let new = snapshots().join("new");
        std::fs::create_dir_all(&new).expect("new folder");
        save_png(img, &new.join(format!("{name}.png"))).expect("write new");
        let diff = image::RgbaImage::from_fn(img.width(), img.height(), |x, y| {
            let (p, q) = (img.get_pixel(x, y), want.get_pixel(x, y));
            let d = |c: usize| ((p[c] as i32 - q[c] as i32).unsigned_abs() * 4).min(255) as u8;
            image::Rgba([d(0), d(1), d(2), 255])
        });
        save_png(&diff, &new.join(format!("{name}.diff.png"))).expect("write diff");
    }
    let made_by = std::fs::read_to_string(&record).unwrap_or_default();
    assert!(
        err <= tolerance,
        "{name}: mean error {err:.3} > {tolerance} against the reference (made on {}); see tests/snapshots/new/",
        made_by.trim()
    );
}
