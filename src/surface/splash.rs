//! One material's surface through splashsurf_lib (Löschner et al. 2023, the SPlisHSPlasH
//! group's surface reconstruction): an SPH density of the beads, marching cubes on sparse
//! subdomains, then a volume-keeping smoothing of the mesh.
//!
//! The beads stand for lattice cells of one bead spacing h, so each is given the particle
//! volume h³ (a particle radius of h·(3/4π)^⅓): the density reads 1 inside a body at rest,
//! and [`super::ISO_LEVEL`] puts the surface on the body's boundary as for our own field.
//!
//! The reconstruction runs on one thread: on several, the library's density sums and its
//! marching cubes' vertex order depend on the thread count. The mesh is then put in one
//! order (vertices by position, triangles by their vertices) and smoothed in parallel, one
//! vertex per task; its vertex normals are summed on one thread (the library's parallel
//! sum adds per-thread partial sums in the order the threads ran: last bits that changed
//! with the thread count and the schedule), so the result is the same bit for bit whatever
//! the thread count.
//!
//! The smoothing is the library's Laplacian (each vertex moves halfway to its neighbours'
//! mean), which evens out marching cubes' slivers and the bead-scale bumps but shrinks the
//! body; the volume is then restored by moving every vertex along its normal by the same
//! distance (the lost volume over the area), so the smoothed mesh holds the reconstructed
//! volume.
//!
//! With a floor ([`FieldSettings::floor_m`]), the vertices below it are then put onto it
//! (see [`super::SurfaceMesh::clip_at_floor`]).

use glam::{Vec3, Vec3A};
use splashsurf_lib::mesh::{Mesh3d as _, TriMesh3d};
use splashsurf_lib::nalgebra::Vector3;

use super::{FieldSettings, SurfaceMesh};

/// How far each smoothing round moves a vertex towards its neighbours' mean.
const SMOOTHING_BETA: f32 = 0.5;
/// The density (of the rest density) on the surface: the library's default. With the
/// default kernel (three bead spacings) it holds a bead ball's volume within 2 %, where 0.5
/// gives 5 % more.
pub const SPLASH_ISO_LEVEL: f32 = 0.6;

/// The surface of the beads at `points` (a body of bead spacing `spacing_m`) and the ms of
/// the reconstruction (field and marching cubes together) and of the smoothing.
pub fn reconstruct(
    points: &[Vec3A],
    spacing_m: f32,
    settings: &FieldSettings,
) -> Result<(SurfaceMesh, f64, f64), String> {
    let positions: Vec<Vector3<f32>> = points
        .iter()
        .filter(|p| p.is_finite())
        .map(|p| Vector3::new(p.x, p.y, p.z))
        .collect();
    if positions.is_empty() {
        return Ok((SurfaceMesh::default(), 0.0, 0.0));
    }
    let h = spacing_m.max(1e-9);
    let radius = h * (3.0 / (4.0 * std::f32::consts::PI)).cbrt();
    let mut params = splashsurf_lib::Parameters::new(
        radius,
        settings.radius_spacings * h,
        settings.cell_spacings * h,
    );
    params.rest_density = 1.0;
    params.iso_surface_threshold = SPLASH_ISO_LEVEL;
    params.enable_multi_threading = false;
    let t = std::time::Instant::now();
    let made = splashsurf_lib::reconstruct_surface::<i64, f32>(&positions, &params)
        .map_err(|e| format!("surface reconstruction: {e:#}"))?;
    let reconstruct_ms = t.elapsed().as_secs_f64() * 1e3;
    let t = std::time::Instant::now();
    let mut mesh = canonical(made.mesh);
    if settings.smoothing_iterations > 0 {
        let before = volume(&mesh);
        let connectivity = mesh.vertex_vertex_connectivity();
        let ones = vec![1.0f32; mesh.vertices.len()];
        splashsurf_lib::postprocessing::par_laplacian_smoothing_inplace(
            &mut mesh,
            &connectivity,
            settings.smoothing_iterations,
            SMOOTHING_BETA,
            &ones,
        );
        // Two rounds of the first-order correction leave well under 0.1 % of the loss.
        for _ in 0..2 {
            let normals = mesh.vertex_normals();
            let area = area(&mesh);
            if area > 0.0 {
                let d = ((before - volume(&mesh)) / area) as f32;
                for (v, n) in mesh.vertices.iter_mut().zip(&normals) {
                    *v += n.into_inner() * d;
                }
            }
        }
    }
    if let Some(floor) = settings.floor_m {
        // Onto the floor, before the normals: they then follow the flattened underside.
        for v in &mut mesh.vertices {
            v.y = v.y.max(floor);
        }
    }
    let normals = mesh.vertex_normals();
    let mut out = SurfaceMesh {
        positions: mesh
            .vertices
            .iter()
            .map(|v| Vec3::new(v.x, v.y, v.z))
            .collect(),
        normals: normals.iter().map(|n| Vec3::new(n.x, n.y, n.z)).collect(),
        triangles: mesh.triangles.iter().map(|t| t.map(|i| i as u32)).collect(),
    };
    // Wound counter-clockwise seen from outside, as our meshes are: a closed mesh wound the
    // other way has a negative volume.
    if out.volume_m3() < 0.0 {
        for t in &mut out.triangles {
            t.swap(1, 2);
        }
        for n in &mut out.normals {
            *n = -*n;
        }
    }
    Ok((out, reconstruct_ms, t.elapsed().as_secs_f64() * 1e3))
}

/// The signed volume (m³) a triangle mesh encloses, in f64 (the terms cancel).
fn volume(mesh: &TriMesh3d<f32>) -> f64 {
    mesh.triangles
        .iter()
        .map(|t| {
            let [a, b, c] = t.map(|i| mesh.vertices[i].cast::<f64>());
            a.dot(&b.cross(&c)) / 6.0
        })
        .sum()
}

/// The surface area (m²). A mesh wound the other way has a negative [`volume`] and inward
/// vertex normals, so the volume correction moves it the right way with the same area.
fn area(mesh: &TriMesh3d<f32>) -> f64 {
    mesh.triangles
        .iter()
        .map(|t| {
            let [a, b, c] = t.map(|i| mesh.vertices[i].cast::<f64>());
            (b - a).cross(&(c - a)).norm() / 2.0
        })
        .sum()
}

/// The mesh with its vertices sorted by position and its triangles by their vertices.
fn canonical(mesh: TriMesh3d<f32>) -> TriMesh3d<f32> {
    let key = |v: &Vector3<f32>| [v.x, v.y, v.z].map(f32::to_bits);
    let mut order: Vec<usize> = (0..mesh.vertices.len()).collect();
    order.sort_by_key(|&i| key(&mesh.vertices[i]));
    let mut new_index = vec![0usize; order.len()];
    for (new, &old) in order.iter().enumerate() {
        new_index[old] = new;
    }
    let vertices = order.iter().map(|&i| mesh.vertices[i]).collect();
    let mut triangles: Vec<[usize; 3]> = mesh
        .triangles
        .iter()
        .map(|t| {
            let t = t.map(|i| new_index[i]);
            // The smallest index first, keeping the winding.
            let k = (0..3).min_by_key(|&k| t[k]).unwrap_or(0);
            [t[k], t[(k + 1) % 3], t[(k + 2) % 3]]
        })
        .collect();
    triangles.sort_unstable();
    TriMesh3d {
        vertices,
        triangles,
    }
}
