//! The solver's compute pipelines, one [`Kernel`] per entry point of its stage table.

use super::stages::STAGES;
use crate::gpu::GpuError;
use crate::gpu::stages::{index, pipeline_layout};

/// A compute pipeline and its entry point.
pub(super) struct Kernel {
    pub(super) entry: &'static str,
    pub(super) pipeline: wgpu::ComputePipeline,
}

/// The compute pipelines, by entry point.
pub(super) struct Pipelines {
    pub(super) bounds_reset: Kernel,
    pub(super) bounds_beads: Kernel,
    pub(super) grid_finish: Kernel,
    pub(super) histogram_clear: Kernel,
    pub(super) histogram_splat: Kernel,
    pub(super) histogram_gradient: Kernel,
    pub(super) momentum_splat: Kernel,
    pub(super) momentum_splat_estimated: Kernel,
    pub(super) cell_flow: Kernel,
    pub(super) pair_clear: Kernel,
    pub(super) pair_count: Kernel,
    pub(super) pair_scan: Kernel,
    pub(super) pair_scatter: Kernel,
    pub(super) pair_sort: Kernel,
    pub(super) pair_density: Kernel,
    pub(super) pair_force: Kernel,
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
        Ok(Pipelines {
            bounds_reset: pipe("grid", "bounds_reset")?,
            bounds_beads: pipe("grid", "bounds_beads")?,
            grid_finish: pipe("grid", "grid_finish")?,
            histogram_clear: pipe("histogram_clear", "histogram_clear")?,
            histogram_splat: pipe("histogram_splat", "histogram_splat")?,
            histogram_gradient: pipe("histogram_gradient", "histogram_gradient")?,
            momentum_splat: pipe("histogram_splat", "momentum_splat")?,
            momentum_splat_estimated: pipe("histogram_splat", "momentum_splat_estimated")?,
            cell_flow: pipe("histogram_gradient", "cell_flow")?,
            pair_clear: pipe("liquid_pairs", "pair_clear")?,
            pair_count: pipe("liquid_pairs", "pair_count")?,
            pair_scan: pipe("liquid_pairs", "pair_scan")?,
            pair_scatter: pipe("liquid_pairs", "pair_scatter")?,
            pair_sort: pipe("liquid_pairs", "pair_sort")?,
            pair_density: pipe("liquid_pairs", "pair_density")?,
            pair_force: pipe("liquid_pairs", "pair_force")?,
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
