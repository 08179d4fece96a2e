//! The modules form layers that import one way only (ARCHITECTURE.md, "Layers"): a module
//! may name `crate::X` only where X is in an earlier layer. This reads the sources, so a
//! cycle such as scene -> sim -> body -> scene cannot come back unnoticed.

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};

/// The layers, lowest first. Modules of one layer do not import one another.
const LAYERS: &[&[&str]] = &[
    &["input_file"],
    &["model", "output"],
    &["gpu"],
    &["scene"],
    &["body"],
    &["sim"],
    &["surface"],
    &["render"],
    &["session"],
    &["viewer", "bench"],
    &["cli"],
];

fn layer_of(module: &str) -> Option<usize> {
    LAYERS.iter().position(|l| l.contains(&module))
}

/// The top module a source file belongs to: `src/sim/cpu/springs.rs` -> `sim`,
/// `src/output.rs` -> `output`, `src/main.rs` -> `cli`.
fn module_of(src: &Path, file: &Path) -> Option<String> {
    let rel = file.strip_prefix(src).ok()?;
    let first = rel.components().next()?.as_os_str().to_str()?;
    let name = first.strip_suffix(".rs").unwrap_or(first);
    match name {
        "lib" => None,
        "main" => Some("cli".into()),
        other => Some(other.into()),
    }
}

/// The code of a file without comments and without its trailing `#[cfg(test)] mod tests`
/// (unit tests may build whole scenes; the layers are about the library's code).
fn code_of(text: &str) -> String {
    let mut out = String::new();
    let lines: Vec<&str> = text.lines().collect();
    for (i, line) in lines.iter().enumerate() {
        let t = line.trim_start();
        if t.starts_with("#[cfg(test)]")
            && lines
                .get(i + 1)
                .is_some_and(|next| next.trim_start().starts_with("mod tests"))
        {
            break;
        }
        let code = match line.find("//") {
            Some(at) => &line[..at],
            None => line,
        };
        out.push_str(code);
        out.push('\n');
    }
    out
}

/// Every top module that `code` names through `crate::` (paths and `use crate::{a, b::c}`).
fn named_modules(code: &str) -> BTreeSet<String> {
    let mut found = BTreeSet::new();
    let mut rest = code;
    while let Some(at) = rest.find("crate::") {
        let before = rest[..at].chars().next_back();
        rest = &rest[at + "crate::".len()..];
        if before.is_some_and(|c| c.is_alphanumeric() || c == '_') {
            continue; // e.g. `springbead_crate::`
        }
        if let Some(group) = rest.strip_prefix('{') {
            let end = group.find('}').unwrap_or(group.len());
            for item in group[..end].split(',') {
                let name: String = item
                    .trim()
                    .chars()
                    .take_while(|c| c.is_alphanumeric() || *c == '_')
                    .collect();
                if !name.is_empty() {
                    found.insert(name);
                }
            }
        } else {
            let name: String = rest
                .chars()
                .take_while(|c| c.is_alphanumeric() || *c == '_')
                .collect();
            if !name.is_empty() {
                found.insert(name);
            }
        }
    }
    found
}

/// The imports of `module` against the layer order, as one line each.
fn violations(module: &str, code: &str) -> Vec<String> {
    let Some(own) = layer_of(module) else {
        return vec![format!(
            "module `{module}` is in no layer of tests/layers.rs"
        )];
    };
    named_modules(code)
        .into_iter()
        .filter(|named| named != module)
        .filter_map(|named| match layer_of(&named) {
            Some(l) if l < own => None,
            Some(_) => Some(format!(
                "`{module}` imports `{named}`, which is not below it"
            )),
            // Items of lib.rs itself (none today) or a module missing from the table.
            None => Some(format!(
                "`{module}` names `crate::{named}`, which is in no layer"
            )),
        })
        .collect()
}

fn rust_files(dir: &Path, out: &mut Vec<PathBuf>) {
    for entry in std::fs::read_dir(dir).expect("read src") {
        let path = entry.expect("dir entry").path();
        if path.is_dir() {
            rust_files(&path, out);
        } else if path.extension().is_some_and(|e| e == "rs") {
            out.push(path);
        }
    }
}

#[test]
fn every_module_imports_only_from_layers_below_it() {
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("src");
    let mut files = Vec::new();
    rust_files(&src, &mut files);
    files.sort();
    assert!(files.len() > 20, "found only {} source files", files.len());
    let mut problems = Vec::new();
    for file in &files {
        let Some(module) = module_of(&src, file) else {
            continue;
        };
        let text = std::fs::read_to_string(file).expect("read source");
        for v in violations(&module, &code_of(&text)) {
            problems.push(format!("{}: {v}", file.display()));
        }
    }
    assert!(
        problems.is_empty(),
        "imports against the layer order:\n{}",
        problems.join("\n")
    );
}

#[test]
fn every_top_module_of_lib_rs_has_a_layer() {
    let lib = std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("src/lib.rs"))
        .expect("read lib.rs");
    let modules: Vec<&str> = lib
        .lines()
        .filter_map(|l| l.trim().strip_prefix("pub mod "))
        .map(|l| l.trim_end_matches(';'))
        .collect();
    assert!(
        modules.contains(&"model"),
        "lib.rs has no `model`: {modules:?}"
    );
    for m in modules {
        assert!(
            layer_of(m).is_some(),
            "`{m}` is in no layer of tests/layers.rs"
        );
    }
}

#[test]
fn the_checker_finds_an_upward_import() {
    // The cycle this test exists for: scene naming sim, in both spellings.
    let code = code_of("use crate::sim::IntegratorKind;\nfn f() {}\n");
    assert_eq!(violations("scene", &code).len(), 1);
    let grouped = code_of("use crate::{model::Params, render::FORMAT};\n");
    assert_eq!(
        violations("sim", &grouped),
        vec!["`sim` imports `render`, which is not below it".to_owned()]
    );
    // Comments and unit tests do not count; same-layer neighbours do.
    let commented =
        code_of("// see crate::viewer\n#[cfg(test)]\nmod tests {\n use crate::cli;\n}\n");
    assert!(violations("scene", &commented).is_empty());
    assert_eq!(violations("bench", "crate::viewer::x").len(), 1);
    assert!(violations("body", "crate::scene::Scene; crate::model::State").is_empty());
}

/// The renderer draws what the solvers compute without naming them: it takes plain data
/// (`render::BeadView`: positions, materials, `model::Params`) and, for the GPU solver,
/// the `gpu::GpuBody` trait (its buffers and counts), which the solver implements. Its
/// layer is above sim's, so the layer order alone would let it import sim.
#[test]
fn render_does_not_name_sim() {
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("src");
    let mut files = Vec::new();
    rust_files(&src.join("render"), &mut files);
    files.sort();
    assert!(files.len() > 5, "found only {} render files", files.len());
    let found: Vec<String> = files
        .iter()
        .filter(|f| {
            let code = code_of(&std::fs::read_to_string(f).expect("read source"));
            named_modules(&code).contains("sim")
        })
        .map(|f| {
            f.strip_prefix(&src)
                .expect("under src")
                .display()
                .to_string()
        })
        .collect();
    assert!(
        found.is_empty(),
        "render must not name `crate::sim` (pass plain data or a `crate::gpu` trait instead): {}",
        found.join(", ")
    );
}

/// The one outer frame loop: outside `session`, frames are stepped only through
/// `Session::run` (render, replay, export, the demo) and `Session::step_frame_of` (one frame
/// of N steps: `sim`, `export --steps`), except by the viewer, which steps one frame per tick
/// of its window (`Viewer::whole_frames`, the live thread). A command that loops over frames
/// by itself again shows up here.
#[test]
fn frames_are_stepped_by_the_one_frame_driver() {
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("src");
    let mut files = Vec::new();
    rust_files(&src, &mut files);
    let mut found = Vec::new();
    for file in &files {
        let rel = file.strip_prefix(&src).expect("under src");
        if rel.starts_with("session") || rel.starts_with("viewer") {
            continue;
        }
        let code = code_of(&std::fs::read_to_string(file).expect("read source"));
        for call in [
            ".step_frame(",
            ".advance(Some",
            ".advance(None",
            ".begin_frame(",
            ".end_frames(",
        ] {
            if code.contains(call) {
                found.push(format!("{}: {call}", rel.display()));
            }
        }
    }
    assert!(
        found.is_empty(),
        "frame loops outside the driver:\n{}",
        found.join("\n")
    );
    let viewer: Vec<String> = files
        .iter()
        .filter(|f| f.strip_prefix(&src).is_ok_and(|r| r.starts_with("viewer")))
        .map(|f| code_of(&std::fs::read_to_string(f).expect("read source")))
        .collect();
    let advances: usize = viewer.iter().map(|c| c.matches(".advance(").count()).sum();
    assert_eq!(
        advances, 2,
        "the viewer steps frames in two places only (whole frames, live)"
    );
}
