//! `springbead bench speed`: milliseconds per full step and per stage against bead count.
//!
//! Each size is built from the bunny scene with the requested bead count (20 connections),
//! warmed up, then timed over `repeats` runs of `steps` steps; the CSV has the median, min
//! and max of the per-step time of each run. The `step` row is the wall clock of the whole
//! step (the stages and the blow-up guard's check); the stage rows are the stages' own
//! timers. The Euler methods are timed on both CPU paths:
//! `plain` (one pass per stage, each the twin of a shader) and `fused` (the histogram made
//! beside one pass for cut and springs, then one pass for pressure, integration and
//! obstacles; its `springs` column is the step less the histogram, cut to integration).
//! The log and every row of the CSV name the CPU, its vector extensions and the fused
//! kernel, since the fused step's speed depends on them (doc/benchmarks.md).

use std::path::Path;
use std::sync::Arc;
use std::time::Instant;

use crate::scene::registry;
use crate::sim::cpu::fused_step::FusedKernel;
use crate::sim::gpu::{GpuContext, GpuSolver};
use crate::sim::{IntegratorKind, Params, Simulation, cpu::StageTimes};

/// The CPU a benchmark runs on: its model and the vector extensions the kernels pick from.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct CpuInfo {
    /// `model name` of /proc/cpuinfo on Linux; elsewhere, or without one, the architecture.
    pub model: String,
    pub avx512f: bool,
    /// The byte permutes the sixteen-lane kernel's packed table needs.
    pub avx512vbmi: bool,
    pub avx2: bool,
}

impl CpuInfo {
    /// This machine's.
    pub fn detect() -> Self {
        let model = std::fs::read_to_string("/proc/cpuinfo")
            .ok()
            .and_then(|text| model_name(&text))
            .unwrap_or_else(|| format!("unknown {} CPU", std::env::consts::ARCH));
        #[cfg(target_arch = "x86_64")]
        let (avx512f, avx512vbmi, avx2) = (
            is_x86_feature_detected!("avx512f"),
            is_x86_feature_detected!("avx512vbmi"),
            is_x86_feature_detected!("avx2"),
        );
        #[cfg(not(target_arch = "x86_64"))]
        let (avx512f, avx512vbmi, avx2) = (false, false, false);
        Self {
            model,
            avx512f,
            avx512vbmi,
            avx2,
        }
    }

    /// The extensions present, `+`-joined (`avx512f+avx512vbmi+avx2`), or `none`.
    pub fn simd(&self) -> String {
        let present: Vec<&str> = [
            (self.avx512f, "avx512f"),
            (self.avx512vbmi, "avx512vbmi"),
            (self.avx2, "avx2"),
        ]
        .into_iter()
        .filter_map(|(has, name)| has.then_some(name))
        .collect();
        if present.is_empty() {
            "none".into()
        } else {
            present.join("+")
        }
    }

    /// One line for the log: the model, AVX-512 and AVX2, and the fused kernels.
    pub fn describe(&self) -> String {
        let yes = |b: bool| if b { "yes" } else { "no" };
        format!(
            "cpu: {} (AVX-512: {}, AVX2: {}); fused kernel: {} for one material, {} for several",
            self.model,
            yes(self.avx512f),
            yes(self.avx2),
            FusedKernel::best(true).name(),
            FusedKernel::best(false).name()
        )
    }
}

/// The first `model name` of /proc/cpuinfo's text, as one CSV field (no commas or quotes).
fn model_name(cpuinfo: &str) -> Option<String> {
    cpuinfo
        .lines()
        .filter_map(|l| l.split_once(':'))
        .find(|(key, _)| key.trim() == "model name")
        .map(|(_, v)| {
            v.replace([',', '"'], " ")
                .split_whitespace()
                .collect::<Vec<_>>()
                .join(" ")
        })
        .filter(|m| !m.is_empty())
}

/// What to measure.
#[derive(Clone, Debug)]
pub struct SpeedConfig {
    pub sizes: Vec<u32>,
    pub connections: u32,
    pub steps: u64,
    pub repeats: usize,
    pub warmup: u64,
    pub integrators: Vec<IntegratorKind>,
    /// Time the GPU backend too, when an adapter exists.
    pub gpu: bool,
}

impl Default for SpeedConfig {
    fn default() -> Self {
        Self {
            sizes: vec![20_000, 100_000, 1_000_000],
            connections: 20,
            steps: 20,
            repeats: 5,
            warmup: 5,
            integrators: IntegratorKind::ALL.to_vec(),
            gpu: true,
        }
    }
}

/// One line of `speed.csv`.
#[derive(Clone, Debug, PartialEq)]
pub struct SpeedRow {
    pub backend: &'static str,
    /// `fused` (the fast path) or `plain` (one pass per stage).
    pub path: &'static str,
    pub integrator: IntegratorKind,
    pub beads: usize,
    pub connections: u32,
    pub stage: &'static str,
    pub ms_median: f64,
    pub ms_min: f64,
    pub ms_max: f64,
    /// What ran it: the fused kernel (`fused` rows), the GPU adapter (`gpu` rows); empty
    /// for the plain path.
    pub kernel: String,
}

impl SpeedRow {
    /// The row of a stage's per-step samples (ms): their median, min and max.
    pub fn from_samples(
        backend: &'static str,
        path: &'static str,
        integrator: IntegratorKind,
        beads: usize,
        connections: u32,
        stage: &'static str,
        mut ms: Vec<f64>,
    ) -> Self {
        ms.sort_by(f64::total_cmp);
        Self {
            backend,
            path,
            integrator,
            beads,
            connections,
            stage,
            ms_median: ms.get(ms.len() / 2).copied().unwrap_or(f64::NAN),
            ms_min: ms.first().copied().unwrap_or(f64::NAN),
            ms_max: ms.last().copied().unwrap_or(f64::NAN),
            kernel: String::new(),
        }
    }

    /// The row, naming what ran it (see [`SpeedRow::kernel`]).
    pub fn ran_by(self, kernel: &str) -> Self {
        Self {
            kernel: kernel.replace([',', '"'], " "),
            ..self
        }
    }

    /// One line for the log.
    pub fn summary(&self) -> String {
        format!(
            "{:<17} N={:<8} {:8.3} ms/step (min {:.3}, max {:.3}), {:.1} ns/bead-step",
            self.integrator.name(),
            self.beads,
            self.ms_median,
            self.ms_min,
            self.ms_max,
            self.ns_per_bead_step()
        )
    }

    pub fn ns_per_bead_step(&self) -> f64 {
        self.ms_median * 1e6 / self.beads as f64
    }
}

/// A stage's name and how to read its time.
type StageColumn = (&'static str, fn(&StageTimes) -> f64);

const STAGES: [StageColumn; 6] = [
    ("step", StageTimes::total_ms),
    ("cut", |t| t.cut_ms),
    ("histogram", |t| t.histogram_ms),
    ("springs", |t| t.springs_ms),
    ("integrate", |t| t.integrate_ms),
    ("obstacles", |t| t.obstacles_ms),
];

/// Runs the benchmark; `progress` hears one line per measurement.
pub fn run(cfg: &SpeedConfig, mut progress: impl FnMut(&str)) -> anyhow::Result<Vec<SpeedRow>> {
    let mut rows = Vec::new();
    progress(&CpuInfo::detect().describe());
    let gpu = if cfg.gpu {
        match GpuContext::new() {
            Ok(ctx) => Some(Arc::new(ctx)),
            Err(e) => {
                progress(&format!("{e}: the GPU columns are left out"));
                None
            }
        }
    } else {
        None
    };
    for &n in &cfg.sizes {
        let mut scene = registry::scene("bunny")?;
        scene.beads = n;
        for m in &mut scene.materials {
            m.connections = cfg.connections;
        }
        scene.validate()?;
        let body = crate::body::build(&scene)?;
        progress(&format!(
            "built {} beads in {:.0} ms",
            body.report.beads, body.report.build_ms
        ));
        let params = Params::from_scene(&scene, &body);
        let runs = cfg.integrators.iter().flat_map(|&kind| {
            let fused = crate::sim::cpu::fused_step::integrator_supported(kind);
            [(kind, "plain", false)]
                .into_iter()
                .chain(fused.then_some((kind, "fused", true)))
        });
        for (kind, path, fused) in runs {
            let mut sim = Simulation::new(&body, params, kind)?;
            sim.fused = fused;
            sim.run(cfg.warmup);
            let mut per_run: Vec<(StageTimes, f64)> = Vec::new();
            for _ in 0..cfg.repeats.max(1) {
                sim.times = StageTimes::default();
                let t = Instant::now();
                sim.run(cfg.steps);
                per_run.push((sim.times, t.elapsed().as_secs_f64() * 1e3));
            }
            for (stage, pick) in STAGES {
                let ms: Vec<f64> = per_run
                    .iter()
                    .map(|(t, wall_ms)| {
                        // The whole step is the wall clock of the run: the stages and what
                        // lies between them (the blow-up guard's check, the sphere's move).
                        (if stage == "step" { *wall_ms } else { pick(t) }) / cfg.steps as f64
                    })
                    .collect();
                let kernel = if fused { sim.fused_kernel.name() } else { "" };
                let row = SpeedRow::from_samples(
                    "cpu",
                    path,
                    kind,
                    body.report.beads,
                    cfg.connections,
                    stage,
                    ms,
                )
                .ran_by(kernel);
                if stage == "step" {
                    let kernel = if fused {
                        format!(" [{kernel}]")
                    } else {
                        String::new()
                    };
                    progress(&format!("cpu {path:<5} {}{kernel}", row.summary()));
                }
                rows.push(row);
            }
        }
        if let Some(ctx) = &gpu {
            // Each GPU row times its own integrator's kernels (`GpuSolver::time_stages`);
            // integrators without a GPU twin get no GPU rows.
            for kind in cfg.integrators.iter().filter(|&&k| !GpuSolver::supports(k)) {
                progress(&format!(
                    "gpu       {}: no GPU implementation, no GPU rows",
                    kind.name()
                ));
            }
            for &kind in cfg.integrators.iter().filter(|&&k| GpuSolver::supports(k)) {
                let sim = Simulation::new(&body, params, kind)?;
                let mut solver = GpuSolver::new(ctx.clone(), &sim)?;
                solver.run(cfg.warmup)?;
                let mut full = Vec::new();
                for _ in 0..cfg.repeats.max(1) {
                    let t = Instant::now();
                    solver.run(cfg.steps)?;
                    full.push(t.elapsed().as_secs_f64() * 1e3 / cfg.steps as f64);
                }
                let mut stages: Vec<(&'static str, Vec<f64>)> = Vec::new();
                for _ in 0..cfg.repeats.max(1) {
                    for (stage, ms) in solver.time_stages(cfg.steps)? {
                        match stages.iter_mut().find(|(s, _)| *s == stage) {
                            Some((_, v)) => v.push(ms),
                            None => stages.push((stage, vec![ms])),
                        }
                    }
                }
                for (stage, ms) in std::iter::once(("step", full)).chain(stages) {
                    // A stage row names the kernels it timed after the adapter.
                    let kernels = kernels_label(&solver.stage_kernels(stage));
                    let ran_by = if kernels.is_empty() {
                        ctx.adapter.name.clone()
                    } else {
                        format!("{}: {kernels}", ctx.adapter.name)
                    };
                    let row = SpeedRow::from_samples(
                        "gpu",
                        "gpu",
                        kind,
                        body.report.beads,
                        cfg.connections,
                        stage,
                        ms,
                    )
                    .ran_by(&ran_by);
                    if stage == "step" {
                        progress(&format!(
                            "gpu       {} on {}",
                            row.summary(),
                            ctx.adapter.name
                        ));
                    }
                    rows.push(row);
                }
            }
        }
    }
    Ok(rows)
}

/// The entry points a stage ran, `+`-joined, a repetition once with its count
/// (Verlet's two histograms a step: `bounds_reset+...+histogram_gradient x2`).
fn kernels_label(entries: &[&str]) -> String {
    let n = entries.len();
    let period = (1..=n)
        .find(|&p| n.is_multiple_of(p) && entries.chunks(p).all(|c| c == &entries[..p]))
        .unwrap_or(n);
    let once = entries[..period].join("+");
    match n.checked_div(period) {
        Some(times) if times > 1 => format!("{once} x{times}"),
        _ => once,
    }
}

/// Writes `speed.csv` into `dir` (through a temporary file, renamed when complete). The
/// last columns name this machine's CPU (`cpu`, `simd`: see [`CpuInfo`]) and what ran the
/// row (`kernel`), after the timing columns, so readers by column number keep working.
pub fn write_csv(rows: &[SpeedRow], dir: &Path) -> anyhow::Result<std::path::PathBuf> {
    let cpu = CpuInfo::detect();
    let simd = cpu.simd();
    let mut lines = vec![
        "backend,path,integrator,beads,connections,stage,ms_median,ms_min,ms_max,ns_per_bead_step,cpu,simd,kernel"
            .to_string(),
    ];
    lines.extend(rows.iter().map(|r| {
        format!(
            "{},{},{},{},{},{},{:.4},{:.4},{:.4},{:.2},{},{simd},{}",
            r.backend,
            r.path,
            r.integrator.name(),
            r.beads,
            r.connections,
            r.stage,
            r.ms_median,
            r.ms_min,
            r.ms_max,
            r.ns_per_bead_step(),
            cpu.model,
            r.kernel
        )
    }));
    Ok(crate::output::write_lines(dir, "speed.csv", &lines)?)
}

/// Draws `speed.png`: ns per bead-step against bead count, log-log, one line per backend,
/// path and integrator (full steps only).
pub fn write_chart(rows: &[SpeedRow], dir: &Path) -> anyhow::Result<()> {
    use super::charts::{Panel, Series, draw, palette};
    let mut keys: Vec<(&str, &str, IntegratorKind)> = Vec::new();
    for r in rows.iter().filter(|r| r.stage == "step") {
        let k = (r.backend, r.path, r.integrator);
        if !keys.contains(&k) {
            keys.push(k);
        }
    }
    let series = keys
        .iter()
        .enumerate()
        .map(|(i, (backend, path, kind))| Series {
            name: format!("{backend} {path} {}", kind.name()).replace("gpu gpu", "gpu"),
            points: rows
                .iter()
                .filter(|r| {
                    r.stage == "step"
                        && r.backend == *backend
                        && r.path == *path
                        && r.integrator == *kind
                })
                .map(|r| (r.beads as f64, r.ns_per_bead_step()))
                .collect(),
            color: palette(i),
            joined: true,
            emphasis: false,
        })
        .collect();
    let panel = Panel {
        title: "cost of a full step per bead (20 connections)".into(),
        x_label: "beads".into(),
        y_label: "ns per bead-step".into(),
        series,
    };
    draw(&dir.join("speed.png"), (1000, 750), 1, &[panel])
}

#[cfg(test)]
mod tests {
    use super::{kernels_label, model_name};

    #[test]
    fn a_repeated_kernel_sequence_is_named_once_with_its_count() {
        assert_eq!(kernels_label(&["a", "b", "a", "b"]), "a+b x2");
        assert_eq!(kernels_label(&["kick_drift", "kick"]), "kick_drift+kick");
        assert_eq!(kernels_label(&["forces"]), "forces");
        assert_eq!(kernels_label(&[]), "");
    }

    #[test]
    fn the_model_is_the_first_model_name_as_one_csv_field() {
        let text = "processor\t: 0\nvendor_id\t: AuthenticAMD\nmodel\t\t: 49\nmodel name\t: AMD EPYC, \"7B12\"  64-Core\nflags\t: avx2\n\nprocessor\t: 1\nmodel name\t: other\n";
        assert_eq!(model_name(text).as_deref(), Some("AMD EPYC 7B12 64-Core"));
        assert_eq!(model_name("processor : 0\nmodel name :  \n"), None);
        assert_eq!(model_name(""), None);
    }
}
