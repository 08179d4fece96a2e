//! The built-in scenes, one registry for every subcommand, the viewer, replays and tests.
//!
//! Each scene is a TOML file in `assets/scenes/`, embedded in the binary so springbead runs
//! from any folder.

use super::{Scene, SceneError};

/// A built-in scene: its name, one line about it, and its TOML text.
pub struct SceneEntry {
    pub name: &'static str,
    pub summary: &'static str,
    pub toml: &'static str,
}

pub const SCENES: &[SceneEntry] = &[
    SceneEntry {
        name: "bunny",
        summary: "the Stanford bunny, 20k beads, 20 connections, a solid sphere beside it (paper Fig. 3)",
        toml: include_str!("../../assets/scenes/bunny.toml"),
    },
    SceneEntry {
        name: "egg",
        summary: "a yolk (20 connections) inside egg white (4 connections) dropped on the floor (paper Fig. 1)",
        toml: include_str!("../../assets/scenes/egg.toml"),
    },
    SceneEntry {
        name: "chain",
        summary: "a straight chain of 64 beads, alpha springs only, no gravity or pressure (analytic tests)",
        toml: include_str!("../../assets/scenes/chain.toml"),
    },
];

const ASSETS: &[(&str, &[u8])] = &[("bunny.obj", include_bytes!("../../assets/bunny.obj"))];

/// The bytes of an embedded asset.
pub fn builtin_asset(name: &str) -> Option<&'static [u8]> {
    ASSETS.iter().find(|(n, _)| *n == name).map(|(_, b)| *b)
}

pub fn builtin_asset_names() -> Vec<&'static str> {
    ASSETS.iter().map(|(n, _)| *n).collect()
}

/// Loads a built-in scene by name.
pub fn scene(name: &str) -> Result<Scene, SceneError> {
    let entry = SCENES
        .iter()
        .find(|e| e.name == name)
        .ok_or_else(|| SceneError::Unknown(name.to_string()))?;
    Scene::from_toml(entry.toml, &format!("builtin scene `{name}`"))
}

/// A built-in scene name, or else a path to a scene file.
pub fn scene_by_name_or_file(name_or_path: &str) -> Result<Scene, SceneError> {
    if SCENES.iter().any(|e| e.name == name_or_path) {
        return scene(name_or_path);
    }
    let path = std::path::Path::new(name_or_path);
    if path.extension().is_some_and(|e| e == "toml") || path.exists() {
        return Scene::from_file(path);
    }
    Err(SceneError::Unknown(name_or_path.to_string()))
}
