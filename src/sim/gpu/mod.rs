//! The GPU backend: the same model in WGSL compute shaders, one file per stage in
//! `shaders/`, each the twin of a CPU stage of the same name.
//!
//! State stays on the GPU between steps; a call to [`GpuSolver::run`] records all its
//! steps into one submission, and nothing is read back unless asked for. Histogram and grid
//! bounds use integer atomics, so the grid is the same in every run and, for the same
//! positions, bit-identical to the CPU's. GPU errors (validation, out of memory, a lost
//! device) come back as [`GpuError`] values, never as a panic in the step loop.

pub mod layout;
pub mod stages;

use std::sync::{Arc, Mutex};

use glam::Vec3A;
use wgpu::util::DeviceExt as _;

use super::grid::{MAX_CELLS, SPLAT_ONE};
use super::integrators::{IntegratorKind, State};
use super::{Coefficients, Params, Simulation};
use crate::model::MAX_MATERIALS;
use layout::{
    Clock, FLAG_CUTTING, FLAG_FLOOR, FLAG_PAIRS, FLAG_PRESSURE, FLAG_SPHERE, FLAG_VISCOSITY, Grid,
    Pair, SimParams, WORKGROUP,
};

pub use stages::{COMMON, STAGES, Stage};

/// Colour format of every render target (the adapter checks in [`Needs`] name it, so it
/// lives here, below the renderer).
pub const FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Rgba8UnormSrgb;

/// Side of the offline renderer's shadow map, texels. 2048 keeps the shadow's edge under a
/// bead spacing for bodies a metre across.
pub const SHADOW_SIZE: u32 = 2048;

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
    /// A stage, entry point or binding that the stage tables (see [`stages`]) lack: a
    /// programming error, reported before anything runs.
    #[error("GPU stage {stage}: {problem}")]
    Stage { stage: String, problem: String },
    /// The adapter lacks a capability (a downlevel flag, a limit, a texture format's use)
    /// that a part of springbead needs; nothing was created on the GPU for it.
    #[error("{what} cannot run on the GPU adapter {adapter}: it lacks {missing}")]
    Missing {
        what: String,
        adapter: String,
        missing: String,
    },
}

/// Which adapter the GPU backend runs on, as the JSON summary reports it.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct AdapterDesc {
    pub name: String,
    pub backend: String,
    pub device_type: String,
}

/// How a texture format is used, checked against the adapter's format features.
#[derive(Clone, Copy, Debug)]
pub struct FormatNeed {
    pub format: wgpu::TextureFormat,
    pub usages: wgpu::TextureUsages,
    /// Sampled with linear filtering, written as a storage texture, blended...
    pub flags: wgpu::TextureFormatFeatureFlags,
}

/// What one part of springbead needs from the adapter beyond WebGPU's downlevel baseline
/// (which GL and old drivers may not reach): checked with [`GpuContext::require`] before the
/// part creates anything, so a missing capability is one [`GpuError::Missing`] line, never a
/// wgpu validation panic.
#[derive(Clone, Copy, Debug)]
pub struct Needs {
    /// The part, as the error names it.
    pub what: &'static str,
    pub flags: wgpu::DownlevelFlags,
    /// Storage buffers one shader stage binds at once.
    pub storage_buffers: u32,
    /// Storage textures one shader stage binds at once.
    pub storage_textures: u32,
    /// Threads in one compute workgroup (along x, and in all).
    pub workgroup: u32,
    /// Side of the largest 2D texture it makes whatever the picture's size.
    pub texture_2d: u32,
    pub formats: &'static [FormatNeed],
}

const F_BIND: wgpu::TextureUsages = wgpu::TextureUsages::TEXTURE_BINDING;
const F_STORE: wgpu::TextureUsages = wgpu::TextureUsages::STORAGE_BINDING;
const F_FILTER: wgpu::TextureFormatFeatureFlags = wgpu::TextureFormatFeatureFlags::FILTERABLE;
const F_WRITE: wgpu::TextureFormatFeatureFlags =
    wgpu::TextureFormatFeatureFlags::STORAGE_WRITE_ONLY;

impl Needs {
    /// The GPU backend: the bindings of [`stages::SOLVER_BINDINGS`] (one uniform, thirteen
    /// storage buffers) in every compute stage, workgroups of [`WORKGROUP`].
    pub const SOLVER: Needs = Needs {
        what: "the GPU solver",
        flags: wgpu::DownlevelFlags::COMPUTE_SHADERS,
        storage_buffers: stages::storage_buffers(stages::SOLVER_BINDINGS),
        storage_textures: 0,
        workgroup: WORKGROUP,
        texture_2d: 0,
        formats: &[],
    };
    /// The slice renderer: the gradient pass writes the normals' 3D storage texture, the
    /// solids read their instances from a storage buffer in the vertex shader, the slices
    /// sample both 3D textures with linear filtering and blend into the sRGB target.
    pub const SLICES: Needs = Needs {
        what: "the slice renderer",
        flags: wgpu::DownlevelFlags::COMPUTE_SHADERS.union(wgpu::DownlevelFlags::VERTEX_STORAGE),
        storage_buffers: 1,
        storage_textures: 1,
        workgroup: 64,
        texture_2d: 0,
        formats: &[
            FormatNeed {
                format: wgpu::TextureFormat::Rgba8Unorm,
                // Storage too: the GPU-made volume writes the same texture.
                usages: F_BIND.union(wgpu::TextureUsages::COPY_DST).union(F_STORE),
                flags: F_FILTER,
            },
            FormatNeed {
                format: wgpu::TextureFormat::Rgba8Snorm,
                usages: F_BIND.union(F_STORE),
                flags: F_FILTER.union(F_WRITE),
            },
            FormatNeed {
                format: FORMAT,
                usages: wgpu::TextureUsages::RENDER_ATTACHMENT.union(wgpu::TextureUsages::COPY_SRC),
                flags: wgpu::TextureFormatFeatureFlags::BLENDABLE,
            },
        ],
    };
    /// The volume made on the GPU: four storage buffers and the density as a write-only
    /// 3D storage texture (or a fifth buffer copied into it, on GL).
    pub const GPU_VOLUME: Needs = Needs {
        what: "the GPU-made volume",
        flags: wgpu::DownlevelFlags::COMPUTE_SHADERS,
        storage_buffers: 5,
        storage_textures: 1,
        workgroup: 64,
        texture_2d: 0,
        formats: &[FormatNeed {
            format: wgpu::TextureFormat::Rgba8Unorm,
            usages: F_STORE,
            flags: F_WRITE,
        }],
    };
    /// The offline renderer: instances from a storage buffer in the vertex shader, a
    /// depth-compare sampler over the 2048² shadow map.
    pub const MESH: Needs = Needs {
        what: "the offline renderer",
        flags: wgpu::DownlevelFlags::VERTEX_STORAGE
            .union(wgpu::DownlevelFlags::COMPARISON_SAMPLERS),
        storage_buffers: 1,
        storage_textures: 0,
        workgroup: 0,
        texture_2d: SHADOW_SIZE,
        formats: &[
            FormatNeed {
                format: wgpu::TextureFormat::Depth32Float,
                usages: F_BIND.union(wgpu::TextureUsages::RENDER_ATTACHMENT),
                flags: wgpu::TextureFormatFeatureFlags::empty(),
            },
            FormatNeed {
                format: FORMAT,
                usages: wgpu::TextureUsages::RENDER_ATTACHMENT.union(wgpu::TextureUsages::COPY_SRC),
                flags: wgpu::TextureFormatFeatureFlags::empty(),
            },
        ],
    };
    /// Every part: the adapter choice prefers adapters that run them all.
    pub const ALL: [Needs; 4] = [Self::SOLVER, Self::SLICES, Self::GPU_VOLUME, Self::MESH];

    /// What of these needs an adapter with `caps`, `limits` and `formats` (the features of
    /// a format) lacks, one phrase each; empty when it has everything.
    pub fn missing(
        &self,
        caps: &wgpu::DownlevelCapabilities,
        limits: &wgpu::Limits,
        formats: impl Fn(wgpu::TextureFormat) -> wgpu::TextureFormatFeatures,
    ) -> Vec<String> {
        let mut out = Vec::new();
        let missing_flags = self.flags.difference(caps.flags);
        for (name, _) in missing_flags.iter_names() {
            out.push(format!("the downlevel flag {name}"));
        }
        let mut limit = |name: &str, needed: u32, has: u32| {
            if has < needed {
                out.push(format!("{name} >= {needed} (it has {has})"));
            }
        };
        limit(
            "max_storage_buffers_per_shader_stage",
            self.storage_buffers,
            limits.max_storage_buffers_per_shader_stage,
        );
        limit(
            "max_storage_textures_per_shader_stage",
            self.storage_textures,
            limits.max_storage_textures_per_shader_stage,
        );
        limit(
            "max_compute_workgroup_size_x",
            self.workgroup,
            limits.max_compute_workgroup_size_x,
        );
        limit(
            "max_compute_invocations_per_workgroup",
            self.workgroup,
            limits.max_compute_invocations_per_workgroup,
        );
        limit(
            "max_texture_dimension_2d",
            self.texture_2d,
            limits.max_texture_dimension_2d,
        );
        for f in self.formats {
            let has = formats(f.format);
            let usages = f.usages.difference(has.allowed_usages);
            let flags = f.flags.difference(has.flags);
            if !usages.is_empty() || !flags.is_empty() {
                out.push(format!("{:?} textures with {usages:?} {flags:?}", f.format));
            }
        }
        out
    }
}

/// Orders adapters: first those that run every part of springbead, then Vulkan, Metal and
/// DX12 before GL (GL lacks view formats and is the slowest path), then by device type
/// (discrete, integrated, other, virtual, software; `WGPU_POWER_PREF=low` puts integrated
/// first). Higher is better.
pub fn adapter_rank(
    backend: wgpu::Backend,
    device_type: wgpu::DeviceType,
    runs_everything: bool,
) -> (bool, u8, u8) {
    let backend = match backend {
        wgpu::Backend::Vulkan | wgpu::Backend::Metal | wgpu::Backend::Dx12 => 2,
        wgpu::Backend::Gl => 1,
        _ => 0,
    };
    let low_power = wgpu::PowerPreference::from_env() == Some(wgpu::PowerPreference::LowPower);
    let device = match device_type {
        wgpu::DeviceType::DiscreteGpu if low_power => 3,
        wgpu::DeviceType::IntegratedGpu if low_power => 4,
        wgpu::DeviceType::DiscreteGpu => 4,
        wgpu::DeviceType::IntegratedGpu => 3,
        wgpu::DeviceType::Other => 2,
        wgpu::DeviceType::VirtualGpu => 1,
        wgpu::DeviceType::Cpu => 0,
    };
    (runs_everything, backend, device)
}

/// Formats a wgpu error (several indented lines) as one line.
fn one_line(text: &str) -> String {
    text.split_whitespace().collect::<Vec<_>>().join(" ")
}

/// An opened GPU device.
pub struct GpuContext {
    pub device: wgpu::Device,
    pub queue: wgpu::Queue,
    pub adapter: AdapterDesc,
    pub limits: wgpu::Limits,
    /// The adapter's downlevel capabilities (what of WebGPU it lacks: GL has no view
    /// formats, GLES 3.0 no compute shaders...).
    pub downlevel: wgpu::DownlevelCapabilities,
    handle: wgpu::Adapter,
    /// Set by the device-lost callback: the reason.
    lost: Arc<Mutex<Option<String>>>,
    /// The first wgpu error raised outside an error scope (wgpu's default handler would
    /// panic), waiting for the next [`GpuContext::scoped`] or check to return it.
    uncaptured: Arc<Mutex<Option<String>>>,
}

impl GpuContext {
    /// Opens the best adapter (see [`GpuContext::choose_adapter`]), honouring
    /// `WGPU_BACKEND`, `WGPU_ADAPTER_NAME` and `WGPU_POWER_PREF`.
    pub fn new() -> Result<Self, GpuError> {
        let instance =
            wgpu::Instance::new(wgpu::InstanceDescriptor::new_without_display_handle_from_env());
        let adapter = Self::choose_adapter(&instance, None)?;
        Self::open(&adapter)
    }

    /// The adapter to use among those `instance` finds (that can draw into `surface`, when
    /// given): the first whose name contains `WGPU_ADAPTER_NAME` (any case) when that is
    /// set, else the best by [`adapter_rank`]. The instance's backends follow `WGPU_BACKEND`.
    pub fn choose_adapter(
        instance: &wgpu::Instance,
        surface: Option<&wgpu::Surface<'_>>,
    ) -> Result<wgpu::Adapter, GpuError> {
        let mut adapters = pollster::block_on(instance.enumerate_adapters(wgpu::Backends::all()));
        let found: Vec<String> = adapters.iter().map(describe).collect();
        if let Some(s) = surface {
            adapters.retain(|a| a.is_surface_supported(s));
        }
        let backends = std::env::var("WGPU_BACKEND")
            .map(|b| format!(" (WGPU_BACKEND={b})"))
            .unwrap_or_default();
        let wanted = std::env::var("WGPU_ADAPTER_NAME")
            .ok()
            .filter(|n| !n.is_empty());
        if let Some(name) = &wanted {
            let name = name.to_lowercase();
            adapters.retain(|a| a.get_info().name.to_lowercase().contains(&name));
        }
        let runs_everything = |a: &wgpu::Adapter| {
            let (caps, limits) = (a.get_downlevel_capabilities(), a.limits());
            Needs::ALL.iter().all(|n| {
                n.missing(&caps, &limits, |f| a.get_texture_format_features(f))
                    .is_empty()
            })
        };
        let best = adapters
            .iter()
            .enumerate()
            // Ties keep wgpu's own order (the first found wins).
            .max_by_key(|(i, a)| {
                (
                    adapter_rank(
                        a.get_info().backend,
                        a.get_info().device_type,
                        runs_everything(a),
                    ),
                    usize::MAX - i,
                )
            })
            .map(|(_, a)| a.clone());
        match best {
            Some(a) => {
                log::debug!(
                    "GPU adapters found{backends}: {}; chose {}",
                    found.join(", "),
                    describe(&a)
                );
                Ok(a)
            }
            None => {
                let what = match (&wanted, surface) {
                    (Some(n), _) => format!("none named like WGPU_ADAPTER_NAME={n}"),
                    (None, Some(_)) => "none can draw into the window".into(),
                    (None, None) => "none found".into(),
                };
                let list = if found.is_empty() {
                    "no adapters".into()
                } else {
                    found.join(", ")
                };
                Err(GpuError::NoAdapter(format!("{what}{backends} ({list})")))
            }
        }
    }

    /// Opens a device on `adapter` (the viewer picks one that can draw to its window).
    pub fn open(adapter: &wgpu::Adapter) -> Result<Self, GpuError> {
        let info = adapter.get_info();
        let limits = adapter.limits();
        let downlevel = adapter.get_downlevel_capabilities();
        log::debug!(
            "GPU {}: downlevel {:?}; 3D textures {}, storage buffers {} and textures {} a stage",
            describe(adapter),
            downlevel.flags,
            limits.max_texture_dimension_3d,
            limits.max_storage_buffers_per_shader_stage,
            limits.max_storage_textures_per_shader_stage
        );
        let (device, queue) = pollster::block_on(adapter.request_device(&wgpu::DeviceDescriptor {
            label: Some("springbead"),
            required_features: wgpu::Features::empty(),
            required_limits: limits.clone(),
            ..Default::default()
        }))
        .map_err(|e| GpuError::Device(one_line(&e.to_string())))?;
        let lost = Arc::new(Mutex::new(None));
        let flag = lost.clone();
        device.set_device_lost_callback(move |reason, message| {
            log::debug!("GPU device lost ({reason:?}): {message}");
            let mut l = flag.lock().unwrap_or_else(|e| e.into_inner());
            l.get_or_insert(one_line(&format!("{reason:?}: {message}")));
        });
        // Errors outside an error scope would reach wgpu's default handler, which panics:
        // keep the first for the next check instead.
        let uncaptured = Arc::new(Mutex::new(None));
        let slot = uncaptured.clone();
        device.on_uncaptured_error(Arc::new(move |e: wgpu::Error| {
            let line = one_line(&e.to_string());
            log::debug!("uncaptured GPU error: {line}");
            let mut s = slot.lock().unwrap_or_else(|e| e.into_inner());
            s.get_or_insert(line);
        }));
        Ok(Self {
            device,
            queue,
            adapter: AdapterDesc {
                name: info.name,
                backend: format!("{:?}", info.backend).to_lowercase(),
                device_type: format!("{:?}", info.device_type),
            },
            limits,
            downlevel,
            handle: adapter.clone(),
            lost,
            uncaptured,
        })
    }

    /// The adapter's backend (Vulkan, GL...).
    pub fn backend(&self) -> wgpu::Backend {
        self.handle.get_info().backend
    }

    /// Whether the adapter has all of `flags`.
    pub fn has(&self, flags: wgpu::DownlevelFlags) -> bool {
        self.downlevel.flags.contains(flags)
    }

    /// The adapter's features of `format`.
    pub fn format_features(&self, format: wgpu::TextureFormat) -> wgpu::TextureFormatFeatures {
        self.handle.get_texture_format_features(format)
    }

    /// `Ok` when the adapter has everything `needs` lists, else one [`GpuError::Missing`].
    pub fn require(&self, needs: &Needs) -> Result<(), GpuError> {
        let missing = needs.missing(&self.downlevel, &self.limits, |f| self.format_features(f));
        if missing.is_empty() {
            return Ok(());
        }
        Err(self.missing(needs.what, &missing.join(", ")))
    }

    /// A [`GpuError::Missing`] naming this adapter.
    pub fn missing(&self, what: &str, missing: &str) -> GpuError {
        GpuError::Missing {
            what: what.to_string(),
            adapter: format!("{} ({})", self.adapter.name, self.adapter.backend),
            missing: missing.to_string(),
        }
    }

    /// The device's state: lost, or an error raised outside an error scope since the last
    /// check (returned once), or fine.
    pub fn check_lost(&self) -> Result<(), GpuError> {
        if let Some(reason) = self.lost.lock().unwrap_or_else(|e| e.into_inner()).clone() {
            return Err(GpuError::Lost(reason));
        }
        if let Some(message) = self
            .uncaptured
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .take()
        {
            return Err(GpuError::Wgpu {
                context: "error".into(),
                message,
            });
        }
        Ok(())
    }

    /// Runs `f` inside validation, out-of-memory and internal error scopes.
    pub fn scoped<T>(&self, context: &str, f: impl FnOnce() -> T) -> Result<T, GpuError> {
        let internal = self.device.push_error_scope(wgpu::ErrorFilter::Internal);
        let oom = self.device.push_error_scope(wgpu::ErrorFilter::OutOfMemory);
        let validation = self.device.push_error_scope(wgpu::ErrorFilter::Validation);
        let out = f();
        let v = pollster::block_on(validation.pop());
        let o = pollster::block_on(oom.pop());
        let i = pollster::block_on(internal.pop());
        if let Some(e) = v.or(o).or(i) {
            return Err(GpuError::Wgpu {
                context: context.to_string(),
                message: one_line(&e.to_string()),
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
                message: one_line(&e.to_string()),
            })?;
        self.check_lost()
    }
}

/// "name (backend, device type)" of an adapter.
fn describe(a: &wgpu::Adapter) -> String {
    let i = a.get_info();
    format!(
        "{} ({}, {:?})",
        i.name,
        format!("{:?}", i.backend).to_lowercase(),
        i.device_type
    )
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
    liquid: wgpu::Buffer,
}

/// A compute pipeline and its entry point.
struct Kernel {
    entry: &'static str,
    pipeline: wgpu::ComputePipeline,
}

/// The compute pipelines, by entry point.
struct Pipelines {
    bounds_reset: Kernel,
    bounds_beads: Kernel,
    grid_finish: Kernel,
    histogram_clear: Kernel,
    histogram_splat: Kernel,
    histogram_gradient: Kernel,
    momentum_splat: Kernel,
    momentum_splat_estimated: Kernel,
    cell_flow: Kernel,
    pair_clear: Kernel,
    pair_count: Kernel,
    pair_scan: Kernel,
    pair_scatter: Kernel,
    pair_sort: Kernel,
    pair_density: Kernel,
    pair_force: Kernel,
    cut: Kernel,
    forces: Kernel,
    forces_estimated: Kernel,
    forces_if_cut: Kernel,
    explicit_euler: Kernel,
    symplectic_euler: Kernel,
    kick_drift: Kernel,
    kick: Kernel,
    obstacles: Kernel,
    advance: Kernel,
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
    if p.has_viscosity() {
        flags |= FLAG_VISCOSITY;
    }
    if p.has_liquid_pairs() {
        flags |= FLAG_PAIRS;
    }
    let liquid = super::cpu::liquid_pairs::PairConstants::new(p);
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
        rest_density: p.rest_density,
        half_inv_cell: 1.0 / (2.0 * p.cell_m),
        mass: coef.mass,
        inv_mass: coef.inv_mass,
        viscosity: coef.viscosity,
        viscosity_weight: coef.viscosity_weight,
        liquid_pressure: liquid.pressure,
        liquid_near: liquid.near,
        liquid_rest: liquid.rest,
        liquid_h: liquid.h,
        liquid_inv_h: 1.0 / liquid.h,
        liquid_mask: super::cpu::liquid_pairs::table_mask(beads as usize),
        liquid_pad: 0,
        pairs,
    }
}

/// The pair stage's buffer for `beads` beads, in u32 words: the hash table's starts and
/// cursors, the sorted order, then four words of cell, two of densities and four of force
/// per bead (the offsets of `liquid_*_at` in shaders/common.wgsl).
fn liquid_words(beads: u32) -> u64 {
    let b = super::cpu::liquid_pairs::table_mask(beads as usize) as u64 + 1;
    let cells = (2 * b + 1 + beads as u64).next_multiple_of(4);
    cells + 10 * beads as u64
}

fn vec4s(v: &[Vec3A]) -> Vec<[f32; 4]> {
    v.iter().map(|p| [p.x, p.y, p.z, 0.0]).collect()
}

impl GpuSolver {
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

    /// Uploads a CPU simulation (its state, springs, parameters and step count) to the GPU.
    pub fn new(ctx: Arc<GpuContext>, sim: &Simulation) -> Result<Self, GpuError> {
        let kind = sim.integrator();
        if !Self::supports(kind) {
            return Err(GpuError::Unsupported { integrator: kind });
        }
        ctx.require(&Needs::SOLVER)?;
        let beads = sim.beads() as u32;
        let width = sim.table().width as u32;
        // One thread per bead along x: the bead count is bounded by one dispatch.
        let groups = beads.div_ceil(WORKGROUP);
        let max_groups = ctx.limits.max_compute_workgroups_per_dimension;
        if groups > max_groups {
            return Err(ctx.missing(
                Needs::SOLVER.what,
                &format!(
                    "max_compute_workgroups_per_dimension >= {groups} for {beads} beads (it has {max_groups})"
                ),
            ));
        }
        // The grid may grow to four times the body's first grid (and at most to what one
        // dispatch covers); past that it shrinks around the middle, like the CPU's at
        // MAX_CELLS. A run that stays within it has the CPU's grid exactly.
        let first = sim.histogram_grid_for(&sim.state.pos);
        let max_dispatch = ctx.limits.max_compute_workgroups_per_dimension.min(65_535) as usize
            * WORKGROUP as usize;
        let capacity = (first.cells() * 4).clamp(1 << 16, MAX_CELLS.min(max_dispatch)) as u32;
        let limit = ctx.limits.max_storage_buffer_binding_size;
        for (what, bytes) in [
            ("neighbour table", sim.table().partner.len() as u64 * 4),
            ("positions", beads as u64 * 16),
            // The gradient, then the cells' flow (the liquid viscosity's).
            ("gradient grid", capacity as u64 * 32),
            // The counts, then four words of momentum per cell.
            ("histogram", capacity as u64 * 20),
            ("liquid pairs", liquid_words(beads) * 4),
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
                counts: zeroed("histogram", capacity as u64 * 20),
                gradient: zeroed("gradient", capacity as u64 * 32),
                liquid: zeroed("liquid pairs", liquid_words(beads) * 4),
            };
            // Every stage shares one layout and one bind group.
            let table = Stage::find(STAGES, "springs")?;
            let layout = table.bind_group_layout(d, 0, false)?;
            let b = &buffers;
            let resources = [
                ("params", b.params.as_entire_binding()),
                ("clock", b.clock.as_entire_binding()),
                ("grid", b.grid.as_entire_binding()),
                ("bounds", b.bounds.as_entire_binding()),
                ("pos", b.pos.as_entire_binding()),
                ("vel", b.vel.as_entire_binding()),
                ("vel_est", b.vel_est.as_entire_binding()),
                ("acc", b.acc.as_entire_binding()),
                ("partner", b.partner.as_entire_binding()),
                ("rest", b.rest.as_entire_binding()),
                ("material", b.material.as_entire_binding()),
                ("counts", b.counts.as_entire_binding()),
                ("gradient", b.gradient.as_entire_binding()),
                ("liquid", b.liquid.as_entire_binding()),
            ];
            let bind_group = table.bind_group(d, 0, false, &layout, &resources)?;
            let pipeline_layout = stages::pipeline_layout(d, "springbead stages", &[&layout]);
            let modules: Vec<wgpu::ShaderModule> = STAGES.iter().map(|s| s.module(d)).collect();
            let pipe = |stage: &str, entry: &str| {
                let i = stages::index(STAGES, stage)?;
                let stage = &STAGES[i];
                Ok::<_, GpuError>(Kernel {
                    entry: stage.entry(entry, false)?,
                    pipeline: stage.compute_pipeline(
                        d,
                        &pipeline_layout,
                        &modules[i],
                        entry,
                        false,
                    )?,
                })
            };
            let pipelines = Pipelines {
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
            };
            Ok::<_, GpuError>((buffers, bind_group, pipelines))
        })??;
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

    /// The dispatches of the histogram: the grid, then the counts and their gradient, and
    /// where the liquid viscosity is on the momentum (of the estimated velocities with
    /// `estimated`) and the cells' flow.
    fn histogram_dispatches(&self, estimated: bool) -> Vec<(&Kernel, u32)> {
        let p = &self.pipelines;
        let beads = self.groups(self.beads);
        let cells = self.groups(self.capacity);
        let mut d = vec![
            (&p.bounds_reset, 1),
            (&p.bounds_beads, beads),
            (&p.grid_finish, 1),
            (&p.histogram_clear, cells),
            (&p.histogram_splat, beads),
        ];
        let viscous = self.params.has_viscosity();
        if viscous {
            let splat = if estimated {
                &p.momentum_splat_estimated
            } else {
                &p.momentum_splat
            };
            d.push((splat, beads));
        }
        d.push((&p.histogram_gradient, cells));
        if viscous {
            d.push((&p.cell_flow, cells));
        }
        d
    }

    fn histogram(&self, pass: &mut wgpu::ComputePass<'_>, estimated: bool) {
        for (kernel, groups) in self.histogram_dispatches(estimated) {
            self.dispatch(pass, kernel, groups);
        }
    }

    /// The dispatches of the liquid's pair stage where a material has it (else none): the
    /// counting sort of the beads into the hash table's buckets, their densities and forces.
    fn pair_dispatches(&self) -> Vec<(&Kernel, u32)> {
        if !self.params.has_liquid_pairs() {
            return Vec::new();
        }
        let p = &self.pipelines;
        let beads = self.groups(self.beads);
        let buckets = super::cpu::liquid_pairs::table_mask(self.beads as usize) + 2;
        // The bucket passes loop over what one dispatch does not cover.
        let per_bucket = self.groups(buckets).min(65_535);
        vec![
            (&p.pair_clear, per_bucket),
            (&p.pair_count, beads),
            (&p.pair_scan, 1),
            (&p.pair_scatter, beads),
            (&p.pair_sort, per_bucket),
            (&p.pair_density, beads),
            (&p.pair_force, beads),
        ]
    }

    /// The forces' grids: the histogram where there is pressure, then the pair stage.
    fn force_grids(&self, pass: &mut wgpu::ComputePass<'_>, estimated: bool) {
        if self.params.pressure_n_m > 0.0 {
            self.histogram(pass, estimated);
        }
        for (kernel, groups) in self.pair_dispatches() {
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
        let pressure = self.params.pressure_n_m > 0.0;
        let cuts = self.params.cutting || self.params.melt_rate_per_s > 0.0;
        let obstacles = self.params.sphere.is_some() || self.params.floor.is_some();
        match stage {
            // Verlet evaluates the forces (and so the histogram) twice a step.
            "histogram" if pressure || self.params.has_liquid_pairs() => {
                let mut d = Vec::new();
                for estimated in [false, true].into_iter().take(if verlet { 2 } else { 1 }) {
                    if pressure {
                        d.extend(self.histogram_dispatches(estimated));
                    }
                    d.extend(self.pair_dispatches());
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

    fn dispatch(&self, pass: &mut wgpu::ComputePass<'_>, kernel: &Kernel, groups: u32) {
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
    /// of this solver's integrator (see [`Self::stage_dispatches`]; a stage the step skips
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
