//! Device setup: headless (tests, CI, benchmarks) with adapter choice and clear errors.

use crate::error::{GpuError, Result};
use std::time::Duration;

/// Which adapter to prefer.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum AdapterPreference {
    /// A CPU (software) adapter such as lavapipe: reproducible results for tests.
    #[default]
    Cpu,
    /// A discrete GPU if there is one.
    HighPerformance,
    /// An integrated GPU if there is one.
    LowPower,
}

/// A wgpu device and queue with the adapter's description.
#[derive(Debug)]
pub struct GpuContext {
    /// The adapter in use.
    pub adapter: wgpu::Adapter,
    /// The logical device.
    pub device: wgpu::Device,
    /// Its queue.
    pub queue: wgpu::Queue,
    /// Adapter name, backend and type.
    pub info: wgpu::AdapterInfo,
}

fn rank(pref: AdapterPreference, t: wgpu::DeviceType) -> u32 {
    use wgpu::DeviceType::*;
    match pref {
        AdapterPreference::Cpu => match t {
            Cpu => 0,
            IntegratedGpu => 1,
            DiscreteGpu => 2,
            _ => 3,
        },
        AdapterPreference::HighPerformance => match t {
            DiscreteGpu => 0,
            IntegratedGpu => 1,
            Cpu => 3,
            _ => 2,
        },
        AdapterPreference::LowPower => match t {
            IntegratedGpu => 0,
            DiscreteGpu => 1,
            Cpu => 3,
            _ => 2,
        },
    }
}

impl GpuContext {
    /// A headless context on the preferred adapter, over the backends wgpu enables by
    /// default (or `WGPU_BACKEND`). `VISTEL_ADAPTER=<name fragment>` picks an adapter by name.
    pub fn headless(pref: AdapterPreference) -> Result<Self> {
        Self::headless_with_backends(pref, wgpu::Backends::all().with_env())
    }

    /// As [`GpuContext::headless`], over the given backends only.
    pub fn headless_with_backends(pref: AdapterPreference, backends: wgpu::Backends) -> Result<Self> {
        let mut desc = wgpu::InstanceDescriptor::new_without_display_handle();
        desc.backends = backends;
        desc.flags = wgpu::InstanceFlags::default().with_env();
        let instance = wgpu::Instance::new(desc);
        Self::on_adapter(&instance, pref, backends, None)
    }

    /// A context that can present to a window: the instance knows the window's display,
    /// the surface is made for `window`, and only adapters that can present to it are
    /// considered (then ranked as in [`GpuContext::headless`]). `window` is anything wgpu
    /// makes a surface from that also names its display, e.g. an `Arc<winit::window::Window>`.
    pub fn for_window<W>(pref: AdapterPreference, window: W) -> Result<(Self, wgpu::Surface<'static>)>
    where
        W: wgpu::rwh::HasDisplayHandle + wgpu::rwh::HasWindowHandle + std::fmt::Debug + Send + Sync + Clone + 'static,
    {
        let backends = wgpu::Backends::all().with_env();
        let mut desc = wgpu::InstanceDescriptor::new_with_display_handle(Box::new(window.clone()));
        desc.backends = backends;
        desc.flags = wgpu::InstanceFlags::default().with_env();
        let instance = wgpu::Instance::new(desc);
        let surface = instance
            .create_surface(wgpu::SurfaceTarget::Window(Box::new(window)))
            .map_err(|e| GpuError::Surface(e.to_string()))?;
        let ctx = Self::on_adapter(&instance, pref, backends, Some(&surface))?;
        Ok((ctx, surface))
    }

    /// Picks an adapter of `instance` (that can present to `surface`, if given) and opens
    /// the device.
    fn on_adapter(
        instance: &wgpu::Instance,
        pref: AdapterPreference,
        backends: wgpu::Backends,
        surface: Option<&wgpu::Surface<'_>>,
    ) -> Result<Self> {
        let mut adapters = pollster::block_on(instance.enumerate_adapters(backends));
        if let Some(s) = surface {
            adapters.retain(|a| a.is_surface_supported(s));
        }
        if adapters.is_empty() {
            return Err(GpuError::NoAdapter { backends: format!("{backends:?}") });
        }
        let wanted = std::env::var("VISTEL_ADAPTER").ok().filter(|s| !s.is_empty());
        let adapter = match wanted {
            Some(w) => {
                let lw = w.to_lowercase();
                let pos = adapters.iter().position(|a| a.get_info().name.to_lowercase().contains(&lw));
                match pos {
                    Some(i) => adapters.swap_remove(i),
                    None => {
                        let available = adapters.iter().map(|a| a.get_info().name).collect::<Vec<_>>().join(", ");
                        return Err(GpuError::AdapterNotFound { wanted: w, available });
                    }
                }
            }
            None => {
                adapters.sort_by_key(|a| rank(pref, a.get_info().device_type));
                adapters.swap_remove(0)
            }
        };
        let info = adapter.get_info();
        let limits = wgpu::Limits::downlevel_defaults().using_resolution(adapter.limits());
        let features = adapter.features() & wgpu::Features::TIMESTAMP_QUERY;
        let (device, queue) = pollster::block_on(adapter.request_device(&wgpu::DeviceDescriptor {
            label: Some("vistel"),
            required_features: features,
            required_limits: wgpu::Limits { max_storage_buffers_per_shader_stage: 8, ..limits },
            experimental_features: wgpu::ExperimentalFeatures::disabled(),
            memory_hints: wgpu::MemoryHints::Performance,
            trace: wgpu::Trace::Off,
        }))
        .map_err(|source| GpuError::RequestDevice { adapter: info.name.clone(), source })?;
        tracing::debug!("GPU adapter: {} ({:?}, {:?})", info.name, info.device_type, info.backend);
        Ok(GpuContext { adapter, device, queue, info })
    }

    /// One line describing the adapter, for logs and benchmark reports.
    pub fn describe(&self) -> String {
        format!(
            "{} ({:?}, {:?}, driver {})",
            self.info.name, self.info.device_type, self.info.backend, self.info.driver
        )
    }

    /// Blocks until submitted work is done (30 s at most).
    pub fn wait(&self) -> Result<()> {
        self.device
            .poll(wgpu::PollType::Wait { submission_index: None, timeout: Some(Duration::from_secs(30)) })
            .map(|_| ())
            .map_err(|e| GpuError::Poll(e.to_string()))
    }

    /// Copies `buffer` (which must have `MAP_READ`) back to the CPU.
    pub fn read_buffer(&self, buffer: &wgpu::Buffer) -> Result<Vec<u8>> {
        let slice = buffer.slice(..);
        let (tx, rx) = std::sync::mpsc::channel();
        slice.map_async(wgpu::MapMode::Read, move |r| {
            let _ = tx.send(r);
        });
        self.wait()?;
        rx.recv_timeout(Duration::from_secs(30))
            .map_err(|e| GpuError::Readback(e.to_string()))?
            .map_err(|e| GpuError::Readback(e.to_string()))?;
        let data = slice.get_mapped_range().map_err(|e| GpuError::Readback(e.to_string()))?.to_vec();
        buffer.unmap();
        Ok(data)
    }

    /// Runs a one-dimensional compute `pipeline` over `threads` invocations (workgroups of 64,
    /// spilling into y past 65,535 groups; the shader folds `(x, y)` back into one index) with
    /// `buffers` bound at 0, 1, … of group 0, then reads `output` (one of them) back.
    pub fn dispatch_and_read(
        &self,
        pipeline: &wgpu::ComputePipeline,
        label: &str,
        buffers: &[&wgpu::Buffer],
        threads: u32,
        output: &wgpu::Buffer,
    ) -> Result<Vec<u8>> {
        let d = &self.device;
        let readback = d.create_buffer(&wgpu::BufferDescriptor {
            label: Some(label),
            size: output.size(),
            usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let entries: Vec<wgpu::BindGroupEntry> = buffers
            .iter()
            .enumerate()
            .map(|(i, b)| wgpu::BindGroupEntry { binding: i as u32, resource: b.as_entire_binding() })
            .collect();
        let layout = pipeline.get_bind_group_layout(0);
        let bind =
            d.create_bind_group(&wgpu::BindGroupDescriptor { label: Some(label), layout: &layout, entries: &entries });
        let mut enc = d.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some(label) });
        {
            let mut pass = enc.begin_compute_pass(&wgpu::ComputePassDescriptor { label: None, timestamp_writes: None });
            pass.set_pipeline(pipeline);
            pass.set_bind_group(0, &bind, &[]);
            let groups = threads.div_ceil(64);
            let (x, y) = if groups <= 65_535 { (groups, 1) } else { (65_535, groups.div_ceil(65_535)) };
            pass.dispatch_workgroups(x, y, 1);
        }
        enc.copy_buffer_to_buffer(output, 0, &readback, 0, output.size());
        self.queue.submit([enc.finish()]);
        self.read_buffer(&readback)
    }
}
