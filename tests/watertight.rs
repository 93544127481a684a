//! Watertightness: a plane tessellated into many triangles that covers the whole view gives
//! every sample exactly one hit (no holes through shared edges, no double hits), static, in
//! motion, and out of focus.

mod common;

use common::*;
use strata::{SamplerKind, Scene};

const NO_HIT: u32 = u32::MAX;

fn tessellated_plane(camera_extra: &str, close: &str) -> Scene {
    let text = format!(
        r#"
[camera]
position = [0.0, 0.0, 5.0]
look_at = [0.0, 0.0, 0.0]
fov_y = 40.0
resolution = [128, 96]
focal_distance = 4.0
{camera_extra}

[[object]]
shape = {{ type = "grid", size = [14.0, 11.0], divisions = [29, 23] }}
material = {{ type = "checker", a = [1.0, 1.0, 1.0], b = [0.0, 0.0, 0.0], cells = 9 }}
open = {{ rotate = [12.0, -20.0, 7.0] }}
{close}
"#
    );
    Scene::from_toml("tessellated-plane", &text).expect("valid scene")
}

fn assert_one_hit_per_sample(scene: &Scene, what: &str) {
    for sampler in [SamplerKind::Stratified, SamplerKind::Random] {
        let mut s = settings(sampler, 16, scene.resolution());
        s.record_ids = true;
        // The brute-force oracle is slow on 1334 triangles: it checks the stratified case.
        let mut renders = vec![("gpu", render_gpu(scene, &s))];
        if sampler == SamplerKind::Stratified {
            renders.push(("cpu", render_cpu(scene, &s)));
        }
        for (backend, image) in renders {
            let ids = image.sample_ids.as_ref().expect("ids recorded");
            let holes = ids.iter().filter(|&&id| id == NO_HIT).count();
            assert_eq!(
                holes, 0,
                "{what}, {sampler} on {backend}: {holes} samples fell through"
            );
            assert_eq!(
                image.stats.hits, image.stats.samples,
                "{what}, {sampler} on {backend}: {} hits for {} samples (double hits on edges)",
                image.stats.hits, image.stats.samples
            );
        }
    }
}

#[test]
fn watertight_plane_has_one_hit_per_sample() {
    assert_one_hit_per_sample(&tessellated_plane("", ""), "static");
}

#[test]
fn watertight_plane_in_motion_has_one_hit_per_sample() {
    let close = r#"close = { translate = [0.7, -0.4, 0.5], rotate = [5.0, -14.0, 11.0] }"#;
    assert_one_hit_per_sample(&tessellated_plane("", close), "motion");
}

#[test]
fn watertight_plane_in_defocus_has_one_hit_per_sample() {
    assert_one_hit_per_sample(&tessellated_plane("aperture = 0.3", ""), "defocus");
}

/// A plane facing the camera, split by even grid divisions so that the optical axis passes
/// exactly through a shared vertex and the axis lines x = 0, y = 0 are shared edges. At
/// 129×97 pixels the `grid` sampler's centre samples (x = ½) land exactly on those edges
/// (film coordinate 0), so every edge-function tie and the vertex tie are exercised.
fn axis_aligned_fan(close: &str) -> Scene {
    let text = format!(
        r#"
[camera]
position = [0.0, 0.0, 5.0]
look_at = [0.0, 0.0, 0.0]
fov_y = 40.0
resolution = [129, 97]

[[object]]
shape = {{ type = "grid", size = [12.0, 9.0], divisions = [8, 6] }}
{close}
"#
    );
    Scene::from_toml("axis-aligned-fan", &text).expect("valid scene")
}

#[test]
fn samples_exactly_on_shared_edges_and_vertices_hit_exactly_one_triangle() {
    for (what, close) in [
        ("static", ""),
        (
            "moving in depth",
            r#"close = { translate = [0.0, 0.0, 1.5] }"#,
        ),
    ] {
        let scene = axis_aligned_fan(close);
        for spp in [1, 9] {
            let mut s = settings(SamplerKind::Grid, spp, scene.resolution());
            s.record_ids = true;
            for (backend, image) in [
                ("gpu", render_gpu(&scene, &s)),
                ("cpu", render_cpu(&scene, &s)),
            ] {
                let ids = image.sample_ids.as_ref().expect("ids recorded");
                let holes = ids.iter().filter(|&&id| id == NO_HIT).count();
                assert_eq!(holes, 0, "{what}, {spp} spp on {backend}: {holes} holes");
                assert_eq!(
                    image.stats.hits, image.stats.samples,
                    "{what}, {spp} spp on {backend}: {} hits for {} samples",
                    image.stats.hits, image.stats.samples
                );
            }
        }
    }
}
