//! Rust mirrors of the GPU-only structs, and every buffer size and workgroup count in one
//! place. Keep in sync with `shaders/common.wgsl` (checked by `gpu_structs_match_wgsl_layout`).

use bytemuck::{Pod, Zeroable};

use crate::sampling::SampleSource;
use crate::scene::FrameGeometry;

/// Tile width and height in pixels; `TILE_SIZE` in `shaders/common.wgsl`.
pub const TILE_SIZE: u32 = 16;
/// Workgroup width of the per-triangle passes (setup, bin_count, bin_scatter).
pub const TRIANGLE_WORKGROUP: u32 = 64;
/// Samples one raster dispatch may take on (pixels × chunk spp): bounds the time of a
/// dispatch, the progress granularity, and keeps per-pixel u32 counters far from overflow.
pub const SAMPLES_PER_DISPATCH: u64 = 1 << 24;
/// At most this many samples per pixel per dispatch, so each f32 chunk sum stays exact to
/// ~1e-5 before it is added in f64 on the host.
pub const MAX_CHUNK_SPP: u32 = 256;

pub const SAMPLER_HASHED: u32 = 0;
pub const SAMPLER_TABLE: u32 = 1;

#[repr(C)]
#[derive(Debug, Clone, Copy, Pod, Zeroable)]
pub struct FrameUniform {
    pub width: u32,
    pub height: u32,
    pub tiles_x: u32,
    pub tiles_y: u32,
    pub triangle_count: u32,
    pub spp: u32,
    pub sample_offset: u32,
    pub chunk_spp: u32,
    pub seed: u32,
    pub sampler: u32,
    pub table_tile: u32,
    pub write_ids: u32,
    pub half_width: f32,
    pub half_height: f32,
    pub film_per_pixel: f32,
    pub focal_distance: f32,
    pub aperture: f32,
    pub near: f32,
    pub _pad0: f32,
    pub _pad1: f32,
    pub background: [f32; 4],
}

#[repr(C)]
#[derive(Debug, Clone, Copy, Pod, Zeroable)]
pub struct TriSetup {
    pub bounds: [f32; 4],
    pub tiles: [u32; 4],
    pub flags: u32,
    pub _pad: [u32; 3],
}

#[repr(C)]
#[derive(Debug, Clone, Copy, Pod, Zeroable)]
pub struct PixelOut {
    pub sum: [f32; 4],
    pub tests: u32,
    pub hits: u32,
    pub _pad: [u32; 2],
}

/// Sizes and counts derived once from the frame.
#[derive(Debug, Clone, Copy)]
pub struct RenderConfig {
    pub tiles_x: u32,
    pub tiles_y: u32,
    pub pixels: u64,
    pub chunk_spp: u32,
    pub chunks: u32,
    pub triangle_workgroups: u32,
}

impl RenderConfig {
    pub fn new(frame: &FrameGeometry, spp: u32) -> Self {
        let (w, h) = (frame.camera.width, frame.camera.height);
        let pixels = w as u64 * h as u64;
        let chunk_spp = (SAMPLES_PER_DISPATCH / pixels).clamp(1, MAX_CHUNK_SPP as u64) as u32;
        let chunk_spp = chunk_spp.min(spp);
        Self {
            tiles_x: w.div_ceil(TILE_SIZE),
            tiles_y: h.div_ceil(TILE_SIZE),
            pixels,
            chunk_spp,
            chunks: spp.div_ceil(chunk_spp),
            triangle_workgroups: (frame.triangles.len() as u32).div_ceil(TRIANGLE_WORKGROUP),
        }
    }

    pub fn tiles(&self) -> u32 {
        self.tiles_x * self.tiles_y
    }

    pub fn frame_uniform(
        &self,
        frame: &FrameGeometry,
        source: &SampleSource,
        spp: u32,
        record_ids: bool,
    ) -> FrameUniform {
        let cam = &frame.camera;
        let (sampler, seed, table_tile) = match source {
            SampleSource::Hashed { seed } => (SAMPLER_HASHED, *seed, 1),
            SampleSource::Table(t) => (SAMPLER_TABLE, 0, t.tile),
        };
        let [r, g, b] = frame.background;
        FrameUniform {
            width: cam.width,
            height: cam.height,
            tiles_x: self.tiles_x,
            tiles_y: self.tiles_y,
            triangle_count: frame.triangles.len() as u32,
            spp,
            sample_offset: 0,
            chunk_spp: self.chunk_spp,
            seed,
            sampler,
            table_tile,
            write_ids: record_ids as u32,
            half_width: cam.half_width,
            half_height: cam.half_height,
            film_per_pixel: cam.film_per_pixel,
            focal_distance: cam.focal_distance,
            aperture: cam.aperture,
            near: cam.near,
            _pad0: 0.0,
            _pad1: 0.0,
            background: [r, g, b, 0.0],
        }
    }
}
