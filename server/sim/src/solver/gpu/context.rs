//! One GPU device and its pipelines, shared by every fabric on it.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

use thiserror::Error;

use super::layout::{self, PASSES};

/// Why no GPU backend could start.
#[derive(Debug, Clone, Error)]
pub enum GpuError {
    #[error("no GPU adapter{}", found_list(.found))]
    NoAdapter { found: Vec<String> },
    #[error("the {adapter} adapter could not open a device: {message}")]
    Device { adapter: String, message: String },
}

fn found_list(found: &[String]) -> String {
    if found.is_empty() {
        " (Vulkan reports none)".into()
    } else {
        format!(
            " (Vulkan reports only {}; a software adapter is used only when asked for)",
            found.join(", ")
        )
    }
}

/// Which adapters count.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum AdapterPolicy {
    /// Hardware only: a software rasteriser such as llvmpipe is slower than
    /// the CPU solver.
    Hardware,
    /// Software adapters too (tests, CI, `--backend gpu` on a machine without one).
    AllowSoftware,
}

/// Entry points, by pass.
#[derive(Debug)]
pub(super) struct Pipelines {
    pub mids: wgpu::ComputePipeline,
    pub wind_grid: wgpu::ComputePipeline,
    pub integrate: wgpu::ComputePipeline,
    pub apply_pins: wgpu::ComputePipeline,
    /// Weft sweeps, `[all, forward, backward]`, in workgroup memory / global memory.
    pub weft_shared: [wgpu::ComputePipeline; 3],
    pub weft_global: [wgpu::ComputePipeline; 3],
    /// Warp sweeps, `[all, forward, backward]`.
    pub warp: [wgpu::ComputePipeline; 3],
    pub tethers: wgpu::ComputePipeline,
    pub collide: wgpu::ComputePipeline,
    pub measure: wgpu::ComputePipeline,
}

/// A device, its queue and the solver's pipelines.
#[derive(Debug)]
pub struct GpuContext {
    pub(super) device: wgpu::Device,
    pub(super) queue: wgpu::Queue,
    pub(super) layout: wgpu::BindGroupLayout,
    pub(super) pipelines: Pipelines,
    pub(super) timestamps: bool,
    pub(super) limits: wgpu::Limits,
    info: wgpu::AdapterInfo,
    /// Set when the device is lost (a driver reset, a removed card).
    lost: Arc<AtomicBool>,
}

impl GpuContext {
    /// Open the best adapter the policy allows: discrete, then integrated,
    /// then virtual, then software.
    pub fn new(policy: AdapterPolicy) -> Result<Arc<GpuContext>, GpuError> {
        let instance = wgpu::Instance::new(wgpu::InstanceDescriptor {
            backends: wgpu::Backends::VULKAN,
            ..wgpu::InstanceDescriptor::new_without_display_handle()
        });
        let adapters = pollster::block_on(instance.enumerate_adapters(wgpu::Backends::VULKAN));
        let rank = |t: wgpu::DeviceType| match t {
            wgpu::DeviceType::DiscreteGpu => 0,
            wgpu::DeviceType::IntegratedGpu => 1,
            wgpu::DeviceType::VirtualGpu => 2,
            wgpu::DeviceType::Other => 3,
            wgpu::DeviceType::Cpu => 4,
        };
        let found: Vec<String> = adapters.iter().map(|a| describe(&a.get_info())).collect();
        let adapter = adapters
            .into_iter()
            .filter(|a| {
                policy == AdapterPolicy::AllowSoftware
                    || a.get_info().device_type != wgpu::DeviceType::Cpu
            })
            .min_by_key(|a| rank(a.get_info().device_type))
            .ok_or(GpuError::NoAdapter { found })?;
        let info = adapter.get_info();
        let timestamps = adapter.features().contains(wgpu::Features::TIMESTAMP_QUERY);
        let features = if timestamps {
            wgpu::Features::TIMESTAMP_QUERY
        } else {
            wgpu::Features::empty()
        };
        // Everything the adapter offers: big fabrics need big storage bindings.
        let limits = adapter.limits();
        let (device, queue) = pollster::block_on(adapter.request_device(&wgpu::DeviceDescriptor {
            label: Some("twill"),
            required_features: features,
            required_limits: limits.clone(),
            ..Default::default()
        }))
        .map_err(|e| GpuError::Device {
            adapter: describe(&info),
            message: e.to_string(),
        })?;
        let lost = Arc::new(AtomicBool::new(false));
        let flag = lost.clone();
        // wgpu 30 calls it for a driver's loss or `destroy`, not on drop.
        device.set_device_lost_callback(move |_, _| flag.store(true, Ordering::SeqCst));
        let layout = layout::bind_group_layout(&device);
        let pipelines = Pipelines::new(&device, &layout);
        Ok(Arc::new(GpuContext {
            device,
            queue,
            layout,
            pipelines,
            timestamps,
            limits,
            info,
            lost,
        }))
    }

    /// Whether the device was lost: nothing more runs on it.
    pub fn is_lost(&self) -> bool {
        self.lost.load(Ordering::SeqCst)
    }

    /// Destroys the device, as a driver reset would lose it (the server's
    /// fault injection uses it to test what follows).
    pub fn lose(&self) {
        self.device.destroy();
        self.lost.store(true, Ordering::SeqCst);
    }

    /// E.g. "NVIDIA H100 (discrete, Vulkan)".
    pub fn adapter_name(&self) -> String {
        describe(&self.info)
    }

    pub fn is_software(&self) -> bool {
        self.info.device_type == wgpu::DeviceType::Cpu
    }

    /// Whether tick times come from GPU timestamp queries.
    pub fn has_timestamps(&self) -> bool {
        self.timestamps
    }
}

fn describe(info: &wgpu::AdapterInfo) -> String {
    let kind = match info.device_type {
        wgpu::DeviceType::DiscreteGpu => "discrete",
        wgpu::DeviceType::IntegratedGpu => "integrated",
        wgpu::DeviceType::VirtualGpu => "virtual",
        wgpu::DeviceType::Cpu => "software",
        wgpu::DeviceType::Other => "other",
    };
    format!("{} ({kind}, {:?})", info.name, info.backend)
}

impl Pipelines {
    fn new(device: &wgpu::Device, layout: &wgpu::BindGroupLayout) -> Pipelines {
        let pipeline_layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("twill solver"),
            bind_group_layouts: &[Some(layout)],
            immediate_size: 0,
        });
        let modules: Vec<(&str, wgpu::ShaderModule)> = PASSES
            .iter()
            .map(|(name, pass)| {
                let module = device.create_shader_module(wgpu::ShaderModuleDescriptor {
                    label: Some(name),
                    source: wgpu::ShaderSource::Wgsl(layout::source(pass).into()),
                });
                (*name, module)
            })
            .collect();
        let make = |file: &str, entry: &str| {
            let module = &modules
                .iter()
                .find(|(n, _)| *n == file)
                .expect("a pass file")
                .1;
            device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
                label: Some(entry),
                layout: Some(&pipeline_layout),
                module,
                entry_point: Some(entry),
                compilation_options: Default::default(),
                cache: None,
            })
        };
        Pipelines {
            mids: make("mids", "mids"),
            wind_grid: make("wind", "wind_grid"),
            integrate: make("integrate", "integrate"),
            apply_pins: make("pins", "apply_pins"),
            weft_shared: ["weft_all", "weft_forward", "weft_backward"].map(|e| make("strain", e)),
            weft_global: [
                "weft_all_global",
                "weft_forward_global",
                "weft_backward_global",
            ]
            .map(|e| make("strain", e)),
            warp: ["warp_all", "warp_forward", "warp_backward"].map(|e| make("strain", e)),
            tethers: make("tethers", "tethers"),
            collide: make("collide", "collide"),
            measure: make("measure", "measure"),
        }
    }
}
