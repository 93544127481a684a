//! Compute pipelines: the fixed ones (setup, bin, resolve), compiled with the renderer, and
//! the raster variants, specialised per frame by WGSL `override` constants and cached.

use std::collections::HashMap;

use crate::scene::{CameraParams, Effects, MATERIAL_TEXTURE, Material};

/// Every material kind and texture filter (what `--force-effects` compiles in).
const ALL_MATERIAL_KINDS: u32 = 0b1111;
const ALL_TEXTURE_FILTERS: u32 = 0b111;

use super::device::Device;
use super::shaders;
use super::specialise::GenericModule;
use crate::error::{Error, Result};

/// The passes every frame runs the same way.
pub struct Pipelines {
    pub setup: wgpu::ComputePipeline,
    /// Setup that also writes the per-sample time-slab bounds (setup.wgsl `SLABS`), for
    /// frames whose raster rejects samples by them.
    pub setup_slabs: wgpu::ComputePipeline,
    pub bin_count: wgpu::ComputePipeline,
    pub bin_scan: wgpu::ComputePipeline,
    pub bin_scatter: wgpu::ComputePipeline,
    pub resolve: wgpu::ComputePipeline,
    pub add_counts: wgpu::ComputePipeline,
    pub finish_image: wgpu::ComputePipeline,
}

impl Pipelines {
    pub fn new(device: &Device) -> Self {
        let setup = device.shader_module("setup", shaders::SETUP);
        let bin = device.shader_module("bin", shaders::BIN);
        let resolve = device.shader_module("resolve", shaders::RESOLVE);
        Self {
            setup: device.pipeline(&setup, "setup", None, &[("SLABS", 0.0)]),
            setup_slabs: device.pipeline(&setup, "setup", None, &[("SLABS", 1.0)]),
            bin_count: device.pipeline(&bin, "bin_count", None, &[]),
            bin_scan: device.pipeline(&bin, "bin_scan", None, &[]),
            bin_scatter: device.pipeline(&bin, "bin_scatter", None, &[]),
            resolve: device.pipeline(&resolve, "resolve", None, &[]),
            add_counts: device.pipeline(&resolve, "add_counts", None, &[]),
            finish_image: device.pipeline(&resolve, "finish_image", None, &[]),
        }
    }
}

/// The raster and shade entry points of one specialisation; a variant whose raster shades
/// itself (`fused_shade`) has no shade pipeline, which halves its compile time, and one on
/// sample cells has the sort that orders its samples.
#[derive(Clone)]
pub struct RasterPipelines {
    pub raster: wgpu::ComputePipeline,
    pub shade: Option<wgpu::ComputePipeline>,
    pub order: Option<wgpu::ComputePipeline>,
    /// A compact raster's `order_tiles` and `fill_empty_tiles`.
    pub tiles: Option<(wgpu::ComputePipeline, wgpu::ComputePipeline)>,
}

/// What a raster pipeline is specialised on (WGSL `override` constants in raster.wgsl).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct RasterVariant {
    pub effects: Effects,
    /// 0 for table samplers, else the `HashedKind` discriminant.
    pub hash_sampler: u32,
    pub record_ids: bool,
    pub sample_bounds: bool,
    pub permute_axes: bool,
    pub fused_shade: bool,
    /// The list walk keeps depth and id only, and the winners' barycentrics are found after
    /// it (raster.wgsl `DEFER_BARYCENTRICS`: frames of several triangle batches).
    pub defer_barycentrics: bool,
    /// The raster runs only on busy tiles (raster.wgsl `COMPACT_TILES`; needs `fused_shade`).
    pub compact_tiles: bool,
    /// The raster adds its chunk to the frame's totals and writes the image on the last
    /// (raster.wgsl `RESOLVE_CHUNK`; needs `fused_shade`), and whether that chunk is the
    /// frame's only one, which keeps no totals (`ONE_CHUNK`).
    pub resolve_chunk: bool,
    pub one_chunk: bool,
    /// Invocations per workgroup of batches of sorted samples through per-cell lists
    /// (raster.wgsl `raster_cells`, `CELL_LANES`); 0: pixel batches.
    pub cell_lanes: u32,
    /// Groups of four samples per raster batch (raster.wgsl `GROUPS`).
    pub groups: u32,
    /// Pixels per invocation at up to 8 samples per pixel in a chunk (raster.wgsl `PACK`,
    /// `plan::packing`).
    pub pack: u32,
    /// Bit k: the frame has a material of kind k / a texture filtered by mode k
    /// (material.wgsl `MATERIAL_KINDS`, `TEXTURE_FILTERS`).
    pub material_kinds: u32,
    pub texture_filters: u32,
    /// The frame has a single material (material.wgsl `ONE_MATERIAL`).
    pub one_material: bool,
}

/// The material kinds and texture filters of `materials` as `RasterVariant` bit sets.
pub fn material_bits(materials: &[Material]) -> (u32, u32) {
    materials.iter().fold((0, 0), |(kinds, filters), m| {
        let filter = if m.kind == MATERIAL_TEXTURE {
            1 << m.texture.filter_mode
        } else {
            0
        };
        (kinds | 1 << m.kind, filters | filter)
    })
}

impl RasterVariant {
    /// The variant that simulates every effect whatever the frame uses (`--force-effects`):
    /// what specialisation is measured against — every tile, one pixel per sample group, a
    /// separate shade pass. Same samples, same results.
    pub fn unspecialised(self) -> Self {
        Self {
            effects: Effects::ALL,
            permute_axes: true,
            fused_shade: false,
            compact_tiles: false,
            resolve_chunk: false,
            one_chunk: false,
            pack: 1,
            // Unpacked, a pixel's groups hold its slots (the packed stride).
            groups: (self.groups * 4 / self.pack).div_ceil(4),
            material_kinds: ALL_MATERIAL_KINDS,
            texture_filters: ALL_TEXTURE_FILTERS,
            one_material: false,
            ..self
        }
    }

    fn constants(&self) -> [(&'static str, f64); 19] {
        let flag = |b: bool| b as u32 as f64;
        [
            ("MOTION", flag(self.effects.motion)),
            ("DEFOCUS", flag(self.effects.defocus)),
            ("TRANSPARENCY", flag(self.effects.transparency)),
            ("TEXTURES", flag(self.effects.textures)),
            ("HASH_SAMPLER", self.hash_sampler as f64),
            ("RECORD_IDS", flag(self.record_ids)),
            ("SAMPLE_BOUNDS", flag(self.sample_bounds)),
            ("PERMUTE_AXES", flag(self.permute_axes)),
            ("FUSED_SHADE", flag(self.fused_shade)),
            ("DEFER_BARYCENTRICS", flag(self.defer_barycentrics)),
            ("COMPACT_TILES", flag(self.compact_tiles)),
            ("RESOLVE_CHUNK", flag(self.resolve_chunk)),
            ("ONE_CHUNK", flag(self.one_chunk)),
            ("GROUPS", self.groups as f64),
            ("PACK", self.pack as f64),
            ("CELL_LANES", self.cell_lanes.max(1) as f64),
            ("MATERIAL_KINDS", self.material_kinds as f64),
            ("TEXTURE_FILTERS", self.texture_filters as f64),
            ("ONE_MATERIAL", flag(self.one_material)),
        ]
    }
}

/// Whether some ray of the frame may leave the view axis by more than 45° (a film corner
/// beyond unit slope, or a lens offset large against the focal distance), so the ray test
/// needs its axis permutation (raster.wgsl `PERMUTE_AXES`). Slightly conservative.
pub fn needs_axis_permutation(cam: &CameraParams, defocus: bool) -> bool {
    let film = cam.half_width.max(cam.half_height) as f64 * cam.film_per_pixel as f64;
    let lens = if defocus {
        cam.aperture as f64 / cam.focal_distance as f64
    } else {
        0.0
    };
    film + lens >= 0.999
}

/// Raster variants compiled on first use, each from a module specialised on the host
/// (`specialise.rs`).
pub struct RasterCache {
    generic: GenericModule,
    /// Built from `shaders::RASTER_SUBGROUPS`.
    subgroups: bool,
    /// Per entry point, the layout of every binding the unspecialised entry point uses:
    /// specialisation drops bindings only dead code used, and the bind groups, built from the
    /// binding tables, keep them.
    layouts: HashMap<&'static str, wgpu::PipelineLayout>,
    variants: HashMap<RasterVariant, RasterPipelines>,
    /// `dump_samples` per sampler kind (`HASH_SAMPLER`).
    dumps: HashMap<u32, wgpu::ComputePipeline>,
}

impl RasterCache {
    /// With `subgroups`, the variant whose lanes share tile-list entries (the device must
    /// have `wgpu::Features::SUBGROUP`).
    pub fn new(subgroups: bool) -> Result<Self> {
        let source = shaders::stage_source(shaders::raster(subgroups));
        let generic = GenericModule::parse("raster.wgsl", &source)
            .map_err(|e| Error::Device(format!("internal error: {e}")))?;
        Ok(Self {
            generic,
            subgroups,
            layouts: HashMap::new(),
            variants: HashMap::new(),
            dumps: HashMap::new(),
        })
    }

    pub fn subgroups(&self) -> bool {
        self.subgroups
    }

    /// The pipeline of raster.wgsl's `entry` with `constants`, specialised on the host.
    pub fn pipeline(
        &mut self,
        device: &Device,
        entry: &'static str,
        constants: &[(&str, f64)],
    ) -> Result<wgpu::ComputePipeline> {
        let generic = &self.generic;
        let layout = self
            .layouts
            .entry(entry)
            .or_insert_with(|| entry_layout(device, generic, entry));
        let module = generic
            .specialise(entry, constants)
            .map_err(|e| Error::Device(format!("internal error: raster.wgsl {e}")))?;
        let module = device
            .wgpu()
            .create_shader_module(wgpu::ShaderModuleDescriptor {
                label: Some(&format!("strata.{entry}")),
                source: wgpu::ShaderSource::Naga(std::borrow::Cow::Owned(module)),
            });
        Ok(device.pipeline(&module, entry, Some(layout), &[]))
    }

    /// `dump_samples` for the sampler kind `hash_sampler` (0: a table), compiled once.
    pub fn dump(&mut self, device: &Device, hash_sampler: u32) -> Result<wgpu::ComputePipeline> {
        if let Some(pipeline) = self.dumps.get(&hash_sampler) {
            return Ok(pipeline.clone());
        }
        let constants = [("HASH_SAMPLER", hash_sampler as f64)];
        let pipeline = self.pipeline(device, "dump_samples", &constants)?;
        self.dumps.insert(hash_sampler, pipeline.clone());
        Ok(pipeline)
    }

    pub fn get(&mut self, device: &Device, variant: RasterVariant) -> Result<RasterPipelines> {
        if let Some(pipelines) = self.variants.get(&variant) {
            return Ok(pipelines.clone());
        }
        let constants = variant.constants();
        let cells = variant.cell_lanes > 0;
        let raster = if cells { "raster_cells" } else { "raster" };
        let pipelines = RasterPipelines {
            raster: self.pipeline(device, raster, &constants)?,
            shade: match variant.fused_shade {
                true => None,
                false => Some(self.pipeline(device, "shade_samples", &constants)?),
            },
            order: match cells {
                true => Some(self.pipeline(device, "order_samples", &constants)?),
                false => None,
            },
            tiles: match variant.compact_tiles {
                true => Some((
                    self.pipeline(device, "order_tiles", &constants)?,
                    self.pipeline(device, "fill_empty_tiles", &constants)?,
                )),
                false => None,
            },
        };
        self.variants.insert(variant, pipelines.clone());
        Ok(pipelines)
    }
}

/// The pipeline layout of every binding `entry` uses in the generic module, with the access
/// each variable declares (as wgpu derives it).
fn entry_layout(device: &Device, generic: &GenericModule, entry: &str) -> wgpu::PipelineLayout {
    let module = &generic.module;
    let index = module
        .entry_points
        .iter()
        .position(|e| e.name == entry)
        .unwrap_or_else(|| panic!("raster.wgsl has no entry point {entry}"));
    let uses = generic.info.get_entry_point(index);
    let mut groups: Vec<Vec<wgpu::BindGroupLayoutEntry>> = Vec::new();
    for (handle, var) in module.global_variables.iter() {
        let Some(binding) = var.binding.as_ref().filter(|_| !uses[handle].is_empty()) else {
            continue;
        };
        let buffer = |ty| wgpu::BindingType::Buffer {
            ty,
            has_dynamic_offset: false,
            min_binding_size: None,
        };
        let ty = match var.space {
            naga::AddressSpace::Uniform => buffer(wgpu::BufferBindingType::Uniform),
            naga::AddressSpace::Storage { access } => buffer(wgpu::BufferBindingType::Storage {
                read_only: !access.contains(naga::StorageAccess::STORE),
            }),
            // The triangle and list textures (`texture_2d<u32>`) and the material texels
            // (`texture_2d<f32>`), fetched by texel, never filtered.
            naga::AddressSpace::Handle => match module.types[var.ty].inner {
                naga::TypeInner::Image {
                    dim: naga::ImageDimension::D2,
                    arrayed: false,
                    class: naga::ImageClass::Sampled { kind, multi: false },
                } => wgpu::BindingType::Texture {
                    sample_type: match kind {
                        naga::ScalarKind::Uint => wgpu::TextureSampleType::Uint,
                        naga::ScalarKind::Float => {
                            wgpu::TextureSampleType::Float { filterable: false }
                        }
                        other => panic!("raster.wgsl binds {:?}, a {other:?} texture", var.name),
                    },
                    view_dimension: wgpu::TextureViewDimension::D2,
                    multisampled: false,
                },
                ref other => panic!("raster.wgsl binds {:?} of type {other:?}", var.name),
            },
            space => panic!("raster.wgsl binds {:?} in {space:?}", var.name),
        };
        let group = binding.group as usize;
        if groups.len() <= group {
            groups.resize_with(group + 1, Vec::new);
        }
        groups[group].push(wgpu::BindGroupLayoutEntry {
            binding: binding.binding,
            visibility: wgpu::ShaderStages::COMPUTE,
            ty,
            count: None,
        });
    }
    let wgpu = device.wgpu();
    let layouts: Vec<wgpu::BindGroupLayout> = groups
        .iter()
        .map(|entries| {
            wgpu.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
                label: Some(&format!("strata.{entry}")),
                entries,
            })
        })
        .collect();
    let refs: Vec<Option<&wgpu::BindGroupLayout>> = layouts.iter().map(Some).collect();
    wgpu.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
        label: Some(&format!("strata.{entry}")),
        bind_group_layouts: &refs,
        immediate_size: 0,
    })
}
