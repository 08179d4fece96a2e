//! Closed triangle meshes: OBJ loading, the closedness check, and the inside test.
//!
//! The inside test casts a ray along +x and counts crossings (parity). Triangles are
//! bucketed by their footprint in the y-z plane, so a test touches only the few triangles
//! whose footprint covers the point. Edges on a footprint boundary follow a top-left style
//! tie rule, so a ray through a shared edge is counted exactly once.

use std::collections::HashMap;

use glam::{DVec2, DVec3, Vec3};

#[derive(Debug, thiserror::Error)]
pub enum MeshError {
    #[error("{file}: not a readable OBJ mesh: {message}")]
    Load { file: String, message: String },
    #[error("{file}: the mesh has no triangles")]
    Empty { file: String },
    #[error(
        "{file}: the mesh is not closed: {open_edges} open edges (edges not shared by exactly two triangles); springbead fills closed meshes only"
    )]
    Open { file: String, open_edges: usize },
    #[error(
        "{file}: the mesh has no extent (every vertex at one point, largest extent {extent:e}); springbead fills meshes with a volume"
    )]
    NoExtent { file: String, extent: f64 },
    #[error(
        "{file}: the mesh encloses (nearly) no volume: {fraction:.1e} of the cube of its largest extent (allowed: at least {MIN_VOLUME_FRACTION:e}); is a triangle listed twice, or the mesh flat?"
    )]
    NoVolume { file: String, fraction: f64 },
    #[error(
        "{file}: the mesh's faces make {triangles} triangles, too many for an OBJ file of {bytes} bytes (allowed: up to {allowed}: one triangle per {OBJ_BYTES_PER_TRIANGLE} bytes of the file, at least {MIN_TRIANGLE_ALLOWANCE} and at most {MAX_TRIANGLES})"
    )]
    TooManyTriangles {
        file: String,
        triangles: u64,
        bytes: usize,
        allowed: u64,
    },
}

/// The most triangles a mesh may have (its faces triangulated): the loader holds some 80
/// bytes a triangle, the inside test 72 (its corners in f64) and the closedness check its
/// edges in hash maps, so this bounds the memory a mesh takes to a few GB.
pub const MAX_TRIANGLES: u64 = 10_000_000;
/// The fewest bytes of OBJ text per triangle that a mesh of more than
/// [`MIN_TRIANGLE_ALLOWANCE`] triangles may have. Such a closed mesh has half a million
/// vertices or more, so its indices have about six digits: a triangle's line takes some 23
/// bytes, a quad's two triangles some 30. Only faces of many corners (a fan of triangles
/// from one line) or triangles of a few small indices make a triangle in fewer bytes; as the
/// loader holds some 100 bytes a triangle, this keeps a mesh's memory within about ten times
/// its file's size.
pub const OBJ_BYTES_PER_TRIANGLE: u64 = 16;
/// The triangles any mesh file may have, however small (a small file of polygons makes more
/// than one triangle per 16 bytes).
pub const MIN_TRIANGLE_ALLOWANCE: u64 = 1_000_000;

/// The triangles an OBJ file of `bytes` bytes may make.
pub fn triangle_allowance(bytes: usize) -> u64 {
    (bytes as u64 / OBJ_BYTES_PER_TRIANGLE).clamp(MIN_TRIANGLE_ALLOWANCE, MAX_TRIANGLES)
}

/// The triangles the faces of OBJ text make once triangulated as the loader (tobj) does: a
/// face or line (`f`, `l`) of n corners makes n - 2, one of one or two corners a
/// degenerate one. Counted line by line without allocating.
pub fn count_obj_triangles(bytes: &[u8]) -> u64 {
    bytes
        .split(|&b| b == b'\n')
        .map(|line| {
            let mut words = line
                .split(u8::is_ascii_whitespace)
                .filter(|w| !w.is_empty())
                .take_while(|w| !w.starts_with(b"#"));
            match words.next() {
                Some(b"f" | b"l") => match words.count() as u64 {
                    0 => 0,
                    1 | 2 => 1,
                    n => n - 2,
                },
                _ => 0,
            }
        })
        .sum()
}

/// The least volume a mesh may enclose, as a fraction of the cube of its largest extent (a
/// cube encloses 1, a sphere 0.52, a 1 x 1 x 0.001 slab 0.001). Less is refused: a closed
/// mesh of zero volume (a triangle listed twice passes the closedness check) holds no bead.
pub const MIN_VOLUME_FRACTION: f64 = 1e-6;

/// A triangle mesh in world units.
#[derive(Clone, Debug)]
pub struct TriMesh {
    pub vertices: Vec<Vec3>,
    pub triangles: Vec<[u32; 3]>,
}

impl TriMesh {
    /// Loads every model of an OBJ file into one mesh; `file` names it in errors.
    pub fn from_obj_bytes(bytes: &[u8], file: &str) -> Result<Self, MeshError> {
        // Counted first: the loader's own vectors take some 80 bytes a triangle, and a face
        // line of many corners makes a triangle every two bytes.
        let triangles = count_obj_triangles(bytes);
        let allowed = triangle_allowance(bytes.len());
        if triangles > allowed {
            return Err(MeshError::TooManyTriangles {
                file: file.to_string(),
                triangles,
                bytes: bytes.len(),
                allowed,
            });
        }
        let mut reader = std::io::BufReader::new(bytes);
        let opts = tobj::LoadOptions {
            triangulate: true,
            single_index: true,
            ..Default::default()
        };
        let (models, _) =
            tobj::load_obj_buf(&mut reader, &opts, |_| Err(tobj::LoadError::OpenFileFailed))
                .map_err(|e| MeshError::Load {
                    file: file.to_string(),
                    message: e.to_string(),
                })?;
        let mut mesh = TriMesh {
            vertices: Vec::new(),
            triangles: Vec::new(),
        };
        // Each model's vectors are freed as soon as they are copied.
        for model in models {
            let tobj::Mesh {
                positions, indices, ..
            } = model.mesh;
            let base = mesh.vertices.len() as u32;
            mesh.vertices.extend(
                positions
                    .chunks_exact(3)
                    .map(|p| Vec3::new(p[0], p[1], p[2])),
            );
            drop(positions);
            mesh.triangles.extend(
                indices
                    .chunks_exact(3)
                    .map(|t| [base + t[0], base + t[1], base + t[2]]),
            );
        }
        if mesh.triangles.is_empty() {
            return Err(MeshError::Empty {
                file: file.to_string(),
            });
        }
        if mesh.vertices.iter().any(|v| !v.is_finite()) {
            return Err(MeshError::Load {
                file: file.to_string(),
                message: "a vertex coordinate is not a finite number".into(),
            });
        }
        let open_edges = mesh.open_edges();
        if open_edges > 0 {
            return Err(MeshError::Open {
                file: file.to_string(),
                open_edges,
            });
        }
        mesh.check_volume(file)?;
        Ok(mesh)
    }

    /// Refuses a mesh without extent or of (nearly) zero volume, measured in f64 on the mesh
    /// scaled to a unit extent, so it holds for coordinates of any size (subnormal ones too).
    /// The volume is the divergence theorem's where every edge is walked once each way (the
    /// triangles consistently oriented); otherwise it is what the inside test sees, the
    /// length inside along a grid of rays.
    pub fn check_volume(&self, file: &str) -> Result<(), MeshError> {
        let (lo, extent) = self.extent_f64();
        if !(extent > 0.0 && extent.is_finite()) {
            return Err(MeshError::NoExtent {
                file: file.to_string(),
                extent,
            });
        }
        // Summed as they are made where the divergence theorem applies, not collected (72
        // bytes a triangle) beside the mesh.
        let tris = || {
            self.triangles
                .iter()
                .map(|t| t.map(|i| (self.vertices[i as usize].as_dvec3() - lo) / extent))
        };
        let fraction = if self.consistently_oriented() {
            tris()
                .map(|[a, b, c]| a.dot(b.cross(c)) / 6.0)
                .sum::<f64>()
                .abs()
        } else {
            InsideTester::from_triangles(tris().collect()).ray_volume(VOLUME_RAYS)
        };
        if fraction >= MIN_VOLUME_FRACTION {
            Ok(())
        } else {
            Err(MeshError::NoVolume {
                file: file.to_string(),
                fraction,
            })
        }
    }

    /// The low corner of the box and the largest extent, in f64.
    fn extent_f64(&self) -> (DVec3, f64) {
        let (lo, hi) = self.vertices.iter().fold(
            (DVec3::splat(f64::INFINITY), DVec3::splat(f64::NEG_INFINITY)),
            |(lo, hi), v| (lo.min(v.as_dvec3()), hi.max(v.as_dvec3())),
        );
        (lo, (hi - lo).max_element())
    }

    /// Whether every edge (welded as in [`TriMesh::open_edges`]) is walked once in each
    /// direction by the triangles that share it.
    pub fn consistently_oriented(&self) -> bool {
        let ids = self.welded_ids();
        let mut edges: HashMap<(u32, u32), i32> = HashMap::new();
        for t in &self.triangles {
            for e in 0..3 {
                let a = ids[t[e] as usize];
                let b = ids[t[(e + 1) % 3] as usize];
                if a != b {
                    *edges.entry((a.min(b), a.max(b))).or_default() += if a < b { 1 } else { -1 };
                }
            }
        }
        edges.values().all(|&n| n == 0)
    }

    fn welded_ids(&self) -> Vec<u32> {
        let mut weld: HashMap<[u32; 3], u32> = HashMap::new();
        self.vertices
            .iter()
            .map(|v| {
                let key = v.to_array().map(f32::to_bits);
                let next = weld.len() as u32;
                *weld.entry(key).or_insert(next)
            })
            .collect()
    }

    /// Edges not shared by exactly two triangles (boundary or non-manifold edges).
    /// Vertices at the same position count as one, since OBJ exporters often split them.
    pub fn open_edges(&self) -> usize {
        let ids = self.welded_ids();
        let mut edges: HashMap<(u32, u32), u32> = HashMap::new();
        for t in &self.triangles {
            for e in 0..3 {
                let a = ids[t[e] as usize];
                let b = ids[t[(e + 1) % 3] as usize];
                if a != b {
                    *edges.entry((a.min(b), a.max(b))).or_default() += 1;
                }
            }
        }
        edges.values().filter(|&&n| n != 2).count()
    }

    pub fn bounds(&self) -> (Vec3, Vec3) {
        self.vertices.iter().fold(
            (Vec3::splat(f32::INFINITY), Vec3::splat(f32::NEG_INFINITY)),
            |(lo, hi), v| (lo.min(*v), hi.max(*v)),
        )
    }

    /// Scales the mesh so its largest extent is `size` and moves its box centre to `center`.
    /// A mesh whose extent or scale factor is no normal f32 (tiny, even subnormal, or huge
    /// coordinates) is scaled in f64, so it comes out at `size` too; the others in f32 as
    /// they always were, so their bodies stay bit for bit the same. A mesh without extent
    /// (refused by [`TriMesh::check_volume`]) is only moved.
    pub fn fit(&mut self, size: f32, center: Vec3) {
        let (lo, hi) = self.bounds();
        let extent = (hi - lo).max_element();
        let scale = size / extent;
        if extent.is_normal() && scale.is_normal() && (hi - lo).is_finite() && (lo + hi).is_finite()
        {
            let mid = (lo + hi) * 0.5;
            for v in &mut self.vertices {
                *v = (*v - mid) * scale + center;
            }
            return;
        }
        let (lo, hi) = (lo.as_dvec3(), hi.as_dvec3());
        let extent = (hi - lo).max_element();
        let scale = if extent > 0.0 && extent.is_finite() {
            size as f64 / extent
        } else {
            1.0
        };
        let mid = (lo + hi) * 0.5;
        let center = center.as_dvec3();
        for v in &mut self.vertices {
            *v = ((v.as_dvec3() - mid) * scale + center).as_vec3();
        }
    }

    /// Enclosed volume (divergence theorem); positive for outward-facing triangles.
    pub fn volume(&self) -> f64 {
        self.triangles
            .iter()
            .map(|t| {
                let [a, b, c] = t.map(|i| self.vertices[i as usize].as_dvec3());
                a.dot(b.cross(c)) / 6.0
            })
            .sum()
    }
}

/// A mesh prepared for fast inside tests.
pub struct InsideTester {
    tris: Vec<[DVec3; 3]>,
    lo: DVec2,
    cell: DVec2,
    dims: [usize; 2],
    buckets: Vec<Vec<u32>>,
}

/// Rays (per side of a square grid) of the volume measure of meshes whose triangles are not
/// consistently oriented.
const VOLUME_RAYS: usize = 128;

impl InsideTester {
    pub fn new(mesh: &TriMesh) -> Self {
        Self::from_triangles(
            mesh.triangles
                .iter()
                .map(|t| t.map(|i| mesh.vertices[i as usize].as_dvec3()))
                .collect(),
        )
    }

    /// The tester of triangles given by their corners.
    pub fn from_triangles(tris: Vec<[DVec3; 3]>) -> Self {
        let (lo, hi) = tris.iter().flatten().fold(
            (DVec2::splat(f64::INFINITY), DVec2::splat(f64::NEG_INFINITY)),
            |(lo, hi), p| {
                let q = DVec2::new(p.y, p.z);
                (lo.min(q), hi.max(q))
            },
        );
        let (lo, hi) = if tris.is_empty() {
            (DVec2::ZERO, DVec2::ZERO)
        } else {
            (lo, hi)
        };
        let side = ((tris.len() as f64).sqrt().ceil() as usize).clamp(1, 256);
        let dims = [side, side];
        let cell = ((hi - lo) / side as f64).max(DVec2::splat(1e-12));
        let mut buckets = vec![Vec::new(); side * side];
        for (ti, t) in tris.iter().enumerate() {
            let ys = t.map(|p| p.y);
            let zs = t.map(|p| p.z);
            let (y0, y1) = (
                ys.iter().cloned().fold(f64::MAX, f64::min),
                ys.iter().cloned().fold(f64::MIN, f64::max),
            );
            let (z0, z1) = (
                zs.iter().cloned().fold(f64::MAX, f64::min),
                zs.iter().cloned().fold(f64::MIN, f64::max),
            );
            let (a0, a1) = (
                Self::bucket(y0, lo.x, cell.x, side),
                Self::bucket(y1, lo.x, cell.x, side),
            );
            let (b0, b1) = (
                Self::bucket(z0, lo.y, cell.y, side),
                Self::bucket(z1, lo.y, cell.y, side),
            );
            for b in b0..=b1 {
                for a in a0..=a1 {
                    buckets[b * side + a].push(ti as u32);
                }
            }
        }
        Self {
            tris,
            lo,
            cell,
            dims,
            buckets,
        }
    }

    /// The volume inside (by the crossing parity that [`InsideTester::contains`] counts)
    /// measured along `rays` x `rays` rays parallel to x, through the centres of a grid over
    /// the triangles' footprint in the y-z plane.
    pub fn ray_volume(&self, rays: usize) -> f64 {
        let hi = self.lo + self.cell * DVec2::new(self.dims[0] as f64, self.dims[1] as f64);
        let step = (hi - self.lo) / rays as f64;
        let mut crossings = Vec::new();
        let mut length = 0.0;
        for j in 0..rays {
            for i in 0..rays {
                let q = self.lo + step * DVec2::new(i as f64 + 0.5, j as f64 + 0.5);
                let rel = q - self.lo;
                let a = ((rel.x / self.cell.x) as usize).min(self.dims[0] - 1);
                let b = ((rel.y / self.cell.y) as usize).min(self.dims[1] - 1);
                crossings.clear();
                crossings.extend(
                    self.buckets[b * self.dims[0] + a]
                        .iter()
                        .filter_map(|&ti| ray_x_crossing(&self.tris[ti as usize], q)),
                );
                crossings.sort_by(f64::total_cmp);
                length += crossings
                    .chunks_exact(2)
                    .map(|pair| pair[1] - pair[0])
                    .sum::<f64>();
            }
        }
        length * step.x * step.y
    }

    fn bucket(v: f64, lo: f64, cell: f64, n: usize) -> usize {
        (((v - lo) / cell).floor().max(0.0) as usize).min(n - 1)
    }

    /// Whether `p` is inside the closed mesh (crossing parity of a ray along +x).
    pub fn contains(&self, p: Vec3) -> bool {
        let p = p.as_dvec3();
        let q = DVec2::new(p.y, p.z);
        let rel = q - self.lo;
        if rel.x < 0.0 || rel.y < 0.0 {
            return false;
        }
        let a = (rel.x / self.cell.x) as usize;
        let b = (rel.y / self.cell.y) as usize;
        if a >= self.dims[0] || b >= self.dims[1] {
            return false;
        }
        let mut crossings = 0u32;
        for &ti in &self.buckets[b * self.dims[0] + a] {
            let t = &self.tris[ti as usize];
            if let Some(x) = ray_x_crossing(t, q)
                && x > p.x
            {
                crossings += 1;
            }
        }
        crossings % 2 == 1
    }
}

/// Where the line through (y, z) = q parallel to x crosses the triangle, if it does.
fn ray_x_crossing(t: &[DVec3; 3], q: DVec2) -> Option<f64> {
    let p2 = t.map(|v| DVec2::new(v.y, v.z));
    let area = (p2[1] - p2[0]).perp_dot(p2[2] - p2[0]);
    if area == 0.0 {
        return None;
    }
    let sign = area.signum();
    let mut w = [0.0f64; 3];
    for e in 0..3 {
        let a = p2[(e + 1) % 3];
        let b = p2[(e + 2) % 3];
        let edge = b - a;
        let value = edge.perp_dot(q - a) * sign;
        // Tie rule: a point exactly on an edge belongs to the triangle only for edges whose
        // direction (in the triangle's own winding) is "top-left"; the neighbour across the
        // edge sees it reversed, so exactly one of the two counts the crossing.
        let e_dir = edge * sign;
        let owns = e_dir.y > 0.0 || (e_dir.y == 0.0 && e_dir.x < 0.0);
        if value < 0.0 || (value == 0.0 && !owns) {
            return None;
        }
        w[e] = value;
    }
    let total = w[0] + w[1] + w[2];
    if total <= 0.0 {
        return None;
    }
    Some((w[0] * t[0].x + w[1] * t[1].x + w[2] * t[2].x) / total)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cube() -> TriMesh {
        let v = |x: f32, y: f32, z: f32| Vec3::new(x, y, z);
        let vertices = vec![
            v(0., 0., 0.),
            v(1., 0., 0.),
            v(1., 1., 0.),
            v(0., 1., 0.),
            v(0., 0., 1.),
            v(1., 0., 1.),
            v(1., 1., 1.),
            v(0., 1., 1.),
        ];
        let triangles = vec![
            [0, 2, 1],
            [0, 3, 2],
            [4, 5, 6],
            [4, 6, 7],
            [0, 1, 5],
            [0, 5, 4],
            [2, 3, 7],
            [2, 7, 6],
            [1, 2, 6],
            [1, 6, 5],
            [0, 4, 7],
            [0, 7, 3],
        ];
        TriMesh {
            vertices,
            triangles,
        }
    }

    /// The count matches what the loader makes of faces, lines and points, and ends at a
    /// comment.
    #[test]
    fn triangles_are_counted_as_the_loader_triangulates() {
        let text = "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\nv 1 1 1\n\
                    f 1 2 3\nf 1/1/1 2/2/2 3/3/3 4/4/4 # a quad\r\n  f 1 2 3 4 5\n\
                    l 1 2\nf 5\nfoo 1 2 3\n# f 1 2 3\nf\n";
        assert_eq!(count_obj_triangles(text.as_bytes()), 1 + 2 + 3 + 1 + 1);
        let opts = tobj::LoadOptions {
            triangulate: true,
            single_index: true,
            ..Default::default()
        };
        // Without what the loader refuses: a comment after a face, a face of no corners.
        let clean = text.replace("\nf\n", "\n").replace(" # a quad", "");
        let (models, _) = tobj::load_obj_buf(&mut clean.as_bytes(), &opts, |_| {
            Err(tobj::LoadError::OpenFileFailed)
        })
        .expect("loads");
        let made: usize = models.iter().map(|m| m.mesh.indices.len() / 3).sum();
        assert_eq!(made as u64, count_obj_triangles(clean.as_bytes()));
        assert_eq!(triangle_allowance(0), MIN_TRIANGLE_ALLOWANCE);
        assert_eq!(triangle_allowance(usize::MAX), MAX_TRIANGLES);
    }

    #[test]
    fn cube_is_closed_with_unit_volume() {
        let m = cube();
        assert_eq!(m.open_edges(), 0);
        assert!((m.volume() - 1.0).abs() < 1e-9);
        let mut open = m.clone();
        open.triangles.pop();
        assert_eq!(open.open_edges(), 3);
    }

    #[test]
    fn volume_is_measured_whatever_the_winding() {
        let m = cube();
        assert!(m.consistently_oriented());
        assert!(m.check_volume("cube").is_ok());
        // One face flipped: the divergence theorem no longer applies, the rays still do.
        let mut flipped = cube();
        flipped.triangles[0].swap(1, 2);
        assert!(!flipped.consistently_oriented());
        let v = InsideTester::new(&flipped).ray_volume(VOLUME_RAYS);
        assert!((v - 1.0).abs() < 1e-9, "{v}");
        assert!(flipped.check_volume("flipped").is_ok());
        // A cube squashed flat encloses nothing, in either case.
        for mut m in [cube(), flipped] {
            for v in &mut m.vertices {
                v.z = 0.0;
            }
            let err = m.check_volume("flat.obj").expect_err("flat").to_string();
            assert!(
                err.contains("flat.obj") && err.contains("no volume"),
                "{err}"
            );
        }
    }

    #[test]
    fn inside_test_counts_shared_edges_once() {
        let t = InsideTester::new(&cube());
        // (y, z) = (0.5, 0.5) hits the diagonal edge shared by two triangles of each face.
        assert!(t.contains(Vec3::new(0.5, 0.5, 0.5)));
        assert!(t.contains(Vec3::new(0.25, 0.75, 0.25)));
        assert!(!t.contains(Vec3::new(1.5, 0.5, 0.5)));
        assert!(!t.contains(Vec3::new(-0.5, 0.5, 0.5)));
        assert!(!t.contains(Vec3::new(0.5, 1.5, 0.5)));
        let mut inside = 0;
        let n = 40;
        for i in 0..n {
            for j in 0..n {
                for k in 0..n {
                    let p = (Vec3::new(i as f32, j as f32, k as f32) + 0.5) / n as f32 * 2.0
                        - Vec3::splat(0.5);
                    inside += t.contains(p) as u32;
                }
            }
        }
        // The cube [0,1]^3 covers exactly 1/8 of the sampled box [-0.5,1.5]^3.
        assert_eq!(inside, n * n * n / 8);
    }
}
