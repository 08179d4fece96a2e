//! The histogram's grid, at its old path: it is pure geometry, and lives in
//! [`crate::model::grid`] so that the layers below the solver (the renderer's volume) share
//! it.

pub use crate::model::grid::*;
