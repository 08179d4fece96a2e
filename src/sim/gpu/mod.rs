//! The GPU backend: the same model in WGSL compute shaders, one file per stage in
//! `shaders/`, each the twin of a CPU stage of the same name.
//!
//! State stays on the GPU between steps; a call to [`GpuSolver::run`] records all its
//! steps into one submission, and nothing is read back unless asked for. Histogram and grid
//! bounds use integer atomics, so the grid is the same in every run and, for the same
//! positions, bit-identical to the CPU's. GPU errors (validation, out of memory, a lost
//! device) come back as [`GpuError`] values, never as a panic in the step loop.

pub mod layout;

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

use glam::Vec3A;
use wgpu::util::DeviceExt as _;

use super::grid::{MAX_CELLS, SPLAT_ONE};
use super::integrators::{IntegratorKind, State};
use super::{Coefficients, Params, Simulation};
use crate::scene::MAX_MATERIALS;
use layout::{
    Clock, FLAG_CUTTING, FLAG_FLOOR, FLAG_PRESSURE, FLAG_SPHERE, Grid, Pair, SimParams, WORKGROUP,
};

/// `shaders/common.wgsl`, prepended to every stage.
pub const COMMON: &str = include_str!("../../../shaders/common.wgsl");

/// Every compute stage: its name (the file `shaders/<name>.wgsl`) and source.
pub const STAGES: &[(&str, &str)] = &[
    ("grid", include_str!("../../../shaders/grid.wgsl")),
    (
        "histogram_clear",
        include_str!("../../../shaders/histogram_clear.wgsl"),
    ),
    (
        "histogram_splat",
        include_str!("../../../shaders/histogram_splat.wgsl"),
    ),
    (
        "histogram_gradient",
        include_str!("../../../shaders/histogram_gradient.wgsl"),
    ),
    ("springs", include_str!("../../../shaders/springs.wgsl")),
    (
        "explicit_euler",
        include_str!("../../../shaders/explicit_euler.wgsl"),
    ),
    (
        "symplectic_euler",
        include_str!("../../../shaders/symplectic_euler.wgsl"),
    ),
    (
        "velocity_verlet",
        include_str!("../../../shaders/velocity_verlet.wgsl"),
    ),
    ("obstacles", include_str!("../../../shaders/obstacles.wgsl")),
];

/// The full WGSL source of a stage (common definitions first).
pub fn stage_source(stage: &str) -> Option<String> {
    STAGES
        .iter()
        .find(|(n, _)| *n == stage)
        .map(|(_, s)| format!("{COMMON}\n{s}"))
}

#[derive(Debug, thiserror::Error)]
pub enum GpuError {
    #[error("no GPU adapter: {0}")]
    NoAdapter(String),
    #[error("cannot open the GPU device: {0}")]
    Device(String),
    #[error("GPU {context}: {message}")]
    Wgpu { context: String, message: String },
    #[error("the GPU device was lost: {0}")]
    Lost(String),
    #[error(
        "{integrator} has no GPU implementation (GPU integrators: explicit-euler, symplectic-euler, velocity-verlet)"
    )]
    Unsupported { integrator: IntegratorKind },
    #[error(
        "the body needs {needed} bytes in one GPU buffer ({what}); this adapter allows {limit}"
    )]
    TooLarge {
        what: &'static str,
        needed: u64,
        limit: u64,
    },
}

/// Which adapter the GPU backend runs on, as the JSON summary reports it.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct AdapterDesc {
    pub name: String,
    pub backend: String,
    pub device_type: String,
}

/// An opened GPU device.
pub struct GpuContext {
    pub device: wgpu::Device,
    pub queue: wgpu::Queue,
    pub adapter: AdapterDesc,
    pub limits: wgpu::Limits,
    lost: Arc<AtomicBool>,
}

impl GpuContext {
    /// Opens the adapter wgpu picks, honouring `WGPU_BACKEND` and `WGPU_ADAPTER_NAME`.
    pub fn new() -> Result<Self, GpuError> {
        let instance =
            wgpu::Instance::new(wgpu::InstanceDescriptor::new_without_display_handle_from_env());
        let adapter = pollster::block_on(wgpu::util::initialize_adapter_from_env_or_default(
            &instance, None,
        ))
        .map_err(|e| GpuError::NoAdapter(e.to_string()))?;
        Self::open(&adapter)
    }

    /// Opens a device on `adapter` (the viewer picks one that can draw to its window).
    pub fn open(adapter: &wgpu::Adapter) -> Result<Self, GpuError> {
        let info = adapter.get_info();
        let limits = adapter.limits();
        let (device, queue) = pollster::block_on(adapter.request_device(&wgpu::DeviceDescriptor {
            label: Some("springbead"),
            required_features: wgpu::Features::empty(),
            required_limits: limits.clone(),
            ..Default::default()
        }))
        .map_err(|e| GpuError::Device(e.to_string()))?;
        let lost = Arc::new(AtomicBool::new(false));
        let flag = lost.clone();
        device.set_device_lost_callback(move |reason, message| {
            log::error!("GPU device lost ({reason:?}): {message}");
            flag.store(true, Ordering::SeqCst);
        });
        Ok(Self {
            device,
            queue,
            adapter: AdapterDesc {
                name: info.name,
                backend: format!("{:?}", info.backend).to_lowercase(),
                device_type: format!("{:?}", info.device_type),
            },
            limits,
            lost,
        })
    }

    fn check_lost(&self) -> Result<(), GpuError> {
        if self.lost.load(Ordering::SeqCst) {
            Err(GpuError::Lost("see the log".into()))
        } else {
            Ok(())
        }
    }

    /// Runs `f` inside validation and out-of-memory error scopes.
    pub fn scoped<T>(&self, context: &str, f: impl FnOnce() -> T) -> Result<T, GpuError> {
        let oom = self.device.push_error_scope(wgpu::ErrorFilter::OutOfMemory);
        let validation = self.device.push_error_scope(wgpu::ErrorFilter::Validation);
        let out = f();
        let v = pollster::block_on(validation.pop());
        let o = pollster::block_on(oom.pop());
        if let Some(e) = v.or(o) {
            return Err(GpuError::Wgpu {
                context: context.to_string(),
                message: e.to_string().replace('\n', " "),
            });
        }
        self.check_lost()?;
        Ok(out)
    }

    /// Maps a MAP_READ buffer whose copies were submitted, waits, and returns its bytes.
    pub fn map_read(&self, buffer: &wgpu::Buffer) -> Result<Vec<u8>, GpuError> {
        let (tx, rx) = std::sync::mpsc::channel();
        buffer.slice(..).map_async(wgpu::MapMode::Read, move |r| {
            let _ = tx.send(r);
        });
        self.wait()?;
        let fail = |e: String| GpuError::Wgpu {
            context: "reading back".into(),
            message: e,
        };
        rx.recv()
            .map_err(|e| fail(e.to_string()))?
            .map_err(|e| fail(e.to_string()))?;
        let bytes = buffer
            .slice(..)
            .get_mapped_range()
            .map_err(|e| fail(e.to_string()))?
            .to_vec();
        buffer.unmap();
        Ok(bytes)
    }

    /// Blocks until the queue is idle.
    pub fn wait(&self) -> Result<(), GpuError> {
        self.device
            .poll(wgpu::PollType::wait_indefinitely())
            .map_err(|e| GpuError::Wgpu {
                context: "poll".into(),
                message: e.to_string(),
            })?;
        self.check_lost()
    }
}

/// Buffers of one body on the GPU.
struct Buffers {
    params: wgpu::Buffer,
    clock: wgpu::Buffer,
    grid: wgpu::Buffer,
    bounds: wgpu::Buffer,
    pos: wgpu::Buffer,
    vel: wgpu::Buffer,
    vel_est: wgpu::Buffer,
    acc: wgpu::Buffer,
    partner: wgpu::Buffer,
    rest: wgpu::Buffer,
    material: wgpu::Buffer,
    counts: wgpu::Buffer,
    gradient: wgpu::Buffer,
}

/// The compute pipelines, by entry point.
struct Pipelines {
    bounds_reset: wgpu::ComputePipeline,
    bounds_beads: wgpu::ComputePipeline,
    grid_finish: wgpu::ComputePipeline,
    histogram_clear: wgpu::ComputePipeline,
    histogram_splat: wgpu::ComputePipeline,
    histogram_gradient: wgpu::ComputePipeline,
    cut: wgpu::ComputePipeline,
    forces: wgpu::ComputePipeline,
    forces_estimated: wgpu::ComputePipeline,
    forces_if_cut: wgpu::ComputePipeline,
    explicit_euler: wgpu::ComputePipeline,
    symplectic_euler: wgpu::ComputePipeline,
    kick_drift: wgpu::ComputePipeline,
    kick: wgpu::ComputePipeline,
    obstacles: wgpu::ComputePipeline,
    advance: wgpu::ComputePipeline,
}

/// A body simulating on the GPU.
pub struct GpuSolver {
    ctx: Arc<GpuContext>,
    kind: IntegratorKind,
    beads: u32,
    width: u32,
    capacity: u32,
    params: Params,
    buffers: Buffers,
    bind_group: wgpu::BindGroup,
    pipelines: Pipelines,
    acc_valid: bool,
    /// Springs cut before the body came to the GPU.
    springs_cut_before: u64,
    /// Steps taken on the GPU.
    pub steps: u64,
    /// Seconds simulated on the GPU.
    pub time_s: f64,
}

/// The bindings every stage shares (a stage declares the ones it uses).
fn bind_group_layout(device: &wgpu::Device) -> wgpu::BindGroupLayout {
    let storage = |binding: u32, read_only: bool| wgpu::BindGroupLayoutEntry {
        binding,
        visibility: wgpu::ShaderStages::COMPUTE,
        ty: wgpu::BindingType::Buffer {
            ty: wgpu::BufferBindingType::Storage { read_only },
            has_dynamic_offset: false,
            min_binding_size: None,
        },
        count: None,
    };
    let mut entries = vec![wgpu::BindGroupLayoutEntry {
        binding: 0,
        visibility: wgpu::ShaderStages::COMPUTE,
        ty: wgpu::BindingType::Buffer {
            ty: wgpu::BufferBindingType::Uniform,
            has_dynamic_offset: false,
            min_binding_size: None,
        },
        count: None,
    }];
    for b in 1..=12 {
        entries.push(storage(b, b == 9 || b == 10));
    }
    device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
        label: Some("springbead stages"),
        entries: &entries,
    })
}

/// The GPU form of the parameters.
fn sim_params(p: &Params, beads: u32, width: u32, capacity: u32) -> SimParams {
    let coef = Coefficients::new(p);
    let mut pairs = [Pair::default(); 16];
    for a in 0..MAX_MATERIALS {
        for b in 0..MAX_MATERIALS {
            let c = coef.pair[a][b];
            pairs[a * 4 + b] = Pair {
                stiffness: c.stiffness,
                damping: c.damping,
                strain_threshold: c.strain_threshold,
                _pad: 0.0,
            };
        }
    }
    let mut flags = 0;
    if p.cutting {
        flags |= FLAG_CUTTING;
    }
    if p.sphere.is_some() {
        flags |= FLAG_SPHERE;
    }
    if p.floor.is_some() {
        flags |= FLAG_FLOOR;
    }
    if p.pressure_n_m > 0.0 {
        flags |= FLAG_PRESSURE;
    }
    let sphere = p.sphere.unwrap_or(super::SphereObstacle {
        center_m: Vec3A::ZERO,
        radius_m: 0.0,
        velocity_m_per_s: Vec3A::ZERO,
    });
    let floor = p.floor.unwrap_or(super::FloorObstacle {
        height_m: 0.0,
        friction: 0.0,
    });
    SimParams {
        gravity: p.gravity_m_s2.extend(0.0).to_array(),
        sphere_velocity: sphere.velocity_m_per_s.extend(sphere.radius_m).to_array(),
        beads,
        width,
        capacity,
        flags,
        dt: p.dt_s,
        pressure: p.pressure_n_m,
        drag: p.drag_n_s_per_m,
        cell: p.cell_m,
        inv_cell: 1.0 / p.cell_m,
        floor_height: floor.height_m,
        floor_friction: floor.friction,
        melt_threshold: super::cpu::springs::melt_cut_threshold(p),
        max_cells: capacity,
        gradient_scale: 1.0 / (SPLAT_ONE as f32 * 2.0 * p.cell_m),
        _pad0: 0,
        _pad1: 0,
        mass: coef.mass,
        inv_mass: coef.inv_mass,
        pairs,
    }
}

fn vec4s(v: &[Vec3A]) -> Vec<[f32; 4]> {
    v.iter().map(|p| [p.x, p.y, p.z, 0.0]).collect()
}

impl GpuSolver {
    /// Uploads a CPU simulation (its state, springs, parameters and step count) to the GPU.
    /// Whether the GPU has a twin of this integrator (the explicit ones but RK4).
    pub fn supports(kind: IntegratorKind) -> bool {
        matches!(
            kind,
            IntegratorKind::ExplicitEuler
                | IntegratorKind::SymplecticEuler
                | IntegratorKind::VelocityVerlet
        )
    }

    pub fn context(&self) -> &Arc<GpuContext> {
        &self.ctx
    }

    pub fn new(ctx: Arc<GpuContext>, sim: &Simulation) -> Result<Self, GpuError> {
        let kind = sim.integrator();
        if !Self::supports(kind) {
            return Err(GpuError::Unsupported { integrator: kind });
        }
        let beads = sim.beads() as u32;
        let width = sim.table().width as u32;
        // The grid may grow to four times the body's first grid (and at most to what one
        // dispatch covers); past that it shrinks around the middle, like the CPU's at
        // MAX_CELLS. A run that stays within it has the CPU's grid exactly.
        let first = sim.histogram_grid_for(&sim.state.pos);
        let max_dispatch = 65_535 * WORKGROUP as usize;
        let capacity = (first.cells() * 4).clamp(1 << 16, MAX_CELLS.min(max_dispatch)) as u32;
        let limit = ctx.limits.max_storage_buffer_binding_size;
        for (what, bytes) in [
            ("neighbour table", sim.table().partner.len() as u64 * 4),
            ("positions", beads as u64 * 16),
            ("gradient grid", capacity as u64 * 16),
        ] {
            if bytes > limit {
                return Err(GpuError::TooLarge {
                    what,
                    needed: bytes,
                    limit,
                });
            }
        }
        let d = &ctx.device;
        let storage = wgpu::BufferUsages::STORAGE
            | wgpu::BufferUsages::COPY_SRC
            | wgpu::BufferUsages::COPY_DST;
        let init = |label: &str, contents: &[u8], usage: wgpu::BufferUsages| {
            d.create_buffer_init(&wgpu::util::BufferInitDescriptor {
                label: Some(label),
                contents,
                usage,
            })
        };
        let zeroed = |label: &str, size: u64| {
            d.create_buffer(&wgpu::BufferDescriptor {
                label: Some(label),
                size: size.max(16),
                usage: storage,
                mapped_at_creation: false,
            })
        };
        let (buffers, bind_group, pipelines) = ctx.scoped("setting up the solver", || {
            let p = sim_params(&sim.params, beads, width, capacity);
            let clock = Clock {
                step_lo: sim.steps as u32,
                step_hi: (sim.steps >> 32) as u32,
                springs_cut: 0,
                cuts_this_step: 0,
                sphere_center: sim
                    .params
                    .sphere
                    .map_or(Vec3A::ZERO, |s| s.center_m)
                    .extend(0.0)
                    .to_array(),
            };
            let material: Vec<u32> = sim.material.iter().map(|&m| m as u32).collect();
            let buffers = Buffers {
                params: init(
                    "params",
                    bytemuck::bytes_of(&p),
                    wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
                ),
                clock: init("clock", bytemuck::bytes_of(&clock), storage),
                grid: zeroed("grid", std::mem::size_of::<Grid>() as u64),
                bounds: zeroed("bounds", 32),
                pos: init(
                    "positions",
                    bytemuck::cast_slice(&vec4s(&sim.state.pos)),
                    storage,
                ),
                vel: init(
                    "velocities",
                    bytemuck::cast_slice(&vec4s(&sim.state.vel)),
                    storage,
                ),
                vel_est: zeroed("estimated velocities", beads as u64 * 16),
                acc: zeroed("accelerations", beads as u64 * 16),
                partner: init(
                    "partners",
                    bytemuck::cast_slice(&sim.table().partner),
                    storage,
                ),
                rest: init(
                    "rest lengths",
                    bytemuck::cast_slice(&sim.table().rest_m),
                    storage,
                ),
                material: init("materials", bytemuck::cast_slice(&material), storage),
                counts: zeroed("histogram", capacity as u64 * 4),
                gradient: zeroed("gradient", capacity as u64 * 16),
            };
            let layout = bind_group_layout(d);
            let b = &buffers;
            let all = [
                &b.params,
                &b.clock,
                &b.grid,
                &b.bounds,
                &b.pos,
                &b.vel,
                &b.vel_est,
                &b.acc,
                &b.partner,
                &b.rest,
                &b.material,
                &b.counts,
                &b.gradient,
            ];
            let entries: Vec<wgpu::BindGroupEntry> = all
                .iter()
                .enumerate()
                .map(|(i, buf)| wgpu::BindGroupEntry {
                    binding: i as u32,
                    resource: buf.as_entire_binding(),
                })
                .collect();
            let bind_group = d.create_bind_group(&wgpu::BindGroupDescriptor {
                label: Some("springbead stages"),
                layout: &layout,
                entries: &entries,
            });
            let pipeline_layout = d.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
                label: Some("springbead stages"),
                bind_group_layouts: &[Some(&layout)],
                immediate_size: 0,
            });
            let modules: Vec<(&str, wgpu::ShaderModule)> = STAGES
                .iter()
                .map(|(name, _)| {
                    let source = stage_source(name).unwrap_or_default();
                    (
                        *name,
                        d.create_shader_module(wgpu::ShaderModuleDescriptor {
                            label: Some(name),
                            source: wgpu::ShaderSource::Wgsl(source.into()),
                        }),
                    )
                })
                .collect();
            let pipe = |stage: &str, entry: &str| {
                let m = modules
                    .iter()
                    .find(|(n, _)| *n == stage)
                    .map(|(_, m)| m)
                    .unwrap_or(&modules[0].1);
                d.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
                    label: Some(entry),
                    layout: Some(&pipeline_layout),
                    module: m,
                    entry_point: Some(entry),
                    compilation_options: Default::default(),
                    cache: None,
                })
            };
            let pipelines = Pipelines {
                bounds_reset: pipe("grid", "bounds_reset"),
                bounds_beads: pipe("grid", "bounds_beads"),
                grid_finish: pipe("grid", "grid_finish"),
                histogram_clear: pipe("histogram_clear", "histogram_clear"),
                histogram_splat: pipe("histogram_splat", "histogram_splat"),
                histogram_gradient: pipe("histogram_gradient", "histogram_gradient"),
                cut: pipe("springs", "cut"),
                forces: pipe("springs", "forces"),
                forces_estimated: pipe("springs", "forces_estimated"),
                forces_if_cut: pipe("springs", "forces_if_cut"),
                explicit_euler: pipe("explicit_euler", "explicit_euler"),
                symplectic_euler: pipe("symplectic_euler", "symplectic_euler"),
                kick_drift: pipe("velocity_verlet", "kick_drift"),
                kick: pipe("velocity_verlet", "kick"),
                obstacles: pipe("obstacles", "obstacles"),
                advance: pipe("obstacles", "advance"),
            };
            (buffers, bind_group, pipelines)
        })?;
        Ok(Self {
            ctx,
            kind,
            beads,
            width,
            capacity,
            params: sim.params,
            buffers,
            bind_group,
            pipelines,
            acc_valid: false,
            springs_cut_before: sim.springs_cut,
            steps: sim.steps,
            time_s: sim.time_s,
        })
    }

    /// The buffers the renderer reads when the GPU simulates: parameters, grid, positions,
    /// materials.
    pub fn render_inputs(&self) -> [&wgpu::Buffer; 4] {
        [
            &self.buffers.params,
            &self.buffers.grid,
            &self.buffers.pos,
            &self.buffers.material,
        ]
    }

    /// Cells the GPU grid may hold.
    pub fn capacity(&self) -> u32 {
        self.capacity
    }

    pub fn beads(&self) -> u32 {
        self.beads
    }

    pub fn params(&self) -> &Params {
        &self.params
    }

    /// Computes the grid of the current positions on the GPU and reads it back (48 bytes).
    pub fn refresh_grid(&self) -> Result<Grid, GpuError> {
        let ctx = &self.ctx;
        ctx.scoped("computing the grid", || {
            let mut encoder = ctx.device.create_command_encoder(&Default::default());
            {
                let mut pass = encoder.begin_compute_pass(&Default::default());
                pass.set_bind_group(0, &self.bind_group, &[]);
                let p = &self.pipelines;
                self.dispatch(&mut pass, &p.bounds_reset, 1);
                self.dispatch(&mut pass, &p.bounds_beads, self.groups(self.beads));
                self.dispatch(&mut pass, &p.grid_finish, 1);
            }
            ctx.queue.submit([encoder.finish()]);
        })?;
        let bytes = self.read(&self.buffers.grid, std::mem::size_of::<Grid>() as u64)?;
        Ok(*bytemuck::from_bytes(&bytes))
    }

    pub fn adapter(&self) -> &AdapterDesc {
        &self.ctx.adapter
    }

    pub fn integrator(&self) -> IntegratorKind {
        self.kind
    }

    /// Replaces the parameters (the sphere keeps the position it has on the GPU). Like the
    /// CPU twin, a change of the sphere alone keeps Verlet's start-of-step acceleration.
    pub fn set_params(&mut self, p: &Params) {
        let forces_changed = Params {
            sphere: None,
            ..self.params
        } != Params { sphere: None, ..*p };
        self.params = *p;
        let gp = sim_params(p, self.beads, self.width, self.capacity);
        self.ctx
            .queue
            .write_buffer(&self.buffers.params, 0, bytemuck::bytes_of(&gp));
        if forces_changed {
            self.acc_valid = false;
        }
    }

    /// Moves the sphere (its centre lives in the GPU's clock).
    pub fn set_sphere_center(&mut self, center: Vec3A) {
        let offset = std::mem::offset_of!(Clock, sphere_center) as u64;
        self.ctx.queue.write_buffer(
            &self.buffers.clock,
            offset,
            bytemuck::bytes_of(&center.extend(0.0).to_array()),
        );
    }

    fn groups(&self, n: u32) -> u32 {
        n.div_ceil(WORKGROUP).max(1)
    }

    fn histogram(&self, pass: &mut wgpu::ComputePass<'_>) {
        let p = &self.pipelines;
        let beads = self.groups(self.beads);
        let cells = self.groups(self.capacity);
        for (pipe, groups) in [
            (&p.bounds_reset, 1),
            (&p.bounds_beads, beads),
            (&p.grid_finish, 1),
            (&p.histogram_clear, cells),
            (&p.histogram_splat, beads),
            (&p.histogram_gradient, cells),
        ] {
            pass.set_pipeline(pipe);
            pass.dispatch_workgroups(groups, 1, 1);
        }
    }

    fn dispatch(
        &self,
        pass: &mut wgpu::ComputePass<'_>,
        pipe: &wgpu::ComputePipeline,
        groups: u32,
    ) {
        pass.set_pipeline(pipe);
        pass.dispatch_workgroups(groups, 1, 1);
    }

    /// Records one step, in the order of the CPU's plain path.
    fn encode_step(&mut self, pass: &mut wgpu::ComputePass<'_>) {
        let p = &self.pipelines;
        let n = self.groups(self.beads);
        let pressure = self.params.pressure_n_m > 0.0;
        let cuts = self.params.cutting || self.params.melt_rate_per_s > 0.0;
        if cuts {
            self.dispatch(pass, &p.cut, n);
        }
        match self.kind {
            IntegratorKind::VelocityVerlet => {
                if pressure {
                    self.histogram(pass);
                }
                // The start-of-step acceleration: on the first step, and again in a step
                // whose cut pass cut something (the CPU twin invalidates its cache then).
                let start = if self.acc_valid {
                    &p.forces_if_cut
                } else {
                    &p.forces
                };
                self.dispatch(pass, start, n);
                self.dispatch(pass, &p.kick_drift, n);
                if pressure {
                    self.histogram(pass);
                }
                self.dispatch(pass, &p.forces_estimated, n);
                self.dispatch(pass, &p.kick, n);
                self.acc_valid = true;
            }
            kind => {
                if pressure {
                    self.histogram(pass);
                }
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

    /// Wall-clock ms per step of each stage alone (`histogram`, `cut`, `springs`,
    /// `integrate`, `obstacles`), each run `reps` times in one submission. The stages change
    /// the state as they run; time a solver that is not used afterwards.
    pub fn time_stages(&mut self, reps: u64) -> Result<Vec<(&'static str, f64)>, GpuError> {
        let ctx = self.ctx.clone();
        let n = self.groups(self.beads);
        let mut out = Vec::new();
        for stage in ["histogram", "cut", "springs", "integrate", "obstacles"] {
            let t = std::time::Instant::now();
            ctx.scoped("timing a stage", || {
                let mut encoder = ctx.device.create_command_encoder(&Default::default());
                {
                    let mut pass = encoder.begin_compute_pass(&Default::default());
                    pass.set_bind_group(0, &self.bind_group, &[]);
                    let p = &self.pipelines;
                    for _ in 0..reps {
                        match stage {
                            "histogram" => self.histogram(&mut pass),
                            "cut" => self.dispatch(&mut pass, &p.cut, n),
                            "springs" => self.dispatch(&mut pass, &p.forces, n),
                            "integrate" => self.dispatch(&mut pass, &p.explicit_euler, n),
                            _ => self.dispatch(&mut pass, &p.obstacles, n),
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
                self.histogram(&mut pass);
            }
            ctx.queue.submit([encoder.finish()]);
        })?;
        ctx.wait()
    }

    /// Copies `size` bytes of a buffer back to the CPU.
    fn read(&self, buffer: &wgpu::Buffer, size: u64) -> Result<Vec<u8>, GpuError> {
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
