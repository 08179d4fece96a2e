//! The fused fast path against the plain stages: the same state, bit for bit.

use glam::Vec3A;
use springbead::body;
use springbead::scene::registry;
use springbead::session::push_velocity;
use springbead::sim::cpu::test_knobs::{self, FusedKernel};
use springbead::sim::{IntegratorKind, Params, Simulation};

/// Runs both paths side by side with both Euler methods; returns the springs cut (the last
/// method's), so a test can check the run did cut.
fn compare(scene_name: &str, beads: u32, steps: u64, tweak: impl Fn(&mut Params, &[Vec3A])) -> u64 {
    compare_with(scene_name, beads, steps, None, false, tweak)
}

/// [`compare`] with the fused step's kernel picked (None: the widest this CPU runs), and
/// with `unpackable` one spring's rest length nudged off the half floats, so that the
/// sixteen-lane kernel reads the table itself rather than its packed copy.
fn compare_with(
    scene_name: &str,
    beads: u32,
    steps: u64,
    kernel: Option<FusedKernel>,
    unpackable: bool,
    tweak: impl Fn(&mut Params, &[Vec3A]),
) -> u64 {
    let mut cut = 0;
    let mut scene = registry::scene(scene_name).expect("scene");
    scene.beads = beads;
    let mut b = body::build(&scene).expect("builds");
    if unpackable {
        let t = &mut b.table;
        let a = t.row(5).find(|&a| t.partner[a] != body::NO_PARTNER);
        let a = a.expect("bead 5 has a spring");
        let j = t.partner[a] as usize;
        let back = t.row(j).find(|&q| t.partner[q] == 5).expect("mirrored");
        let r = t.rest_m[a] * (1.0 + 1e-6);
        (t.rest_m[a], t.rest_m[back]) = (r, r);
    }
    let mut p = Params::from_scene(&scene, &b);
    tweak(&mut p, &b.positions);
    for kind in [
        IntegratorKind::ExplicitEuler,
        IntegratorKind::SymplecticEuler,
    ] {
        let mut plain = Simulation::new(&b, p, kind).expect("valid");
        plain.fused = false;
        let mut fused = Simulation::new(&b, p, kind).expect("valid");
        assert!(fused.fused);
        if let Some(k) = kernel {
            fused.fused_kernel = k;
        }
        // The bunny's table packs (its rest lengths are rounded to half floats): where the
        // kernel reads the packing, it must be what this test compares.
        let packs = !unpackable
            && fused.fused_kernel.reads_packed(fused.one_material())
            && (kernel.is_some() || test_knobs::packed_kernel_runs(fused.one_material()));
        for s in 0..steps {
            plain.step();
            fused.step();
            assert_eq!(fused.fused_table_packed(), packs, "packed at step {s}");
            // Bits, not float equality: a zero's sign must match too.
            let bits = |v: Vec3A| v.to_array().map(f32::to_bits);
            let differ = (0..plain.beads())
                .filter(|&i| {
                    bits(plain.state.pos[i]) != bits(fused.state.pos[i])
                        || bits(plain.state.vel[i]) != bits(fused.state.vel[i])
                })
                .count();
            let worst = (0..plain.beads())
                .map(|i| {
                    (plain.state.pos[i] - fused.state.pos[i])
                        .abs()
                        .max_element()
                })
                .fold(0.0f32, f32::max);
            assert_eq!(
                differ, 0,
                "{scene_name} {kind}: {differ} beads differ at step {s} (worst {worst:e} m)"
            );
        }
        assert_eq!(plain.state, fused.state);
        assert_eq!(plain.table(), fused.table());
        if packs && fused.springs_cut as usize * 4 > b.table.alive() {
            // Over a quarter of the springs cut: the packing was made again (at an eighth)
            // without their slots, and the pass reads fewer.
            let (read, held) = fused.fused_packed_reads().expect("packed");
            assert!(
                read < held,
                "{scene_name} {kind}: reads {read} of {held} slots"
            );
        }
        assert_eq!(plain.springs_cut, fused.springs_cut);
        assert!(plain.finite());
        cut = fused.springs_cut;
    }
    cut
}

#[test]
fn fused_equals_plain_on_the_bunny_poked_by_the_sphere() {
    // 1000 steps with the sphere driven in, so strain cutting happens on both paths.
    let cut = compare("bunny", 6000, 1000, |p, pos| {
        let s = p.sphere.as_mut().expect("sphere");
        s.velocity_m_per_s = push_velocity(s.center_m, pos, 1.0);
    });
    assert!(cut > 0, "the sphere should tear springs");
}

#[test]
fn fused_equals_plain_on_the_egg_with_two_materials_and_melting() {
    let cut = compare("egg", 6000, 1000, |p, _| p.melt_rate_per_s = 0.5);
    assert!(cut > 0, "melting should cut springs");
}

#[test]
fn fused_equals_plain_on_the_bunny_melting_with_a_ragged_last_group() {
    // One material: the fastest kernel this CPU runs (sixteen AVX-512 lanes, or eight AVX2
    // with the bead pass in sixteen),
    // with melting and strain cutting writing the table; 6003 beads leave a last chunk that
    // ends in a group of three, taken by the scalar rows.
    eprintln!("fused kernel: {}", FusedKernel::best(true).name());
    let cut = compare("bunny", 6003, 600, |p, pos| {
        p.melt_rate_per_s = 0.5;
        let s = p.sphere.as_mut().expect("sphere");
        s.velocity_m_per_s = push_velocity(s.center_m, pos, 1.0);
    });
    assert!(cut > 100, "the run should melt and tear springs, cut {cut}");
}

#[test]
fn fused_equals_plain_on_the_bunny_melting_fast_through_repackings() {
    // Most springs melt, so the packed table is made again several times over the run,
    // each time leaving the melted springs' slots out (checked in `compare_with`).
    let cut = compare("bunny", 3000, 600, |p, _| p.melt_rate_per_s = 6.0);
    assert!(cut > 12_000, "the run should melt most springs, cut {cut}");
}

#[test]
fn the_widest_kernel_on_a_table_that_does_not_pack_equals_plain() {
    // Where a kernel reads the packed table (AVX-512 VBMI, two AVX2 halves), it takes the packed
    // copy; this one makes the table unpackable, so the sixteen-lane kernel that reads the
    // table's own rows is compared too (on other CPUs it is the widest kernel anyway).
    let cut = compare_with("bunny", 4001, 300, None, true, |p, pos| {
        p.melt_rate_per_s = 2.0;
        let s = p.sphere.as_mut().expect("sphere");
        s.velocity_m_per_s = push_velocity(s.center_m, pos, 2.0);
    });
    assert!(cut > 100, "the run should cut springs, cut {cut}");
}

#[test]
fn every_fused_kernel_this_cpu_runs_equals_plain() {
    // The widest kernel is tested above; here each narrower one this CPU runs (a chunk's
    // last beads fall to them anyway, but only a few), with melting and strain cutting.
    let kernels: Vec<_> = FusedKernel::ALL
        .into_iter()
        .filter(|&k| k.runs(true) && k != FusedKernel::best(true))
        .collect();
    eprintln!("narrower kernels on this CPU: {kernels:?}");
    assert!(kernels.contains(&FusedKernel::Scalar));
    for k in kernels {
        let cut = compare_with("bunny", 4001, 300, Some(k), false, |p, pos| {
            p.melt_rate_per_s = 2.0;
            let s = p.sphere.as_mut().expect("sphere");
            s.velocity_m_per_s = push_velocity(s.center_m, pos, 2.0);
        });
        assert!(
            cut > 100,
            "{}: the run should cut springs, cut {cut}",
            k.name()
        );
    }
}

#[test]
fn the_sixteen_lane_kernels_in_portable_lanes_equal_plain_on_every_cpu() {
    // The sixteen-lane spring and bead passes, in portable lanes (one scalar operation a
    // lane), so their logic is tested on CPUs without sixteen-lane registers: reading the
    // packed table (asserted in `compare_with`) and the table itself, with melting, tearing
    // and a ragged last group. Where the CPU has them, the AVX-512 and two-AVX2-halves
    // kernels run the same logic (above, as the widest kernel, or in the loop over kernels).
    for unpackable in [false, true] {
        let cut = compare_with(
            "bunny",
            4003,
            300,
            Some(FusedKernel::Portable16),
            unpackable,
            |p, pos| {
                p.melt_rate_per_s = 2.0;
                let s = p.sphere.as_mut().expect("sphere");
                s.velocity_m_per_s = push_velocity(s.center_m, pos, 2.0);
            },
        );
        assert!(cut > 100, "unpackable {unpackable}: cut {cut}");
    }
}

#[test]
fn the_scalar_rows_equal_plain_on_two_materials() {
    // Two materials take the four SSE lanes; the scalar rows, picked here, read each
    // partner's material one bead at a time.
    let cut = compare_with(
        "egg",
        3001,
        300,
        Some(FusedKernel::Scalar),
        false,
        |p, _| p.melt_rate_per_s = 2.0,
    );
    assert!(cut > 0, "melting should cut springs");
}

/// Every liquid term on, over melting springs: the cell pressure's state equation at the
/// body's density, the viscosity (`yolk`, the second material where there is one, half as
/// viscous), and the pair pressure at the body's kernel density.
fn liquid(p: &mut Params, pos: &[Vec3A]) {
    let mut h = springbead::sim::cpu::Histogram::default();
    h.update(pos, p.cell_m);
    let (s1, s2) = h.counts.iter().fold((0.0f64, 0.0f64), |(a, b), &c| {
        let rho = c as f64 / springbead::model::grid::SPLAT_ONE as f64;
        (a + rho, b + rho * rho)
    });
    p.rest_density = (s2 / s1) as f32;
    let d = test_knobs::LiquidPairs::densities_at(pos, p.cell_m);
    let rest = d.iter().map(|d| d[0] as f64).sum::<f64>() / d.len() as f64;
    for (k, m) in p.materials.iter_mut().enumerate() {
        m.viscosity_n_s_per_m = if k == 0 { 0.05 } else { 0.025 };
        m.liquid_pressure_n = 2.0;
        m.liquid_near_pressure_n = 2.0;
        m.liquid_rest_density = rest as f32;
    }
    p.melt_rate_per_s = 2.0;
    assert!(p.has_viscosity() && p.has_liquid_pairs() && p.rest_density > 1.0);
}

#[test]
fn fused_equals_plain_with_every_liquid_term_on_the_melting_bunny() {
    // One material: the widest kernel's spring and bead passes, the bead pass sampling the
    // cells' flow beside the gradient and adding the pair forces; 4003 beads leave a ragged
    // last chunk and group.
    let cut = compare("bunny", 4003, 400, liquid);
    assert!(cut > 100, "the run should melt springs, cut {cut}");
}

#[test]
fn every_fused_kernel_this_cpu_runs_equals_plain_with_every_liquid_term() {
    let kernels: Vec<_> = FusedKernel::ALL
        .into_iter()
        .filter(|&k| k.runs(true) && k != FusedKernel::best(true))
        .chain([FusedKernel::Portable16])
        .collect();
    for k in kernels {
        let cut = compare_with("bunny", 2001, 200, Some(k), false, liquid);
        assert!(
            cut > 10,
            "{}: the run should melt springs, cut {cut}",
            k.name()
        );
    }
}

#[test]
fn fused_equals_plain_with_every_liquid_term_on_the_egg_with_two_materials() {
    // Two materials (two viscosities): the four SSE lanes' spring pass and the scalar bead
    // pass, with strain cutting.
    let cut = compare("egg", 3001, 400, liquid);
    assert!(cut > 0, "melting should cut springs");
}

#[test]
fn the_packed_table_follows_the_changes_made_between_steps() {
    // The fast path keeps a packed copy of the table; every change made to the table from
    // outside the step must reach it: cuts near a point, a slot emptied through
    // `table_mut`, steps by a kernel that cuts the table alone, and a reset.
    let mut scene = registry::scene("bunny").expect("scene");
    scene.beads = 4003;
    let b = body::build(&scene).expect("builds");
    let mut p = Params::from_scene(&scene, &b);
    let centre = b.positions.iter().fold(Vec3A::ZERO, |a, x| a + *x) / b.positions.len() as f32;
    let s = p.sphere.as_mut().expect("sphere");
    s.velocity_m_per_s = (centre - s.center_m).normalize() * 2.0;
    p.melt_rate_per_s = 1.0; // springs melt every few steps, whichever kernel runs
    let kind = IntegratorKind::ExplicitEuler;
    let mut plain = Simulation::new(&b, p, kind).expect("valid");
    plain.fused = false;
    let mut fused = Simulation::new(&b, p, kind).expect("valid");
    let packs = test_knobs::packed_kernel_runs(true);
    eprintln!("packed kernel on this CPU: {packs}");
    let mut cut_before_avx2 = 0;
    for step in 0..400 {
        match step {
            100 => {
                for sim in [&mut plain, &mut fused] {
                    assert!(sim.cut_springs_near(centre, 0.02) > 0);
                }
            }
            150 => fused.fused_kernel = FusedKernel::Avx2x8,
            200 => fused.fused_kernel = FusedKernel::best(true),
            250 => {
                for sim in [&mut plain, &mut fused] {
                    // Empty both slots of bead 7's first alive spring.
                    let t = sim.table_mut();
                    let a = t.row(7).find(|&a| t.partner[a] != body::NO_PARTNER);
                    let a = a.expect("bead 7 has a spring");
                    let j = t.partner[a] as usize;
                    let b = t.row(j).find(|&b| t.partner[b] == 7).expect("mirrored");
                    (t.partner[a], t.partner[b]) = (body::NO_PARTNER, body::NO_PARTNER);
                }
            }
            300 => {
                assert!(plain.springs_cut > 0, "the sphere and the cuts cut springs");
                plain.reset();
                fused.reset();
            }
            _ => {}
        }
        if step == 150 {
            cut_before_avx2 = fused.springs_cut;
        }
        if step == 200 {
            assert!(
                fused.springs_cut > cut_before_avx2,
                "the AVX2 kernel cut springs while it ran"
            );
        }
        plain.step();
        fused.step();
        let bits = |s: &Simulation| -> Vec<[u32; 3]> {
            (s.state.pos.iter().chain(&s.state.vel))
                .map(|v| v.to_array().map(f32::to_bits))
                .collect()
        };
        assert!(
            bits(&plain) == bits(&fused) && plain.table() == fused.table(),
            "the paths part at step {step}"
        );
        if step == 120 {
            assert_eq!(fused.fused_table_packed(), packs);
        }
    }
    assert!(plain.finite());
}
