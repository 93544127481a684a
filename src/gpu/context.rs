//! The wgpu device: picks a Vulkan adapter (lavapipe works) and opens it with its own limits.

use crate::error::{Error, Result};

/// Environment variable naming the adapter to use (a case-insensitive substring of its name).
pub const ADAPTER_ENV: &str = "STRATA_ADAPTER";

pub struct GpuContext {
    pub device: wgpu::Device,
    pub queue: wgpu::Queue,
    pub info: wgpu::AdapterInfo,
    pub limits: wgpu::Limits,
}

/// Names of every Vulkan adapter on this machine.
pub fn adapter_names() -> Vec<String> {
    let instance = instance();
    pollster::block_on(instance.enumerate_adapters(wgpu::Backends::VULKAN))
        .iter()
        .map(|a| a.get_info().name)
        .collect()
}

fn instance() -> wgpu::Instance {
    wgpu::Instance::new(wgpu::InstanceDescriptor {
        backends: wgpu::Backends::VULKAN,
        ..wgpu::InstanceDescriptor::new_without_display_handle()
    })
}

/// Preference when no adapter is named: real GPUs first, software last.
fn rank(kind: wgpu::DeviceType) -> u8 {
    match kind {
        wgpu::DeviceType::DiscreteGpu => 0,
        wgpu::DeviceType::IntegratedGpu => 1,
        wgpu::DeviceType::VirtualGpu => 2,
        wgpu::DeviceType::Other => 3,
        wgpu::DeviceType::Cpu => 4,
    }
}

impl GpuContext {
    /// Opens the adapter whose name contains `choice` (or `$STRATA_ADAPTER`), else the best.
    pub fn new(choice: Option<&str>) -> Result<Self> {
        let instance = instance();
        let adapters = pollster::block_on(instance.enumerate_adapters(wgpu::Backends::VULKAN));
        if adapters.is_empty() {
            return Err(Error::Device(
                "no Vulkan adapter found: install Mesa's Vulkan drivers \
                 (apt-get install mesa-vulkan-drivers), or render on the CPU backend (the f64 \
                 oracle) instead"
                    .into(),
            ));
        }
        let env_choice = std::env::var(ADAPTER_ENV).ok().filter(|s| !s.is_empty());
        let choice = choice.map(str::to_string).or(env_choice);
        let adapter = match &choice {
            Some(name) => {
                let wanted = name.to_lowercase();
                let found = adapters
                    .iter()
                    .find(|a| a.get_info().name.to_lowercase().contains(&wanted));
                match found {
                    Some(a) => a.clone(),
                    None => {
                        let names: Vec<_> = adapters.iter().map(|a| a.get_info().name).collect();
                        return Err(Error::Device(format!(
                            "no Vulkan adapter matches '{name}': available are {}",
                            names.join(", ")
                        )));
                    }
                }
            }
            None => adapters
                .iter()
                .min_by_key(|a| rank(a.get_info().device_type))
                .expect("adapters is not empty")
                .clone(),
        };
        let info = adapter.get_info();
        // The adapter's own limits: lavapipe allows 128 MiB storage bindings and 2 GiB buffers,
        // far above the WebGPU defaults that would cap tile lists and sample tables.
        let limits = adapter.limits();
        // Subgroup operations where the adapter has them: the raster's lanes then share the
        // triangles they load (raster.wgsl `test_list`). On a CPU device every buffer is host
        // memory, so the image is mapped where it was written rather than copied through a
        // staging buffer first (`Device::read_back_range`); a GPU keeps its storage in device
        // memory.
        let mut wanted = wgpu::Features::SUBGROUP;
        if info.device_type == wgpu::DeviceType::Cpu {
            wanted |= wgpu::Features::MAPPABLE_PRIMARY_BUFFERS;
        }
        let (device, queue) = pollster::block_on(adapter.request_device(&wgpu::DeviceDescriptor {
            label: Some("strata.device"),
            required_features: adapter.features() & wanted,
            required_limits: limits.clone(),
            memory_hints: wgpu::MemoryHints::Performance,
            ..Default::default()
        }))
        .map_err(|e| Error::Device(format!("cannot open Vulkan adapter {}: {e}", info.name)))?;
        Ok(Self {
            device,
            queue,
            info,
            limits,
        })
    }
}
