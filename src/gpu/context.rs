//! The adapter choice and the opened device: [`GpuContext`] with its error scopes,
//! device-lost flag and readback helpers.

use std::sync::{Arc, Mutex};

use super::{GpuError, Needs};

/// Which adapter the GPU backend runs on, as the JSON summary reports it.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct AdapterDesc {
    pub name: String,
    pub backend: String,
    pub device_type: String,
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
