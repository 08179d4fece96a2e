//! A built body as raw little-endian arrays, so other tools (and the peer benchmarks in
//! `benches/peers`) can run the very same beads and springs.
//!
//! Files: `pos.f32` (N x 3), `partner.u32` and `rest.f32` (N x K, bead by bead, slot by
//! slot; an empty slot is `u32::MAX` with rest 0), `material.u8` (N), and `body.json` with
//! the counts, the step's parameters and every material's own connections and constants
//! (doc/formats.md). Its top-level spring constants and mass are material 0's, which the
//! one-material peer benchmarks read.

use std::io::Write as _;
use std::path::Path;

use anyhow::Context as _;
use serde::Serialize;

use crate::scene::Scene;
use crate::sim::Simulation;
use crate::sim::params::Coefficients;

#[derive(Serialize)]
struct RawBody {
    beads: usize,
    /// K, the table's slots per bead: the largest connection count over the materials.
    connections: usize,
    dt_s: f32,
    gravity_m_s2: [f32; 3],
    pressure_n_m: f32,
    cell_m: f32,
    drag_n_s_per_m: f32,
    stiffness_n_per_m: f32,
    damping_n_s_per_m: f32,
    mass_kg: f32,
    floor_height_m: Option<f32>,
    floor_friction: Option<f32>,
    /// The histogram's fixed-point steps per cell and axis (see `model::grid::SPLAT_AXIS`).
    splat_axis: u32,
    materials: Vec<RawMaterial>,
}

/// One material as `body.json` lists it, by its index in `material.u8`.
#[derive(Serialize)]
struct RawMaterial {
    index: usize,
    name: String,
    beads: usize,
    /// Its springs per bead (a bead of it uses this many of its row's K slots at most).
    connections: u32,
    stiffness_n_per_m: f32,
    damping_n_s_per_m: f32,
    strain_threshold: f32,
    mass_kg: f32,
    viscosity_n_s_per_m: f32,
    liquid_pressure_n: f32,
    liquid_near_pressure_n: f32,
    liquid_rest_density: f32,
}

fn write_bytes(dir: &Path, name: &str, bytes: &[u8]) -> anyhow::Result<()> {
    let path = dir.join(name);
    let mut f = std::io::BufWriter::new(
        std::fs::File::create(&path).with_context(|| format!("cannot write {}", path.display()))?,
    );
    f.write_all(bytes)
        .with_context(|| format!("cannot write {}", path.display()))?;
    f.flush()?;
    Ok(())
}

/// Writes the simulation's current beads, springs and parameters into `dir`; `scene` (the
/// one `sim` was made for) names the materials and their connections.
pub fn write(dir: &Path, sim: &Simulation, scene: &Scene) -> anyhow::Result<()> {
    let n = sim.beads();
    let t = sim.table();
    let pos: Vec<f32> = sim.state.pos.iter().flat_map(|p| p.to_array()).collect();
    let mut partner = Vec::with_capacity(n * t.width);
    let mut rest = Vec::with_capacity(n * t.width);
    for i in 0..n {
        for s in 0..t.width {
            let k = t.slot(i, s);
            partner.push(t.partner[k]);
            rest.push(t.rest_m[k]);
        }
    }
    write_bytes(dir, "pos.f32", bytemuck::cast_slice(&pos))?;
    write_bytes(dir, "partner.u32", bytemuck::cast_slice(&partner))?;
    write_bytes(dir, "rest.f32", bytemuck::cast_slice(&rest))?;
    write_bytes(dir, "material.u8", &sim.material)?;
    let p = &sim.params;
    let c = Coefficients::new(p);
    let mut beads = vec![0usize; scene.materials.len()];
    for &m in &sim.material {
        if let Some(b) = beads.get_mut(m as usize) {
            *b += 1;
        }
    }
    let materials = scene
        .materials
        .iter()
        .zip(&p.materials)
        .enumerate()
        .map(|(index, (m, mp))| RawMaterial {
            index,
            name: m.name.clone(),
            beads: beads[index],
            connections: m.connections,
            stiffness_n_per_m: mp.stiffness_n_per_m,
            damping_n_s_per_m: mp.damping_n_s_per_m,
            strain_threshold: mp.strain_threshold,
            mass_kg: mp.mass_kg,
            viscosity_n_s_per_m: mp.viscosity_n_s_per_m,
            liquid_pressure_n: mp.liquid_pressure_n,
            liquid_near_pressure_n: mp.liquid_near_pressure_n,
            liquid_rest_density: mp.liquid_rest_density,
        })
        .collect();
    let meta = RawBody {
        beads: n,
        connections: t.width,
        dt_s: p.dt_s,
        gravity_m_s2: p.gravity_m_s2.to_array(),
        pressure_n_m: p.pressure_n_m,
        cell_m: p.cell_m,
        drag_n_s_per_m: p.drag_n_s_per_m,
        stiffness_n_per_m: c.pair[0][0].stiffness,
        damping_n_s_per_m: c.pair[0][0].damping,
        mass_kg: c.mass[0],
        floor_height_m: p.floor.map(|f| f.height_m),
        floor_friction: p.floor.map(|f| f.friction),
        splat_axis: crate::model::grid::SPLAT_AXIS,
        materials,
    };
    write_bytes(
        dir,
        "body.json",
        serde_json::to_string_pretty(&meta)?.as_bytes(),
    )
}
