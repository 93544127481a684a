//! The GPU pipeline (setup bounds, binning, f32 raster) against the brute-force f64 oracle
//! on the same samples: per-sample nearest triangle ids, identical except where the oracle
//! shows f32 cannot decide, and per-pixel colours.

mod common;

use common::*;
use strata::SamplerKind;

const SIZE: [u32; 2] = [128, 96];
const SPP: u32 = 8;

fn compare(name: &str, sampler: SamplerKind) {
    let scene = scene(name);
    let mut s = settings(sampler, SPP, SIZE);
    s.record_ids = true;
    s.seed = 3;
    let cpu = render_cpu(&scene, &s);
    for bounds in [true, false] {
        compare_one(
            name,
            sampler,
            &render_gpu_with_bounds(&scene, &s, bounds),
            &cpu,
        );
    }
}

fn compare_one(
    name: &str,
    sampler: SamplerKind,
    gpu: &strata::RenderImage,
    cpu: &strata::RenderImage,
) {
    let what = format!("{name} ({sampler})");
    assert_agrees_with_oracle(&what, gpu, cpu, 1e-3);
    assert!(
        gpu.stats.sample_tests <= cpu.stats.sample_tests,
        "binning never adds tests"
    );
}

fn compare_all_samplers(name: &str) {
    for sampler in SamplerKind::ALL {
        compare(name, sampler);
    }
}

#[test]
fn gpu_matches_cpu_oracle_under_motion() {
    compare_all_samplers("01-billboard-motion");
}

#[test]
fn gpu_matches_cpu_oracle_under_motion_and_defocus() {
    compare_all_samplers("02-billboard-motion-defocus");
}

#[test]
fn gpu_matches_cpu_oracle_under_defocus() {
    compare_all_samplers("03-billboard-defocus");
}

#[test]
fn gpu_matches_cpu_oracle_when_a_triangle_crosses_the_camera_plane() {
    compare_all_samplers("hard/camera-crossing");
}

#[test]
fn gpu_matches_cpu_oracle_on_the_focal_plane_with_huge_blur() {
    compare_all_samplers("hard/focal-plane");
}

#[test]
fn gpu_matches_cpu_oracle_on_a_static_checker() {
    compare_all_samplers("static-checker");
}

/// Thousands of small triangles over 768 tiles: every scan thread handles several tiles and
/// every tile list many triangles, so binning (count → scan → scatter) is exercised at size.
#[test]
fn gpu_matches_cpu_oracle_with_thousands_of_binned_triangles() {
    let text = r#"
[camera]
position = [0.0, 0.0, 5.0]
look_at = [0.0, 0.0, 0.0]
fov_y = 40.0
resolution = [512, 384]
focal_distance = 4.0
aperture = 0.05

[[object]]
shape = { type = "quad", size = [8.0, 6.0] }
material = { type = "checker", a = [0.2, 0.3, 0.4], b = [0.6, 0.5, 0.1], cells = 5 }
open = { translate = [0.0, 0.0, -1.0] }

[[object]]
shape = { type = "grid", size = [3.0, 2.2], divisions = [32, 32] }
material = { type = "gradient", from = [1.0, 0.0, 0.0], to = [0.0, 0.0, 1.0], axis = "v" }
open = { translate = [-0.4, 0.1, 0.5], rotate = [20.0, 35.0, 10.0] }
close = { translate = [0.5, -0.2, 0.8], rotate = [25.0, 30.0, 14.0] }
"#;
    let scene = strata::Scene::from_toml("binned-grid", text).expect("valid scene");
    let mut s = settings(SamplerKind::Stratified, 1, [512, 384]);
    s.record_ids = true;
    let gpu = render_gpu(&scene, &s);
    let cpu = render_cpu(&scene, &s);
    assert!(
        gpu.stats.tile_list_entries > 4 * 768,
        "binning produced {} entries",
        gpu.stats.tile_list_entries
    );
    assert_agrees_with_oracle("binned grid", &gpu, &cpu, 1e-3);
    // Binning keeps the GPU far from brute force.
    assert!(
        gpu.stats.sample_tests * 20 < cpu.stats.sample_tests,
        "STE {} vs {}",
        gpu.stats.ste,
        cpu.stats.ste
    );
}

/// Every bundled scene (the study's, the hard cases in `scenes/hard/`, the material tests)
/// parses, and the GPU agrees with the oracle on it at a small size. Coverage near a
/// texture's alpha edge or a threshold counts as undecidable for f32.
#[test]
fn gpu_matches_cpu_oracle_on_every_bundled_scene() {
    let dir = concat!(env!("CARGO_MANIFEST_DIR"), "/scenes");
    let mut paths: Vec<_> = ["", "/hard"]
        .iter()
        .flat_map(|sub| std::fs::read_dir(format!("{dir}{sub}")).expect("scenes folder"))
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|e| e == "toml"))
        .collect();
    paths.sort();
    assert!(paths.len() >= 29, "bundled scenes: {}", paths.len());
    for path in paths {
        let scene = strata::Scene::load(&path).unwrap_or_else(|e| panic!("{e}"));
        let [w, h] = scene.resolution();
        let mut s = settings(SamplerKind::Stratified, 4, [w / 16, h / 16]);
        s.record_ids = true;
        let gpu = render_gpu(&scene, &s);
        let cpu = render_cpu(&scene, &s);
        // Decidable within the f32 error bound only: a texture's filtered alpha near a
        // threshold (foliage at 64×48), and the hard cases (8000 slivers leave every sample
        // within a few ulps of an edge) leave a few percent undecidable.
        let effects = gpu.stats.effects;
        let hard = path.parent().is_some_and(|p| p.ends_with("hard"));
        let share = if hard || (effects.transparency && effects.textures) {
            5e-2
        } else {
            1e-2
        };
        assert_agrees_with_oracle(&scene.name, &gpu, &cpu, share);
    }
}

/// Time cells (each tile's samples sorted by shutter interval, each interval tested against
/// its own list) change only which samples share a batch: the image and every sample's
/// winner equal the pixel batches' bit for bit, and the oracle's. Moving meshes with
/// textured alpha and stochastic transparency, a grid crossing tiles, table and hashed
/// samplers, sizes off the tile grid, several chunks and list slices.
#[test]
fn time_cells_equal_pixel_batches_and_the_oracle() {
    let text = r#"
background = [0.1, 0.2, 0.8]

[camera]
position = [0.0, 1.5, 6.0]
look_at = [0.0, 1.0, 0.0]
fov_y = 40.0
resolution = [512, 384]
focal_distance = 5.0
aperture = 0.04

[[object]]
shape = { type = "gltf", path = "scenes/assets/quaternius_stylized_nature_trees/CommonTree_1.gltf" }
alpha_mode = "blend"
open = { translate = [-0.8, 0.0, 0.5] }
close = { translate = [0.4, 0.0, 0.6] }

[[object]]
shape = { type = "grid", size = [4.0, 3.0], divisions = [24, 24] }
material = { type = "checker", a = [0.9, 0.9, 0.9], b = [0.2, 0.2, 0.2], cells = 6 }
opacity = 0.7
open = { translate = [0.0, 1.0, -0.5], rotate = [0.0, 20.0, 0.0] }
close = { translate = [0.6, 1.2, -0.3], rotate = [0.0, 30.0, 5.0] }
"#;
    let scene = strata::Scene::from_toml("moving-mix", text).expect("valid scene");
    let cases = [
        (SamplerKind::Stratified, 16, [64, 48], (None, None)),
        (SamplerKind::Random, 12, [45, 31], (Some(4), Some(7))),
        (SamplerKind::SobolOwen, 8, [40, 26], (None, Some(3))),
        (SamplerKind::Hwlds, 32, [24, 18], (Some(16), None)),
    ];
    for (sampler, spp, size, caps) in cases {
        let mut s = settings(sampler, spp, size);
        s.record_ids = true;
        s.seed = 5;
        let what = format!("{sampler} {spp} spp {size:?} caps {caps:?}");
        let knobs = |cells| Knobs {
            chunk_cap: caps.0,
            slice_cap: caps.1,
            cells: Some(cells),
            ..Knobs::default()
        };
        let cells = render_gpu_knobs(&scene, &s, knobs(true));
        let pixels = render_gpu_knobs(&scene, &s, knobs(false));
        assert!(cells.stats.time_cells > 1, "{what}: cells not used");
        assert_eq!(pixels.stats.time_cells, 1, "{what}");
        // Cells cut the tests below what whole-shutter lists cost without the pixel
        // raster's culling: every chunk sample of a tile against each of its entries.
        let unculled = pixels.stats.tile_list_entries * 64 * spp as u64;
        assert!(
            cells.stats.sample_tests < unculled,
            "{what}: cells test {} vs {unculled}",
            cells.stats.sample_tests,
        );
        assert_eq!(cells.stats.hits, pixels.stats.hits, "{what}: hits");
        assert_eq!(cells.sample_ids, pixels.sample_ids, "{what}: winners");
        assert!(cells.pixels == pixels.pixels, "{what}: image differs");
        let cpu = render_cpu(&scene, &s);
        assert_agrees_with_oracle(&what, &cells, &cpu, 5e-2);
    }
}

/// The pixel raster culls a tile's entries per subgroup by the culling cells binning marks
/// them with: pixel rows, or 4×2-pixel blocks without motion. Both give the same winners,
/// image and hits, and the oracle's; on a defocused grid of small triangles (bounds about as
/// tall as wide) blocks test less, and forced onto moving triangles they stay exact. The
/// image is no multiple of the tile, so some blocks lie past its edge; at 2 spp the raster
/// packs pixels and keeps rows whatever is forced.
#[test]
fn culling_by_blocks_equals_culling_by_rows_and_the_oracle() {
    let text = r#"
[camera]
position = [0.0, 0.0, 5.0]
look_at = [0.0, 0.0, 0.0]
fov_y = 40.0
resolution = [100, 70]
focal_distance = 4.0
aperture = 0.05

[[object]]
shape = { type = "grid", size = [1.6, 1.2], divisions = [24, 24] }
material = { type = "gradient", from = [1.0, 0.2, 0.0], to = [0.0, 0.4, 1.0], axis = "u" }
open = { rotate = [0.0, 0.0, 10.0] }
"#;
    let still = strata::Scene::from_toml("defocused-grid", text).expect("valid scene");
    let moving = strata::Scene::from_toml(
        "moving-grid",
        &format!("{text}close = {{ translate = [0.3, 0.1, 0.0], rotate = [0.0, 0.0, 25.0] }}\n"),
    )
    .expect("valid scene");
    for (scene, spp, blocks_cull_more) in
        [(&still, 16, true), (&moving, 12, false), (&still, 2, false)]
    {
        let mut s = settings(SamplerKind::Random, spp, [100, 70]);
        s.record_ids = true;
        s.seed = 9;
        let what = format!("{} at {spp} spp", scene.name);
        let knobs = |blocks| Knobs {
            blocks: Some(blocks),
            ..Knobs::default()
        };
        let blocks = render_gpu_knobs(scene, &s, knobs(true));
        let rows = render_gpu_knobs(scene, &s, knobs(false));
        let (a, b) = (blocks.sample_ids.as_deref(), rows.sample_ids.as_deref());
        let differ = a
            .zip(b)
            .map(|(a, b)| a.iter().zip(b).filter(|(x, y)| x != y).count());
        assert_eq!(differ, Some(0), "{what}: samples with other winners");
        assert!(blocks.pixels == rows.pixels, "{what}: image differs");
        assert_eq!(blocks.stats.hits, rows.stats.hits, "{what}: hits");
        assert!(blocks.stats.hits > 0, "{what}: nothing hit");
        if blocks_cull_more {
            assert!(
                blocks.stats.sample_tests * 10 < rows.stats.sample_tests * 9,
                "{what}: blocks test {} against rows {}",
                blocks.stats.sample_tests,
                rows.stats.sample_tests
            );
        } else if spp < 3 {
            assert_eq!(blocks.stats.sample_tests, rows.stats.sample_tests, "{what}");
        }
        // The renderer's own choice is blocks for the still grid at 16 spp.
        if scene.name == still.name && spp == 16 {
            let chosen = render_gpu_knobs(scene, &s, Knobs::default());
            assert_eq!(
                chosen.stats.sample_tests, blocks.stats.sample_tests,
                "{what}"
            );
        }
        assert_agrees_with_oracle(&what, &blocks, &render_cpu(scene, &s), 1e-3);
    }
}

/// Hundreds of triangles per tile at 64 spp in one chunk: the raster that shades itself loops
/// over the chunk's four batches, each walking the whole list (≈ 1 600 loop iterations a
/// batch, under llvmpipe's 65 535 per invocation only because the host sizes the chunk to the
/// loop budget, plan.rs `fuse`), and agrees with the oracle.
#[test]
fn gpu_matches_cpu_oracle_with_hundreds_of_triangles_per_tile_at_high_spp() {
    let text = r#"
[camera]
position = [0.0, 0.0, 5.0]
look_at = [0.0, 0.0, 0.0]
fov_y = 40.0
resolution = [16, 16]
focal_distance = 4.0
aperture = 0.05

[[object]]
shape = { type = "grid", size = [3.0, 3.0], divisions = [24, 24] }
material = { type = "gradient", from = [1.0, 0.0, 0.0], to = [0.0, 0.0, 1.0], axis = "v" }
open = { translate = [0.0, 0.0, 0.0], rotate = [10.0, 20.0, 5.0] }
close = { translate = [0.1, -0.05, 0.2], rotate = [12.0, 24.0, 6.0] }
"#;
    let scene = strata::Scene::from_toml("dense-tiles", text).expect("valid scene");
    let mut s = settings(SamplerKind::Stratified, 64, [16, 16]);
    s.record_ids = true;
    let gpu = render_gpu(&scene, &s);
    let cpu = render_cpu(&scene, &s);
    let per_tile = gpu.stats.tile_list_entries / 4;
    assert!(per_tile >= 300, "{per_tile} triangles a tile");
    assert_eq!(gpu.stats.chunks, 1, "one chunk of four batches");
    assert_eq!(gpu.stats.raster_dispatches_per_chunk, 1, "one list slice");
    assert_agrees_with_oracle("dense tiles", &gpu, &cpu, 1e-3);
}

/// Time-cell lists hold, for each interval of the shutter, every tile that a triangle's
/// bounds over that interval reach — counted here in f64 from the definition (the box of its
/// vertices' pinhole images at the interval's ends, grown by half a pixel and the circle of
/// confusion, within its whole-shutter tiles): not one too many, and none missing (with the
/// circle of confusion left out of setup, this 8×8 grid's lists held 5 508, not 6 360).
#[test]
fn time_cell_lists_hold_every_tile_an_interval_reaches() {
    let (size, divisions, shift, aperture, focus) = (128u32, 8usize, 0.25, 0.05, 4.0);
    let text = format!(
        r#"
[camera]
position = [0.0, 0.0, 5.0]
look_at = [0.0, 0.0, 0.0]
fov_y = 40.0
resolution = [{size}, {size}]
focal_distance = {focus}
aperture = {aperture}

[[object]]
shape = {{ type = "grid", size = [2.0, 2.0], divisions = [{divisions}, {divisions}] }}
material = {{ type = "solid", color = [1.0, 1.0, 1.0] }}
close = {{ translate = [{shift}, 0.0, 0.0] }}
"#
    );
    let scene = strata::Scene::from_toml("moving-grid", &text).expect("valid scene");
    let s = settings(SamplerKind::Random, 16, [size, size]);
    let knobs = |cells| Knobs {
        cells: Some(cells),
        ..Knobs::default()
    };
    let cells = render_gpu_knobs(&scene, &s, knobs(true));
    let pixels = render_gpu_knobs(&scene, &s, knobs(false));
    assert_eq!(cells.stats.hits, pixels.stats.hits);
    let k = cells.stats.time_cells as usize;
    assert!(k > 1, "cells not used");

    // Camera space looking down −z from z = 5: x right, y down, depth 5 − z; raster
    // position x / depth / film + size / 2, the film per pixel tan(20°) / (size / 2).
    let half = size as f64 / 2.0;
    let film = 20f64.to_radians().tan() / half;
    let pinhole = |x: f64, y: f64| [x / 5.0 / film + half, -y / 5.0 / film + half];
    let radius = (aperture * (1.0 / 5.0 - 1.0 / focus) / film).abs() * 1.001;
    let last = (size / 8 - 1) as i64;
    let tiles = |t0: f64, t1: f64, corners: &[[f64; 2]]| {
        let points: Vec<[f64; 2]> = corners
            .iter()
            .flat_map(|&[x, y]| [t0, t1].map(|t| pinhole(x + t * shift, y)))
            .collect();
        let lo = |a: usize| points.iter().map(|p| p[a]).fold(f64::MAX, f64::min) - 0.5 - radius;
        let hi = |a: usize| points.iter().map(|p| p[a]).fold(f64::MIN, f64::max) + 0.5 + radius;
        let tile = |v: f64| ((v.clamp(0.0, size as f64) / 8.0).floor() as i64).min(last);
        [tile(lo(0)), tile(lo(1)), tile(hi(0)), tile(hi(1))]
    };
    let step = 2.0 / divisions as f64;
    let mut expected = 0;
    for i in 0..divisions {
        for j in 0..divisions {
            // Both triangles of a grid square span its whole box.
            let (x0, y0) = (-1.0 + i as f64 * step, -1.0 + j as f64 * step);
            let square = [
                [x0, y0],
                [x0 + step, y0],
                [x0, y0 + step],
                [x0 + step, y0 + step],
            ];
            let whole = tiles(0.0, 1.0, &square);
            for cell in 0..k {
                let t = tiles(
                    cell as f64 / k as f64,
                    (cell + 1) as f64 / k as f64,
                    &square,
                );
                let (x0, y0) = (t[0].max(whole[0]), t[1].max(whole[1]));
                let (x1, y1) = (t[2].min(whole[2]), t[3].min(whole[3]));
                if x0 <= x1 && y0 <= y1 {
                    expected += 2 * (x1 - x0 + 1) * (y1 - y0 + 1);
                }
            }
        }
    }
    assert_eq!(
        cells.stats.tile_list_entries, expected as u64,
        "{k} time cells"
    );
}
