//! The GPU pipeline (setup bounds, binning, raster) against the brute-force CPU oracle on
//! the same samples: per-sample nearest triangle ids and per-pixel colours.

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
    let gpu = render_gpu(&scene, &s);
    let cpu = render_cpu(&scene, &s);
    let gpu_ids = gpu.sample_ids.as_ref().expect("ids recorded");
    let cpu_ids = cpu.sample_ids.as_ref().expect("ids recorded");
    assert_eq!(gpu_ids.len(), cpu_ids.len());
    let mismatched: Vec<usize> = (0..gpu_ids.len())
        .filter(|&i| gpu_ids[i] != cpu_ids[i])
        .collect();
    // Hashed samplers map (u, v) to the lens with sin/cos, whose last bits differ between GPU
    // and CPU, so a sample lying within an ulp of an edge may land on the other side there.
    let allowed = if sampler.is_hashed() && scene.geometry(None).expect("geometry").effects.defocus
    {
        gpu_ids.len() / 10_000
    } else {
        0
    };
    assert!(
        mismatched.len() <= allowed,
        "{name} ({sampler}): {} of {} samples hit different triangles (allowed {allowed}); first at sample {:?}: gpu {:?} cpu {:?}",
        mismatched.len(),
        gpu_ids.len(),
        mismatched.first(),
        mismatched.first().map(|&i| gpu_ids[i]),
        mismatched.first().map(|&i| cpu_ids[i]),
    );
    eprintln!(
        "{name} ({sampler}): {} mismatched of {}, hits gpu {} cpu {}, tests gpu {} cpu {}",
        mismatched.len(),
        gpu_ids.len(),
        gpu.stats.hits,
        cpu.stats.hits,
        gpu.stats.sample_tests,
        cpu.stats.sample_tests
    );
    let diff = max_abs_diff(&gpu.pixels, &cpu.pixels);
    let tolerance = 1e-5 + mismatched.len() as f64 / SPP as f64;
    assert!(
        diff <= tolerance,
        "{name} ({sampler}): max colour difference {diff} > {tolerance}"
    );
    if mismatched.is_empty() {
        assert_eq!(
            gpu.stats.hits, cpu.stats.hits,
            "{name} ({sampler}): exact-test hits"
        );
    }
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
    compare_all_samplers("hard-camera-crossing");
}

#[test]
fn gpu_matches_cpu_oracle_on_the_focal_plane_with_huge_blur() {
    compare_all_samplers("hard-focal-plane");
}

#[test]
fn gpu_matches_cpu_oracle_on_a_static_checker() {
    compare_all_samplers("static-checker");
}
