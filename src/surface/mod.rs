//! Iso-surfaces of the bead bodies, for offline pictures and mesh export: the paper's
//! offline images fill a volume with a scalar field from the beads and extract its
//! iso-surface with marching cubes.
//!
//! [`splash`] makes each material's surface through splashsurf_lib (an SPH density,
//! marching cubes on sparse subdomains, a volume-keeping smoothing), and [`export`] writes
//! OBJ and PLY files. Our own poly6 [`field`] and [`marching_cubes`] (one face rule, so
//! closed meshes) stay as the reference the tests compare the library's meshes with. Knows nothing of wgpu: the mesh renderer
//! (`render::mesh`) and `springbead export` both take [`SurfaceMesh`] values.

pub mod export;
pub mod field;
pub mod marching_cubes;
pub mod splash;

use std::collections::HashMap;
use std::time::Instant;

use glam::{DVec3, Vec3, Vec3A};

pub use export::{MeshFormat, write_mesh};
pub use field::{Field, FieldSettings};

/// The iso level. The field is normalised so a uniformly filled region reads 1 and empty
/// space 0, and the kernel is symmetric: across a flat boundary of a filled half-space the
/// field passes 0.5 exactly at the boundary. The beads stand for lattice cells centred on
/// them, so that boundary is about half a spacing outside the outermost beads, where the
/// mesh they were placed in runs; 0.5 therefore puts the surface on the body's boundary
/// (within a small fraction of a spacing for curvature radii of many spacings).
pub const ISO_LEVEL: f32 = 0.5;

/// An indexed triangle mesh, wound counter-clockwise seen from outside, with unit normals.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct SurfaceMesh {
    pub positions: Vec<Vec3>,
    pub normals: Vec<Vec3>,
    pub triangles: Vec<[u32; 3]>,
}

impl SurfaceMesh {
    /// The enclosed volume (m³) by the divergence theorem: the sum of the signed volumes
    /// of the tetrahedra from the origin to each triangle (in f64, since the terms cancel).
    pub fn volume_m3(&self) -> f64 {
        self.triangles
            .iter()
            .map(|t| {
                let [a, b, c] = t.map(|i| DVec3::from(self.positions[i as usize]));
                a.dot(b.cross(c)) / 6.0
            })
            .sum()
    }

    /// Edges not shared by exactly two triangles (0 for a closed mesh).
    pub fn open_edges(&self) -> usize {
        let mut count: HashMap<(u32, u32), u32> = HashMap::new();
        for t in &self.triangles {
            for k in 0..3 {
                let (a, b) = (t[k], t[(k + 1) % 3]);
                *count.entry((a.min(b), a.max(b))).or_insert(0) += 1;
            }
        }
        count.values().filter(|&&n| n != 2).count()
    }

    /// Puts every vertex below the floor plane y = `floor_m` onto it, its normal the
    /// floor's (down, out of the body). The triangles stay as they were, so a closed mesh
    /// stays closed: the part of the surface below the floor becomes a flat patch on it
    /// (where the body rests on the floor, its contact), and the volume below the floor is
    /// cut off. A mesh wholly above the floor is left as it is, bit for bit.
    pub fn clip_at_floor(&mut self, floor_m: f32) {
        for (p, n) in self.positions.iter_mut().zip(&mut self.normals) {
            if p.y < floor_m {
                p.y = floor_m;
                *n = Vec3::NEG_Y;
            }
        }
    }

    /// Lower and upper corners of the vertices.
    pub fn bounds(&self) -> Option<(Vec3, Vec3)> {
        let first = *self.positions.first()?;
        Some(
            self.positions
                .iter()
                .fold((first, first), |(lo, hi), p| (lo.min(*p), hi.max(*p))),
        )
    }
}

/// One material's surface and what making it took.
#[derive(Clone, Debug)]
pub struct MaterialSurface {
    pub material: u8,
    pub mesh: SurfaceMesh,
    /// The density field; splashsurf makes it with the marching cubes, counted there.
    pub field_ms: f64,
    pub extract_ms: f64,
    pub smooth_ms: f64,
}

/// The surface of the beads of one material (empty when it has no beads), clipped at
/// `settings.floor_m` where there is a floor.
pub fn material_surface(
    pos: &[Vec3A],
    material: &[u8],
    which: u8,
    spacing_m: f32,
    settings: &FieldSettings,
) -> MaterialSurface {
    let mine: Vec<Vec3A> = pos
        .iter()
        .zip(material)
        .filter(|(_, m)| **m == which)
        .map(|(p, _)| *p)
        .collect();
    let (mesh, extract_ms, smooth_ms) = splash::reconstruct(&mine, spacing_m, settings)
        .unwrap_or_else(|e| {
            log::error!("material {which}: {e}; its surface is left out");
            (SurfaceMesh::default(), 0.0, 0.0)
        });
    MaterialSurface {
        material: which,
        mesh,
        field_ms: 0.0,
        extract_ms,
        smooth_ms,
    }
}

/// The surface of one material's beads by our own poly6 field and marching cubes (the
/// reference for [`material_surface`]).
pub fn own_material_surface(
    pos: &[Vec3A],
    material: &[u8],
    which: u8,
    spacing_m: f32,
    settings: &FieldSettings,
) -> MaterialSurface {
    let t = Instant::now();
    let field = Field::from_beads(pos, material, which, spacing_m, settings);
    let field_ms = t.elapsed().as_secs_f64() * 1e3;
    let t = Instant::now();
    let mut mesh = field
        .map(|f| marching_cubes::extract(&f, ISO_LEVEL))
        .unwrap_or_default();
    if let Some(floor) = settings.floor_m {
        mesh.clip_at_floor(floor);
    }
    MaterialSurface {
        material: which,
        mesh,
        field_ms,
        extract_ms: t.elapsed().as_secs_f64() * 1e3,
        smooth_ms: 0.0,
    }
}

/// One surface per material that has beads, yolk and white apart: each material's field
/// is made from its own beads only.
pub fn surfaces(
    pos: &[Vec3A],
    material: &[u8],
    materials: usize,
    spacing_m: f32,
    settings: &FieldSettings,
) -> Vec<MaterialSurface> {
    (0..materials.min(u8::MAX as usize + 1))
        .map(|m| material_surface(pos, material, m as u8, spacing_m, settings))
        .filter(|s| !s.mesh.triangles.is_empty())
        .collect()
}
