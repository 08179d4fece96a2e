//! Marching cubes (Lorensen & Cline 1987) with a face-consistent case table.
//!
//! No marching-cubes crate is available offline, so the extraction is written here. Instead
//! of typing in the classic 256 × 16 triangle table, the table is *derived* once from the
//! rule that makes marching cubes watertight: the contour on each cube face depends only on
//! the signs of that face's four corners, with one fixed choice on the ambiguous face (two
//! diagonal corners inside): the inside corners are cut off separately. Two cubes sharing a
//! face therefore cut it with the same segments, and the surface closes. Each case's
//! segments are chained into loops around the cube and each loop is fanned into triangles.
//!
//! Corner `c` of a cube sits at `(c & 1, c >> 1 & 1, c >> 2 & 1)`; edge `4 * axis + k`
//! runs along `axis` from the corner whose other two bits are `k` (in axis order). A vertex
//! is made once per crossed grid edge and shared by every cube around that edge, so the mesh
//! is indexed and welded.

use std::sync::OnceLock;

use glam::Vec3;
use rayon::prelude::*;

use super::SurfaceMesh;
use super::field::Field;

/// Most triangles one cube case makes (12 crossed edges, at least one loop of 3).
pub const MAX_TRIANGLES: usize = 10;

/// The derived case tables: for each of the 256 sign patterns (bit c set: corner c inside),
/// the crossed edges and the triangles over cube edges, wound counter-clockwise seen from
/// outside the body (so normals point from inside to outside).
pub struct CaseTable {
    pub edge_mask: [u16; 256],
    pub triangle_count: [u8; 256],
    pub triangles: [[[u8; 3]; MAX_TRIANGLES]; 256],
}

/// The two corners an edge joins (the low corner first).
pub fn edge_corners(edge: usize) -> (usize, usize) {
    let axis = edge / 4;
    let k = edge % 4;
    // The other two axes in increasing order take the bits of k.
    let (a1, a2) = match axis {
        0 => (1, 2),
        1 => (0, 2),
        _ => (0, 1),
    };
    let low = ((k & 1) << a1) | (((k >> 1) & 1) << a2);
    (low, low | (1 << axis))
}

/// The edge joining two corners that differ in one bit.
fn edge_between(a: usize, b: usize) -> usize {
    let low = a.min(b);
    let axis = (a ^ b).trailing_zeros() as usize;
    let (a1, a2) = match axis {
        0 => (1, 2),
        1 => (0, 2),
        _ => (0, 1),
    };
    4 * axis + ((low >> a1) & 1) + 2 * ((low >> a2) & 1)
}

pub fn corner_position(c: usize) -> Vec3 {
    Vec3::new((c & 1) as f32, ((c >> 1) & 1) as f32, ((c >> 2) & 1) as f32)
}

fn edge_midpoint(e: usize) -> Vec3 {
    let (a, b) = edge_corners(e);
    (corner_position(a) + corner_position(b)) * 0.5
}

/// The six faces: their corners in cyclic order and the outward normal.
fn faces() -> [([usize; 4], Vec3); 6] {
    let mut out = [([0; 4], Vec3::ZERO); 6];
    for axis in 0..3 {
        let (a1, a2) = match axis {
            0 => (1, 2),
            1 => (0, 2),
            _ => (0, 1),
        };
        for side in 0..2 {
            let base = side << axis;
            let ring = [
                base,
                base | (1 << a1),
                base | (1 << a1) | (1 << a2),
                base | (1 << a2),
            ];
            let mut n = Vec3::ZERO;
            n[axis] = if side == 1 { 1.0 } else { -1.0 };
            out[2 * axis + side] = (ring, n);
        }
    }
    out
}

/// The oriented contour segments (edge → edge) on one face for a sign pattern.
fn face_segments(case: usize, ring: [usize; 4], normal: Vec3, out: &mut Vec<(usize, usize)>) {
    let inside = |c: usize| case & (1 << c) != 0;
    let count = ring.iter().filter(|&&c| inside(c)).count();
    // (edge, edge, a point on the inside side of the segment, or on its outside side).
    let mut push = |e1: usize, e2: usize, reference: Vec3, towards_inside: bool| {
        let (p1, p2) = (edge_midpoint(e1), edge_midpoint(e2));
        let side = (p2 - p1).cross(normal).dot(reference - (p1 + p2) * 0.5);
        // Walking the loop in the winding of the surface, the inside lies to the side of
        // d × n (worked out on the one-corner case and invariant under the cube's rotations).
        let forward = (side > 0.0) == towards_inside;
        out.push(if forward { (e1, e2) } else { (e2, e1) });
    };
    let e = |i: usize| edge_between(ring[i % 4], ring[(i + 1) % 4]);
    match count {
        1 | 3 => {
            // One corner differs from the other three: cut it off.
            let odd = (0..4)
                .find(|&i| inside(ring[i]) == (count == 1))
                .unwrap_or(0);
            push(e(odd + 3), e(odd), corner_position(ring[odd]), count == 1);
        }
        2 => {
            let first = (0..4).find(|&i| inside(ring[i])).unwrap_or(0);
            if inside(ring[(first + 1) % 4]) || inside(ring[(first + 3) % 4]) {
                // Two adjacent inside corners: one segment across the face.
                let start = if inside(ring[(first + 1) % 4]) {
                    first
                } else {
                    first + 3
                };
                let mid = (corner_position(ring[start % 4])
                    + corner_position(ring[(start + 1) % 4]))
                    * 0.5;
                push(e(start + 3), e(start + 1), mid, true);
            } else {
                // The ambiguous face: the two inside corners are cut off apart, a fixed
                // choice that the neighbouring cube makes the same way.
                for k in [first, first + 2] {
                    push(e(k + 3), e(k), corner_position(ring[k % 4]), true);
                }
            }
        }
        _ => {}
    }
}

fn build_table() -> CaseTable {
    let mut table = CaseTable {
        edge_mask: [0; 256],
        triangle_count: [0; 256],
        triangles: [[[0; 3]; MAX_TRIANGLES]; 256],
    };
    let faces = faces();
    let mut segments = Vec::with_capacity(12);
    for case in 0..256usize {
        segments.clear();
        for &(ring, normal) in &faces {
            face_segments(case, ring, normal, &mut segments);
        }
        let mut next = [usize::MAX; 12];
        for &(a, b) in &segments {
            next[a] = b;
            table.edge_mask[case] |= 1 << a;
        }
        // Chain the segments into loops and fan each loop into triangles.
        let mut used = [false; 12];
        let mut n = 0;
        for start in 0..12 {
            if next[start] == usize::MAX || used[start] {
                continue;
            }
            let mut ring = vec![start];
            used[start] = true;
            let mut e = next[start];
            while e != start && e != usize::MAX && !used[e] {
                used[e] = true;
                ring.push(e);
                e = next[e];
            }
            for k in 1..ring.len().saturating_sub(1) {
                if n < MAX_TRIANGLES {
                    table.triangles[case][n] = [ring[0] as u8, ring[k] as u8, ring[k + 1] as u8];
                    n += 1;
                }
            }
        }
        table.triangle_count[case] = n as u8;
    }
    table
}

/// The case tables, derived on first use.
pub fn table() -> &'static CaseTable {
    static TABLE: OnceLock<CaseTable> = OnceLock::new();
    TABLE.get_or_init(build_table)
}

/// Grid point `[x, y, z]` → its index, x fastest.
fn index(dims: [usize; 3], x: usize, y: usize, z: usize) -> usize {
    (z * dims[1] + y) * dims[0] + x
}

/// The iso-surface `field = iso` of a field, the inside being where the field is above
/// `iso`. Vertices lie on grid edges (linear interpolation), normals are the normalised
/// negative field gradient (central differences at the grid points, interpolated along the
/// edge). The field must be below `iso` on its border for the mesh to be closed.
pub fn extract(field: &Field, iso: f32) -> SurfaceMesh {
    let dims = field.dims;
    if dims.iter().any(|&d| d < 2) {
        return SurfaceMesh::default();
    }
    let plane = dims[0] * dims[1];
    let inside = |i: usize| field.values[i] > iso;
    // Pass 1, a z plane per task: one vertex per crossed edge starting at each grid point,
    // numbered within its plane, then offset by the planes before it (a fixed order, so
    // the mesh does not depend on the thread count).
    let mut edge_vertex = vec![u32::MAX; 3 * plane * dims[2]];
    let planes: Vec<(Vec<Vec3>, Vec<Vec3>)> = edge_vertex
        .par_chunks_mut(3 * plane)
        .enumerate()
        .map(|(z, slots)| {
            let mut pos = Vec::new();
            let mut nrm = Vec::new();
            for y in 0..dims[1] {
                for x in 0..dims[0] {
                    let i = index(dims, x, y, z);
                    let here = [x, y, z];
                    for axis in 0..3 {
                        if here[axis] + 1 >= dims[axis] {
                            continue;
                        }
                        let mut there = here;
                        there[axis] += 1;
                        let j = index(dims, there[0], there[1], there[2]);
                        if inside(i) == inside(j) {
                            continue;
                        }
                        let (a, b) = (field.values[i], field.values[j]);
                        let t = ((iso - a) / (b - a)).clamp(0.0, 1.0);
                        let pa = field.point(here);
                        let pb = field.point(there);
                        let g = field.gradient(here).lerp(field.gradient(there), t);
                        slots[(i - z * plane) * 3 + axis] = pos.len() as u32;
                        pos.push(pa.lerp(pb, t));
                        nrm.push((-g).normalize_or_zero());
                    }
                }
            }
            (pos, nrm)
        })
        .collect();
    let mut offsets = Vec::with_capacity(planes.len());
    let mut total = 0u32;
    for (p, _) in &planes {
        offsets.push(total);
        total += p.len() as u32;
    }
    edge_vertex
        .par_chunks_mut(3 * plane)
        .zip(offsets.par_iter())
        .for_each(|(slots, &off)| {
            for s in slots.iter_mut().filter(|s| **s != u32::MAX) {
                *s += off;
            }
        });
    let mut mesh = SurfaceMesh {
        positions: Vec::with_capacity(total as usize),
        normals: Vec::with_capacity(total as usize),
        triangles: Vec::new(),
    };
    for (p, n) in planes {
        mesh.positions.extend(p);
        mesh.normals.extend(n);
    }
    // Pass 2, a layer of cubes per task: the case table over the welded vertices.
    let table = table();
    let layers: Vec<Vec<[u32; 3]>> = (0..dims[2] - 1)
        .into_par_iter()
        .map(|z| {
            let mut tris = Vec::new();
            for y in 0..dims[1] - 1 {
                for x in 0..dims[0] - 1 {
                    let corner =
                        |c: usize| index(dims, x + (c & 1), y + ((c >> 1) & 1), z + ((c >> 2) & 1));
                    let case =
                        (0..8).fold(0usize, |acc, c| acc | (usize::from(inside(corner(c))) << c));
                    for t in &table.triangles[case][..table.triangle_count[case] as usize] {
                        tris.push(t.map(|e| {
                            let (low, _) = edge_corners(e as usize);
                            edge_vertex[3 * corner(low) + e as usize / 4]
                        }));
                    }
                }
            }
            tris
        })
        .collect();
    for l in layers {
        mesh.triangles.extend(l);
    }
    mesh
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sign_change_edges(case: usize) -> u16 {
        (0..12).fold(0u16, |acc, e| {
            let (a, b) = edge_corners(e);
            let change = (case >> a & 1) != (case >> b & 1);
            acc | (u16::from(change) << e)
        })
    }

    #[test]
    fn every_edge_joins_two_corners_one_bit_apart() {
        for e in 0..12 {
            let (a, b) = edge_corners(e);
            assert_eq!((a ^ b).count_ones(), 1, "edge {e}");
            assert_eq!(edge_between(a, b), e);
            assert_eq!(edge_between(b, a), e);
        }
    }

    #[test]
    fn every_case_uses_exactly_the_edges_with_a_sign_change() {
        let t = table();
        for case in 0..256 {
            let want = sign_change_edges(case);
            assert_eq!(t.edge_mask[case], want, "case {case:08b}");
            let mut used = 0u16;
            for tri in &t.triangles[case][..t.triangle_count[case] as usize] {
                for &e in tri {
                    used |= 1 << e;
                }
                assert!(tri[0] != tri[1] && tri[1] != tri[2] && tri[0] != tri[2]);
            }
            assert_eq!(used, want, "case {case:08b}: triangles use other edges");
        }
        assert_eq!(t.triangle_count[0], 0);
        assert_eq!(t.triangle_count[255], 0);
    }

    /// A case's patch has its boundary on the cube faces: an edge between two cube edges
    /// that lie on no common face is inside the cube and must be shared by two triangles
    /// with opposite directions; a boundary edge lies on a face and appears once.
    #[test]
    fn every_case_is_a_patch_whose_boundary_lies_on_the_faces() {
        let t = table();
        let faces = faces();
        let on_common_face = |a: usize, b: usize| {
            faces.iter().any(|(ring, _)| {
                let has = |e: usize| {
                    let (p, q) = edge_corners(e);
                    ring.contains(&p) && ring.contains(&q)
                };
                has(a) && has(b)
            })
        };
        for case in 0..256 {
            let mut directed = std::collections::HashMap::new();
            for tri in &t.triangles[case][..t.triangle_count[case] as usize] {
                for k in 0..3 {
                    let (a, b) = (tri[k] as usize, tri[(k + 1) % 3] as usize);
                    *directed.entry((a, b)).or_insert(0) += 1;
                }
            }
            for (&(a, b), &n) in &directed {
                assert_eq!(n, 1, "case {case:08b}: edge {a}->{b} twice the same way");
                let back = directed.get(&(b, a)).copied().unwrap_or(0);
                if !on_common_face(a, b) {
                    assert_eq!(back, 1, "case {case:08b}: interior edge {a}-{b} is open");
                }
            }
            // Each boundary segment on a face is the face's contour: every crossed edge has
            // exactly one boundary segment leaving and one arriving.
            let boundary: Vec<_> = directed
                .keys()
                .filter(|(a, b)| !directed.contains_key(&(*b, *a)))
                .collect();
            assert_eq!(
                boundary.len(),
                t.edge_mask[case].count_ones() as usize,
                "case {case:08b}"
            );
        }
    }

    /// The neighbour across a face sees the same four corner signs there, so it must cut
    /// the face with the same segments, run the opposite way (two patches of one oriented
    /// surface cross their shared edge in opposite directions): the case table then closes
    /// the surface between cubes, whatever the neighbour's other corners are.
    #[test]
    fn a_shared_face_is_cut_the_same_way_from_both_cubes() {
        let faces = faces();
        for case in 0..256usize {
            for axis in 0..3 {
                // The neighbour along +axis: its low face is this cube's high face.
                let high = &faces[2 * axis + 1];
                let low = &faces[2 * axis];
                let mut neighbour = 0usize;
                for c in 0..8 {
                    if c & (1 << axis) != 0 && case & (1 << c) != 0 {
                        neighbour |= 1 << (c ^ (1 << axis));
                    }
                }
                let (mut mine, mut theirs) = (Vec::new(), Vec::new());
                face_segments(case, high.0, high.1, &mut mine);
                face_segments(neighbour, low.0, low.1, &mut theirs);
                // The neighbour's edges moved back across the face are this cube's edges.
                let shift = |e: usize| {
                    let (a, b) = edge_corners(e);
                    edge_between(a ^ (1 << axis), b ^ (1 << axis))
                };
                let mut theirs: Vec<_> =
                    theirs.iter().map(|&(a, b)| (shift(b), shift(a))).collect();
                mine.sort_unstable();
                theirs.sort_unstable();
                assert_eq!(mine, theirs, "case {case:08b} across axis {axis}");
            }
        }
    }

    #[test]
    fn the_one_corner_case_points_away_from_the_corner() {
        let t = table();
        assert_eq!(t.triangle_count[1], 1);
        let tri = t.triangles[1][0].map(|e| edge_midpoint(e as usize));
        let n = (tri[1] - tri[0]).cross(tri[2] - tri[0]);
        assert!(n.dot(Vec3::ONE) > 0.0, "{n}");
    }
}
