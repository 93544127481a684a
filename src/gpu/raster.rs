//! The raster and shade dispatches of a chunk (raster.wgsl): list slices of every triangle
//! batch into the per-sample hit state, then shading per batch and sample range.

use crate::error::Result;
use crate::sampling::SampleSource;
use crate::scene::FrameGeometry;

use super::binning::Batch;
use super::device::{Device, Dispatch};
use super::layout::{Bindings, FrameUniform, PassParams, bindings};
use super::pipelines::RasterPipelines;
use super::plan::{FramePlan, HIT_STATE_BYTES, SampleCells};

/// The buffers every triangle batch and chunk of a render shares.
pub struct SharedBuffers {
    pub frame: wgpu::Buffer,
    /// The frame's materials, and its textures: mip levels and texels (material.wgsl).
    pub materials: wgpu::TextureView,
    pub texture_levels: wgpu::TextureView,
    pub texels: wgpu::TextureView,
    /// A table sampler's samples (`Device::sample_texture`).
    pub samples: wgpu::TextureView,
    /// Nearest hit per chunk sample: (depth, id), and barycentrics. One placeholder sample
    /// until `allocate_hit_state`: a raster that shades itself never touches them.
    pub hit_depth_ids: wgpu::Buffer,
    pub hit_barycentrics: wgpu::Buffer,
    /// Per pixel: the chunk's colour sum (one placeholder pixel until `allocate_pixel_sums`:
    /// a raster that resolves its chunk never touches them).
    pub pixel_sums: wgpu::Buffer,
    /// Per tile: the chunk's exact tests and hits.
    pub tile_tests: wgpu::Buffer,
    pub sample_ids: wgpu::Buffer,
    /// Words of `sample_ids` in use: W·H·spp when ids are recorded.
    pub id_words: u64,
}

impl SharedBuffers {
    pub fn new(
        device: &Device,
        frame: &FrameGeometry,
        source: &SampleSource,
        plan: &FramePlan,
        uniform: &FrameUniform,
        record_ids: bool,
    ) -> Result<Self> {
        use wgpu::util::DeviceExt;
        let pixels = plan.pixels;
        let read = wgpu::BufferUsages::COPY_SRC;
        let (hit_depth_ids, hit_barycentrics) = hit_state_placeholders(device)?;
        let id_words = if record_ids {
            pixels * uniform.spp as u64
        } else {
            1
        };
        Ok(Self {
            frame: device
                .wgpu()
                .create_buffer_init(&wgpu::util::BufferInitDescriptor {
                    label: Some("strata.frame"),
                    contents: bytemuck::bytes_of(uniform),
                    usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
                }),
            materials: device.material_texture(&frame.materials)?,
            texture_levels: device.level_texture(&frame.textures.levels)?,
            texels: device.image_texture(&frame.textures.texels)?,
            samples: device.sample_texture(source.table_samples())?,
            hit_depth_ids,
            hit_barycentrics,
            pixel_sums: device.zeroed("pixel sums", 1, "pixels", 16, read)?,
            tile_tests: device.zeroed(
                "tile test counts",
                plan.tiles() as u64 * 2,
                "counters",
                4,
                read | wgpu::BufferUsages::COPY_DST,
            )?,
            sample_ids: device.zeroed(
                "recorded sample ids",
                id_words,
                "samples",
                4,
                read | device.readable(),
            )?,
            id_words,
        })
    }

    /// The per-pixel sums of a chunk, for rasters that do not resolve their chunk themselves
    /// (wgpu zero-fills a buffer before its first use: 12.6 MB at 1024×768).
    pub fn allocate_pixel_sums(&mut self, device: &Device, plan: &FramePlan) -> Result<()> {
        let read = wgpu::BufferUsages::COPY_SRC;
        self.pixel_sums = device.reused("pixel sums", plan.pixels, "pixels", 16, read)?;
        Ok(())
    }

    /// The per-sample hit state of a chunk, for rasters that do not shade themselves:
    /// allocated only then, since wgpu zero-fills a buffer before its first use (200 MB, a
    /// fifth of a 16-spp 1024×768 billboard frame, for state a fused raster never touches).
    pub fn allocate_hit_state(&mut self, device: &Device, plan: &FramePlan) -> Result<()> {
        let samples = plan.pixels * plan.chunk_spp as u64;
        let buffer = |label| {
            let none = wgpu::BufferUsages::empty();
            device.reused(label, samples, "samples", HIT_STATE_BYTES, none)
        };
        self.hit_depth_ids = buffer("per-sample hit state")?;
        self.hit_barycentrics = buffer("per-sample hit barycentrics")?;
        Ok(())
    }

    /// The buffers the next frame may reuse (`Device::reused`): every frame writes them
    /// before it reads them (each chunk's first raster slice and shade dispatch start them
    /// afresh).
    pub fn frame_buffers(&self) -> [wgpu::Buffer; 3] {
        [
            &self.pixel_sums,
            &self.hit_depth_ids,
            &self.hit_barycentrics,
        ]
        .map(Clone::clone)
    }
}

/// The buffers of a chunk's passes that are neither a batch's nor shared by every pass.
#[derive(Default)]
struct FrameResources<'a> {
    /// The sample order of a cells variant.
    sorted: Option<&'a wgpu::Buffer>,
    tile_order: Option<&'a wgpu::Buffer>,
    /// The frame's colour sums, compensations and image (`Totals::raster_buffers`).
    totals: Option<[&'a wgpu::Buffer; 3]>,
}

impl<'a> FrameResources<'a> {
    /// The resources of `table`'s slots for `batch`, looked up by the slots' binding names,
    /// in the table's order.
    fn named(
        &self,
        table: &Bindings,
        batch: &'a Batch,
        s: &'a SharedBuffers,
    ) -> Vec<wgpu::BindingResource<'a>> {
        let buffer = |name: &str| -> &'a wgpu::Buffer {
            let missing = || -> ! { panic!("{}: no buffer for binding {name}", table.entry) };
            let total = |i: usize| self.totals.unwrap_or_else(|| missing())[i];
            match name {
                "frame" => &s.frame,
                "setups" => &batch.setups,
                "tile_offsets" => &batch.tile_offsets,
                "hit_depth_ids" => &s.hit_depth_ids,
                "hit_barycentrics" => &s.hit_barycentrics,
                "pixel_sums" => &s.pixel_sums,
                "tile_tests" => &s.tile_tests,
                "sample_ids" => &s.sample_ids,
                "sample_order" => self.sorted.unwrap_or_else(|| missing()),
                "tile_order" => self.tile_order.unwrap_or_else(|| missing()),
                "total_sums" => total(0),
                "total_compensations" => total(1),
                "image" => total(2),
                _ => missing(),
            }
        };
        let view = wgpu::BindingResource::TextureView;
        table
            .slots
            .iter()
            .map(|&(_, name)| match name {
                "triangle_texels" => view(&batch.triangle_texels),
                "list_texels" => view(&batch.list_texels),
                "sample_slabs" => view(&batch.sample_slabs),
                "texels" => view(&s.texels),
                "sample_texels" => view(&s.samples),
                "material_texels" => view(&s.materials),
                "level_texels" => view(&s.texture_levels),
                name => buffer(name).as_entire_binding(),
            })
            .collect()
    }
}

/// The placeholder hit-state buffers (depth and id, barycentrics) of one sample.
fn hit_state_placeholders(device: &Device) -> Result<(wgpu::Buffer, wgpu::Buffer)> {
    let buffer = |label| {
        let none = wgpu::BufferUsages::empty();
        device.zeroed(label, 1, "samples", HIT_STATE_BYTES, none)
    };
    Ok((
        buffer("per-sample hit state")?,
        buffer("per-sample hit barycentrics")?,
    ))
}

/// The bind groups of one chunk's dispatches, built once per render: (batch, pass) for each
/// raster slice and shade range, and each batch's resources.
pub struct ChunkWork {
    raster: Vec<(usize, wgpu::BindGroup)>,
    shade: Vec<(usize, wgpu::BindGroup)>,
    raster_resources: Vec<wgpu::BindGroup>,
    shade_resources: Vec<wgpu::BindGroup>,
    /// With sample cells: the sort's bind group, and its sorted order, scratch and the
    /// raster's workgroup counts (which the sort writes).
    order: Option<(wgpu::BindGroup, [wgpu::Buffer; 3])>,
    /// With compact tiles: the workgroup counts of the raster and of `fill_empty_tiles`
    /// (which `order_tiles` wrote), and the fill's bind group.
    compact: Option<(wgpu::Buffer, wgpu::BindGroup)>,
}

/// A compact raster's tile order, written once per frame: `order_tiles` is queued here,
/// after the binning it reads. Returns the order (a one-word placeholder for other rasters,
/// whose binding table names it too) and, when compact, the workgroup counts and the fill's
/// bind group.
fn order_tiles(
    device: &Device,
    plan: &FramePlan,
    batches: &[Batch],
    pipelines: &RasterPipelines,
    shared: &SharedBuffers,
    totals: [&wgpu::Buffer; 3],
) -> Result<(wgpu::Buffer, Option<(wgpu::Buffer, wgpu::BindGroup)>)> {
    let none = wgpu::BufferUsages::empty();
    let Some((order_pipeline, fill_pipeline)) = &pipelines.tiles else {
        return Ok((device.zeroed("tile order", 1, "tiles", 4, none)?, None));
    };
    let tiles = plan.tiles() as u64;
    let order = device.zeroed("tile order", tiles + 1, "tiles", 4, none)?;
    let groups = device.zeroed(
        "tile workgroups",
        6,
        "counts",
        4,
        wgpu::BufferUsages::INDIRECT,
    )?;
    let resources = device.bind_group(
        &bindings::ORDER_TILES,
        order_pipeline,
        &[&shared.frame, &batches[0].tile_offsets, &order, &groups],
    );
    device.submit({
        let mut encoder = device.encoder("strata.order_tiles");
        let dispatch = Dispatch {
            pipeline: order_pipeline,
            resources: &resources,
            work: None,
            workgroups: (1, 1, 1),
            indirect: None,
        };
        Device::record(&mut encoder, "strata.order_tiles", &[dispatch]);
        encoder
    });
    let others = FrameResources {
        tile_order: Some(&order),
        totals: Some(totals),
        ..FrameResources::default()
    };
    let table = &bindings::FILL_EMPTY_TILES;
    let fill = device.bind_resources(
        table,
        fill_pipeline,
        others.named(table, &batches[0], shared),
    );
    Ok((order, Some((groups, fill))))
}

impl ChunkWork {
    /// The bind groups of one chunk's dispatches: raster slices of every batch, then shading
    /// per batch and sample range (none when the raster shades itself). The first of each
    /// kind starts the chunk's state afresh.
    pub fn new(
        device: &Device,
        plan: &FramePlan,
        batches: &[Batch],
        pipelines: &RasterPipelines,
        shared: &SharedBuffers,
        totals: [&wgpu::Buffer; 3],
        cells: SampleCells,
    ) -> Result<Self> {
        let order = match &pipelines.order {
            Some(pipeline) => {
                use wgpu::util::DeviceExt;
                let words = plan.order_words(cells);
                let none = wgpu::BufferUsages::empty();
                let counts = [plan.tiles_x, plan.tiles_y, 0];
                let buffers = [
                    device.zeroed("sample order", words, "samples", 4, none)?,
                    device.zeroed("sample cells", words, "samples", 4, none)?,
                    device
                        .wgpu()
                        .create_buffer_init(&wgpu::util::BufferInitDescriptor {
                            label: Some("strata.raster_groups"),
                            contents: bytemuck::cast_slice(&counts),
                            usage: wgpu::BufferUsages::STORAGE
                                | wgpu::BufferUsages::INDIRECT
                                | wgpu::BufferUsages::COPY_DST,
                        }),
                ];
                let mut resources = vec![
                    shared.frame.as_entire_binding(),
                    wgpu::BindingResource::TextureView(&shared.samples),
                ];
                resources.extend(buffers.iter().map(|b| b.as_entire_binding()));
                let group = device.bind_resources(&bindings::ORDER_SAMPLES, pipeline, resources);
                Some((group, buffers))
            }
            None => None,
        };
        let mut raster = Vec::new();
        let mut shade = Vec::new();
        for (b, batch) in batches.iter().enumerate() {
            for slice in 0..plan.raster_slices(batch.longest_list) {
                let fresh = raster.is_empty() as u32;
                raster.push((
                    b,
                    PassParams {
                        list_begin: slice * plan.raster_slice,
                        list_count: plan.raster_slice,
                        fresh,
                        ..batch.params()
                    },
                ));
            }
            // A raster that shades itself has no shade pipeline.
            let dispatches = if pipelines.shade.is_none() {
                0
            } else {
                plan.shade_dispatches()
            };
            for d in 0..dispatches {
                let fresh = shade.is_empty() as u32;
                shade.push((
                    b,
                    PassParams {
                        sample_begin: d * plan.shade_samples,
                        sample_count: plan.shade_samples,
                        fresh,
                        ..batch.params()
                    },
                ));
            }
        }
        if raster.is_empty() {
            // No triangle lands on screen: one empty slice still writes the background state.
            let fresh = PassParams {
                fresh: 1,
                ..batches[0].params()
            };
            raster.push((0, fresh));
        }
        let groups = |pipeline: &wgpu::ComputePipeline, params: &[(usize, PassParams)]| {
            let table = device.pass_table(&params.iter().map(|p| p.1).collect::<Vec<_>>());
            (0..params.len())
                .map(|i| (params[i].0, device.pass_group(pipeline, &table, i)))
                .collect()
        };
        let s = shared;
        let sorted = order.as_ref().map(|o| &o.1[0]);
        let (tile_order, compact) = order_tiles(device, plan, batches, pipelines, s, totals)?;
        let raster_resources =
            Self::raster_resources(device, batches, pipelines, s, sorted, &tile_order, totals);
        let Some(shade_pipeline) = &pipelines.shade else {
            assert!(shade.is_empty(), "a fused variant has no shade pass");
            return Ok(Self {
                raster: groups(&pipelines.raster, &raster),
                shade: Vec::new(),
                raster_resources,
                shade_resources: Vec::new(),
                order,
                compact,
            });
        };
        Ok(Self {
            raster: groups(&pipelines.raster, &raster),
            shade: groups(shade_pipeline, &shade),
            raster_resources,
            shade_resources: batches
                .iter()
                .map(|batch| {
                    let table = &bindings::SHADE;
                    let resources = FrameResources::default().named(table, batch, s);
                    device.bind_resources(table, shade_pipeline, resources)
                })
                .collect(),
            order,
            compact,
        })
    }

    /// Each batch's raster bind group (`sorted`: the sample order of a cells variant).
    fn raster_resources(
        device: &Device,
        batches: &[Batch],
        pipelines: &RasterPipelines,
        s: &SharedBuffers,
        sorted: Option<&wgpu::Buffer>,
        tile_order: &wgpu::Buffer,
        totals: [&wgpu::Buffer; 3],
    ) -> Vec<wgpu::BindGroup> {
        let table = match sorted {
            Some(_) => &bindings::RASTER_CELLS,
            None => &bindings::RASTER,
        };
        let others = FrameResources {
            sorted,
            tile_order: Some(tile_order),
            totals: Some(totals),
        };
        batches
            .iter()
            .map(|batch| {
                let resources = others.named(table, batch, s);
                device.bind_resources(table, &pipelines.raster, resources)
            })
            .collect()
    }

    pub fn raster_dispatch_count(&self) -> usize {
        self.raster.len()
    }

    /// The raster's workgroup counts with sample cells: the chunk's sort raises their z from
    /// 0, so it is cleared first.
    pub fn raster_groups(&self) -> Option<&wgpu::Buffer> {
        self.order.as_ref().map(|o| &o.1[2])
    }

    /// The sort (with sample cells), raster and shade dispatches of a chunk, in order.
    pub fn dispatches<'a>(
        &'a self,
        pipelines: &'a RasterPipelines,
        plan: &FramePlan,
    ) -> (Option<Dispatch<'a>>, Vec<Dispatch<'a>>, Vec<Dispatch<'a>>) {
        let (x, y) = (plan.tiles_x, plan.tiles_y);
        let order = self.order.as_ref().map(|(group, _)| Dispatch {
            pipeline: pipelines
                .order
                .as_ref()
                .expect("a cells variant has the sort"),
            resources: group,
            work: None,
            workgroups: (x, y, 1),
            indirect: None,
        });
        let raster = self
            .raster
            .iter()
            .map(|(b, work)| Dispatch {
                pipeline: &pipelines.raster,
                resources: &self.raster_resources[*b],
                work: Some(work),
                workgroups: (x, y, plan.raster_sample_groups()),
                indirect: match (&self.order, &self.compact) {
                    (Some(order), _) => Some((&order.1[2], 0)),
                    (None, Some((groups, _))) => Some((groups, 0)),
                    (None, None) => None,
                },
            })
            .collect();
        if let (Some((groups, fill)), Some((_, fill_pipeline))) = (&self.compact, &pipelines.tiles)
        {
            // The empty tiles' background sums are the chunk's whole shading.
            let fill = Dispatch {
                pipeline: fill_pipeline,
                resources: fill,
                work: None,
                workgroups: (0, 0, 0),
                indirect: Some((groups, 12)),
            };
            return (order, raster, vec![fill]);
        }
        let shade = self
            .shade
            .iter()
            .map(|(b, work)| Dispatch {
                pipeline: pipelines
                    .shade
                    .as_ref()
                    .expect("shade dispatches need the pipeline"),
                resources: &self.shade_resources[*b],
                work: Some(work),
                workgroups: (x, y, 1),
                indirect: None,
            })
            .collect();
        (order, raster, shade)
    }
}
