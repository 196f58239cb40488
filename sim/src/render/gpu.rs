//! The GPU device: picked from the environment (`WGPU_BACKEND`, `WGPU_ADAPTER_NAME`),
//! falling back to whatever adapter exists; headless, no window, no surface. On a
//! machine without a GPU that is Mesa's llvmpipe (GL/EGL) or lavapipe (Vulkan).

use std::sync::{Arc, OnceLock};

use super::RenderError;

/// A device and queue with what was chosen.
pub struct Gpu {
    pub device: wgpu::Device,
    pub queue: wgpu::Queue,
    pub adapter_info: wgpu::AdapterInfo,
    pub limits: wgpu::Limits,
}

impl std::fmt::Debug for Gpu {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "Gpu({})", self.describe())
    }
}

const INSTALL_HINT: &str = "headless rendering needs a GPU driver or Mesa's software \
rasterisers: on Debian/Ubuntu `apt-get install mesa-vulkan-drivers libvulkan1` (Vulkan \
lavapipe) or `apt-get install libegl1 libegl-mesa0 libgl1-mesa-dri` (GL llvmpipe)";

impl Gpu {
    /// Opens a device on the adapter the environment asks for, else any adapter.
    pub fn new() -> Result<Gpu, RenderError> {
        pollster::block_on(Self::open())
    }

    /// One device per process, opened on first use (tests and the CLI share it).
    pub fn shared() -> Result<Arc<Gpu>, RenderError> {
        static SHARED: OnceLock<Result<Arc<Gpu>, String>> = OnceLock::new();
        SHARED
            .get_or_init(|| Gpu::new().map(Arc::new).map_err(|e| e.to_string()))
            .clone()
            .map_err(RenderError::NoAdapter)
    }

    /// A device for one more worker thread beside the process's shared one: its own
    /// device where the driver keeps devices apart, else the shared one.
    ///
    /// Mesa's GL devices in one process share one llvmpipe screen (EGL gives every
    /// caller the same display for the same platform), and two GL contexts drawing from
    /// two threads at once crashed batches now and then, always at one instruction of
    /// `swrast_dri.so` (a walk of a list of resource blocks: llvmpipe's check whether a
    /// scene references a resource, read while another thread changes it). wgpu's GL
    /// backend guards its context with a lock, so workers sharing one GL device take
    /// turns on the driver. Vulkan devices (lavapipe included) each have their own
    /// screen, queue and rasteriser threads, so each worker gets one of its own.
    pub fn for_another_worker() -> Result<Arc<Gpu>, RenderError> {
        let shared = Self::shared()?;
        if shared.adapter_info.backend == wgpu::Backend::Gl {
            log::info!("batch workers share the process's one GL device");
            return Ok(shared);
        }
        Self::new().map(Arc::new)
    }

    /// "name (backend, device type)".
    pub fn describe(&self) -> String {
        let i = &self.adapter_info;
        format!(
            "{} ({:?}, {:?}, driver {} {})",
            i.name, i.backend, i.device_type, i.driver, i.driver_info
        )
    }

    async fn open() -> Result<Gpu, RenderError> {
        let wanted = wgpu::Backends::from_env();
        let backends = wanted.unwrap_or(wgpu::Backends::all());
        let mut desc = wgpu::InstanceDescriptor::new_without_display_handle();
        desc.backends = backends;
        let instance = wgpu::Instance::new(desc);
        let mut adapters = instance.enumerate_adapters(backends).await;
        if adapters.is_empty() && wanted.is_some() {
            log::warn!("no adapter for WGPU_BACKEND={backends:?}; trying every backend");
            let mut desc = wgpu::InstanceDescriptor::new_without_display_handle();
            desc.backends = wgpu::Backends::all();
            let all = wgpu::Instance::new(desc);
            adapters = all.enumerate_adapters(wgpu::Backends::all()).await;
        }
        if adapters.is_empty() {
            return Err(RenderError::NoAdapter(format!(
                "no graphics adapter found; {INSTALL_HINT}"
            )));
        }
        if let Ok(name) = std::env::var("WGPU_ADAPTER_NAME") {
            let needle = name.to_lowercase();
            let names: Vec<String> = adapters.iter().map(|a| a.get_info().name).collect();
            adapters.retain(|a| a.get_info().name.to_lowercase().contains(&needle));
            if adapters.is_empty() {
                return Err(RenderError::NoAdapter(format!(
                    "WGPU_ADAPTER_NAME={name} matches none of the adapters {names:?}"
                )));
            }
        }
        // Prefer real GPUs, then Vulkan over GL (lavapipe is faster than llvmpipe's GL).
        let rank = |a: &wgpu::Adapter| {
            let i = a.get_info();
            let kind = match i.device_type {
                wgpu::DeviceType::DiscreteGpu => 0,
                wgpu::DeviceType::IntegratedGpu => 1,
                wgpu::DeviceType::VirtualGpu => 2,
                wgpu::DeviceType::Cpu => 3,
                wgpu::DeviceType::Other => 4,
            };
            let backend = match i.backend {
                wgpu::Backend::Vulkan | wgpu::Backend::Metal | wgpu::Backend::Dx12 => 0,
                _ => 1,
            };
            (kind, backend)
        };
        adapters.sort_by_key(rank);
        let adapter = adapters.swap_remove(0);
        let adapter_info = adapter.get_info();
        let limits = adapter.limits();
        let (device, queue) = adapter
            .request_device(&wgpu::DeviceDescriptor {
                label: Some("qualnav-sim"),
                required_features: wgpu::Features::empty(),
                required_limits: limits.clone(),
                experimental_features: wgpu::ExperimentalFeatures::disabled(),
                memory_hints: wgpu::MemoryHints::Performance,
                trace: wgpu::Trace::Off,
            })
            .await
            .map_err(|e| RenderError::Device(format!("{}: {e}", adapter_info.name)))?;
        let gpu = Gpu {
            device,
            queue,
            adapter_info,
            limits,
        };
        log::info!("renderer adapter: {}", gpu.describe());
        if gpu.adapter_info.device_type == wgpu::DeviceType::Cpu {
            let threads = std::env::var("LP_NUM_THREADS");
            log::info!(
                "software rasteriser threads: {}",
                threads
                    .as_deref()
                    .unwrap_or("one per core (LP_NUM_THREADS unset)")
            );
        }
        Ok(gpu)
    }
}

/// Gives Mesa's software rasterisers (llvmpipe under GL, lavapipe under Vulkan) one
/// rasteriser thread more than the cores, through `LP_NUM_THREADS` (read when the device
/// opens), unless the user has set it. Mesa starts one per core, and a frame also runs on
/// the app's thread (culling, uniforms, the read-back) and, under Vulkan, lavapipe's queue
/// thread (vertex shading and binning of each pass), while the rasteriser threads wait; a
/// third rasteriser thread keeps both cores of a 2-core machine busy then (more gain
/// nothing; measurements in `docs/render-profile.md`).
///
/// # Safety
/// It sets the process environment: call it while no other thread runs (first thing in
/// `main`, as the `qualnav` binary and the render benchmark do).
pub unsafe fn use_one_more_rasteriser_thread() {
    if std::env::var_os("LP_NUM_THREADS").is_some() {
        return;
    }
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    // SAFETY: the caller guarantees that no other thread runs.
    unsafe { std::env::set_var("LP_NUM_THREADS", (cores + 1).to_string()) };
}
