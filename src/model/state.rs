//! The state every integrator advances.

use glam::Vec3A;

/// Positions and velocities of every bead, struct of arrays (16-byte padded vectors, like
/// the WGSL `vec4<f32>` storage buffers).
#[derive(Debug, Default, PartialEq)]
pub struct State {
    pub pos: Vec<Vec3A>,
    pub vel: Vec<Vec3A>,
}

impl Clone for State {
    fn clone(&self) -> Self {
        Self {
            pos: self.pos.clone(),
            vel: self.vel.clone(),
        }
    }

    /// Into the buffers `self` already has, as [`crate::model::NeighborTable`]'s.
    fn clone_from(&mut self, source: &Self) {
        self.pos.clone_from(&source.pos);
        self.vel.clone_from(&source.vel);
    }
}
