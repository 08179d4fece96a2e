//! Iso-surfaces of bead bodies: closed meshes whose volumes match the shapes the beads
//! were placed in, mesh files that read back with the same counts, and a snapshot of the
//! offline (mesh and shadow) renderer.

mod common;

use springbead::body;
use springbead::scene::{BodyDesc, Scene, ShapeDesc, registry};
use springbead::surface::{self, FieldSettings, MeshFormat, SurfaceMesh};

/// The bunny scene with its body replaced by a sphere of `radius_m`.
fn sphere_scene(radius_m: f32, beads: u32) -> Scene {
    let mut s = registry::scene("bunny").expect("bunny scene");
    s.beads = beads;
    s.bodies = vec![BodyDesc {
        material: s.materials[0].name.clone(),
        shape: ShapeDesc::Sphere { radius_m },
        center_m: [0.0, 0.5, 0.0],
    }];
    s
}

fn surface_of(b: &body::Body, material: u8) -> SurfaceMesh {
    surface::material_surface(
        &b.positions,
        &b.material,
        material,
        b.spacing_m,
        &FieldSettings::default(),
    )
    .mesh
}

fn assert_closed(mesh: &SurfaceMesh, what: &str) {
    assert!(!mesh.triangles.is_empty(), "{what}: no triangles");
    assert_eq!(mesh.open_edges(), 0, "{what}: open edges");
    assert_eq!(mesh.positions.len(), mesh.normals.len());
    assert!(
        mesh.normals.iter().all(|n| (n.length() - 1.0).abs() < 1e-3),
        "{what}: normals are not unit"
    );
}

#[test]
fn the_surface_of_a_bead_sphere_is_closed_and_holds_the_sphere_volume() {
    let r = 0.3f32;
    let b = body::build(&sphere_scene(r, 20_000)).expect("builds");
    let mesh = surface_of(&b, 0);
    assert_closed(&mesh, "sphere");
    let want = 4.0 / 3.0 * std::f64::consts::PI * (r as f64).powi(3);
    let got = mesh.volume_m3();
    let err = (got - want) / want;
    eprintln!(
        "sphere r = {r} m, {} beads (spacing {:.4} m): {} vertices, {} triangles, volume {got:.5} m³ against {want:.5} m³ ({:+.2} %)",
        b.positions.len(),
        b.spacing_m,
        mesh.positions.len(),
        mesh.triangles.len(),
        100.0 * err
    );
    assert!(err.abs() < 0.05, "volume error {:.2} %", 100.0 * err);
    // The normals point outwards: away from the centre on the sphere.
    let centre = glam::Vec3::new(0.0, 0.5, 0.0);
    let outward = mesh
        .positions
        .iter()
        .zip(&mesh.normals)
        .filter(|(p, n)| (**p - centre).dot(**n) > 0.0)
        .count();
    assert!(outward as f64 > 0.99 * mesh.positions.len() as f64);
}

/// The mean and 90th percentile (degrees) of the angle between each face's normal and the
/// radial direction from `centre` at the face's centroid.
fn face_normal_angles(mesh: &SurfaceMesh, centre: glam::Vec3) -> (f64, f64) {
    let mut angles: Vec<f64> = mesh
        .triangles
        .iter()
        .map(|t| {
            let [a, b, c] = t.map(|i| mesh.positions[i as usize]);
            let n = (b - a).cross(c - a).normalize_or_zero();
            let radial = ((a + b + c) / 3.0 - centre).normalize_or_zero();
            (n.dot(radial).clamp(-1.0, 1.0) as f64).acos().to_degrees()
        })
        .collect();
    angles.sort_by(f64::total_cmp);
    let mean = angles.iter().sum::<f64>() / angles.len().max(1) as f64;
    (mean, angles[(angles.len() * 9 / 10).min(angles.len() - 1)])
}

#[test]
fn a_ball_at_rest_exports_normals_near_radial_and_its_volume() {
    let r = 0.3f32;
    let b = body::build(&sphere_scene(r, 20_000)).expect("builds");
    let centre = glam::Vec3::new(0.0, 0.5, 0.0);
    let mesh = surface_of(&b, 0);
    assert_closed(&mesh, "ball");
    let (mean, p90) = face_normal_angles(&mesh, centre);
    let own = surface::own_material_surface(
        &b.positions,
        &b.material,
        0,
        b.spacing_m,
        &FieldSettings::default(),
    )
    .mesh;
    let (own_mean, own_p90) = face_normal_angles(&own, centre);
    let want = 4.0 / 3.0 * std::f64::consts::PI * (r as f64).powi(3);
    let err = (mesh.volume_m3() - want) / want;
    eprintln!(
        "ball of 20k beads: face normals {mean:.2} deg from radial on average (p90 {p90:.2}), volume {:+.2} %; our own marching cubes: {own_mean:.2} (p90 {own_p90:.2})",
        100.0 * err
    );
    // A sphere's own facets at this mesh size are under a degree off radial; the bead-scale
    // bumps of an unsmoothed surface are about 16 degrees (our own marching cubes).
    assert!(mean < 3.0, "face normals {mean:.2} degrees from radial");
    assert!(err.abs() < 0.05, "volume error {:.2} %", 100.0 * err);
}

/// Volume of an OBJ file scaled like the builder does (largest extent `size_m`).
fn obj_volume(bytes: &[u8], size_m: f32) -> f64 {
    let (models, _) = tobj::load_obj_buf(
        &mut std::io::BufReader::new(bytes),
        &tobj::LoadOptions {
            triangulate: true,
            single_index: true,
            ..Default::default()
        },
        |_| Err(tobj::LoadError::OpenFileFailed),
    )
    .expect("OBJ");
    let mut lo = glam::DVec3::splat(f64::MAX);
    let mut hi = glam::DVec3::splat(f64::MIN);
    let mut volume = 0.0;
    for m in &models {
        let p = |i: u32| {
            let i = 3 * i as usize;
            glam::DVec3::new(
                m.mesh.positions[i] as f64,
                m.mesh.positions[i + 1] as f64,
                m.mesh.positions[i + 2] as f64,
            )
        };
        for i in 0..m.mesh.positions.len() as u32 / 3 {
            lo = lo.min(p(i));
            hi = hi.max(p(i));
        }
        for t in m.mesh.indices.chunks_exact(3) {
            volume += p(t[0]).dot(p(t[1]).cross(p(t[2]))) / 6.0;
        }
    }
    let scale = size_m as f64 / (hi - lo).max_element();
    volume * scale.powi(3)
}

#[test]
fn the_bunny_surface_holds_the_bunny_mesh_volume() {
    let scene = registry::scene("bunny").expect("bunny");
    let ShapeDesc::Mesh { size_m, .. } = scene.bodies[0].shape.clone() else {
        panic!("the bunny is a mesh");
    };
    let want = obj_volume(
        registry::builtin_asset("bunny.obj").expect("embedded"),
        size_m,
    );
    let b = body::build(&scene).expect("builds");
    let mesh = surface_of(&b, 0);
    assert_closed(&mesh, "bunny");
    let got = mesh.volume_m3();
    let err = (got - want) / want;
    eprintln!(
        "bunny, {} beads: {} vertices, {} triangles, volume {got:.5} m³ against the mesh's {want:.5} m³ ({:+.2} %)",
        b.positions.len(),
        mesh.positions.len(),
        mesh.triangles.len(),
        100.0 * err
    );
    assert!(err.abs() < 0.10, "volume error {:.2} %", 100.0 * err);
}

#[test]
fn the_egg_has_a_closed_surface_per_material_and_the_yolk_inside_the_white() {
    let scene = registry::scene("egg").expect("egg");
    let b = body::build(&scene).expect("builds");
    let all = surface::surfaces(
        &b.positions,
        &b.material,
        scene.materials.len(),
        b.spacing_m,
        &FieldSettings::default(),
    );
    assert_eq!(all.len(), 2);
    for s in &all {
        assert_closed(&s.mesh, &scene.materials[s.material as usize].name);
    }
    let (white, yolk) = (&all[0].mesh, &all[1].mesh);
    let yolk_want = 4.0 / 3.0 * std::f64::consts::PI * 0.13f64.powi(3);
    let yolk_err = (yolk.volume_m3() - yolk_want) / yolk_want;
    assert!(yolk_err.abs() < 0.10, "yolk volume error {yolk_err:.3}");
    // The white's field is from the white's beads only: its surface has a cavity where the
    // yolk is, so its enclosed volume is the shell's.
    let shell = 4.0 / 3.0 * std::f64::consts::PI * 0.32 * 0.24 * 0.28 - yolk_want;
    let white_err = (white.volume_m3() - shell) / shell;
    assert!(white_err.abs() < 0.10, "white volume error {white_err:.3}");
}

#[test]
fn the_same_beads_give_the_same_mesh_whatever_the_thread_count() {
    let b = body::build(&sphere_scene(0.2, 4000)).expect("builds");
    let one = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .expect("pool")
        .install(|| surface_of(&b, 0));
    let many = rayon::ThreadPoolBuilder::new()
        .num_threads(3)
        .build()
        .expect("pool")
        .install(|| surface_of(&b, 0));
    assert_eq!(one, many);
}

fn temp_dir(name: &str) -> std::path::PathBuf {
    let dir =
        std::env::temp_dir().join(format!("springbead-surface-{}-{name}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("temp dir");
    dir
}

#[test]
fn an_exported_obj_reads_back_with_the_same_counts() {
    let b = body::build(&sphere_scene(0.2, 4000)).expect("builds");
    let mesh = surface_of(&b, 0);
    let path = temp_dir("obj").join("sphere.obj");
    surface::write_mesh(&mesh, &path, MeshFormat::Obj).expect("writes");
    let (models, _) = tobj::load_obj(
        &path,
        &tobj::LoadOptions {
            single_index: true,
            ..Default::default()
        },
    )
    .expect("tobj reads it");
    assert_eq!(models.len(), 1);
    let m = &models[0].mesh;
    assert_eq!(m.positions.len() / 3, mesh.positions.len());
    assert_eq!(m.normals.len() / 3, mesh.normals.len());
    assert_eq!(m.indices.len() / 3, mesh.triangles.len());
    // tobj may renumber the vertices; the triangles' corners must be the same points (f32
    // written in its shortest exact form reads back bit for bit).
    let corner = |i: u32| {
        let i = 3 * i as usize;
        glam::Vec3::from_slice(&m.positions[i..i + 3])
    };
    let same = mesh
        .triangles
        .iter()
        .flatten()
        .zip(&m.indices)
        .all(|(&a, &b)| mesh.positions[a as usize] == corner(b));
    assert!(same, "the triangles read back are not the ones written");
    // No temporary file is left beside it.
    let names: Vec<_> = std::fs::read_dir(path.parent().expect("folder"))
        .expect("list")
        .filter_map(|e| e.ok())
        .map(|e| e.file_name())
        .collect();
    assert_eq!(names, vec![std::ffi::OsString::from("sphere.obj")]);
}

/// A reader for exactly the PLY the exporter writes (binary little-endian, float x y z nx
/// ny nz, uchar-counted int faces): vertices and triangles.
fn read_ply(bytes: &[u8]) -> (Vec<[f32; 6]>, Vec<[i32; 3]>) {
    let end = b"end_header\n";
    let at = bytes
        .windows(end.len())
        .position(|w| w == end)
        .expect("a header")
        + end.len();
    let header = std::str::from_utf8(&bytes[..at]).expect("ASCII header");
    assert!(header.starts_with("ply\nformat binary_little_endian 1.0\n"));
    let count = |element: &str| -> usize {
        header
            .lines()
            .find_map(|l| l.strip_prefix(&format!("element {element} ")))
            .expect("element line")
            .parse()
            .expect("a count")
    };
    let (nv, nf) = (count("vertex"), count("face"));
    let mut body = &bytes[at..];
    let mut take = |n: usize| {
        let (a, b) = body.split_at(n);
        body = b;
        a
    };
    let vertices = (0..nv)
        .map(|_| {
            let mut v = [0f32; 6];
            for x in &mut v {
                *x = f32::from_le_bytes(take(4).try_into().expect("4 bytes"));
            }
            v
        })
        .collect();
    let faces = (0..nf)
        .map(|_| {
            assert_eq!(take(1), [3], "triangles only");
            [0; 3].map(|_: i32| i32::from_le_bytes(take(4).try_into().expect("4 bytes")))
        })
        .collect();
    assert!(body.is_empty(), "{} bytes after the faces", body.len());
    (vertices, faces)
}

#[test]
fn an_exported_ply_reads_back_with_the_same_counts() {
    let b = body::build(&sphere_scene(0.2, 4000)).expect("builds");
    let mesh = surface_of(&b, 0);
    let path = temp_dir("ply").join("sphere.ply");
    surface::write_mesh(&mesh, &path, MeshFormat::Ply).expect("writes");
    let (vertices, faces) = read_ply(&std::fs::read(&path).expect("read"));
    assert_eq!(vertices.len(), mesh.positions.len());
    assert_eq!(faces.len(), mesh.triangles.len());
    assert_eq!(vertices[7][..3], mesh.positions[7].to_array());
    assert_eq!(vertices[7][3..], mesh.normals[7].to_array());
    assert_eq!(faces[3].map(|i| i as u32), mesh.triangles[3]);
}

/// Mean absolute error per channel (0..255) the offline egg may have against its reference.
/// lavapipe draws it to the byte every time; another adapter rasterises and filters the
/// shadow map a little differently along edges, which costs a fraction of a level.
const OFFLINE_TOLERANCE: f64 = 1.0;

fn offline_egg(
    ctx: &springbead::sim::gpu::GpuContext,
    tweak: impl Fn(&mut springbead::render::mesh::MeshCapture),
) -> image::RgbaImage {
    use springbead::sim::{IntegratorKind, Params, Simulation};
    let scene = registry::scene("egg").expect("egg");
    let b = body::build(&scene).expect("builds");
    let sim = Simulation::new(
        &b,
        Params::from_scene(&scene, &b),
        IntegratorKind::ExplicitEuler,
    )
    .expect("valid");
    let mut cap =
        springbead::render::mesh::MeshCapture::new(ctx, &scene, 160, 120).expect("renderer");
    tweak(&mut cap);
    cap.frame(ctx, &sim, b.spacing_m).expect("frame").0
}

#[test]
fn snapshot_of_the_offline_egg_with_its_shadow() {
    let Some(ctx) = common::gpu() else { return };
    let img = offline_egg(&ctx, |_| {});
    common::check_snapshot(&ctx, "egg_offline", &img, OFFLINE_TOLERANCE);
    // The snapshot sees the light: moving it moves the shading and the shadow.
    let moved = offline_egg(&ctx, |c| {
        c.settings.light_dir = glam::Vec3::new(-0.6, 1.0, 0.2)
    });
    let err = common::mae(&img, &moved);
    assert!(
        err > OFFLINE_TOLERANCE,
        "moving the light changed the picture by only {err:.3}"
    );
}

#[test]
#[ignore = "a parameter sweep: SPRINGBEAD_SWEEP=radius,cell,iterations;..."]
fn sweep_surface_settings() {
    let b = body::build(&sphere_scene(0.3, 20_000)).expect("builds");
    let centre = glam::Vec3::new(0.0, 0.5, 0.0);
    let want = 4.0 / 3.0 * std::f64::consts::PI * 0.027;
    let sweep = std::env::var("SPRINGBEAD_SWEEP").unwrap_or_default();
    for item in sweep.split(';').filter(|s| !s.is_empty()) {
        let v: Vec<f32> = item
            .split(',')
            .map(|x| x.parse().expect("number"))
            .collect();
        let settings = FieldSettings {
            radius_spacings: v[0],
            cell_spacings: v[1],
            smoothing_iterations: v[2] as usize,
            ..FieldSettings::default()
        };
        let t = std::time::Instant::now();
        let s = surface::material_surface(&b.positions, &b.material, 0, b.spacing_m, &settings);
        let ms = t.elapsed().as_secs_f64() * 1e3;
        let (mean, p90) = face_normal_angles(&s.mesh, centre);
        let err = (s.mesh.volume_m3() - want) / want;
        eprintln!(
            "R {} cell {} it {}: normals {mean:.2} (p90 {p90:.2}) volume {:+.2} % open {} tris {} {ms:.0} ms",
            v[0],
            v[1],
            v[2],
            100.0 * err,
            s.mesh.open_edges(),
            s.mesh.triangles.len()
        );
    }
    let small = body::build(&sphere_scene(0.2, 4000)).expect("builds");
    let run = |n| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(n)
            .build()
            .expect("pool")
            .install(|| surface_of(&small, 0))
    };
    let (one, many) = (run(1), run(3));
    let mut a: Vec<[u32; 3]> = one
        .positions
        .iter()
        .map(|p| p.to_array().map(f32::to_bits))
        .collect();
    let mut c: Vec<[u32; 3]> = many
        .positions
        .iter()
        .map(|p| p.to_array().map(f32::to_bits))
        .collect();
    a.sort();
    c.sort();
    eprintln!(
        "threads: {} vs {} vertices, same sorted positions {}, same meshes {}",
        one.positions.len(),
        many.positions.len(),
        a == c,
        one == many
    );
}
