//! The types every layer shares: the neighbour table and its empty-slot marker, the state,
//! the integrator kind, the parameters and the obstacles, and the histogram's grid
//! ([`grid`], pure geometry).
//!
//! A leaf: it imports nothing from the crate, so `scene`, `body`, `sim` and everything above
//! them can name these types without depending on one another (tests/layers.rs checks it).

pub mod grid;
mod integrator;
mod params;
mod state;
mod table;

pub use integrator::IntegratorKind;
pub use params::{
    FloorObstacle, MAX_MATERIALS, MaterialParams, ParamError, Params, SphereObstacle,
};
pub use state::State;
pub use table::{NO_PARTNER, NeighborTable, slot_index};
