//! The solver's compute pipelines, one [`Kernel`] per entry point of its stage table.

use super::stages::STAGES;
use crate::gpu::GpuError;
use crate::gpu::stages::{index, pipeline_layout};
use crate::sim::terms::{GpuPass, TERMS};

/// A compute pipeline and its entry point.
pub(super) struct Kernel {
    pub(super) entry: &'static str,
    pub(super) pipeline: wgpu::ComputePipeline,
}

/// The compute pipelines: the force terms' passes, built from the term table, and the
/// step's own by entry point.
pub(super) struct Pipelines {
    /// Each term's passes (`terms[id as usize]`, in its `GpuPlan` order): the pipeline and,
    /// where the pass has one, its estimated velocities' twin.
    pub(super) terms: Vec<Vec<(Kernel, Option<Kernel>, GpuPass)>>,
    pub(super) cut: Kernel,
    pub(super) forces: Kernel,
    pub(super) forces_estimated: Kernel,
    pub(super) forces_if_cut: Kernel,
    pub(super) explicit_euler: Kernel,
    pub(super) symplectic_euler: Kernel,
    pub(super) kick_drift: Kernel,
    pub(super) kick: Kernel,
    pub(super) obstacles: Kernel,
    pub(super) advance: Kernel,
}

impl Pipelines {
    /// Every stage's pipelines, on the shared bind group `layout`.
    pub(super) fn new(d: &wgpu::Device, layout: &wgpu::BindGroupLayout) -> Result<Self, GpuError> {
        let pipeline_layout = pipeline_layout(d, "springbead stages", &[layout]);
        let modules: Vec<wgpu::ShaderModule> = STAGES.iter().map(|s| s.module(d)).collect();
        let pipe = |stage: &str, entry: &str| {
            let i = index(STAGES, stage)?;
            let stage = &STAGES[i];
            Ok::<_, GpuError>(Kernel {
                entry: stage.entry(entry, false)?,
                pipeline: stage.compute_pipeline(d, &pipeline_layout, &modules[i], entry, false)?,
            })
        };
        let mut terms = Vec::with_capacity(TERMS.len());
        for t in TERMS {
            let mut passes = Vec::new();
            for &pass in t.gpu().map_or(&[][..], |plan| plan.before_forces) {
                let twin = if pass.estimated_twin {
                    Some(pipe(pass.stage, &format!("{}_estimated", pass.entry))?)
                } else {
                    None
                };
                passes.push((pipe(pass.stage, pass.entry)?, twin, pass));
            }
            terms.push(passes);
        }
        Ok(Pipelines {
            terms,
            cut: pipe("springs", "cut")?,
            forces: pipe("springs", "forces")?,
            forces_estimated: pipe("springs", "forces_estimated")?,
            forces_if_cut: pipe("springs", "forces_if_cut")?,
            explicit_euler: pipe("explicit_euler", "explicit_euler")?,
            symplectic_euler: pipe("symplectic_euler", "symplectic_euler")?,
            kick_drift: pipe("velocity_verlet", "kick_drift")?,
            kick: pipe("velocity_verlet", "kick")?,
            obstacles: pipe("obstacles", "obstacles")?,
            advance: pipe("obstacles", "advance")?,
        })
    }
}

impl Pipelines {
    /// The terms' pass of entry point `entry` (the grid's passes, which the solver also runs
    /// alone).
    pub(super) fn term_pass(&self, entry: &str) -> Option<&Kernel> {
        self.terms
            .iter()
            .flatten()
            .find(|(k, _, _)| k.entry == entry)
            .map(|(k, _, _)| k)
    }
}
