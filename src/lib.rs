//! strata renders motion blur and defocus blur by stochastic rasterization in WGSL compute
//! shaders (wgpu, Vulkan), with a CPU oracle that implements the same definitions.
//!
//! A frame goes through four stages, named the same in shaders, oracle, stats and benches:
//! **setup** (conservative bounds over shutter and lens), **bin** (exact tile lists),
//! **raster** (per-sample watertight visibility at time t from lens point (u, v)) and
//! **resolve** (box mean per pixel, compensated sums kept on the device across chunks).
//!
//! ```no_run
//! use strata::{Backend, NoProgress, RenderSettings, Renderer, SamplerKind, Scene};
//!
//! let scene = Scene::load("scenes/01-billboard-motion.toml")?;
//! let mut renderer = Renderer::new(Backend::Cpu, None)?;
//! let settings = RenderSettings::new(SamplerKind::Stratified, 16);
//! let image = renderer.render(&scene, &settings, &NoProgress)?;
//! println!("{} samples in {:.1} ms", image.stats.samples, image.stats.timings.total_ms);
//! # Ok::<(), strata::Error>(())
//! ```

pub mod analysis;
pub mod checkpoint;
pub mod cpu;
mod error;
pub mod gpu;
pub mod image_io;
pub mod metrics;
mod progress;
mod render;
pub mod sampling;
pub mod scene;
pub mod study;

pub use error::{Error, Result};
pub use progress::{NoProgress, Progress};
pub use render::{
    Backend, Budget, FrameStatus, RenderFrame, RenderImage, RenderSettings, RenderStats, Renderer,
    Timings, parse_size,
};
pub use sampling::SamplerKind;
pub use scene::Scene;
