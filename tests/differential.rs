//! Seeded differential test: random adversarial scenes rendered by the GPU pipeline and by
//! the f64 oracle for every sampler, with per-sample bounds on and off (and, with them on,
//! in list slices of two triangles). Every sample's
//! nearest triangle must agree, except where the oracle shows f32 cannot decide; the share
//! of such samples over the whole run stays small, so the tolerance cannot hide errors.
//!
//! `STRATA_FUZZ_SCENES=N` (default 24) sets the number of scenes, `STRATA_FUZZ_SEED` the
//! first seed; a failure names the seed and prints the scene's TOML.

mod common;

use common::*;
use strata::sampling::Pcg32;
use strata::{SamplerKind, Scene};

struct Gen(Pcg32);

impl Gen {
    fn unit(&mut self) -> f64 {
        self.0.next_f64()
    }

    fn range(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.unit()
    }

    fn chance(&mut self, p: f64) -> bool {
        self.unit() < p
    }

    fn int(&mut self, lo: u32, hi: u32) -> u32 {
        lo + (self.unit() * (hi - lo + 1) as f64) as u32
    }

    fn vec3(&mut self, r: f64) -> String {
        format!(
            "[{}, {}, {}]",
            self.range(-r, r),
            self.range(-r, r),
            self.range(-r, r)
        )
    }

    fn colour(&mut self) -> String {
        format!("[{}, {}, {}]", self.unit(), self.unit(), self.unit())
    }
}

/// One adversarial scene. The camera looks from z = 5 towards the origin (jittered), so
/// world z = 5 − d is about camera depth d: vertices land on the focal plane, on the near
/// plane and behind the camera on purpose.
fn random_scene(seed: u64) -> String {
    let mut g = Gen(Pcg32::new(seed, 0x5eed));
    let w = if g.chance(0.15) { 1 } else { g.int(1, 40) };
    let h = if g.chance(0.15) { 1 } else { g.int(1, 28) };
    let focal = if g.chance(0.1) {
        g.range(0.001, 0.05)
    } else {
        g.range(1.0, 8.0)
    };
    let aperture = match g.int(0, 9) {
        0..=2 => 0.0,
        3..=7 => g.range(0.01, 0.5),
        _ => g.range(1.0, 100.0),
    };
    let near = if g.chance(0.3) {
        g.range(0.2, 2.0)
    } else {
        0.001
    };
    let fov = if g.chance(0.2) {
        g.range(90.0, 150.0)
    } else {
        g.range(20.0, 60.0)
    };
    let mut text = format!(
        "background = {}\n\n[camera]\nposition = [{}, {}, 5.0]\nlook_at = [{}, {}, 0.0]\n\
         fov_y = {fov}\nresolution = [{w}, {h}]\nfocal_distance = {focal}\naperture = {aperture}\n\
         near = {near}\n",
        g.colour(),
        g.range(-0.3, 0.3),
        g.range(-0.3, 0.3),
        g.range(-0.3, 0.3),
        g.range(-0.3, 0.3),
    );
    if g.chance(0.25) {
        text += &format!(
            "motion = {{ position = [{}, {}, {}], look_at = [0.0, 0.0, 0.0] }}\n",
            g.range(-1.0, 1.0),
            g.range(-1.0, 1.0),
            g.range(3.0, 7.0)
        );
    }
    // Depths of interest: the focal plane, the near plane, the camera plane, beyond.
    let special = [5.0 - focal, 5.0 - near, 5.0, 4.0, 0.0, -3.0];
    for _ in 0..g.int(1, 4) {
        let shape = match g.int(0, 4) {
            0 => {
                // A random triangle soup, some vertices on a special depth.
                let n = g.int(1, 5);
                let mut positions = Vec::new();
                for _ in 0..3 * n {
                    let z = if g.chance(0.4) {
                        special[g.int(0, special.len() as u32 - 1) as usize]
                    } else {
                        g.range(-4.0, 6.0)
                    };
                    positions.push(format!(
                        "[{}, {}, {z}]",
                        g.range(-2.0, 2.0),
                        g.range(-2.0, 2.0)
                    ));
                }
                let indices: Vec<String> = (0..n)
                    .map(|i| format!("[{}, {}, {}]", 3 * i, 3 * i + 1, 3 * i + 2))
                    .collect();
                format!(
                    "{{ type = \"mesh\", positions = [{}], indices = [{}] }}",
                    positions.join(", "),
                    indices.join(", ")
                )
            }
            1 => {
                // A sliver: two far vertices and a third within 1e-6..1e-3 of their line.
                let (x, y) = (g.range(-2.0, 2.0), g.range(-2.0, 2.0));
                let d = 10f64.powf(g.range(-6.0, -3.0));
                format!(
                    "{{ type = \"mesh\", positions = [[{}, {}, 0.0], [{x}, {y}, 0.0], [{x}, {}, 0.0]], indices = [[0, 1, 2]] }}",
                    -x,
                    -y,
                    y + d
                )
            }
            2 => format!(
                "{{ type = \"grid\", size = [{}, {}], divisions = [{}, {}] }}",
                g.range(0.5, 4.0),
                g.range(0.5, 4.0),
                g.int(1, 6),
                g.int(1, 6)
            ),
            _ => format!(
                "{{ type = \"quad\", size = [{}, {}] }}",
                g.range(0.2, 4.0),
                g.range(0.2, 4.0)
            ),
        };
        let material = match g.int(0, 2) {
            0 => format!("{{ type = \"solid\", color = {} }}", g.colour()),
            1 => format!(
                "{{ type = \"gradient\", from = {}, to = {}, axis = \"v\" }}",
                g.colour(),
                g.colour()
            ),
            _ => format!(
                "{{ type = \"checker\", a = {}, b = {}, cells = {} }}",
                g.colour(),
                g.colour(),
                g.int(1, 9)
            ),
        };
        // Quads and grids sit at a special depth, facing the camera or turned.
        let z = special[g.int(0, special.len() as u32 - 1) as usize];
        let rotate = if g.chance(0.5) {
            "[0.0, 0.0, 0.0]".to_string()
        } else {
            g.vec3(80.0)
        };
        text += &format!(
            "\n[[object]]\nshape = {shape}\nmaterial = {material}\nopen = {{ translate = [{}, {}, {z}], rotate = {rotate} }}\n",
            g.range(-0.5, 0.5),
            g.range(-0.5, 0.5)
        );
        if g.chance(0.5) {
            // Motion, possibly through the camera plane, with rotation.
            text += &format!(
                "close = {{ translate = [{}, {}, {}], rotate = {} }}\n",
                g.range(-1.5, 1.5),
                g.range(-1.5, 1.5),
                z + g.range(-6.0, 3.0),
                g.vec3(60.0)
            );
        }
    }
    text
}

fn env_number(name: &str, default: u64) -> u64 {
    std::env::var(name)
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(default)
}

#[test]
fn random_adversarial_scenes_agree_with_the_oracle() {
    let count = env_number("STRATA_FUZZ_SCENES", 24);
    let first = env_number("STRATA_FUZZ_SEED", 1);
    let (mut samples, mut ambiguous, mut mismatched) = (0usize, 0usize, 0usize);
    for seed in first..first + count {
        let text = random_scene(seed);
        let scene = Scene::from_toml(&format!("fuzz-{seed}"), &text)
            .unwrap_or_else(|e| panic!("seed {seed}: generated scene invalid: {e}\n{text}"));
        // 12 spp takes two sample batches per pixel: the separate shade pass.
        let spp = [1, 3, 4, 12][(seed % 4) as usize];
        for sampler in SamplerKind::ALL {
            let mut s = settings(sampler, spp, scene.resolution());
            s.record_ids = true;
            s.seed = seed as u32;
            let cpu = render_cpu(&scene, &s);
            // With the bounds on, also at most 2 triangles per tile and dispatch: many list
            // slices carrying the hit state between them.
            for bounds in [false, true] {
                let gpu = render_gpu_with(&scene, &s, bounds, bounds.then_some(2));
                let what = format!("seed {seed}, {sampler}, sample bounds {bounds}");
                let result =
                    std::panic::catch_unwind(|| assert_agrees_with_oracle(&what, &gpu, &cpu, 1.0));
                let agreement = result.unwrap_or_else(|e| {
                    eprintln!("scene of seed {seed}:\n{text}");
                    std::panic::resume_unwind(e)
                });
                samples += agreement.samples;
                ambiguous += agreement.ambiguous;
                mismatched += agreement.mismatched;
            }
        }
    }
    let share = ambiguous as f64 / samples as f64;
    eprintln!(
        "{count} scenes: {samples} samples, {mismatched} mismatched (all ambiguous), \
         {ambiguous} ambiguous ({share:.2e})"
    );
    assert!(
        share < 0.02,
        "ambiguous share {share:.2e} of {samples} samples"
    );
}
