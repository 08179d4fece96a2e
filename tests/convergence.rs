//! Convergence in space at sizes CI can run (issue #37 part 2; the full ladder is `bench
//! convergence`, measured in doc/benchmarks.md): the runs are complete, the CSV says so, and
//! the sag at rest and the lowest frequency come closer to the finest run's as the beads
//! grow. The sizes are 5000 to 20,000: below about 10,000 beads the seeds' spread of the sag
//! (6-24 % at 800 to 5000 beads) is larger than its trend, and at 800, 1600 and 3200 beads
//! the sag's difference from the finest went 4.4 %, 8.9 %: noise, not convergence.

use springbead::bench::convergence::{self, ConvergenceConfig, QUANTITIES};

#[test]
fn the_sag_converges_and_the_csv_is_complete() {
    let cfg = ConvergenceConfig {
        sizes: vec![5000, 10_000, 20_000],
        poke_frames: Some(45),
        ..ConvergenceConfig::full()
    };
    assert_eq!(cfg.seeds, 3);
    let (c, series) = convergence::run(&cfg, |l| println!("{l}")).expect("the ladder runs");
    assert_eq!(c.sizes.len(), 3);
    for r in c.sizes.iter().flat_map(|s| &s.seeds) {
        assert!(r.beads_built > 0 && r.steps > 0, "{r:?}");
        assert!(r.spacing_m > 0.0 && r.dt_s > 0.0 && r.wall_s > 0.0, "{r:?}");
        for v in r.quantities() {
            assert!(v.is_finite() && v > 0.0, "{r:?}");
        }
    }
    // The body sags under its weight (centimetres: G = 123 kPa, a metre tall).
    for r in c.sizes.iter().flat_map(|s| &s.seeds) {
        assert!((0.005..0.1).contains(&r.sag_m), "{r:?}");
    }
    // Quantity 0 is the sag, 1 the lowest frequency (`QUANTITIES`).
    for (q, name) in [(0, "sag"), (1, "lowest frequency")] {
        let d: Vec<f64> = (0..3).map(|i| c.relative_difference(i, q).abs()).collect();
        println!("the {name}'s |relative difference| from the finest, of the seeds' means: {d:?}");
        assert!(
            d[1] < d[0],
            "the {name}'s difference from the finest run grew from {} at {} beads to {} at {}",
            d[0],
            c.sizes[0].beads,
            d[1],
            c.sizes[1].beads
        );
    }

    let dir = std::env::temp_dir().join(format!("springbead-convergence-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("a temporary folder");
    convergence::write_outputs(&c, &series, None, &dir).expect("the outputs are written");
    let csv = std::fs::read_to_string(dir.join("convergence.csv")).expect("convergence.csv");
    let lines: Vec<&str> = csv.lines().collect();
    assert_eq!(lines.len(), 4, "{csv}");
    let header: Vec<&str> = lines[0].split(',').collect();
    for col in [
        "beads",
        "spacing_m",
        "dt_s",
        "steps",
        "wall_s",
        "ms_per_step",
        "cost_ms_per_sim_s",
    ] {
        assert!(header.contains(&col), "no column {col}: {}", lines[0]);
    }
    for (q, unit, _) in QUANTITIES {
        for col in [
            format!("{q}_{unit}"),
            format!("{q}_sd"),
            format!("{q}_rel_diff"),
        ] {
            assert!(header.contains(&col.as_str()), "no column {col}");
        }
    }
    for l in &lines[1..] {
        let fields: Vec<&str> = l.split(',').collect();
        assert_eq!(fields.len(), header.len(), "{l}");
        for (h, f) in header.iter().zip(&fields) {
            if !matches!(*h, "cpu" | "simd") {
                let v: f64 = f.parse().unwrap_or_else(|_| panic!("{h} = {f:?}"));
                assert!(v.is_finite(), "{h} = {f}");
            }
        }
    }
    let orders = std::fs::read_to_string(dir.join("convergence_orders.csv"))
        .expect("convergence_orders.csv");
    assert_eq!(orders.lines().count(), 1 + QUANTITIES.len(), "{orders}");
    assert!(dir.join("convergence.png").is_file());
    assert!(dir.join("convergence_series.csv").is_file());
    let seeds =
        std::fs::read_to_string(dir.join("convergence_seeds.csv")).expect("convergence_seeds.csv");
    assert_eq!(seeds.lines().count(), 1 + 3 * 3, "{seeds}");
    std::fs::remove_dir_all(&dir).ok();
}
