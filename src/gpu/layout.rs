//! Rust mirrors of the GPU-only structs and the frame uniform; buffer sizes and dispatch
//! counts live in `plan.rs`. Keep in sync with `shaders/common.wgsl` (checked by
//! `gpu_structs_match_wgsl_layout`).

use bytemuck::{Pod, Zeroable};

use crate::sampling::SampleSource;
use crate::scene::FrameGeometry;

use super::plan::FramePlan;

/// Tile width and height in pixels; `TILE_SIZE` in `shaders/common.wgsl`.
pub const TILE_SIZE: u32 = 8;
/// Workgroup width of the per-triangle passes (setup, bin_count, bin_scatter).
pub const TRIANGLE_WORKGROUP: u32 = 64;
/// Texels per row of a batch's triangle texture and texels per triangle (its bytes, 16 a
/// texel); `TRIANGLE_TEXTURE_WIDTH` and `TRIANGLE_TEXELS` in `shaders/common.wgsl`
/// (`triangle_texel`).
pub const TRIANGLE_TEXTURE_WIDTH: u32 = 4096;
pub const TRIANGLE_TEXELS: u32 = 8;
/// Tile-list entries per texel row of a batch's list texture; `LIST_TEXTURE_WIDTH` in
/// `shaders/common.wgsl` (`list_texel`).
pub const LIST_TEXTURE_WIDTH: u32 = 4096;
/// Material texels per texel row of the frame's image texture; `IMAGE_TEXTURE_WIDTH` in
/// `shaders/common.wgsl` (`image_texel`).
pub const IMAGE_TEXTURE_WIDTH: u32 = 4096;
/// Texels per texel row of a table sampler's sample texture (two a sample);
/// `SAMPLE_TEXTURE_WIDTH` in `shaders/common.wgsl`.
pub const SAMPLE_TEXTURE_WIDTH: u32 = 4096;
/// Texels per material (`MATERIAL_TEXELS`), and per texel row of the frame's material and
/// mip-level textures (`TABLE_TEXTURE_WIDTH`), in `shaders/common.wgsl` (`table_texel`).
pub const MATERIAL_TEXELS: u32 = 6;
pub const TABLE_TEXTURE_WIDTH: u32 = 4096;

#[repr(C)]
#[derive(Debug, Clone, Copy, Pod, Zeroable)]
pub struct FrameUniform {
    pub width: u32,
    pub height: u32,
    pub tiles_x: u32,
    pub tiles_y: u32,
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
    pub time_cells: u32,
    pub estimate_cells: u32,
    /// Tile row of workgroup row y: y · row_stride mod tiles_y (`FramePlan::row_stride`).
    pub row_stride: u32,
    /// 1: binning marks the 4×2-pixel blocks each entry reaches and the pixel raster's
    /// workgroup rows are those blocks; 0: pixel rows (`FramePlan::cull_blocks`).
    pub cull_blocks: u32,
    pub _pad: u32,
    pub background: [f32; 4],
}

#[repr(C)]
#[derive(Debug, Clone, Copy, Pod, Zeroable)]
pub struct TriSetup {
    pub bounds: [f32; 4],
    pub tiles: [u32; 4],
    pub coc: [f32; 2],
    pub flags: u32,
    pub _pad: u32,
}

/// Time slabs a triangle's per-sample bounds are kept for: texels of the slab texture per
/// triangle (common.wgsl `slab_texel`), written by setup only for frames whose raster reads
/// them.
pub const TIME_SLABS: u32 = 4;

/// One pixel's running colour totals, as resolve.wgsl keeps them in two buffers (and the
/// checkpoint stores them): the colour sum is `sum + compensation`.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Pod, Zeroable)]
pub struct PixelTotal {
    pub sum: [f32; 4],
    pub compensation: [f32; 4],
}

/// One dispatch's share of the work; `Pass` in `shaders/common.wgsl`.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, Pod, Zeroable)]
pub struct PassParams {
    pub id_base: u32,
    pub id_count: u32,
    pub list_begin: u32,
    pub list_count: u32,
    pub sample_begin: u32,
    pub sample_count: u32,
    pub rows: u32,
    pub fresh: u32,
}

/// The group-0 bindings of one entry point: WGSL binding number and variable name, in the
/// order the host passes the buffers. `bindings_match_wgsl_reflection` checks every table
/// against what naga finds the entry point uses.
pub struct Bindings {
    pub entry: &'static str,
    pub slots: &'static [(u32, &'static str)],
}

pub mod bindings {
    use super::Bindings;

    pub const SETUP: Bindings = Bindings {
        entry: "setup",
        slots: &[
            (0, "frame"),
            (1, "triangle_texels"),
            (2, "setups"),
            (3, "sample_slabs"),
        ],
    };
    pub const BIN_COUNT: Bindings = Bindings {
        entry: "bin_count",
        slots: &[
            (0, "frame"),
            (1, "setups"),
            (2, "tile_counts"),
            (5, "triangle_texels"),
        ],
    };
    pub const BIN_SCAN: Bindings = Bindings {
        entry: "bin_scan",
        slots: &[(0, "frame"), (2, "tile_counts"), (3, "tile_offsets")],
    };
    pub const BIN_SCATTER: Bindings = Bindings {
        entry: "bin_scatter",
        slots: &[
            (0, "frame"),
            (1, "setups"),
            (2, "tile_counts"),
            (4, "list_texels"),
            (5, "triangle_texels"),
        ],
    };
    pub const RASTER: Bindings = Bindings {
        entry: "raster",
        slots: &[
            (0, "frame"),
            (2, "setups"),
            (22, "sample_slabs"),
            (3, "tile_offsets"),
            (4, "list_texels"),
            (21, "triangle_texels"),
            (5, "material_texels"),
            (6, "sample_texels"),
            (7, "hit_depth_ids"),
            (8, "pixel_sums"),
            (9, "tile_tests"),
            (10, "sample_ids"),
            (12, "hit_barycentrics"),
            (13, "level_texels"),
            (14, "texels"),
            (18, "tile_order"),
            (20, "image"),
            (23, "total_sums"),
            (24, "total_compensations"),
        ],
    };
    pub const ORDER_TILES: Bindings = Bindings {
        entry: "order_tiles",
        slots: &[
            (0, "frame"),
            (3, "tile_offsets"),
            (18, "tile_order"),
            (19, "tile_groups"),
        ],
    };
    pub const FILL_EMPTY_TILES: Bindings = Bindings {
        entry: "fill_empty_tiles",
        slots: &[
            (0, "frame"),
            (8, "pixel_sums"),
            (18, "tile_order"),
            (20, "image"),
            (23, "total_sums"),
            (24, "total_compensations"),
        ],
    };
    pub const ORDER_SAMPLES: Bindings = Bindings {
        entry: "order_samples",
        slots: &[
            (0, "frame"),
            (6, "sample_texels"),
            (15, "sample_order"),
            (16, "sample_keys"),
            (17, "raster_groups"),
        ],
    };
    pub const RASTER_CELLS: Bindings = Bindings {
        entry: "raster_cells",
        slots: &[
            (0, "frame"),
            (2, "setups"),
            (22, "sample_slabs"),
            (3, "tile_offsets"),
            (4, "list_texels"),
            (21, "triangle_texels"),
            (5, "material_texels"),
            (6, "sample_texels"),
            (7, "hit_depth_ids"),
            (9, "tile_tests"),
            (12, "hit_barycentrics"),
            (13, "level_texels"),
            (14, "texels"),
            (15, "sample_order"),
        ],
    };
    pub const SHADE: Bindings = Bindings {
        entry: "shade_samples",
        slots: &[
            (0, "frame"),
            (21, "triangle_texels"),
            (5, "material_texels"),
            (6, "sample_texels"),
            (7, "hit_depth_ids"),
            (8, "pixel_sums"),
            (10, "sample_ids"),
            (12, "hit_barycentrics"),
            (13, "level_texels"),
            (14, "texels"),
        ],
    };
    pub const DUMP_SAMPLES: Bindings = Bindings {
        entry: "dump_samples",
        slots: &[(0, "frame"), (6, "sample_texels"), (11, "dumped")],
    };
    pub const RESOLVE: Bindings = Bindings {
        entry: "resolve",
        slots: &[
            (0, "frame"),
            (8, "pixel_sums"),
            (9, "tile_tests"),
            (12, "total_sums"),
            (13, "total_compensations"),
            (14, "frame_counts"),
            (15, "image"),
        ],
    };
    pub const ADD_COUNTS: Bindings = Bindings {
        entry: "add_counts",
        slots: &[(0, "frame"), (9, "tile_tests"), (14, "frame_counts")],
    };
    pub const FINISH_IMAGE: Bindings = Bindings {
        entry: "finish_image",
        slots: &[
            (0, "frame"),
            (12, "total_sums"),
            (13, "total_compensations"),
            (15, "image"),
        ],
    };
}

/// The frame uniform of a render (the chunk fields are set per chunk).
pub fn frame_uniform(
    frame: &FrameGeometry,
    source: &SampleSource,
    spp: u32,
    plan: &FramePlan,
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
        tiles_x: plan.tiles_x,
        tiles_y: plan.tiles_y,
        spp,
        sample_offset: 0,
        chunk_spp: plan.chunk_spp,
        seed,
        table_tile,
        half_width: cam.half_width,
        half_height: cam.half_height,
        film_per_pixel: cam.film_per_pixel,
        focal_distance: cam.focal_distance,
        aperture: cam.aperture,
        near: cam.near,
        time_cells: 1,
        // Binning without cells counts what the plan's cells would give (none to count for
        // one cell).
        estimate_cells: if plan.cells.count() > 1 {
            plan.cells.count()
        } else {
            0
        },
        row_stride: plan.row_stride(),
        cull_blocks: plan.cull_blocks as u32,
        _pad: 0,
        background: [r, g, b, 0.0],
    }
}

#[cfg(test)]
mod tests {
    use std::mem::{offset_of, size_of};

    use super::*;
    use crate::gpu::shaders;
    use crate::sampling::Sample;
    use crate::scene::{Material, TextureLevel, TextureRef, Triangle};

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
            offsets!(FrameUniform: width, height, tiles_x, tiles_y, spp,
                sample_offset, chunk_spp, seed, table_tile, half_width,
                half_height, film_per_pixel, focal_distance, aperture, near, time_cells,
                estimate_cells, row_stride, cull_blocks, background),
        );
        check(
            "Triangle",
            size_of::<Triangle>(),
            offsets!(Triangle: open, close, uv, material, flags),
        );
        check(
            "Material",
            size_of::<Material>(),
            offsets!(Material: kind, cells, axis, alpha_mode, a, b, texture, cutoff),
        );
        check(
            "TextureRef",
            size_of::<TextureRef>(),
            offsets!(TextureRef: first_level, levels, filter_mode, wrap, scale),
        );
        check(
            "TextureLevel",
            size_of::<TextureLevel>(),
            offsets!(TextureLevel: offset, width, height, opaque),
        );
        check(
            "Sample",
            size_of::<Sample>(),
            offsets!(Sample: x, y, t, alpha, lens),
        );
        check(
            "TriSetup",
            size_of::<TriSetup>(),
            offsets!(TriSetup: bounds, tiles, coc, flags),
        );
        check(
            "Pass",
            size_of::<PassParams>(),
            offsets!(PassParams: id_base, id_count, list_begin, list_count, sample_begin,
                sample_count, rows, fresh),
        );
    }

    /// Every binding table names exactly the group-0 variables its entry point uses, at their
    /// binding numbers, as naga reflects them from the WGSL.
    #[test]
    fn bindings_match_wgsl_reflection() {
        use super::bindings::*;
        let tables = [
            (shaders::SETUP, SETUP),
            (shaders::BIN, BIN_COUNT),
            (shaders::BIN, BIN_SCAN),
            (shaders::BIN, BIN_SCATTER),
            (shaders::RASTER, RASTER),
            (shaders::RASTER, RASTER_CELLS),
            (shaders::RASTER, ORDER_SAMPLES),
            (shaders::RASTER, ORDER_TILES),
            (shaders::RASTER, FILL_EMPTY_TILES),
            (shaders::RASTER, SHADE),
            (shaders::RASTER, DUMP_SAMPLES),
            (shaders::RESOLVE, RESOLVE),
            (shaders::RESOLVE, ADD_COUNTS),
            (shaders::RESOLVE, FINISH_IMAGE),
        ];
        for (stage, table) in tables {
            let source = shaders::stage_source(stage);
            let module = naga::front::wgsl::parse_str(&source).expect("parses");
            let info = naga::valid::Validator::new(
                naga::valid::ValidationFlags::all(),
                naga::valid::Capabilities::default(),
            )
            .validate(&module)
            .expect("validates");
            let index = module
                .entry_points
                .iter()
                .position(|e| e.name == table.entry)
                .unwrap_or_else(|| panic!("no entry point {}", table.entry));
            let uses = info.get_entry_point(index);
            let mut used: Vec<(u32, String)> = module
                .global_variables
                .iter()
                .filter(|(handle, _)| !uses[*handle].is_empty())
                .filter_map(|(_, var)| {
                    let b = var.binding.as_ref()?;
                    (b.group == 0).then(|| (b.binding, var.name.clone().unwrap_or_default()))
                })
                .collect();
            used.sort();
            let mut expected: Vec<(u32, String)> = table
                .slots
                .iter()
                .map(|&(b, n)| (b, n.to_string()))
                .collect();
            expected.sort();
            assert_eq!(used, expected, "bindings of {}", table.entry);
        }
    }

    /// Every stage validates; only the subgroup raster needs subgroup operations, so the
    /// others run on devices without them.
    #[test]
    fn every_stage_validates_with_naga() {
        for (name, stage) in shaders::STAGES {
            let source = shaders::stage_source(stage);
            let module = naga::front::wgsl::parse_str(&source)
                .unwrap_or_else(|e| panic!("{name}.wgsl: {}", e.emit_to_string(&source)));
            let mut capabilities = naga::valid::Capabilities::default();
            if stage == shaders::RASTER_SUBGROUPS {
                capabilities |= naga::valid::Capabilities::SUBGROUP;
            }
            naga::valid::Validator::new(naga::valid::ValidationFlags::all(), capabilities)
                .validate(&module)
                .unwrap_or_else(|e| panic!("{name}.wgsl: {e:?}"));
        }
    }

    #[test]
    fn tile_size_matches_wgsl() {
        assert!(shaders::COMMON.contains(&format!("const TILE_SIZE: u32 = {TILE_SIZE}u;")));
        for (name, value) in [
            ("TRIANGLE_TEXTURE_WIDTH", TRIANGLE_TEXTURE_WIDTH),
            ("TRIANGLE_TEXELS", TRIANGLE_TEXELS),
            ("LIST_TEXTURE_WIDTH", LIST_TEXTURE_WIDTH),
            ("IMAGE_TEXTURE_WIDTH", IMAGE_TEXTURE_WIDTH),
            ("SAMPLE_TEXTURE_WIDTH", SAMPLE_TEXTURE_WIDTH),
            ("TABLE_TEXTURE_WIDTH", TABLE_TEXTURE_WIDTH),
            ("MATERIAL_TEXELS", MATERIAL_TEXELS),
            ("TIME_SLABS", TIME_SLABS),
        ] {
            let line = format!("const {name}: u32 = {value}u;");
            assert!(shaders::COMMON.contains(&line), "common.wgsl lacks {line}");
        }
        // The raster reads texture coordinates from texels 6 and 7 and the flags from 7's w.
        assert_eq!(size_of::<Triangle>(), TRIANGLE_TEXELS as usize * 16);
        assert_eq!(offset_of!(Triangle, uv), 6 * 16);
        assert_eq!(offset_of!(Triangle, flags), 7 * 16 + 12);
        // Whole texels per material and level, read field by field (`material_load`).
        assert_eq!(size_of::<Material>(), MATERIAL_TEXELS as usize * 16);
        assert_eq!(offset_of!(Material, texture), 3 * 16);
        assert_eq!(offset_of!(Material, cutoff), 5 * 16);
        assert_eq!(offset_of!(TextureRef, scale), 16);
        assert_eq!(size_of::<TextureLevel>(), 16);
        // Two texels a sample, in the field order `sample_at` reads them.
        use crate::sampling::Sample;
        assert_eq!(size_of::<Sample>(), 32);
        assert_eq!(offset_of!(Sample, alpha), 12);
        assert_eq!(offset_of!(Sample, lens), 16);
        assert_eq!(offset_of!(Sample, square), 24);
        for stage in [shaders::RASTER, shaders::RESOLVE] {
            assert!(stage.contains(&format!("@workgroup_size({TILE_SIZE}, {TILE_SIZE})")));
        }
        let batch = crate::gpu::plan::RASTER_BATCH;
        assert!(shaders::RASTER.contains(&format!("const BATCH: u32 = {batch}u;")));
        use crate::gpu::resolve::{COUNT_COLUMNS, RESOLVE_COLUMNS};
        assert!(shaders::RESOLVE.contains("const RESOLVE_ROWS: u32 = TILE_SIZE;"));
        for (columns, entry) in [(RESOLVE_COLUMNS, "resolve"), (COUNT_COLUMNS, "add_counts")] {
            let size = format!("@workgroup_size({columns})\nfn {entry}(");
            assert!(shaders::RESOLVE.contains(&size), "{entry}");
        }
    }
}
