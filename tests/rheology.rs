//! The virtual rheometer against closed forms: a straight bundle of springs between the
//! plates, a Maxwell pair (a spring and a dashpot in series), and the fitter on synthetic
//! curves of known parameters.

use glam::Vec3A;
use springbead::bench::rheology::fit::{
    burgers, fit_creep, fit_relaxation, physical, physical_relaxation_envelope, prony,
};
use springbead::bench::rheology::rheometer::{Sample, body_from_springs};
use springbead::sim::{IntegratorKind, MaterialParams, Params, Simulation};

/// Plain springs: no gravity, pressure, drag or cutting.
fn plain_params(materials: &[(f32, f32, f32)]) -> Params {
    let mut p = Params {
        gravity_m_s2: Vec3A::ZERO,
        pressure_n_m: 0.0,
        cutting: false,
        ..Params::default()
    };
    for (m, &(k, c, mass)) in p.materials.iter_mut().zip(materials) {
        *m = MaterialParams {
            stiffness_n_per_m: k,
            damping_n_s_per_m: c,
            mass_kg: mass,
            ..MaterialParams::default()
        };
    }
    p
}

#[test]
fn a_straight_bundle_gives_its_spring_stiffness_and_dashpot() {
    // A 4 x 4 bundle of springs of length h along y, bottom beads in the plane y = 0,
    // the top plate's beads above them, pulled and pushed along y.
    let (k, c, h, pitch) = (250.0f32, 0.8f32, 0.05f32, 0.02f32);
    let n = 16;
    let mut pos = Vec::new();
    for layer in [0.0, h] {
        for i in 0..n {
            pos.push(Vec3A::new(
                (i % 4) as f32 * pitch,
                layer,
                (i / 4) as f32 * pitch,
            ));
        }
    }
    let springs: Vec<(usize, usize)> = (0..n).map(|i| (i, i + n)).collect();
    let body = body_from_springs(pos, vec![0; 2 * n], &springs);
    let mut p = plain_params(&[(k, c, 0.01)]);
    p.dt_s = 1e-4;
    let mut sim = Simulation::new(&body, p, IntegratorKind::ExplicitEuler).expect("valid");
    sim.guard.enabled = false;
    let area = 0.1f64 * 0.1;
    let mut sample = Sample::new(
        sim,
        (0..n).collect(),
        (n..2 * n).collect(),
        Vec3A::Y,
        h as f64,
        area,
    );
    // Closed form: n springs, each k u + c u', u = strain h sin(w t), over the area, per
    // strain: G' = n k h / A, G'' = w n c h / A.
    let g_storage = n as f64 * k as f64 * h as f64 / area;
    for omega in [20.0, 200.0, 1000.0] {
        let o = sample.oscillation(0.01, omega, 1, 3);
        let g_loss = o.omega_rad_s * n as f64 * c as f64 * h as f64 / area;
        // 1 %: the projection over whole periods is exact; what is left is f32 rounding
        // of positions (1e-7 of h against a 1e-2 strain, 1e-5 relative) and the second
        // order of the spring's length in its strain (the bundle stays straight: none).
        assert!(
            (o.storage_pa / g_storage - 1.0).abs() < 0.01,
            "w {omega}: G' {} against {g_storage}",
            o.storage_pa
        );
        assert!(
            (o.loss_pa / g_loss - 1.0).abs() < 0.01,
            "w {omega}: G'' {} against {g_loss}",
            o.loss_pa
        );
    }
}

#[test]
fn a_maxwell_pair_relaxes_with_its_closed_form_time() {
    // Bottom bead (material 0) -- spring k, no dashpot -- middle bead (material 1) --
    // dashpot c, no spring -- top bead (material 2), all along y. A spring between two
    // materials takes the mean of both, so material 0 has 2k, 1 and 2 no stiffness, and
    // only material 2 a dashpot, of 2c.
    let (k, c, m) = (100.0f32, 1.0f32, 1e-3f32);
    let pos = vec![
        Vec3A::ZERO,
        Vec3A::new(0.0, 0.05, 0.0),
        Vec3A::new(0.0, 0.1, 0.0),
    ];
    let body = body_from_springs(pos, vec![0, 1, 2], &[(0, 1), (1, 2)]);
    let mut p = plain_params(&[(2.0 * k, 0.0, m), (0.0, 0.0, m), (0.0, 2.0 * c, m)]);
    p.dt_s = 1e-5;
    let mut sim = Simulation::new(&body, p, IntegratorKind::ExplicitEuler).expect("valid");
    sim.guard.enabled = false;
    let mut sample = Sample::new(sim, vec![0], vec![2], Vec3A::Y, 0.1, 1.0);
    // After the step the middle bead obeys m x'' + c x' + k x = 0, and the stress on the
    // plate is c x': two exponentials, the slow one at rate
    // (c - sqrt(c² - 4 k m)) / (2 m), the Maxwell time c / k as the mass goes to zero.
    let (kf, cf, mf) = (k as f64, c as f64, m as f64);
    let slow = (cf - (cf * cf - 4.0 * kf * mf).sqrt()) / (2.0 * mf);
    let fast = (cf + (cf * cf - 4.0 * kf * mf).sqrt()) / (2.0 * mf);
    let tau = 1.0 / slow;
    let curve = sample.relaxation(0.02, 2e-4, 6.0 * tau, 10);
    // Fit the tail, after ten fast times, with no plateau expected (the dashpot carries
    // no stress at rest).
    let (t, g): (Vec<f64>, Vec<f64>) = curve
        .t
        .iter()
        .zip(&curve.v)
        .filter(|(t, _)| **t > 10.0 / fast)
        .map(|(t, g)| (*t, *g))
        .unzip();
    let fit = fit_relaxation(&t, &g, false).expect("a fit");
    let measured = fit.params[2];
    // 2 %: explicit Euler's rate differs from the continuous one by a relative
    // O(slow dt) = 1e-3, and the fast mode is e^-10 of its start where the fit begins.
    assert!(
        (measured / tau - 1.0).abs() < 0.02,
        "tau {measured} s against {tau} s (Maxwell c/k = {} s)",
        cf / kf
    );
    assert!(
        fit.params[0].abs() < 0.01 * fit.params[1].abs(),
        "plateau {:?}",
        fit.params
    );
}

#[test]
fn the_fits_recover_known_parameters_from_synthetic_curves() {
    let t: Vec<f64> = (0..400).map(|i| i as f64 * 0.005).collect();
    // A plateau and two exponentials, a decade apart.
    let truth = [1500.0, 3000.0, 0.3, 2000.0, 0.03];
    let g: Vec<f64> = t.iter().map(|&x| prony(x, &truth)).collect();
    let fit = fit_relaxation(&t, &g, true).expect("a fit");
    let mut got = fit.params.clone();
    // The two exponentials may come out in either order.
    if got[2] < got[4] {
        got.swap(1, 3);
        got.swap(2, 4);
    }
    for (g, w) in got.iter().zip(&truth) {
        // 1 %: the data are exact; the fit stops where the sum of squares stops falling.
        assert!((g / w - 1.0).abs() < 0.01, "{got:?} against {truth:?}");
    }
    // Burgers: instant, delayed and viscous compliance.
    let truth = [2e-4, 5e-4, 0.2, 1e-4];
    let j: Vec<f64> = t.iter().map(|&x| burgers(x, &truth)).collect();
    let fit = fit_creep(&t, &j).expect("a fit");
    for (g, w) in fit.params.iter().zip(&truth) {
        assert!(
            (g / w - 1.0).abs() < 0.01,
            "{:?} against {truth:?}",
            fit.params
        );
    }
}

#[test]
fn a_curve_that_does_not_decay_within_its_hold_has_no_fit() {
    // A plateau with a ringing mode: decaying (tau 0.2 s over a 2 s hold) it has a fit;
    // growing, or ringing at a constant amplitude, it has none.
    let t: Vec<f64> = (0..2000).map(|i| i as f64 * 1e-3).collect();
    let ringing = |rate: f64| -> Vec<f64> {
        t.iter()
            .map(|&x| 1000.0 + 400.0 * (rate * x).exp() * (std::f64::consts::TAU * 25.0 * x).cos())
            .collect()
    };
    let decaying = physical_relaxation_envelope(&t, &ringing(-5.0)).expect("a decaying fit");
    // 5 %: 25 Hz ringing over windows of 83 ms averages its root mean square to a few
    // parts in a thousand of the exponential's.
    assert!(
        (decaying.params[2] / 0.2 - 1.0).abs() < 0.05,
        "{:?}",
        decaying.params
    );
    for rate in [1.0, 0.0] {
        let g = ringing(rate);
        assert_eq!(
            physical_relaxation_envelope(&t, &g),
            None,
            "rate {rate}: the envelope does not decay"
        );
    }
    // A fit with a negative or infinite time, or a non-finite parameter, is no fit.
    let fit = |params: Vec<f64>| {
        Some(springbead::bench::rheology::fit::Fit {
            errors: vec![0.0; params.len()],
            params,
            rms: 0.0,
        })
    };
    assert!(physical(fit(vec![1.0, 2.0, 0.3]), &[2]).is_some());
    assert!(physical(fit(vec![1.0, 2.0, -0.3]), &[2]).is_none());
    assert!(physical(fit(vec![1.0, f64::NAN, 0.3]), &[2]).is_none());
    assert!(physical(fit(vec![1.0, 2.0, f64::INFINITY]), &[2]).is_none());
}

#[test]
fn a_sample_with_no_relaxation_fit_writes_no_fit_in_the_csv() {
    use springbead::bench::rheology::rheometer::Curve;
    use springbead::bench::rheology::{MaterialSpec, NO_FIT, SampleResult, csv_lines};
    let curve = Curve {
        t: vec![0.0, 1.0],
        v: vec![5.0, 6.0],
    };
    let r = SampleResult {
        spec: MaterialSpec {
            name: "c4".into(),
            connections: 4,
            stiffness_n_per_m: 400.0,
            damping_n_s_per_m: 0.6,
            melted: false,
        },
        beads: 10,
        dt_s: 1e-4,
        relaxation: curve.clone(),
        relaxation_fit: None,
        relaxation_fit2: None,
        creep_stress_pa: 1.0,
        creep: curve,
        creep_fit: None,
        sweep: Vec::new(),
        sweep_tau_s: f64::NAN,
    };
    let lines = csv_lines(&[r]);
    let fit_line = lines
        .iter()
        .find(|l| l.contains("fit_envelope_one_exponential"))
        .expect("the fit line");
    assert_eq!(
        fit_line,
        &format!("c4,4,relaxation,fit_envelope_one_exponential,,,,{NO_FIT}")
    );
    assert!(
        lines.iter().skip(1).all(|l| l.ends_with(NO_FIT)),
        "{lines:?}"
    );
}

#[test]
fn material_from_a_target_relaxation_time_measures_within_ten_percent() {
    use springbead::bench::rheology::{CONNECTIONS, RheologyConfig, inverse};
    for target in [0.05, 0.2] {
        let cfg = inverse::config_for(&RheologyConfig::new(true), target);
        let curves = inverse::measure_curves(&CONNECTIONS, &cfg).expect("the curves");
        let s = curves
            .suggest(target, None)
            .expect("a target within the range");
        let rounds = inverse::measure_suggestion(&s, &curves, &cfg).expect("measured");
        let (spec, m) = rounds.last().expect("one round at least");
        // 10 %: the bar; the envelope fit's own scatter between samples of the
        // same material is a few per cent (doc/benchmarks.md).
        assert!(
            (m.relaxation_time_s / target - 1.0).abs() < 0.1,
            "target {target} s: {spec:?} measured {m:?} (rounds {rounds:?})"
        );
    }
    // Out of the range: one clear error naming it.
    let cfg = RheologyConfig::new(true);
    let curves = inverse::measure_curves(&[12, 20], &cfg).expect("the curves");
    let err = curves.suggest(1e3, None).expect_err("far out of range");
    assert!(
        err.to_string().contains("outside the measured range"),
        "{err}"
    );
}

#[test]
fn no_measured_oscillation_point_is_negative_or_unmarked() {
    use springbead::bench::rheology::rheometer::MAX_GAP_WAVE_NUMBER;
    use springbead::bench::rheology::{
        MaterialSpec, RheologyConfig, SampleResult, csv_lines, measure_transients, settled_sample,
        sweep,
    };
    // A small quick sample: 400 beads, three frequencies from quasi-static to well past
    // the inertia limit (at 200 rad/s the shear wavelength of either sample is under a
    // gap), at 4 connections (floppy) and 20.
    let cfg = RheologyConfig {
        beads: 400,
        settle_s: 0.3,
        hold_s: 0.5,
        frequencies: 3,
        periods: 4,
    };
    let omegas = [2.0, 20.0, 200.0];
    let mut lowest = Vec::new();
    let mut results: Vec<SampleResult> = Vec::new();
    for z in [4, 20] {
        let spec = MaterialSpec::yolk_with(z).expect("the yolk");
        let mut sample = settled_sample(&spec, &cfg, 1).expect("a sample");
        let mut r = measure_transients(&spec, &mut sample, &cfg);
        r.sweep = sweep(&mut sample, &omegas, 0.05, &cfg);
        for o in &r.sweep {
            if o.measurable {
                assert!(
                    o.storage_pa > 0.0 && o.loss_pa > 0.0,
                    "{z} connections: a measurable point with a negative modulus: {o:?}"
                );
                assert!(o.gap_wave_number <= MAX_GAP_WAVE_NUMBER, "{o:?}");
            } else {
                assert!(
                    o.gap_wave_number.is_nan()
                        || o.gap_wave_number > MAX_GAP_WAVE_NUMBER
                        || o.storage_pa.is_nan()
                        || o.storage_pa <= 0.0
                        || o.loss_pa.is_nan()
                        || o.loss_pa <= 0.0,
                    "{z} connections: a point within the limit, both moduli positive, marked not measurable: {o:?}"
                );
            }
        }
        let top = r.sweep.last().expect("three points");
        assert!(
            !top.measurable,
            "{z} connections: 200 rad/s is past the inertia limit: {top:?}"
        );
        let first = r
            .sweep
            .iter()
            .find(|o| o.measurable)
            .unwrap_or_else(|| panic!("{z} connections: no measurable point: {:?}", r.sweep));
        lowest.push(first.storage_pa);
        results.push(r);
    }
    assert!(
        lowest[1] > 5.0 * lowest[0],
        "G' rises with the connections: {lowest:?}"
    );
    // The CSV: every oscillation modulus at or below zero (or not finite) says `false`.
    for line in csv_lines(&results)
        .iter()
        .filter(|l| l.contains(",oscillation,"))
    {
        let f: Vec<&str> = line.split(',').collect();
        let value: f64 = f[5].parse().expect("a number");
        if f[3] == "G_storage_pa" || f[3] == "G_loss_pa" {
            assert!(value > 0.0 || f[6] == "false", "{line}");
        }
        assert!(f[6] == "true" || f[6] == "false", "{line}");
    }
}

#[test]
fn a_cubic_lattice_measures_its_closed_form_affine_modulus() {
    use springbead::bench::rheology::rheometer::affine_shear_modulus_pa;
    use springbead::bench::rheology::{RheologyConfig, ramped_relaxation, tail_mean};
    // A simple cubic lattice of pitch a, nx x ny x nz beads, with springs to its nearest
    // neighbours (length a) and its face diagonals (a sqrt 2), all of stiffness k.
    let (k, a) = (400.0f32, 0.02f32);
    let (nx, ny, nz) = (24usize, 5usize, 6usize);
    let id = |x: usize, y: usize, z: usize| (y * nz + z) * nx + x;
    let mut pos = vec![Vec3A::ZERO; nx * ny * nz];
    for y in 0..ny {
        for z in 0..nz {
            for x in 0..nx {
                pos[id(x, y, z)] = Vec3A::new(x as f32, y as f32, z as f32) * a;
            }
        }
    }
    let mut springs = Vec::new();
    let (mut nn, mut diag) = (0usize, 0usize);
    for y in 0..ny as i64 {
        for z in 0..nz as i64 {
            for x in 0..nx as i64 {
                let offsets: [(i64, i64, i64); 9] = [
                    (1, 0, 0),
                    (0, 1, 0),
                    (0, 0, 1),
                    (1, 1, 0),
                    (1, -1, 0),
                    (1, 0, 1),
                    (1, 0, -1),
                    (0, 1, 1),
                    (0, 1, -1),
                ];
                for (n, (dx, dy, dz)) in offsets.into_iter().enumerate() {
                    let (u, v, w) = (x + dx, y + dy, z + dz);
                    if u < 0 || v < 0 || w < 0 || u >= nx as i64 || v >= ny as i64 || w >= nz as i64
                    {
                        continue;
                    }
                    springs.push((
                        id(x as usize, y as usize, z as usize),
                        id(u as usize, v as usize, w as usize),
                    ));
                    if n < 3 {
                        nn += 1;
                    } else {
                        diag += 1;
                    }
                }
            }
        }
    }
    let beads = nx * ny * nz;
    let body = body_from_springs(pos, vec![0; beads], &springs);
    let volume = beads as f64 * (a as f64).powi(3);
    let affine = affine_shear_modulus_pa(&body.table, |_, _| k as f64, volume);
    // By hand: Σ k L0² = k a² (nn + 2 diag) over 15 V; in the bulk (3 neighbours and 6
    // diagonals a bead) that is k (3 + 12) a² / (15 a³) = k / a.
    let (kf, af) = (k as f64, a as f64);
    let hand = kf * af * af * (nn + 2 * diag) as f64 / (15.0 * volume);
    // 1e-6: f32 rest lengths (a sqrt 2 to 6e-8 of itself), summed in f64.
    assert!(
        (affine / hand - 1.0).abs() < 1e-6,
        "affine {affine} Pa against {hand} Pa by hand"
    );
    let bulk = kf / af;
    // The finite lattice's beads on its faces lack some springs: its affine sum is below
    // the bulk's.
    assert!(
        affine < bulk && affine > 0.5 * bulk,
        "{affine} against {bulk}"
    );

    // The rheometer: bottom layer held, top layer sheared along x, no pressure. A Bravais
    // lattice deforms affinely in its bulk (every bead a centre of symmetry), where simple
    // shear in xy stretches only the xy diagonals: G_xy = k / a exactly, which is also
    // the isotropic affine formula's value k / a (above) — the closed-form ratio is 1.
    let mut p = plain_params(&[(k, 0.05, 0.01)]);
    p.dt_s = 1e-3;
    let mut sim = Simulation::new(&body, p, IntegratorKind::ExplicitEuler).expect("valid");
    sim.choose_dt(None, 0.5, "lattice").expect("a step");
    sim.guard.enabled = false;
    let bottom: Vec<usize> = (0..beads).filter(|&i| i / (nx * nz) == 0).collect();
    let top: Vec<usize> = (0..beads).filter(|&i| i / (nx * nz) == ny - 1).collect();
    // The plates' area: the xy diagonals from the top layer reach (nx - 1) columns of
    // width a across nz rows of width a.
    let area = ((nx - 1) * nz) as f64 * af * af;
    let gap = (ny - 1) as f64 * af;
    let mut sample = Sample::new(sim, bottom, top, Vec3A::X, gap, area);
    let cfg = RheologyConfig {
        beads: beads as u32,
        settle_s: 0.0,
        hold_s: 0.5,
        frequencies: 1,
        periods: 2,
    };
    let (curve, _) = ramped_relaxation(&mut sample, &cfg, affine);
    let measured = tail_mean(&curve.v);
    let o = sample.oscillation(0.02, 2.0, 1, 2);
    println!(
        "lattice: affine {affine:.1} Pa (bulk k/a {bulk:.1}), relaxation plateau {measured:.1} Pa, G' at {:.2} rad/s {:.1} Pa",
        o.omega_rad_s, o.storage_pa
    );
    // 5 %: the sample's x faces are free, so they carry none of the shear traction the
    // affine field needs there and the beads near them relax (the rheometer's edge
    // effect): measured 3.5 % below k / a at 24 beads across, 1.7 % at 48 (0.8 / (nx - 1),
    // one over the width); the step's ramp and the oscillation's inertia add under 0.1 %.
    for (what, g) in [
        ("relaxation plateau", measured),
        ("G' at 2 rad/s", o.storage_pa),
    ] {
        assert!(
            (g / bulk - 1.0).abs() < 0.05,
            "{what} {g} Pa against k / a = {bulk} Pa"
        );
        // The calibration's ratio against its closed form (k / a over the affine sum).
        let ratio = g / affine;
        assert!(
            (ratio / (bulk / hand) - 1.0).abs() < 0.05,
            "{what}: ratio {ratio} against {}",
            bulk / hand
        );
    }
    assert!(o.measurable, "{o:?}");
}
