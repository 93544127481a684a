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
    pub table_tile: u32,
    pub half_width: f32,
    pub half_height: f32,
    pub film_per_pixel: f32,
    pub focal_distance: f32,
    pub aperture: f32,
    pub near: f32,
    pub background: [f32; 4],
}

#[repr(C)]
#[derive(Debug, Clone, Copy, Pod, Zeroable)]
pub struct TriSetup {
    pub bounds: [f32; 4],
    pub tiles: [u32; 4],
    pub slabs: [[f32; 4]; 4],
    pub coc: [f32; 2],
    pub flags: u32,
    pub _pad: u32,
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
    ) -> FrameUniform {
        let cam = &frame.camera;
        let (seed, table_tile) = match source {
            SampleSource::Hashed { seed, .. } => (*seed, 1),
            SampleSource::Table(t) => (0, t.tile),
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
            table_tile,
            half_width: cam.half_width,
            half_height: cam.half_height,
            film_per_pixel: cam.film_per_pixel,
            focal_distance: cam.focal_distance,
            aperture: cam.aperture,
            near: cam.near,
            background: [r, g, b, 0.0],
        }
    }
}

#[cfg(test)]
mod tests {
    use std::mem::{offset_of, size_of};

    use super::*;
    use crate::gpu::shaders;
    use crate::sampling::Sample;
    use crate::scene::{Material, Triangle};

    /// Size and member offsets of a struct declared in `shaders/common.wgsl`, by naga.
    fn wgsl_struct(name: &str) -> (u32, Vec<(String, u32)>) {
        let module = naga::front::wgsl::parse_str(shaders::COMMON).expect("common.wgsl parses");
        let mut layouter = naga::proc::Layouter::default();
        layouter.update(module.to_ctx()).expect("layout");
        for (_, ty) in module.types.iter() {
            if ty.name.as_deref() == Some(name)
                && let naga::TypeInner::Struct { members, span } = &ty.inner
            {
                let offsets = members
                    .iter()
                    .map(|m| (m.name.clone().unwrap_or_default(), m.offset))
                    .collect();
                return (*span, offsets);
            }
        }
        panic!("struct {name} not found in common.wgsl");
    }

    fn check(name: &str, rust_size: usize, rust_offsets: &[(&str, usize)]) {
        let (size, members) = wgsl_struct(name);
        assert_eq!(size as usize, rust_size, "size of {name}");
        for (field, offset) in rust_offsets {
            let wgsl = members
                .iter()
                .find(|(m, _)| m == field)
                .unwrap_or_else(|| panic!("{name}.{field} missing in WGSL"));
            assert_eq!(wgsl.1 as usize, *offset, "offset of {name}.{field}");
        }
    }

    macro_rules! offsets {
        ($t:ty: $($f:ident),*) => { &[$((stringify!($f), offset_of!($t, $f))),*] };
    }

    #[test]
    fn gpu_structs_match_wgsl_layout() {
        check(
            "Frame",
            size_of::<FrameUniform>(),
            offsets!(FrameUniform: width, height, tiles_x, tiles_y, triangle_count, spp,
                sample_offset, chunk_spp, seed, table_tile, half_width,
                half_height, film_per_pixel, focal_distance, aperture, near, background),
        );
        check(
            "Triangle",
            size_of::<Triangle>(),
            offsets!(Triangle: open, close, uv, material),
        );
        check(
            "Material",
            size_of::<Material>(),
            offsets!(Material: kind, cells, axis, a, b),
        );
        check(
            "Sample",
            size_of::<Sample>(),
            offsets!(Sample: x, y, t, alpha, lens),
        );
        check(
            "TriSetup",
            size_of::<TriSetup>(),
            offsets!(TriSetup: bounds, tiles, flags),
        );
        check(
            "PixelOut",
            size_of::<PixelOut>(),
            offsets!(PixelOut: sum, tests, hits),
        );
    }

    #[test]
    fn every_stage_validates_with_naga() {
        for (name, stage) in shaders::STAGES {
            let source = shaders::stage_source(stage);
            let module = naga::front::wgsl::parse_str(&source)
                .unwrap_or_else(|e| panic!("{name}.wgsl: {}", e.emit_to_string(&source)));
            naga::valid::Validator::new(
                naga::valid::ValidationFlags::all(),
                naga::valid::Capabilities::default(),
            )
            .validate(&module)
            .unwrap_or_else(|e| panic!("{name}.wgsl: {e:?}"));
        }
    }

    #[test]
    fn sobol_direction_numbers_match_wgsl() {
        let list: Vec<String> = crate::sampling::sobol_dim1()
            .iter()
            .map(|v| format!("0x{v:08x}u"))
            .collect();
        let wgsl: String = shaders::COMMON.split_whitespace().collect();
        assert!(
            wgsl.contains(&list.join(",")),
            "SOBOL_DIM1 in common.wgsl is stale"
        );
    }

    #[test]
    fn tile_size_matches_wgsl() {
        assert!(shaders::COMMON.contains(&format!("const TILE_SIZE: u32 = {TILE_SIZE}u;")));
        assert!(shaders::RASTER.contains(&format!("@workgroup_size({TILE_SIZE}, {TILE_SIZE})")));
    }
}
