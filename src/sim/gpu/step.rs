//! The solver's steps: which kernels a step dispatches, in the order of the CPU's plain path,
//! recorded into one compute pass per call ([`GpuSolver::run`]), and the stages timed alone.

use super::GpuSolver;
use super::layout::WORKGROUP;
use super::pipelines::Kernel;
use crate::gpu::GpuError;
use crate::model::IntegratorKind;
use crate::sim::terms::{Over, TermId, Terms};

impl GpuSolver {
    pub(super) fn groups(&self, n: u32) -> u32 {
        n.div_ceil(WORKGROUP).max(1)
    }

    /// Workgroups for a pass over `over`.
    fn groups_over(&self, over: Over) -> u32 {
        match over {
            Over::Beads => self.groups(self.beads),
            Over::Cells => self.groups(self.capacity),
            // The bucket passes loop over what one dispatch does not cover.
            Over::Buckets => self
                .groups(crate::sim::cpu::liquid_pairs::table_mask(self.beads as usize) + 2)
                .min(65_535),
            Over::One => 1,
        }
    }

    /// The passes the terms `on` dispatch before a force evaluation, in the term table's
    /// order (the estimated velocities' twins with `estimated`), from the pipelines the
    /// solver built from the same table.
    fn term_dispatches(&self, on: Terms, estimated: bool) -> Vec<(&Kernel, u32)> {
        on.iter()
            .flat_map(|t| self.pipelines.terms[t.id() as usize].iter())
            .map(|(kernel, twin, pass)| {
                let kernel = match twin {
                    Some(twin) if estimated => twin,
                    _ => kernel,
                };
                (kernel, self.groups_over(pass.over))
            })
            .collect()
    }

    /// The histogram's passes alone: the grid, the counts and their gradient.
    pub(super) fn histogram(&self, pass: &mut wgpu::ComputePass<'_>, estimated: bool) {
        let on = Terms(TermId::CellPressure.bit());
        for (kernel, groups) in self.term_dispatches(on, estimated) {
            self.dispatch(pass, kernel, groups);
        }
    }

    /// The forces' grids and bins: every enabled term's passes, in table order.
    fn force_grids(&self, pass: &mut wgpu::ComputePass<'_>, estimated: bool) {
        for (kernel, groups) in self.term_dispatches(Terms::enabled(&self.params), estimated) {
            self.dispatch(pass, kernel, groups);
        }
    }

    /// The dispatches of `stage` (`histogram`, `cut`, `springs`, `integrate` or
    /// `obstacles`) in one step of this solver's integrator, as [`Self::encode_step`]
    /// records them once the start-of-step acceleration is known; empty where the step
    /// skips the stage (no pressure, no cutting, no obstacle), as the CPU's are then.
    fn stage_dispatches(&self, stage: &str) -> Vec<(&Kernel, u32)> {
        let p = &self.pipelines;
        let n = self.groups(self.beads);
        let verlet = self.kind == IntegratorKind::VelocityVerlet;
        let on = Terms::enabled(&self.params);
        let cuts = self.params.cutting || self.params.melt_rate_per_s > 0.0;
        let obstacles = self.params.sphere.is_some() || self.params.floor.is_some();
        match stage {
            // Verlet evaluates the forces (and so the histogram) twice a step.
            "histogram" => {
                let mut d = Vec::new();
                for estimated in [false, true].into_iter().take(if verlet { 2 } else { 1 }) {
                    d.extend(self.term_dispatches(on, estimated));
                }
                d
            }
            "cut" if cuts => vec![(&p.cut, n)],
            "springs" if verlet => vec![(&p.forces_if_cut, n), (&p.forces_estimated, n)],
            "springs" => vec![(&p.forces, n)],
            "integrate" => match self.kind {
                IntegratorKind::VelocityVerlet => vec![(&p.kick_drift, n), (&p.kick, n)],
                IntegratorKind::SymplecticEuler => vec![(&p.symplectic_euler, n)],
                _ => vec![(&p.explicit_euler, n)],
            },
            "obstacles" if obstacles => vec![(&p.obstacles, n)],
            _ => Vec::new(),
        }
    }

    pub(super) fn dispatch(&self, pass: &mut wgpu::ComputePass<'_>, kernel: &Kernel, groups: u32) {
        pass.set_pipeline(&kernel.pipeline);
        pass.dispatch_workgroups(groups, 1, 1);
    }

    /// Records one step, in the order of the CPU's plain path.
    fn encode_step(&mut self, pass: &mut wgpu::ComputePass<'_>) {
        let p = &self.pipelines;
        let n = self.groups(self.beads);
        let cuts = self.params.cutting || self.params.melt_rate_per_s > 0.0;
        if cuts {
            self.dispatch(pass, &p.cut, n);
        }
        match self.kind {
            IntegratorKind::VelocityVerlet => {
                self.force_grids(pass, false);
                // The start-of-step acceleration: on the first step, and again in a step
                // whose cut pass cut something (the CPU twin invalidates its cache then).
                let start = if self.acc_valid {
                    &p.forces_if_cut
                } else {
                    &p.forces
                };
                self.dispatch(pass, start, n);
                self.dispatch(pass, &p.kick_drift, n);
                self.force_grids(pass, true);
                self.dispatch(pass, &p.forces_estimated, n);
                self.dispatch(pass, &p.kick, n);
                self.acc_valid = true;
            }
            kind => {
                self.force_grids(pass, false);
                self.dispatch(pass, &p.forces, n);
                let update = if kind == IntegratorKind::SymplecticEuler {
                    &p.symplectic_euler
                } else {
                    &p.explicit_euler
                };
                self.dispatch(pass, update, n);
            }
        }
        if self.params.sphere.is_some() || self.params.floor.is_some() {
            self.dispatch(pass, &p.obstacles, n);
        }
        self.dispatch(pass, &p.advance, 1);
    }

    /// Runs `steps` steps in one submission and waits for them.
    pub fn run(&mut self, steps: u64) -> Result<(), GpuError> {
        if steps == 0 {
            return Ok(());
        }
        let ctx = self.ctx.clone();
        ctx.scoped("running the step", || {
            let mut encoder = ctx
                .device
                .create_command_encoder(&wgpu::CommandEncoderDescriptor {
                    label: Some("steps"),
                });
            {
                let mut pass = encoder.begin_compute_pass(&wgpu::ComputePassDescriptor {
                    label: Some("steps"),
                    timestamp_writes: None,
                });
                pass.set_bind_group(0, &self.bind_group, &[]);
                for _ in 0..steps {
                    self.encode_step(&mut pass);
                }
            }
            ctx.queue.submit([encoder.finish()]);
        })?;
        ctx.wait()?;
        self.steps += steps;
        self.time_s += steps as f64 * self.params.dt_s as f64;
        Ok(())
    }

    /// The entry points that [`Self::time_stages`] times for `stage`, in order (empty where
    /// the step skips it).
    pub fn stage_kernels(&self, stage: &str) -> Vec<&'static str> {
        self.stage_dispatches(stage)
            .iter()
            .map(|(k, _)| k.entry)
            .collect()
    }

    /// Wall-clock ms per step of each stage alone (`histogram`, `cut`, `springs`,
    /// `integrate`, `obstacles`), each run `reps` times in one submission, with the kernels
    /// of this solver's integrator (see `Self::stage_dispatches`; a stage the step skips
    /// takes 0 ms). The stages change the state as they run; time a solver that is not
    /// used afterwards.
    pub fn time_stages(&mut self, reps: u64) -> Result<Vec<(&'static str, f64)>, GpuError> {
        let ctx = self.ctx.clone();
        let mut out = Vec::new();
        for stage in ["histogram", "cut", "springs", "integrate", "obstacles"] {
            let dispatches = self.stage_dispatches(stage);
            if dispatches.is_empty() {
                out.push((stage, 0.0));
                continue;
            }
            let t = std::time::Instant::now();
            ctx.scoped("timing a stage", || {
                let mut encoder = ctx.device.create_command_encoder(&Default::default());
                {
                    let mut pass = encoder.begin_compute_pass(&Default::default());
                    pass.set_bind_group(0, &self.bind_group, &[]);
                    for _ in 0..reps {
                        for (pipe, groups) in &dispatches {
                            self.dispatch(&mut pass, pipe, *groups);
                        }
                    }
                }
                ctx.queue.submit([encoder.finish()]);
            })?;
            ctx.wait()?;
            out.push((stage, t.elapsed().as_secs_f64() * 1e3 / reps.max(1) as f64));
        }
        Ok(out)
    }

    /// Runs only the histogram stages (grid, clear, splat, gradient) on the current positions.
    pub fn run_histogram(&mut self) -> Result<(), GpuError> {
        let ctx = self.ctx.clone();
        ctx.scoped("running the histogram", || {
            let mut encoder = ctx.device.create_command_encoder(&Default::default());
            {
                let mut pass = encoder.begin_compute_pass(&Default::default());
                pass.set_bind_group(0, &self.bind_group, &[]);
                self.histogram(&mut pass, false);
            }
            ctx.queue.submit([encoder.finish()]);
        })?;
        ctx.wait()
    }
}
