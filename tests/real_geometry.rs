//! Real meshes at size: tile lists far longer than one shader invocation may loop over on
//! lavapipe, meshes larger than one storage binding, and the reproducers of what went wrong
//! before the raster was split into bounded dispatches.

mod common;

use common::*;
use strata::{SamplerKind, Scene};

/// Renders on both backends with ids and checks them against each other; at most
/// `max_ambiguous` of the samples may lie beyond f32's reach.
fn assert_matches_oracle(
    scene: &Scene,
    s: &strata::RenderSettings,
    max_ambiguous: f64,
) -> strata::RenderImage {
    let gpu = render_gpu(scene, s);
    let cpu = render_cpu(scene, s);
    assert_agrees_with_oracle(&scene.name, &gpu, &cpu, max_ambiguous);
    gpu
}

/// The reproducer of the silent loss: 512 triangles in the one tile of a 16×12 image at
/// 256 spp made each invocation loop 512 × 256 times, and llvmpipe stopped at 65 535
/// (PSNR 8.9 dB against the oracle). The quad of scene 02 is tessellated into a 16×16 grid.
/// The same with time cells forced: the sort loops over 256 samples a pixel and each cell's
/// batches over its list; and with the culling by 4×2-pixel blocks forced (the pixel layout
/// of static frames) onto this moving one.
#[test]
fn many_triangles_in_one_tile_at_256_spp_equal_the_oracle() {
    let text = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/scenes/02-billboard-motion-defocus.toml"
    ))
    .expect("scene 02");
    let text = text.replace(
        r#"shape = { type = "quad", size = [4.8529364, 4.0] }"#,
        r#"shape = { type = "grid", size = [4.8529364, 4.0], divisions = [16, 16] }"#,
    );
    let scene = Scene::from_toml("02-as-512-triangles", &text).expect("valid scene");
    assert_eq!(scene.geometry(None).expect("geometry").triangles.len(), 512);
    for sampler in [SamplerKind::Stratified, SamplerKind::SobolOwen] {
        let mut s = settings(sampler, 256, [16, 12]);
        s.record_ids = true;
        let gpu = assert_matches_oracle(&scene, &s, 1e-3);
        assert!(gpu.stats.hits > 0);
        let knobs = Knobs {
            bounds: true,
            cells: Some(true),
            ..Knobs::default()
        };
        let cells = render_gpu_knobs(&scene, &s, knobs);
        assert_eq!(cells.stats.time_cells, 32, "{sampler}");
        let cpu = render_cpu(&scene, &s);
        assert_agrees_with_oracle(&scene.name, &cells, &cpu, 1e-3);
        let knobs = Knobs {
            bounds: true,
            cells: Some(false),
            blocks: Some(true),
            ..Knobs::default()
        };
        let blocks = render_gpu_knobs(&scene, &s, knobs);
        assert_agrees_with_oracle(&scene.name, &blocks, &cpu, 1e-3);
    }
}

/// A coarse grid (80 triangles) with a gradient, in motion and defocus, at 48×36.
const MOVING_GRADIENT_GRID: &str = r#"
background = [0.1, 0.2, 0.3]

[camera]
position = [0.0, 0.0, 5.0]
look_at = [0.0, 0.0, 0.0]
fov_y = 40.0
resolution = [48, 36]
focal_distance = 4.5
aperture = 0.05

[[object]]
shape = { type = "grid", size = [3.0, 2.2], divisions = [8, 5] }
material = { type = "gradient", from = [0.0, 0.1, 1.0], to = [1.0, 0.9, 0.0], axis = "u" }
open = { rotate = [0.0, 0.0, 5.0] }
close = { translate = [0.3, 0.1, 0.0], rotate = [0.0, 0.0, 8.0] }
"#;

/// Frames of several triangle batches find their winners' barycentrics after each batch's
/// list walk (raster.wgsl `DEFER_BARYCENTRICS`) and keep those of winners from other
/// batches: a gradient over a coarse grid in motion and defocus, cut into batches of five
/// triangles, has the winners of the same frame in one batch, its image within rounding, and
/// agrees with the oracle pixel by pixel (a stale or missing barycentric moves the gradient
/// by up to a cell, an eighth of the image).
#[test]
fn barycentrics_across_triangle_batches_equal_the_oracle() {
    let scene = Scene::from_toml("batched-gradient", MOVING_GRADIENT_GRID).expect("valid scene");
    let mut s = settings(SamplerKind::Stratified, 8, [48, 36]);
    s.record_ids = true;
    let batched = Knobs {
        batch_cap: Some(5),
        ..Knobs::default()
    };
    let gpu = render_gpu_knobs(&scene, &s, batched);
    assert!(gpu.stats.triangle_batches >= 16, "{:?}", gpu.stats);
    let whole = render_gpu_knobs(&scene, &s, Knobs::default());
    assert_eq!(whole.stats.triangle_batches, 1);
    assert_eq!(gpu.sample_ids, whole.sample_ids, "winners");
    let diff = max_abs_diff(&gpu.pixels, &whole.pixels);
    assert!(diff < 1e-5, "batched image differs by {diff}");
    let cpu = render_cpu(&scene, &s);
    assert_agrees_with_oracle(&scene.name, &gpu, &cpu, 1e-2);
}

/// A batch whose tile lists would hold more entries than one list texture (a dense mesh
/// under long motion: 2 M triangles moving a quarter of a 1024×768 frame give 106 M entries
/// against lavapipe's 67 M) is cut into batches that fit. With the lists capped at a third
/// of the frame's entries, the moving grid renders in three batches or more with the same
/// entries, winners and image as in one (with per-sample bounds too), and agrees with the
/// oracle; a single triangle whose lists exceed the cap is refused, named.
#[test]
fn a_batch_whose_lists_overflow_a_list_texture_is_split() {
    let scene = Scene::from_toml("split-gradient", MOVING_GRADIENT_GRID).expect("valid scene");
    let mut s = settings(SamplerKind::Stratified, 8, [48, 36]);
    s.record_ids = true;
    let whole = render_gpu_knobs(&scene, &s, Knobs::default());
    assert_eq!(whole.stats.triangle_batches, 1);
    let capped = Knobs {
        list_cap: Some(whole.stats.tile_list_entries / 3),
        ..Knobs::default()
    };
    let split = render_gpu_knobs(&scene, &s, capped);
    assert!(split.stats.triangle_batches >= 3, "{:?}", split.stats);
    assert_eq!(split.stats.tile_list_entries, whole.stats.tile_list_entries);
    assert_eq!(split.sample_ids, whole.sample_ids, "winners");
    let diff = max_abs_diff(&split.pixels, &whole.pixels);
    assert!(diff < 1e-5, "split image differs by {diff}");
    let cpu = render_cpu(&scene, &s);
    assert_agrees_with_oracle(&scene.name, &split, &cpu, 1e-2);
    // Each part writes its own per-sample bounds.
    let bounded = Knobs {
        bounds: true,
        ..capped
    };
    let split_bounded = render_gpu_knobs(&scene, &s, bounded);
    assert_eq!(
        split_bounded.stats.triangle_batches,
        split.stats.triangle_batches
    );
    assert_eq!(
        split_bounded.sample_ids, whole.sample_ids,
        "winners with bounds"
    );

    let one_entry = Knobs {
        list_cap: Some(1),
        ..Knobs::default()
    };
    let refused = try_render_gpu_knobs(&scene, &s, one_entry);
    let text = refused.expect_err("one entry a batch").to_string();
    assert!(
        text.contains("alone gives") && text.contains("list texture"),
        "{text}"
    );
}

/// Three million triangles: two triangle batches (lavapipe's 128 MiB binding holds the
/// setups of 2 796 202, 48 bytes each), and a tile list of every triangle, tested in dozens
/// of bounded slices.
#[test]
fn a_three_million_triangle_grid_renders_in_two_batches_and_equals_the_oracle() {
    let text = r#"
background = [0.1, 0.2, 0.3]

[camera]
position = [0.0, 0.0, 5.0]
look_at = [0.0, 0.0, 0.0]
fov_y = 40.0
resolution = [16, 12]
focal_distance = 5.0
aperture = 0.02

[[object]]
shape = { type = "grid", size = [2.4, 3.6], divisions = [1500, 1000] }
material = { type = "checker", a = [0.9, 0.8, 0.1], b = [0.1, 0.3, 0.8], cells = 7 }
open = { rotate = [0.0, 0.0, 10.0] }
close = { translate = [0.3, 0.0, 0.0], rotate = [0.0, 0.0, 12.0] }
"#;
    let scene = Scene::from_toml("three-million-grid", text).expect("valid scene");
    let mut s = settings(SamplerKind::Stratified, 1, [16, 12]);
    s.record_ids = true;
    // Cells 0.0016 units across at depth 5: f32 resolves positions to about 1e-3 of a cell,
    // so a percent of the samples lies within its error bound of an edge.
    let gpu = assert_matches_oracle(&scene, &s, 3e-2);
    assert_eq!(gpu.stats.triangles, 3_000_000);
    assert!(gpu.stats.triangle_batches >= 2, "{:?}", gpu.stats);
    assert!(
        gpu.stats.raster_dispatches_per_chunk > 40,
        "{} raster dispatches",
        gpu.stats.raster_dispatches_per_chunk
    );
    assert!(gpu.stats.hits > 0);
}

#[test]
fn grid_cells_are_counted_without_wrapping() {
    let text = r#"
[camera]
position = [0.0, 0.0, 5.0]
look_at = [0.0, 0.0, 0.0]
fov_y = 40.0
resolution = [16, 12]
focal_distance = 5.0
aperture = 0.0

[[object]]
shape = { type = "grid", size = [2.0, 2.0], divisions = [65536, 65536] }
material = { type = "solid", color = [1.0, 1.0, 1.0] }
"#;
    let error = Scene::from_toml("wrapping-grid", text).expect_err("too many cells");
    let text = error.to_string();
    assert!(
        text.contains("shape.divisions") && text.contains("cells"),
        "{text}"
    );
}

fn camera_scene(up: &str) -> Result<Scene, strata::Error> {
    let text = format!(
        r#"
[camera]
position = [0.0, 0.0, 5.0]
look_at = [0.0, 0.0, 0.0]
up = {up}
fov_y = 40.0
resolution = [16, 12]
focal_distance = 5.0
aperture = 0.0

[[object]]
shape = {{ type = "quad", size = [2.0, 2.0] }}
material = {{ type = "solid", color = [1.0, 1.0, 1.0] }}
"#
    );
    Scene::from_toml("camera", &text)
}

/// `up = [1e300, 1e300, 0]` used to collapse the basis after normalising (blank image); it
/// is a valid direction and renders like `[1, 1, 0]`.
#[test]
fn huge_camera_up_vectors_keep_the_basis() {
    let huge = camera_scene("[1e300, 1e300, 0.0]").expect("huge up is a direction");
    let unit = camera_scene("[1.0, 1.0, 0.0]").expect("valid");
    let s = settings(SamplerKind::Grid, 1, [16, 12]);
    let (a, b) = (render_cpu(&huge, &s), render_cpu(&unit, &s));
    assert!(a.pixels.iter().any(|p| p[0] > 0.5), "the quad is in view");
    assert_eq!(a.pixels, b.pixels);
}

#[test]
fn degenerate_camera_up_vectors_name_camera_up() {
    for up in ["[0.0, 0.0, 0.0]", "[0.0, 0.0, 1.0]"] {
        let error = camera_scene(up).expect_err("degenerate up").to_string();
        assert!(error.contains("camera.up"), "{up}: {error}");
    }
}

/// A scene with the camera at z = 5 looking down −z, so world z = 5 − d is camera depth d.
fn axis_camera_scene(camera: &str, objects: &str) -> Scene {
    let text = format!(
        r#"
background = [0.05, 0.05, 0.05]

[camera]
position = [0.0, 0.0, 5.0]
look_at = [0.0, 0.0, 0.0]
resolution = [48, 32]
{camera}

{objects}
"#
    );
    Scene::from_toml("hard-case", &text).unwrap_or_else(|e| panic!("{e}"))
}

fn render_both_ways(scene: &Scene, sampler: SamplerKind, spp: u32, max_ambiguous: f64) {
    let mut s = settings(sampler, spp, scene.resolution());
    s.record_ids = true;
    s.seed = 11;
    let cpu = render_cpu(scene, &s);
    for bounds in [false, true] {
        let gpu = render_gpu_with_bounds(scene, &s, bounds);
        let what = format!("{} ({sampler}, sample bounds {bounds})", scene.name);
        assert_agrees_with_oracle(&what, &gpu, &cpu, max_ambiguous);
    }
}

/// A sliver 10⁻⁶ units across seen through a lens far larger than its focal distance (rays
/// up to 60° off axis): without the axis permutation the f32 shear is unbounded and the GPU
/// found hits far outside the sliver; exact arithmetic finds none there.
#[test]
fn a_sliver_has_no_hit_outside_its_exact_extent() {
    let scene = axis_camera_scene(
        "fov_y = 120.0\nfocal_distance = 0.05\naperture = 1.5",
        r#"
[[object]]
shape = { type = "mesh", positions = [[-30.0, -10.0, 4.7], [30.0, 10.0, 4.7], [30.0, 10.000001, 4.7]], indices = [[0, 1, 2]] }
material = { type = "solid", color = [1.0, 1.0, 1.0] }

[[object]]
shape = { type = "quad", size = [60.0, 40.0] }
material = { type = "solid", color = [0.0, 0.0, 1.0] }
open = { translate = [0.0, 0.0, 4.6], rotate = [0.0, 40.0, 0.0] }
"#,
    );
    for sampler in [SamplerKind::Random, SamplerKind::Stratified] {
        render_both_ways(&scene, sampler, 16, 2e-2);
    }
}

/// Radius 100 against a focal distance of 0.001: lens shifts of millions of pixels, where the
/// per-sample bounds lost 11 pixels to f32 rounding.
#[test]
fn a_huge_lens_keeps_every_hit_with_per_sample_bounds() {
    let scene = axis_camera_scene(
        "fov_y = 40.0\nfocal_distance = 0.001\naperture = 100.0",
        r#"
[[object]]
shape = { type = "quad", size = [3.0, 2.0] }
material = { type = "checker", a = [1.0, 0.5, 0.0], b = [0.0, 0.5, 1.0], cells = 4 }
open = { rotate = [10.0, 20.0, 0.0] }
"#,
    );
    render_both_ways(&scene, SamplerKind::Stratified, 8, 1e-2);
}

/// A quad exactly on z = near: setup drops it and the raster's depth is clamped to its
/// vertices', so no sample sees it on either backend (the oracle's depth used to round one
/// ulp above near for 30 % of the samples). A quad crossing near is cut there alike.
#[test]
fn a_triangle_on_the_near_plane_agrees_on_both_backends() {
    let on_near = axis_camera_scene(
        "fov_y = 40.0\nfocal_distance = 2.0\naperture = 0.0\nnear = 0.5",
        r#"
[[object]]
shape = { type = "quad", size = [0.6, 0.4] }
material = { type = "solid", color = [1.0, 0.0, 0.0] }
open = { translate = [0.0, 0.0, 4.5] }
"#,
    );
    let geometry = on_near.geometry(None).expect("geometry");
    assert!(
        geometry
            .triangles
            .iter()
            .all(|t| t.open.iter().all(|v| v[2] == 0.5))
    );
    let mut s = settings(SamplerKind::Random, 4, on_near.resolution());
    s.record_ids = true;
    for image in [render_cpu(&on_near, &s), render_gpu(&on_near, &s)] {
        assert_eq!(
            image.stats.hits, 0,
            "{} sees the quad on near",
            image.stats.backend
        );
    }
    let crossing = axis_camera_scene(
        "fov_y = 40.0\nfocal_distance = 2.0\naperture = 0.05\nnear = 0.5",
        r#"
[[object]]
shape = { type = "quad", size = [0.8, 0.8] }
material = { type = "gradient", from = [1.0, 0.0, 0.0], to = [0.0, 1.0, 0.0], axis = "u" }
open = { translate = [0.0, 0.0, 4.5], rotate = [0.0, 70.0, 0.0] }
"#,
    );
    render_both_ways(&crossing, SamplerKind::Stratified, 4, 1e-2);
}

/// Two coplanar quads facing the camera overlap: every overlapped sample is a depth tie,
/// which both backends give to the lower id (the clamped depth is exact there). With the
/// hashed samplers' lens map in integer arithmetic the samples are identical too, so the
/// backends agree sample for sample (265 of 3072 pixels differed with device sin/cos).
#[test]
fn coplanar_overlaps_agree_exactly_with_hashed_samplers() {
    let scene = axis_camera_scene(
        "fov_y = 40.0\nfocal_distance = 3.0\naperture = 0.2",
        r#"
[[object]]
shape = { type = "quad", size = [2.0, 1.2] }
material = { type = "solid", color = [1.0, 0.2, 0.2] }

[[object]]
shape = { type = "quad", size = [1.2, 2.0] }
material = { type = "solid", color = [0.2, 0.2, 1.0] }
open = { rotate = [0.0, 0.0, 30.0] }
"#,
    );
    for sampler in [SamplerKind::Random, SamplerKind::SobolOwen] {
        let mut s = settings(sampler, 8, [64, 48]);
        s.record_ids = true;
        let cpu = render_cpu(&scene, &s);
        let gpu = render_gpu(&scene, &s);
        let a = assert_agrees_with_oracle(&format!("coplanar ({sampler})"), &gpu, &cpu, 1e-3);
        assert_eq!(a.mismatched, 0, "coplanar ({sampler})");
    }
}

/// Two grids at the cell cap exceed the scene's triangle cap: one error naming the count,
/// before any triangle is built.
#[test]
fn too_many_triangles_is_one_named_error() {
    let grid = r#"
[[object]]
shape = { type = "grid", size = [2.0, 2.0], divisions = [4096, 2048] }
material = { type = "solid", color = [1.0, 1.0, 1.0] }
"#;
    let scene = axis_camera_scene(
        "fov_y = 40.0\nfocal_distance = 2.0\naperture = 0.0",
        &format!("{grid}{grid}{grid}"),
    );
    let error = scene.geometry(None).expect_err("over the cap").to_string();
    assert!(
        error.contains("50331648 triangles") && error.contains("16777216"),
        "{error}"
    );
}

/// A buffer past the device's binding limit is refused before anything runs, naming the
/// quantity, its size and the limit (it used to surface as a wgpu validation error).
#[test]
fn buffers_over_the_binding_limit_are_named() {
    let scene = axis_camera_scene(
        "fov_y = 40.0\nfocal_distance = 2.0\naperture = 0.0",
        r#"
[[object]]
shape = { type = "quad", size = [1.0, 1.0] }
material = { type = "solid", color = [1.0, 1.0, 1.0] }
"#,
    );
    let mut s = settings(SamplerKind::Stratified, 9, [2048, 2048]);
    s.record_ids = true;
    let mut gpu = gpu().lock().unwrap_or_else(|e| e.into_inner());
    let limit = match &*gpu {
        strata::Renderer::Gpu(g) => g.max_binding_size(),
        strata::Renderer::Cpu => unreachable!("GPU renderer"),
    };
    let ids = 2048u64 * 2048 * 9 * 4;
    let result = gpu.render(&scene, &s, &strata::NoProgress);
    if ids <= limit {
        eprintln!("this device binds {limit} bytes: {ids} bytes of ids fit, nothing to refuse");
        assert!(result.is_ok());
        return;
    }
    let error = result.expect_err("ids over the limit").to_string();
    assert!(
        error.contains("recorded sample ids") && error.contains("37748736 samples"),
        "{error}"
    );
    assert!(error.contains(&format!("{} MiB", limit >> 20)), "{error}");
}

/// A scene without objects is the background on both backends (one empty triangle batch).
#[test]
fn an_empty_scene_is_its_background() {
    let text = r#"
background = [0.25, 0.5, 0.75]

[camera]
position = [0.0, 0.0, 5.0]
look_at = [0.0, 0.0, 0.0]
fov_y = 40.0
resolution = [20, 10]
focal_distance = 2.0
aperture = 0.1
"#;
    let scene = Scene::from_toml("empty", text).expect("valid scene");
    for spp in [1, 12] {
        let mut s = settings(SamplerKind::Random, spp, [20, 10]);
        s.record_ids = true;
        for image in [render_gpu(&scene, &s), render_cpu(&scene, &s)] {
            assert!(
                image.pixels.iter().all(|p| *p == [0.25, 0.5, 0.75]),
                "{} at {spp} spp",
                image.stats.backend
            );
        }
    }
}
