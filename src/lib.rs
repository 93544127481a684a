//! strata renders motion blur and defocus blur by stochastic rasterization in WGSL compute
//! shaders (wgpu, Vulkan), with a CPU oracle that implements the same definitions.
//!
//! A frame goes through four stages, named the same in shaders, oracle, stats and benches:
//! **setup** (conservative bounds over shutter and lens), **bin** (exact tile lists),
//! **raster** (per-sample watertight visibility at time t from lens point (u, v)) and
//! **resolve** (box mean per pixel, accumulated in f64).
//!
//! ```no_run
//! use strata::{Backend, Progress, RenderSettings, Renderer, SamplerKind, Scene};
//!
//! let scene = Scene::load("scenes/01-billboard-motion.toml")?;
//! let mut renderer = Renderer::new(Backend::Cpu, None)?;
//! let settings = RenderSettings::new(SamplerKind::Stratified, 16);
//! let image = renderer.render(&scene, &settings, &Progress::hidden())?;
//! println!("{} samples in {:.1} ms", image.stats.samples, image.stats.timings.total_ms);
//! # Ok::<(), strata::Error>(())
//! ```

pub mod analysis;
pub mod bench;
pub mod checkpoint;
pub mod cpu;
mod error;
pub mod gpu;
pub mod image_io;
pub mod metrics;
mod render;
pub mod sampling;
pub mod scene;

pub use error::{Error, Result};
pub use render::{
    Backend, Progress, RenderImage, RenderSettings, RenderStats, Renderer, Timings, parse_size,
};
pub use sampling::SamplerKind;
pub use scene::Scene;
