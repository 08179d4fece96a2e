//! The bead builder: from a scene's shapes to beads, one random chain per material (alpha
//! springs) and random cross-links (beta springs), renumbered along a Morton curve.
//!
//! Knows nothing of the solver or of rendering; its output is a [`Body`].

pub(crate) mod bead_grid;
pub(crate) mod beta_links;
pub mod mesh;
pub(crate) mod morton_order;
pub mod placement;
pub(crate) mod random_chain;
pub mod units;

use std::time::Instant;

use glam::{Vec3, Vec3A};
use rand::SeedableRng as _;
use rand_chacha::ChaCha8Rng;
use serde::Serialize;

pub use crate::model::{NO_PARTNER, NeighborTable, slot_index};
use crate::scene::{MaterialDesc, Scene, SceneError, ShapeDesc};
use mesh::{InsideTester, MeshError, TriMesh};
use placement::Solid;

#[derive(Debug, thiserror::Error)]
pub enum BuildError {
    #[error(transparent)]
    Scene(#[from] SceneError),
    #[error(transparent)]
    Mesh(#[from] MeshError),
    #[error("{origin}: could not place {beads} beads inside the bodies: {reason}")]
    Placement {
        origin: String,
        beads: u32,
        reason: placement::PlacementError,
    },
}

/// Per-material line of the build report.
#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct MaterialReport {
    pub name: String,
    pub beads: usize,
    pub connections_target: u32,
    pub connections_mean: f64,
}

/// What the builder made, as `springbead build --json` prints it.
#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct BuildReport {
    pub beads: usize,
    pub alpha_springs: usize,
    pub beta_springs: usize,
    pub chains: usize,
    pub chain_jumps: usize,
    pub connections_mean: f64,
    pub connections_min: u32,
    pub connections_max: u32,
    pub bead_spacing_m: f32,
    pub materials: Vec<MaterialReport>,
    pub build_ms: f64,
    /// What the builder could not do as asked (each also logged as a warning), e.g. a
    /// material whose beads reached too few of their connections.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub warnings: Vec<String>,
}

/// A material whose volumetric beads reach on average less than this share of their
/// connection count gets a warning in the build report.
pub const CONNECTIONS_WARNING_SHARE: f64 = 0.9;

/// A built bead body, ready for a solver.
#[derive(Clone, Debug)]
pub struct Body {
    /// Rest positions, m (w lane unused).
    pub positions: Vec<Vec3A>,
    /// Index into `materials` per bead.
    pub material: Vec<u8>,
    pub table: NeighborTable,
    /// The first `alpha_count[i]` slots of row i are alpha (chain) springs; the beta slots
    /// after them are in their partners' order.
    pub alpha_count: Vec<u8>,
    /// Index of each bead before the Morton renumbering (the order the builder made them).
    pub original_id: Vec<u32>,
    pub materials: Vec<MaterialDesc>,
    /// Mean distance between neighbouring beads, m.
    pub spacing_m: f32,
    /// The volume each bead stands for, m³ (materials in physical units scale with it:
    /// [`units`]). A body of chains only has none of its own: its spacing cubed.
    pub bead_volume_m3: f64,
    pub report: BuildReport,
}

/// Loads the solid of a body description, in world coordinates.
pub fn solid(scene: &Scene, shape: &ShapeDesc, center: Vec3) -> Result<Option<Solid>, BuildError> {
    Ok(Some(match shape {
        ShapeDesc::Mesh { path, size_m } => {
            let (file, bytes) = scene.mesh_source(path)?;
            let mut m = TriMesh::from_obj_bytes(&bytes, &file)?;
            // The text is not needed beside the inside tester.
            drop(bytes);
            // Loading refused meshes without extent or volume, so the fit is to `size_m`.
            m.fit(*size_m, center);
            let tester = InsideTester::new(&m);
            Solid::Mesh(Box::new((m, tester)))
        }
        ShapeDesc::Sphere { radius_m } => Solid::Sphere {
            center,
            radius: *radius_m,
        },
        ShapeDesc::Ellipsoid { radii_m } => Solid::Ellipsoid {
            center,
            radii: Vec3::from(*radii_m),
        },
        ShapeDesc::Box { half_extents_m } => Solid::Box {
            center,
            half: Vec3::from(*half_extents_m),
        },
        ShapeDesc::Chain { .. } => return Ok(None),
    }))
}

/// Radius (in spacings) within which the chain walk looks for its next bead.
const CHAIN_STEP_SPACINGS: f32 = 1.75;

/// Builds of this many beads or more take seconds, the largest minutes: they log each
/// phase with its time at info level and show the progress of the long ones (a bar on a
/// terminal, else a line every few seconds). Smaller builds log their phases at debug level.
pub const REPORTED_BUILD_BEADS: usize = 100_000;

/// The level a build's (or a phase's) progress of `beads` beads is logged at: info from
/// [`REPORTED_BUILD_BEADS`] on, else debug.
fn report_level(beads: usize) -> log::Level {
    if beads >= REPORTED_BUILD_BEADS {
        log::Level::Info
    } else {
        log::Level::Debug
    }
}

/// The phases of one build: each logged with its time when it ends.
struct Phases<'a> {
    origin: &'a str,
    level: log::Level,
    since: Instant,
}

impl Phases<'_> {
    fn level(&self) -> log::Level {
        self.level
    }

    /// Logs the phase that ends now, `what` saying what it made.
    fn done(&mut self, what: std::fmt::Arguments<'_>) {
        log::log!(
            self.level(),
            "{}: {what} in {:.2} s",
            self.origin,
            self.since.elapsed().as_secs_f64()
        );
        self.since = Instant::now();
    }

    /// The progress of a long phase of `total` beads (none for a small build).
    fn progress(&self, what: &str, total: usize) -> Ticker {
        Ticker {
            progress: (self.level == log::Level::Info)
                .then(|| crate::output::Progress::new(what, total as u64)),
            pending: 0,
        }
    }
}

/// A phase's progress, counted one bead at a time and passed on in batches, so that
/// counting costs nothing next to the work per bead.
pub(crate) struct Ticker {
    progress: Option<crate::output::Progress>,
    pending: u64,
}

impl Ticker {
    const BATCH: u64 = 4096;

    pub(crate) fn tick(&mut self) {
        self.pending += 1;
        if self.pending == Self::BATCH {
            if let Some(p) = &mut self.progress {
                p.inc(Self::BATCH);
            }
            self.pending = 0;
        }
    }
}

/// Builds the bead body of a scene. The same scene and seed give the same body.
pub fn build(scene: &Scene) -> Result<Body, BuildError> {
    let start = Instant::now();
    let mut rng = ChaCha8Rng::seed_from_u64(scene.seed);
    let has_volume = scene
        .bodies
        .iter()
        .any(|b| !matches!(b.shape, ShapeDesc::Chain { .. }));
    let chain_beads: usize = scene
        .bodies
        .iter()
        .map(|b| match b.shape {
            ShapeDesc::Chain { beads, .. } => beads as usize,
            _ => 0,
        })
        .sum();
    let asked = chain_beads + if has_volume { scene.beads as usize } else { 0 };
    let mut phases = Phases {
        origin: &scene.origin,
        level: report_level(asked),
        since: start,
    };
    log::log!(phases.level(), "{}: building {asked} beads", scene.origin);

    // Volumetric bodies share one lattice; the later body owns overlapping beads.
    let mut solids = Vec::new();
    let mut solid_material = Vec::new();
    for b in &scene.bodies {
        let center = Vec3::from(b.center_m);
        if let Some(s) = solid(scene, &b.shape, center)? {
            solids.push(s);
            solid_material.push(scene.material_index(&b.material).unwrap_or(0) as u8);
        }
    }
    if scene
        .bodies
        .iter()
        .any(|b| matches!(b.shape, ShapeDesc::Mesh { .. }))
    {
        phases.done(format_args!("loaded the meshes"));
    }
    let mut positions = Vec::new();
    let mut material = Vec::new();
    let mut spacing = f32::INFINITY;
    let mut bead_volume = f64::NAN;
    if !solids.is_empty() {
        let placed =
            placement::fill(&solids, scene.beads as usize, scene.seed).map_err(|reason| {
                BuildError::Placement {
                    origin: scene.origin.clone(),
                    beads: scene.beads,
                    reason,
                }
            })?;
        positions = placed.positions;
        material = placed
            .owner
            .iter()
            .map(|&o| solid_material[o as usize])
            .collect();
        spacing = placed.spacing_m;
        bead_volume = placed.bead_volume_m3;
        phases.done(format_args!(
            "placed {} beads {spacing:.3e} m apart",
            positions.len()
        ));
    }
    // The lattice's spacing sizes the neighbour searches among the lattice beads (a chain's
    // own spacing, which may be far smaller, would make their grid absurdly fine).
    let lattice_spacing = if spacing.is_finite() { spacing } else { 1.0 };
    let volumetric = positions.len();
    // Straight chains come after the lattice beads, in chain order.
    let mut straight_chains = Vec::new();
    for b in &scene.bodies {
        if let ShapeDesc::Chain { beads, spacing_m } = b.shape {
            let first = positions.len();
            let c = Vec3A::from(b.center_m);
            for k in 0..beads {
                let x = (k as f32 - (beads - 1) as f32 * 0.5) * spacing_m;
                positions.push(c + Vec3A::new(x, 0.0, 0.0));
                material.push(scene.material_index(&b.material).unwrap_or(0) as u8);
            }
            straight_chains.push(first..positions.len());
            spacing = spacing.min(spacing_m);
        }
    }

    let n = positions.len();
    let target: Vec<u8> = material
        .iter()
        .map(|&m| scene.materials[m as usize].connections as u8)
        .collect();
    let width = target.iter().copied().max().unwrap_or(2).max(2) as usize;
    let mut links = beta_links::Links::new(n, width);

    let grid = bead_grid::BeadGrid::new(&positions[..volumetric], lattice_spacing);
    let mut chains = straight_chains.len();
    let mut jumps = 0;
    let mut ticker = phases.progress("chain walk (beads)", volumetric);
    for m in 0..scene.materials.len() {
        let members: Vec<u32> = (0..volumetric as u32)
            .filter(|&i| material[i as usize] == m as u8)
            .collect();
        if members.is_empty() {
            continue;
        }
        let chain = random_chain::walk(
            &positions[..volumetric],
            &grid,
            &members,
            CHAIN_STEP_SPACINGS * lattice_spacing,
            &mut rng,
            &mut ticker,
        );
        for w in chain.order.windows(2) {
            links.link(w[0], w[1]);
        }
        chains += 1;
        jumps += chain.jumps;
    }
    for range in &straight_chains {
        for i in range.start..range.end - 1 {
            links.link(i as u32, i as u32 + 1);
        }
    }
    drop(ticker);
    let alpha_count = links.degree.clone();
    let alpha_springs = alpha_count.iter().map(|&a| a as usize).sum::<usize>() / 2;
    phases.done(format_args!(
        "walked {chains} chains ({jumps} jumps, {alpha_springs} alpha springs)"
    ));
    // Straight chains keep only their alpha springs.
    let mut beta_target = target.clone();
    for range in &straight_chains {
        for i in range.clone() {
            beta_target[i] = alpha_count[i];
        }
    }
    let beta_springs = beta_links::add(
        &positions[..volumetric],
        &grid,
        &mut links,
        &beta_target[..volumetric],
        scene.link_radius_spacings * lattice_spacing,
        &mut rng,
        &mut phases.progress("beta links (beads)", volumetric),
    );
    phases.done(format_args!("linked {beta_springs} beta springs"));

    // Renumber along a Morton curve: order[new] = old.
    let order = morton_order::order(&positions);
    let mut new_of_old = vec![0u32; n];
    for (new, &old) in order.iter().enumerate() {
        new_of_old[old as usize] = new as u32;
    }
    let mut table = NeighborTable::new(n, width);
    let mut row = Vec::with_capacity(width);
    for (new, &old) in order.iter().enumerate() {
        let old = old as usize;
        row.clear();
        row.extend(links.row(old).iter().map(|&j| new_of_old[j as usize]));
        // The beta slots in their partners' order. The spring kernels take one slot of
        // sixteen neighbouring beads at a time, so a slot's partners then lie close
        // together, and each slot's a little further on than the one before: that shortens
        // the fused step of large bodies, whose partners no longer fit in the cache
        // (measured in doc/decisions.md).
        row[alpha_count[old] as usize..].sort_unstable();
        for (s, &j) in row.iter().enumerate() {
            let slot = table.slot(new, s);
            table.partner[slot] = j;
            table.rest_m[slot] = positions[old].distance(positions[order[j as usize] as usize]);
        }
    }
    // The rest lengths of beads placed at random are rounded to half floats, so the fast
    // path's packed table holds them (a change far below the placement's own randomness).
    // A straight chain's springs start exactly at rest, which the analytic tests measure
    // against: its rest lengths stay as they are (and its table is not packed).
    if straight_chains.is_empty() {
        table.round_rest_lengths();
    }
    phases.done(format_args!(
        "renumbered the beads along a Morton curve and made the spring table"
    ));
    let degree: Vec<u8> = order.iter().map(|&o| links.degree[o as usize]).collect();
    let body_positions: Vec<Vec3A> = order.iter().map(|&o| positions[o as usize]).collect();
    let body_material: Vec<u8> = order.iter().map(|&o| material[o as usize]).collect();
    let body_alpha: Vec<u8> = order.iter().map(|&o| alpha_count[o as usize]).collect();

    let materials_report: Vec<MaterialReport> = scene
        .materials
        .iter()
        .enumerate()
        .map(|(m, desc)| {
            let degs: Vec<u32> = (0..n)
                .filter(|&i| body_material[i] == m as u8)
                .map(|i| degree[i] as u32)
                .collect();
            MaterialReport {
                name: desc.name.clone(),
                beads: degs.len(),
                connections_target: desc.connections,
                connections_mean: mean(&degs),
            }
        })
        .collect();
    let warnings = connection_warnings(
        scene,
        &material[..volumetric],
        &links.degree[..volumetric],
        lattice_spacing,
    );
    for w in &warnings {
        log::warn!("{w}");
    }
    let all: Vec<u32> = degree.iter().map(|&d| d as u32).collect();
    let report = BuildReport {
        beads: n,
        alpha_springs,
        beta_springs,
        chains,
        chain_jumps: jumps,
        connections_mean: mean(&all),
        connections_min: all.iter().copied().min().unwrap_or(0),
        connections_max: all.iter().copied().max().unwrap_or(0),
        bead_spacing_m: spacing,
        materials: materials_report,
        build_ms: start.elapsed().as_secs_f64() * 1e3,
        warnings,
    };
    Ok(Body {
        positions: body_positions,
        material: body_material,
        table,
        alpha_count: body_alpha,
        original_id: order,
        materials: scene.materials.clone(),
        spacing_m: spacing,
        bead_volume_m3: if bead_volume.is_finite() {
            bead_volume
        } else {
            (spacing as f64).powi(3)
        },
        report,
    })
}

/// One warning per material whose lattice beads (straight chains keep only their alpha
/// springs by design) reach on average less than [`CONNECTIONS_WARNING_SHARE`] of the
/// material's connection count: the beads have too few neighbours within the link radius,
/// as in a slab thinner than a few spacings.
fn connection_warnings(scene: &Scene, material: &[u8], degree: &[u8], spacing: f32) -> Vec<String> {
    let mut out = Vec::new();
    for (m, desc) in scene.materials.iter().enumerate() {
        let degs: Vec<u32> = material
            .iter()
            .zip(degree)
            .filter(|(k, _)| **k == m as u8)
            .map(|(_, &d)| d as u32)
            .collect();
        if degs.is_empty() {
            continue;
        }
        let reached = mean(&degs);
        let target = desc.connections as f64;
        if reached < CONNECTIONS_WARNING_SHARE * target {
            out.push(format!(
                "{}: material `{}` reached {reached:.2} connections per bead on average of its target {} (materials[{m}].connections); its beads have too few neighbours within link_radius_spacings = {} ({:.3e} m): the shape may be too thin for this bead count, or ask for fewer connections",
                scene.origin,
                desc.name,
                desc.connections,
                scene.link_radius_spacings,
                scene.link_radius_spacings * spacing
            ));
        }
    }
    out
}

fn mean(v: &[u32]) -> f64 {
    if v.is_empty() {
        0.0
    } else {
        v.iter().map(|&x| x as f64).sum::<f64>() / v.len() as f64
    }
}
