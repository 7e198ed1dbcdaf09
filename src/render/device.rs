use super::error::RenderError;

/// A headless wgpu device and the adapter it runs on.
pub struct Gpu {
    pub device: wgpu::Device,
    pub queue: wgpu::Queue,
    pub info: wgpu::AdapterInfo,
}

impl Gpu {
    /// "adapter name (backend)", as printed and written into every summary.
    pub fn describe(&self) -> String {
        format!("{} ({:?})", self.info.name, self.info.backend)
    }
}

/// How to pick the adapter; [`AdapterChoice::from_env`] reads `WGPU_BACKEND` and `WGPU_ADAPTER_NAME`.
#[derive(Debug, Clone, Default)]
pub struct AdapterChoice {
    /// Backends to try; None means Vulkan, then GL.
    pub backends: Option<wgpu::Backends>,
    /// A case-insensitive part of the adapter's name.
    pub name: Option<String>,
}

impl AdapterChoice {
    pub fn from_env() -> Self {
        AdapterChoice {
            backends: wgpu::Backends::from_env(),
            name: std::env::var("WGPU_ADAPTER_NAME").ok().filter(|s| !s.is_empty()),
        }
    }
}

fn rank(info: &wgpu::AdapterInfo) -> (u8, u8) {
    let backend = match info.backend {
        wgpu::Backend::Vulkan => 0,
        wgpu::Backend::Gl => 1,
        _ => 2,
    };
    let kind = match info.device_type {
        wgpu::DeviceType::DiscreteGpu => 0,
        wgpu::DeviceType::IntegratedGpu => 1,
        wgpu::DeviceType::VirtualGpu => 2,
        wgpu::DeviceType::Cpu => 3,
        wgpu::DeviceType::Other => 4,
    };
    (backend, kind)
}

/// Lavapipe's rasterizer threads, unless the user chose (`LP_NUM_THREADS`): each of
/// `simulations` keeps a thread busy with its vision and control and lavapipe's queue thread busy
/// with its rendering, so the rasterizer gets the cores those leave, none on a two-core machine.
/// (With areas of interest a frame is a few small windows; on two cores the closed loop ran
/// 10–12 % faster with no rasterizer threads than with two, and a two-job sweep 20 % faster.)
/// Call it before any thread starts (and before the first adapter opens): setting the
/// environment is not safe once others may read it. Other drivers ignore the variable.
pub fn share_cores_with_lavapipe(simulations: usize) {
    if std::env::var_os("LP_NUM_THREADS").is_none() {
        let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
        std::env::set_var("LP_NUM_THREADS", cores.saturating_sub(2 * simulations.max(1)).to_string());
    }
}

/// Opens a headless device: Vulkan preferred, GL (EGL) as the fallback, filtered by name.
pub fn open(choice: &AdapterChoice) -> Result<Gpu, RenderError> {
    // Without WGPU_BACKEND: Vulkan first, GL only when Vulkan has no adapter (probing EGL is
    // slow and noisy on machines that do not need it).
    let tries: Vec<wgpu::Backends> = match choice.backends {
        Some(b) => vec![b],
        None => vec![wgpu::Backends::VULKAN, wgpu::Backends::GL],
    };
    let mut adapters = Vec::new();
    // Every adapter of every backend tried, for the message when none matches the name.
    let mut seen: Vec<String> = Vec::new();
    for &backends in &tries {
        let instance = wgpu::Instance::new(wgpu::InstanceDescriptor {
            backends,
            flags: wgpu::InstanceFlags::from_env_or_default(),
            ..wgpu::InstanceDescriptor::new_without_display_handle()
        });
        adapters = pollster::block_on(instance.enumerate_adapters(backends));
        seen.extend(adapters.iter().map(|a| format!("{} ({:?})", a.get_info().name, a.get_info().backend)));
        if let Some(wanted) = &choice.name {
            let w = wanted.to_lowercase();
            if !adapters.iter().any(|a| a.get_info().name.to_lowercase().contains(&w)) && tries.len() > 1 {
                continue;
            }
        }
        if !adapters.is_empty() {
            break;
        }
    }
    if adapters.is_empty() {
        let tried: Vec<String> = tries.iter().map(|b| format!("{b:?}")).collect();
        return Err(RenderError::NoAdapter { tried: tried.join(", then ") });
    }
    if let Some(wanted) = &choice.name {
        let available = seen;
        let w = wanted.to_lowercase();
        adapters.retain(|a| a.get_info().name.to_lowercase().contains(&w));
        if adapters.is_empty() {
            return Err(RenderError::NoMatchingAdapter { wanted: wanted.clone(), available: available.join(", ") });
        }
    }
    adapters.sort_by_key(|a| rank(&a.get_info()));
    let adapter = adapters.remove(0);
    let info = adapter.get_info();
    let (device, queue) = pollster::block_on(adapter.request_device(&wgpu::DeviceDescriptor {
        label: Some("stereo-servo"),
        required_features: wgpu::Features::empty(),
        required_limits: wgpu::Limits::downlevel_defaults().using_resolution(adapter.limits()),
        ..Default::default()
    }))
    .map_err(|e| RenderError::Device { adapter: info.name.clone(), message: e.to_string() })?;
    Ok(Gpu { device, queue, info })
}
