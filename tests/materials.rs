//! Materials beyond flat colour: stochastic transparency against the analytic alpha
//! compositing, alpha masks and textures from glTF against the oracle, the trilinear level
//! of detail on a plane at a known distance, and clear errors for bad assets.

mod common;

use common::*;
use strata::cpu::material::{sample_texture, texture_lod};
use strata::cpu::raster::{intersect, sample_ray};
use strata::sampling::Sample;
use strata::{RenderSettings, SamplerKind, Scene};

const SIZE: [u32; 2] = [64, 48];

/// The ordered compositing of `scenes/transparent-layers.toml` at a pixel centre: front
/// over back over background, with each region's analytic colour.
fn composited(scene: &Scene, px: u32, py: u32) -> Option<[f64; 3]> {
    let frame = scene.geometry(Some(SIZE)).expect("geometry");
    let cam = frame.camera;
    let fpp = cam.film_per_pixel as f64;
    // Film point of the pixel centre, and where its pinhole ray meets depth z.
    let film = [
        (px as f64 + 0.5 - cam.half_width as f64) * fpp,
        (py as f64 + 0.5 - cam.half_height as f64) * fpp,
    ];
    let inside = |cx: f64, depth: f64| {
        let (x, y) = (film[0] * depth, film[1] * depth);
        // Keep two pixels off every edge: the box filter blends across them.
        let margin = 2.0 * fpp * depth;
        (x - cx).abs() < 1.0 - margin && y.abs() < 1.0 - margin
    };
    let outside = |cx: f64, depth: f64| {
        let (x, y) = (film[0] * depth, film[1] * depth);
        let margin = 2.0 * fpp * depth;
        (x - cx).abs() > 1.0 + margin || y.abs() > 1.0 + margin
    };
    let bg = [0.1, 0.2, 0.8];
    let (front, back) = ([1.0, 0.2, 0.1], [0.1, 0.9, 0.2]);
    let over =
        |c: [f64; 3], a: f64, under: [f64; 3]| [0, 1, 2].map(|i| a * c[i] + (1.0 - a) * under[i]);
    // The camera is at z = 5: the front quad (z = 0.5) at depth 4.5, the back one at 5.
    let in_front = (inside(-0.5, 4.5), outside(-0.5, 4.5));
    let in_back = (inside(0.5, 5.0), outside(0.5, 5.0));
    let under = match in_back {
        (true, _) => over(back, 0.5, bg),
        (_, true) => bg,
        _ => return None,
    };
    match in_front {
        (true, _) => Some(over(front, 0.6, under)),
        (_, true) => Some(under),
        _ => None,
    }
}

#[test]
fn stochastic_transparency_converges_to_alpha_compositing() {
    let scene = scene("transparent-layers");
    let expected: Vec<_> = (0..SIZE[0] * SIZE[1])
        .map(|i| composited(&scene, i % SIZE[0], i / SIZE[0]))
        .collect();
    let regions = expected.iter().filter(|e| e.is_some()).count();
    assert!(regions > 1000, "{regions} pixels away from edges");
    for sampler in [
        SamplerKind::Stratified,
        SamplerKind::Random,
        SamplerKind::Hwlds,
    ] {
        let mut errors = Vec::new();
        for spp in [4, 16, 64, 256] {
            let image = render_gpu(&scene, &settings(sampler, spp, SIZE));
            let (mut sum, mut n) = (0.0, 0);
            for (p, e) in image.pixels.iter().zip(&expected) {
                if let Some(e) = e {
                    for c in 0..3 {
                        sum += (p[c] as f64 - e[c]).powi(2);
                    }
                    n += 3;
                }
            }
            errors.push((sum / n as f64).sqrt());
        }
        eprintln!("{sampler:?}: RMSE to the compositing at 4/16/64/256 spp {errors:.4?}");
        // Each layer's thresholds are stratified and two layers pair like a Latin
        // hypercube, so the error falls faster than 1/√spp and leaves no bias: 64 times the
        // samples, at least 8 times less error. (Thresholds XORed with the triangle id, as
        // in the study, stall at an RMSE of 0.034 here: the layers' thresholds are tied.)
        assert!(errors[3] < errors[0] / 8.0, "{sampler:?}: {errors:?}");
        assert!(
            errors.windows(2).all(|w| w[1] < w[0]),
            "{sampler:?}: {errors:?}"
        );
        assert!(errors[3] < 0.006, "{sampler:?}: {errors:?}");
    }
}

#[test]
fn transparency_and_textures_on_the_gpu_equal_the_oracle() {
    for (name, sampler) in [
        ("transparent-layers", SamplerKind::Stratified),
        ("transparent-layers", SamplerKind::Random),
        ("gltf-alpha-modes", SamplerKind::Stratified),
        ("gltf-alpha-modes", SamplerKind::SobolOwen),
    ] {
        let scene = scene(name);
        let s = RenderSettings {
            record_ids: true,
            ..settings(sampler, 16, SIZE)
        };
        let gpu = render_gpu(&scene, &s);
        let cpu = render_cpu(&scene, &s);
        assert_agrees_with_oracle(&format!("{name} {sampler:?}"), &gpu, &cpu, 0.02);
    }
}

/// At 1 and 2 spp per chunk the raster packs 4 or 2 pixels into a group of four samples:
/// each sample still hits the oracle's triangle, through transparency, with ids recorded.
#[test]
fn packed_sample_groups_equal_the_oracle() {
    let scene = scene("transparent-layers");
    for spp in [1, 2] {
        let s = RenderSettings {
            record_ids: true,
            ..settings(SamplerKind::Random, spp, SIZE)
        };
        let gpu = render_gpu(&scene, &s);
        let cpu = render_cpu(&scene, &s);
        assert_agrees_with_oracle(&format!("{spp} spp"), &gpu, &cpu, 0.02);
    }
}

/// The glTF asset's three quads: the opaque checker hides the wall, the mask's holes show
/// it, and the ramp blends between the wall at its left and the texture at its right.
#[test]
fn gltf_alpha_modes_render_as_the_file_says() {
    let scene = scene("gltf-alpha-modes");
    let frame = scene.geometry(Some(SIZE)).expect("geometry");
    assert_eq!(frame.triangles.len(), 8, "three glTF quads and the wall");
    assert!(frame.effects.transparency && frame.effects.textures);
    let image = render_cpu(&scene, &settings(SamplerKind::Stratified, 64, SIZE));
    let wall = [0.1f32, 0.2, 0.9];
    // Fraction of pixels in each quad's column (y at the centre row) that show the wall.
    let (w, h) = (SIZE[0] as usize, SIZE[1] as usize);
    let blueness = |x0: usize, x1: usize| {
        let row = h / 2;
        let shows_wall = (x0..x1)
            .filter(|&x| {
                let p = image.pixels[row * w + x];
                (0..3).all(|c| (p[c] - wall[c]).abs() < 0.02)
            })
            .count();
        shows_wall as f64 / (x1 - x0) as f64
    };
    // Quads span x ∈ [−3.2, −1.2], [−1, 1], [1.2, 3.2] at depth 8; pixel = fpp·8 units.
    let cam = frame.camera;
    let unit = 1.0 / (cam.film_per_pixel as f64 * 8.0);
    let column = |x: f64| (cam.half_width as f64 + x * unit) as usize;
    let opaque = blueness(column(-3.0), column(-1.4));
    let mask = blueness(column(-0.8), column(0.8));
    assert_eq!(opaque, 0.0, "the opaque checker shows the wall");
    assert!(mask > 0.05 && mask < 0.95, "mask holes: {mask}");
    // The ramp: alpha rises left to right, so the colour moves away from the wall's.
    let row = h / 2;
    let wall_share = |x: usize| {
        let p = image.pixels[row * w + x];
        -(0..3).map(|c| (p[c] - wall[c]).abs()).sum::<f32>()
    };
    let (left, right) = (column(1.4), column(3.0));
    assert!(
        wall_share(left) > wall_share(right),
        "blend ramp: blue {} at its left, {} at its right",
        wall_share(left),
        wall_share(right)
    );
}

/// A textured quad facing the camera at depth d: one pixel spans fpp·d scene units, the
/// quad's S units hold W texels, so the footprint is W·fpp·d/S texels and the level of
/// detail log2 of that — 2 here.
/// The shaders' texel wrap computes i mod n without integer division (common.wgsl
/// `floor_mod`, `floor_mod4`): equal to `rem_euclid` for every texture size and wrapped size
/// up to 2^16, at the ends of the i32 range, around multiples of n and at random, where a
/// single f32 quotient alone is often wrong.
#[test]
fn shader_texel_wrap_equals_rem_euclid() {
    let mut sizes: Vec<i32> = vec![1, 2, 3, 5, 7, 255, 256, 257, 1000, 4095, 16383, 16384];
    sizes.extend([32767, 32768, 65535, 65536]);
    let mut x = 0x2545_f491_u32;
    let mut next = move || {
        x ^= x << 13;
        x ^= x >> 17;
        x ^= x << 5;
        x
    };
    for _ in 0..48 {
        sizes.push((next() % 65536) as i32 + 1);
    }
    let mut inputs: Vec<[i32; 2]> = Vec::new();
    for &n in &sizes {
        let mut values = vec![i32::MIN, i32::MIN + 1, i32::MAX - 1, i32::MAX, 0, 1, -1];
        for k in [1i64, 2, 1000, 1 << 20, 1 << 24, (i32::MAX / n) as i64] {
            for d in [-1i64, 0, 1] {
                values.push((k * n as i64 + d).clamp(i32::MIN as i64, i32::MAX as i64) as i32);
                values.push((-k * n as i64 + d).clamp(i32::MIN as i64, i32::MAX as i64) as i32);
            }
        }
        values.extend((0..200).map(|_| next() as i32));
        values.extend((0..200).map(|_| (next() % (1 << 25)) as i32 - (1 << 24)));
        inputs.extend(values.into_iter().map(|i| [i, n]));
    }
    // A single f32 quotient, uncorrected, is wrong for many of them.
    let one_step =
        |i: i32, n: i32| i.wrapping_sub(n.wrapping_mul((i as f32 / n as f32).floor() as i32));
    let wrong = inputs
        .iter()
        .filter(|&&[i, n]| one_step(i, n) != i.rem_euclid(n))
        .count();
    assert!(wrong > 1000, "only {wrong} inputs need the correction");
    let scalar: Vec<i32> =
        run_common_kernel("vec2<i32>", "i32", "floor_mod(input.x, input.y)", &inputs);
    // floor_mod4 on (i, i + 1, i − 1, !i), wrapping.
    let vector: Vec<[i32; 4]> = run_common_kernel(
        "vec2<i32>",
        "vec4<i32>",
        "floor_mod4(vec4<i32>(input.x, input.x + 1, input.x - 1, ~input.x), vec4<i32>(input.y))",
        &inputs,
    );
    let differ: Vec<_> = inputs
        .iter()
        .zip(scalar.iter().zip(&vector))
        .filter(|&(&[i, n], (&s, v))| {
            let lanes = [i, i.wrapping_add(1), i.wrapping_sub(1), !i];
            s != i.rem_euclid(n) || lanes.iter().zip(v).any(|(&l, &m)| m != l.rem_euclid(n))
        })
        .take(5)
        .collect();
    assert!(
        differ.is_empty(),
        "shader wrap differs from rem_euclid: {differ:?}"
    );
}

#[test]
fn trilinear_lod_picks_the_level_of_the_footprint() {
    let dir = tempfile::tempdir().expect("temp dir");
    let texture = dir.path().join("ramp.png");
    let (tw, th) = (64u32, 64u32);
    let pixels: Vec<u8> = (0..tw * th)
        .flat_map(|i| {
            let (x, y) = (i % tw, i / tw);
            // Red: stripes 4 texels wide (level 2 keeps them, level 3 averages them to ½);
            // green: a ramp; blue: a one-texel checker (½ from level 1 on).
            [
                ((x / 4) & 1) as u8 * 255,
                (y * 4) as u8,
                ((x ^ y) & 1) as u8 * 255,
                255,
            ]
        })
        .collect();
    image::save_buffer(&texture, &pixels, tw, th, image::ExtendedColorType::Rgba8)
        .expect("texture written");
    // fov 40°, 48 rows: fpp = tan 20° / 24. Footprint 4 texels: S = W·fpp·d/4.
    let fpp = (20f64.to_radians()).tan() / 24.0;
    let depth = 5.0;
    let size = tw as f64 * fpp * depth / 4.0;
    let text = format!(
        r#"
[camera]
position = [0.0, 0.0, {depth}]
look_at = [0.0, 0.0, 0.0]
fov_y = 40.0
resolution = [64, 48]

[[object]]
shape = {{ type = "quad", size = [{size}, {size}] }}
material = {{ type = "texture", image = "{}", filter = "trilinear", color_space = "linear" }}
"#,
        texture.display()
    );
    let scene = Scene::from_toml("lod", &text).expect("scene");
    let frame = scene.geometry(None).expect("geometry");
    let m = frame.materials[0];
    let centre = Sample {
        x: 0.5,
        y: 0.5,
        t: 0.0,
        alpha: 0.0,
        lens: [0.0; 2],
        square: [0.5; 2],
    };
    for (px, py) in [(32, 24), (30, 22), (34, 26)] {
        let ray = sample_ray(&frame.camera, px, py, &centre, false);
        let hit = [0, 1]
            .into_iter()
            .filter_map(|k| {
                intersect(&frame.triangles[k], &ray, false, 1e-3)
                    .filter(|c| c.hit)
                    .map(|c| (k, c))
            })
            .next()
            .expect("the quad covers the centre");
        let lod = texture_lod(
            &frame,
            &frame.triangles[hit.0],
            &m.texture,
            &ray,
            hit.1.bary,
        );
        assert!((lod - 2.0).abs() < 1e-3, "pixel ({px}, {py}): lod {lod}");
    }
    // At lod 2 the filter reads level 2 only (16×16 texels, each a 4×4 mean of level 0):
    // at a level-2 texel centre the red stripes are intact; at lod 2.5 it mixes in level 3,
    // where they average to ½; the one-texel blue checker is ½ from level 1 on.
    let centre_of_texel_5 = [5.5 / 16.0, 0.5];
    let at = |lod: f64| sample_texture(&frame, &m.texture, centre_of_texel_5, lod);
    assert!((at(2.0)[0] - 1.0).abs() < 1e-6, "lod 2 red {}", at(2.0)[0]);
    assert!(
        (at(2.5)[0] - 0.75).abs() < 1e-6,
        "lod 2.5 red {}",
        at(2.5)[0]
    );
    assert!((at(3.0)[0] - 0.5).abs() < 1e-6, "lod 3 red {}", at(3.0)[0]);
    assert!((at(2.0)[2] - 0.5).abs() < 1e-6, "lod 2 blue {}", at(2.0)[2]);
    let texel_centre_0 = sample_texture(&frame, &m.texture, [1.5 / 64.0, 0.5 / 64.0], 0.0);
    assert!(
        (texel_centre_0[2] - 1.0).abs() < 1e-6,
        "lod 0 reads texel (1, 0) alone"
    );
    // And the GPU filters like the oracle (colours; no visibility question here).
    let s = settings(SamplerKind::Stratified, 4, [64, 48]);
    let gpu = render_gpu(&scene, &s);
    let cpu = render_cpu(&scene, &s);
    let diff = max_abs_diff(&gpu.pixels, &cpu.pixels);
    assert!(
        diff < 1e-3,
        "GPU trilinear differs from the oracle by {diff}"
    );
}

#[test]
fn bad_assets_get_one_clear_error() {
    let dir = tempfile::tempdir().expect("temp dir");
    let scene_with = |object: &str| {
        let text = format!(
            "[camera]\nposition = [0.0, 0.0, 5.0]\nlook_at = [0.0, 0.0, 0.0]\nfov_y = 40.0\nresolution = [32, 24]\n\n[[object]]\n{object}\n"
        );
        let path = dir.path().join("scene.toml");
        std::fs::write(&path, text).expect("scene written");
        Scene::load(&path)
            .map(|_| ())
            .expect_err("the scene is refused")
            .to_string()
    };
    let missing = scene_with(
        "shape = { type = \"quad\", size = [1.0, 1.0] }\nmaterial = { type = \"texture\", image = \"nowhere.png\" }",
    );
    assert!(
        missing.contains("nowhere.png") && missing.contains("no such texture"),
        "{missing}"
    );

    // A glTF with a skin, one with a required Draco extension, one with a NaN vertex.
    let minimal = |extra: &str, position: [f32; 3]| {
        let mut bin = Vec::new();
        for p in [position, [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]] {
            for v in p {
                bin.extend_from_slice(&v.to_le_bytes());
            }
        }
        std::fs::write(dir.path().join("m.bin"), &bin).expect("bin");
        format!(
            r#"{{"asset": {{"version": "2.0"}}, {extra}
"buffers": [{{"uri": "m.bin", "byteLength": 36}}],
"bufferViews": [{{"buffer": 0, "byteLength": 36}}],
"accessors": [{{"bufferView": 0, "componentType": 5126, "count": 3, "type": "VEC3", "min": [0, 0, 0], "max": [1, 1, 0]}}],
"meshes": [{{"primitives": [{{"attributes": {{"POSITION": 0}}}}]}}],
"nodes": [{{"mesh": 0, "name": "leaf"}}],
"scenes": [{{"nodes": [0]}}], "scene": 0}}"#
        )
    };
    let gltf_error = |json: String| {
        std::fs::write(dir.path().join("m.gltf"), json).expect("gltf");
        scene_with("shape = { type = \"gltf\", path = \"m.gltf\" }")
    };
    let draco = gltf_error(minimal(
        r#""extensionsUsed": ["KHR_draco_mesh_compression"], "extensionsRequired": ["KHR_draco_mesh_compression"],"#,
        [0.0; 3],
    ));
    assert!(
        draco.contains("KHR_draco_mesh_compression") && draco.contains("object[0]"),
        "{draco}"
    );
    let nan = gltf_error(minimal("", [f32::NAN, 0.0, 0.0]));
    assert!(
        nan.contains("vertex 0") && nan.contains("finite") && nan.contains("leaf"),
        "{nan}"
    );
    let fine = minimal("", [0.0; 3]);
    std::fs::write(dir.path().join("m.gltf"), &fine).expect("gltf");
    let path = dir.path().join("ok.toml");
    std::fs::write(
        &path,
        "[camera]\nposition = [0.0, 0.0, 5.0]\nlook_at = [0.0, 0.0, 0.0]\nfov_y = 40.0\nresolution = [32, 24]\n\n[[object]]\nshape = { type = \"gltf\", path = \"m.gltf\" }\n",
    )
    .expect("scene");
    let scene = Scene::load(&path).expect("a minimal glTF loads");
    assert_eq!(scene.geometry(None).expect("geometry").triangles.len(), 1);
    let material = scene_with(
        "shape = { type = \"gltf\", path = \"m.gltf\" }\nmaterial = { type = \"solid\", color = [1.0, 0.0, 0.0] }",
    );
    assert!(material.contains("brings its own materials"), "{material}");
}

/// Every bundled asset loads, with the triangle counts of `../shared/assets/README.md`.
#[test]
fn bundled_gltf_assets_load() {
    for (file, triangles) in [
        ("kenney_car_kit/sedan-sports.glb", 2088),
        ("quaternius_stylized_nature_trees/CommonTree_1.gltf", 6265),
        ("quaternius_stylized_nature_trees/CommonTree_3.gltf", 3505),
        ("checker_alpha_test/checker_alpha_test.gltf", 6),
    ] {
        let text = format!(
            "[camera]\nposition = [0.0, 2.0, 12.0]\nlook_at = [0.0, 2.0, 0.0]\nfov_y = 40.0\nresolution = [32, 24]\n\n[[object]]\nshape = {{ type = \"gltf\", path = \"scenes/assets/{file}\" }}\n"
        );
        let dir = std::env::current_dir().expect("cwd");
        assert!(
            dir.join("scenes/assets").is_dir(),
            "tests run in the package root"
        );
        let scene = Scene::from_toml(file, &text).unwrap_or_else(|e| panic!("{file}: {e}"));
        let frame = scene.geometry(None).expect("geometry");
        assert_eq!(frame.triangles.len(), triangles, "{file}");
    }
}
