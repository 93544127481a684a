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
    }
}

/// More than a million triangles: two triangle batches (lavapipe's 128 MiB binding holds
/// 1 048 576), and a tile list of every triangle, tested in hundreds of bounded slices.
#[test]
fn a_million_triangle_grid_renders_and_equals_the_oracle() {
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
shape = { type = "grid", size = [2.4, 1.8], divisions = [1100, 500] }
material = { type = "checker", a = [0.9, 0.8, 0.1], b = [0.1, 0.3, 0.8], cells = 7 }
open = { rotate = [0.0, 0.0, 10.0] }
close = { translate = [0.3, 0.0, 0.0], rotate = [0.0, 0.0, 12.0] }
"#;
    let scene = Scene::from_toml("million-grid", text).expect("valid scene");
    let mut s = settings(SamplerKind::Stratified, 1, [16, 12]);
    s.record_ids = true;
    // Cells 0.002 units across at depth 5: f32 resolves positions to about 1e-3 of a cell,
    // so a percent of the samples lies within its error bound of an edge.
    let gpu = assert_matches_oracle(&scene, &s, 3e-2);
    assert_eq!(gpu.stats.triangles, 1_100_000);
    assert!(gpu.stats.triangle_batches >= 2, "{:?}", gpu.stats);
    assert!(
        gpu.stats.raster_dispatches_per_chunk > 100,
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
