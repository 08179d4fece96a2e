//! What comes back from the GPU: the grid, the state, the springs, the clock and the
//! histogram, each copied through a staging buffer; and the whole body into a [`Simulation`].

use glam::Vec3A;

use super::GpuSolver;
use super::layout::{Clock, Grid};
use crate::gpu::GpuError;
use crate::sim::Simulation;
use crate::sim::integrators::State;

impl GpuSolver {
    /// Computes the grid of the current positions on the GPU and reads it back (48 bytes).
    pub fn refresh_grid(&self) -> Result<Grid, GpuError> {
        let ctx = &self.ctx;
        let p = &self.pipelines;
        let pass_of = |entry: &str| {
            p.term_pass(entry).ok_or_else(|| GpuError::Stage {
                stage: "grid".into(),
                problem: format!("the cell pressure's passes have no {entry}"),
            })
        };
        let (reset, beads, finish) = (
            pass_of("bounds_reset")?,
            pass_of("bounds_beads")?,
            pass_of("grid_finish")?,
        );
        ctx.scoped("computing the grid", || {
            let mut encoder = ctx.device.create_command_encoder(&Default::default());
            {
                let mut pass = encoder.begin_compute_pass(&Default::default());
                pass.set_bind_group(0, &self.bind_group, &[]);
                self.dispatch(&mut pass, reset, 1);
                self.dispatch(&mut pass, beads, self.groups(self.beads));
                self.dispatch(&mut pass, finish, 1);
            }
            ctx.queue.submit([encoder.finish()]);
        })?;
        let bytes = self.read(&self.buffers.grid, std::mem::size_of::<Grid>() as u64)?;
        Ok(*bytemuck::from_bytes(&bytes))
    }

    /// Copies `size` bytes of a buffer back to the CPU.
    pub(super) fn read(&self, buffer: &wgpu::Buffer, size: u64) -> Result<Vec<u8>, GpuError> {
        let ctx = &self.ctx;
        let staging = ctx.scoped("reading back", || {
            let staging = ctx.device.create_buffer(&wgpu::BufferDescriptor {
                label: Some("readback"),
                size: size.max(4),
                usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
                mapped_at_creation: false,
            });
            let mut encoder = ctx.device.create_command_encoder(&Default::default());
            encoder.copy_buffer_to_buffer(buffer, 0, &staging, 0, size);
            ctx.queue.submit([encoder.finish()]);
            staging
        })?;
        let (tx, rx) = std::sync::mpsc::channel();
        staging.slice(..).map_async(wgpu::MapMode::Read, move |r| {
            let _ = tx.send(r);
        });
        ctx.wait()?;
        rx.recv()
            .map_err(|e| GpuError::Wgpu {
                context: "reading back".into(),
                message: e.to_string(),
            })?
            .map_err(|e| GpuError::Wgpu {
                context: "reading back".into(),
                message: e.to_string(),
            })?;
        let bytes = staging
            .slice(..)
            .get_mapped_range()
            .map_err(|e| GpuError::Wgpu {
                context: "reading back".into(),
                message: e.to_string(),
            })?
            .to_vec();
        Ok(bytes[..size as usize].to_vec())
    }

    fn read_vec4s(&self, buffer: &wgpu::Buffer) -> Result<Vec<Vec3A>, GpuError> {
        let bytes = self.read(buffer, self.beads as u64 * 16)?;
        let v: &[[f32; 4]] = bytemuck::cast_slice(&bytes);
        Ok(v.iter().map(|a| Vec3A::new(a[0], a[1], a[2])).collect())
    }

    /// Positions and velocities.
    pub fn download_state(&self) -> Result<State, GpuError> {
        Ok(State {
            pos: self.read_vec4s(&self.buffers.pos)?,
            vel: self.read_vec4s(&self.buffers.vel)?,
        })
    }

    /// The neighbour table's partners (with the cuts made on the GPU).
    pub fn download_partners(&self) -> Result<Vec<u32>, GpuError> {
        let bytes = self.read(&self.buffers.partner, self.buffers.partner.size())?;
        Ok(bytemuck::cast_slice(&bytes).to_vec())
    }

    /// The clock: step, slots cut, the sphere's centre.
    pub fn download_clock(&self) -> Result<Clock, GpuError> {
        let bytes = self.read(&self.buffers.clock, std::mem::size_of::<Clock>() as u64)?;
        Ok(*bytemuck::from_bytes(&bytes))
    }

    /// The grid of the last histogram and its counts.
    pub fn download_histogram(&self) -> Result<(Grid, Vec<u32>), GpuError> {
        let bytes = self.read(&self.buffers.grid, std::mem::size_of::<Grid>() as u64)?;
        let grid: Grid = *bytemuck::from_bytes(&bytes);
        let cells = (grid.dims[3] as u64).min(self.capacity as u64);
        let counts = self.read(&self.buffers.counts, cells * 4)?;
        Ok((grid, bytemuck::cast_slice(&counts).to_vec()))
    }

    /// Writes the GPU's state, springs, clock and sphere back into `sim`.
    pub fn download_into(&self, sim: &mut Simulation) -> Result<(), GpuError> {
        sim.state = self.download_state()?;
        sim.table_mut().partner = self.download_partners()?;
        let clock = self.download_clock()?;
        sim.springs_cut = self.springs_cut_before + clock.springs_cut as u64 / 2;
        sim.steps = self.steps;
        sim.time_s = self.time_s;
        if let Some(s) = &mut sim.params.sphere {
            s.center_m = Vec3A::new(
                clock.sphere_center[0],
                clock.sphere_center[1],
                clock.sphere_center[2],
            );
        }
        Ok(())
    }
}
