//! springbead: spring-bead animation of viscoelastic materials (Tamura et al., SIGGRAPH 2006
//! sketch, after Rouse 1953).
//!
//! Data walks one way: [`scene`] (what to simulate) → [`body`] (beads, the random chain, the
//! cross-links) → [`sim`] (the model and its solvers) → summaries, benchmarks, pictures; [`surface`] turns beads into meshes.
//! [`gpu`] (the device, the adapter checks, the stage tables' machinery) sits below them all.
//! See ARCHITECTURE.md.

pub mod bench;
pub mod body;
pub mod cli;
pub mod gpu;
pub mod input_file;
pub mod model;
pub mod output;
pub mod render;
pub mod scene;
pub mod session;
pub mod sim;
pub mod surface;
pub mod viewer;
