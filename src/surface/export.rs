//! Mesh files: Wavefront OBJ (text, `v`, `vn`, `f a//a b//b c//c`) and PLY
//! (binary little-endian: float x y z nx ny nz per vertex, a uchar-counted int list per
//! face). Each file is written under a temporary name in the same folder and renamed when
//! complete, so a reader never sees half a mesh.

use std::io::Write as _;
use std::path::{Path, PathBuf};

use super::SurfaceMesh;

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum MeshFormat {
    Obj,
    Ply,
}

impl MeshFormat {
    pub fn extension(self) -> &'static str {
        match self {
            MeshFormat::Obj => "obj",
            MeshFormat::Ply => "ply",
        }
    }
}

#[derive(Debug, thiserror::Error)]
#[error("cannot write {}: {source}", path.display())]
pub struct ExportError {
    pub path: PathBuf,
    #[source]
    pub source: std::io::Error,
}

fn write_obj(mesh: &SurfaceMesh, w: &mut impl std::io::Write) -> std::io::Result<()> {
    writeln!(w, "# springbead iso-surface")?;
    for p in &mesh.positions {
        writeln!(w, "v {} {} {}", p.x, p.y, p.z)?;
    }
    for n in &mesh.normals {
        writeln!(w, "vn {} {} {}", n.x, n.y, n.z)?;
    }
    for t in &mesh.triangles {
        // OBJ counts from 1.
        let [a, b, c] = t.map(|i| i as u64 + 1);
        writeln!(w, "f {a}//{a} {b}//{b} {c}//{c}")?;
    }
    Ok(())
}

fn write_ply(mesh: &SurfaceMesh, w: &mut impl std::io::Write) -> std::io::Result<()> {
    write!(
        w,
        "ply\nformat binary_little_endian 1.0\ncomment springbead iso-surface\n\
         element vertex {}\nproperty float x\nproperty float y\nproperty float z\n\
         property float nx\nproperty float ny\nproperty float nz\n\
         element face {}\nproperty list uchar int vertex_indices\nend_header\n",
        mesh.positions.len(),
        mesh.triangles.len()
    )?;
    for (p, n) in mesh.positions.iter().zip(&mesh.normals) {
        for v in [p.x, p.y, p.z, n.x, n.y, n.z] {
            w.write_all(&v.to_le_bytes())?;
        }
    }
    for t in &mesh.triangles {
        w.write_all(&[3])?;
        for &i in t {
            w.write_all(&(i as i32).to_le_bytes())?;
        }
    }
    Ok(())
}

/// Writes `mesh` to `path` in `format`, atomically (a temporary file beside it, renamed).
pub fn write_mesh(mesh: &SurfaceMesh, path: &Path, format: MeshFormat) -> Result<(), ExportError> {
    let fail = |path: &Path| {
        let path = path.to_path_buf();
        move |source| ExportError { path, source }
    };
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    let tmp = path.with_file_name(format!(".{name}.tmp"));
    let file = std::fs::File::create(&tmp).map_err(fail(&tmp))?;
    let mut w = std::io::BufWriter::with_capacity(1 << 20, file);
    match format {
        MeshFormat::Obj => write_obj(mesh, &mut w),
        MeshFormat::Ply => write_ply(mesh, &mut w),
    }
    .map_err(fail(&tmp))?;
    w.flush().map_err(fail(&tmp))?;
    drop(w);
    std::fs::rename(&tmp, path).map_err(fail(path))
}
