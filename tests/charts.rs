//! The benchmarks' outputs: every series of a chart stays inside its panel's plot area, and
//! speed.csv names the CPU and the kernel that made its numbers.

use plotters::style::RGBColor;
use springbead::bench::charts::{Axes, Panel, PlotArea, Series, render};

const SIZE: (u32, u32) = (900, 700);
const RED: RGBColor = RGBColor(214, 39, 40);
const BLUE: RGBColor = RGBColor(31, 119, 180);

/// A panel whose series run far beyond the axes (1 to 1e3 by 1e-3 to 1) on every side.
fn wild_panel(title: &str) -> Panel {
    Panel {
        title: title.into(),
        x_label: "x".into(),
        y_label: "y".into(),
        series: vec![
            Series {
                name: "line".into(),
                points: vec![
                    (1e-6, 1e-9),
                    (3.0, 1e-2),
                    (30.0, 0.3),
                    (1e9, 1e6),
                    (1e12, 1e-12),
                    (2.0, 1e12),
                ],
                color: RED,
                joined: true,
                emphasis: true,
            },
            Series {
                name: "points".into(),
                points: vec![
                    (1e-5, 0.1),
                    (1e8, 0.1),
                    (10.0, 1e-8),
                    (10.0, 1e8),
                    (50.0, 0.05),
                ],
                color: BLUE,
                joined: false,
                emphasis: false,
            },
        ],
    }
}

fn axes() -> Option<Axes> {
    Some(Axes {
        x: 1.0..1e3,
        y: 1e-3..1.0,
    })
}

fn is(p: &image::Rgb<u8>, c: RGBColor) -> bool {
    p.0 == [c.0, c.1, c.2]
}

#[test]
fn series_beyond_the_axes_stay_inside_the_plot_areas() {
    let panels: Vec<Panel> = (0..4).map(|i| wild_panel(&format!("panel {i}"))).collect();
    let all_axes = vec![axes(); 4];
    let (img, areas) = render(SIZE, 2, &panels, &all_axes).expect("chart");
    assert_eq!(areas.len(), 4);
    // The same chart without its series: the frame alone.
    let bare: Vec<Panel> = (0..4)
        .map(|i| Panel {
            series: Vec::new(),
            ..wild_panel(&format!("panel {i}"))
        })
        .collect();
    let (frame, frame_areas) = render(SIZE, 2, &bare, &all_axes).expect("chart");
    assert_eq!(areas, frame_areas);
    let inside = |x: u32, y: u32| areas.iter().any(|a| a.contains(x as i32, y as i32));
    let mut outside = 0;
    for (x, y, p) in img.enumerate_pixels() {
        if inside(x, y) {
            continue;
        }
        outside += 1;
        // Only the frame's black, grey and white out there: no series colour, no blend.
        assert!(
            p.0[0] == p.0[1] && p.0[1] == p.0[2],
            "a coloured pixel {p:?} at ({x}, {y}), outside every plot area {areas:?}"
        );
        assert_eq!(
            p,
            frame.get_pixel(x, y),
            "pixel ({x}, {y}) outside the plot areas differs from the bare chart"
        );
    }
    assert!(outside > 100_000, "{outside} pixels outside the plot areas");
    for a in &areas {
        check_series_drawn_inside(&img, a);
    }
}

/// The series are drawn: the line's part within the axes, and the points beyond them as
/// markers on the border on their side.
fn check_series_drawn_inside(img: &image::RgbImage, a: &PlotArea) {
    let count = |c: RGBColor, xs: std::ops::Range<i32>, ys: std::ops::Range<i32>| {
        let mut n = 0;
        for y in ys {
            for x in xs.clone() {
                n += usize::from(is(img.get_pixel(x as u32, y as u32), c));
            }
        }
        n
    };
    let all = count(RED, a.x.clone(), a.y.clone());
    assert!(all > 200, "the line hardly shows in {a:?}: {all} pixels");
    // Within 20 pixels of each border: a marker of a point beyond it (the points' series).
    let edge = 20;
    let borders = [
        ("left", a.x.start..a.x.start + edge, a.y.clone()),
        ("right", a.x.end - edge..a.x.end, a.y.clone()),
        ("top", a.x.clone(), a.y.start..a.y.start + edge),
        ("bottom", a.x.clone(), a.y.end - edge..a.y.end),
    ];
    for (side, xs, ys) in borders {
        let n = count(BLUE, xs, ys);
        assert!(
            n > 10,
            "no marker at the {side} border of {a:?} ({n} pixels)"
        );
    }
}

#[test]
fn points_on_the_border_of_axes_taken_from_the_points_stay_inside() {
    // The axes go from decade to decade, so these points lie on the corners.
    let panel = Panel {
        series: vec![Series {
            name: "line".into(),
            points: vec![(1.0, 1e-3), (40.0, 0.2), (1e3, 1.0)],
            color: RED,
            joined: true,
            emphasis: true,
        }],
        ..wild_panel("axes from the points")
    };
    let (img, areas) = render((600, 500), 1, &[panel], &[]).expect("chart");
    let a = &areas[0];
    let red: Vec<(i32, i32)> = img
        .enumerate_pixels()
        .filter(|(_, _, p)| is(p, RED))
        .map(|(x, y, _)| (x as i32, y as i32))
        .collect();
    assert!(red.len() > 100, "{} red pixels", red.len());
    let out: Vec<_> = red.iter().filter(|&&(x, y)| !a.contains(x, y)).collect();
    assert!(
        out.is_empty(),
        "{} red pixels outside {a:?}: {:?}",
        out.len(),
        &out[..out.len().min(5)]
    );
    // The corners' markers show, cut at the border.
    let near = |cx: i32, cy: i32| {
        red.iter()
            .any(|&(x, y)| (x - cx).abs() <= 2 && (y - cy).abs() <= 2)
    };
    assert!(
        near(a.x.start, a.y.end - 1) && near(a.x.end - 1, a.y.start),
        "{a:?}"
    );
}

/// What /proc/cpuinfo calls this machine's CPU (Linux), as springbead should report it.
fn cpu_model() -> Option<String> {
    let text = std::fs::read_to_string("/proc/cpuinfo").ok()?;
    let line = text.lines().find(|l| l.starts_with("model name"))?;
    let model = line.split_once(':')?.1.replace([',', '"'], " ");
    Some(model.split_whitespace().collect::<Vec<_>>().join(" "))
}

#[test]
fn bench_speed_names_the_cpu_and_the_kernel() {
    let out = std::env::temp_dir().join(format!("springbead-charts-{}-speed", std::process::id()));
    let _ = std::fs::remove_dir_all(&out);
    let run = std::process::Command::new(env!("CARGO_BIN_EXE_springbead"))
        .args([
            "bench",
            "speed",
            "--sizes",
            "2000",
            "--steps",
            "2",
            "--repeats",
            "1",
        ])
        .args([
            "--integrator",
            "explicit-euler",
            "--integrator",
            "rk4",
            "--no-gpu",
            "--out",
        ])
        .arg(&out)
        .env("RUST_LOG", "info")
        .output()
        .expect("springbead runs");
    let log = String::from_utf8_lossy(&run.stderr);
    assert!(run.status.success(), "{log}");
    let csv = std::fs::read_to_string(out.join("speed.csv")).expect("speed.csv");
    let mut lines = csv.lines();
    let header: Vec<&str> = lines.next().expect("header").split(',').collect();
    // The columns before are where they were (benches/peers/rounds.sh reads them by number).
    assert_eq!(
        header[..10],
        [
            "backend",
            "path",
            "integrator",
            "beads",
            "connections",
            "stage",
            "ms_median",
            "ms_min",
            "ms_max",
            "ns_per_bead_step"
        ]
    );
    let col = |name: &str| {
        header
            .iter()
            .position(|h| *h == name)
            .unwrap_or_else(|| panic!("no {name} column: {header:?}"))
    };
    let (cpu, simd, kernel, path) = (col("cpu"), col("simd"), col("kernel"), col("path"));
    let model = cpu_model();
    let fused_kernel = springbead::sim::cpu::test_knobs::FusedKernel::best(true).name();
    #[cfg(target_arch = "x86_64")]
    let expected_simd = {
        let mut v = Vec::new();
        if is_x86_feature_detected!("avx512f") {
            v.push("avx512f");
        }
        if is_x86_feature_detected!("avx512vbmi") {
            v.push("avx512vbmi");
        }
        if is_x86_feature_detected!("avx2") {
            v.push("avx2");
        }
        if v.is_empty() {
            "none".to_string()
        } else {
            v.join("+")
        }
    };
    let mut fused_rows = 0;
    for line in lines {
        let v: Vec<&str> = line.split(',').collect();
        assert_eq!(v.len(), header.len(), "{line}");
        match &model {
            Some(m) => assert_eq!(v[cpu], m, "{line}"),
            None => assert!(!v[cpu].is_empty(), "{line}"),
        }
        #[cfg(target_arch = "x86_64")]
        assert_eq!(v[simd], expected_simd, "{line}");
        #[cfg(not(target_arch = "x86_64"))]
        assert_eq!(v[simd], "none", "{line}");
        if v[path] == "fused" {
            fused_rows += 1;
            assert_eq!(v[kernel], fused_kernel, "{line}");
        } else {
            assert_eq!(v[kernel], "", "{line}");
        }
    }
    assert!(fused_rows >= 6, "{csv}");
    // The log says it too, once, before the timings.
    let says = log
        .lines()
        .find(|l| l.contains("cpu: "))
        .unwrap_or_else(|| panic!("the log names no CPU: {log}"));
    if let Some(m) = &model {
        assert!(says.contains(m.as_str()), "{says}");
    }
    assert!(
        says.contains("AVX-512: ") && says.contains("AVX2: "),
        "{says}"
    );
    assert!(
        says.contains(&format!("fused kernel: {fused_kernel}")),
        "{says}"
    );
    assert!(log.contains(&format!("[{fused_kernel}]")), "{log}");
    let _ = std::fs::remove_dir_all(&out);
}
