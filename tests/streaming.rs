//! The streaming render API on both backends: a frame refines chunk by chunk, its snapshots
//! are the mean of the samples so far, the totals stay on the device (compensated, read back
//! only when asked), and forcing every effect on changes the cost, not the image.

mod common;

use common::*;
use strata::{Budget, NoProgress, RenderImage, RenderSettings, Renderer, SamplerKind, Scene};

fn bits(image: &RenderImage) -> Vec<u32> {
    image
        .pixels
        .iter()
        .flat_map(|c| c.map(f32::to_bits))
        .collect()
}

/// Runs `f` on the shared GPU renderer with chunks of at most `chunk_spp` samples per pixel.
fn with_chunks<T>(chunk_spp: Option<u32>, f: impl FnOnce(&mut Renderer) -> T) -> T {
    let mut gpu = gpu().lock().unwrap_or_else(|e| e.into_inner());
    if let Renderer::Gpu(g) = &mut *gpu {
        g.set_chunk_spp_cap(chunk_spp);
    }
    let result = f(&mut gpu);
    if let Renderer::Gpu(g) = &mut *gpu {
        g.set_chunk_spp_cap(None);
    }
    result
}

/// A snapshot after k chunks is the render of k chunks' samples: with a hashed sampler
/// sample i does not depend on spp, so it equals (bit for bit on the GPU) the whole render
/// at that spp; and finishing gives the whole render's image.
#[test]
fn snapshots_are_the_renders_of_the_samples_so_far() {
    let scene = scene("02-billboard-motion-defocus");
    let s = settings(SamplerKind::Random, 32, [24, 16]);
    with_chunks(Some(8), |gpu| {
        let mut frame = gpu.begin(&scene, &s, &NoProgress).expect("begin");
        assert_eq!(frame.status().chunks, 4);
        assert!(
            frame
                .advance(Budget::Chunks(1), &NoProgress)
                .expect("advance")
        );
        let status = frame.status();
        assert_eq!((status.chunks_done, status.spp_done), (1, 8));
        let first = frame.snapshot().expect("snapshot");
        assert_eq!(first.stats.spp, 8);
        assert!(
            frame
                .advance(Budget::Chunks(2), &NoProgress)
                .expect("advance")
        );
        let three = frame.snapshot().expect("snapshot");
        let whole_frame = frame.finish(&NoProgress).expect("finish");

        for (image, spp) in [(&first, 8), (&three, 24), (&whole_frame, 32)] {
            let direct = gpu
                .render(
                    &scene,
                    &settings(SamplerKind::Random, spp, [24, 16]),
                    &NoProgress,
                )
                .expect("render");
            assert_eq!(bits(image), bits(&direct), "snapshot at {spp} spp");
            assert_eq!(image.stats.hits, direct.stats.hits, "{spp} spp");
        }
    });
}

/// A renderer reuses the frame-sized buffers of its last frame (image, totals, pixel sums,
/// hit state) when the next has the same size: whatever one frame leaves in them never shows
/// in the next. Frames of several chunks, the unspecialised pipeline (hit state and a shade
/// pass) and one-chunk frames whose raster writes the image take turns at one size, and each
/// equals its first render bit for bit.
#[test]
fn reused_buffers_carry_nothing_between_frames() {
    let size = [24, 16];
    let frames = [
        ("02-billboard-motion-defocus", 32, false),
        ("17-forest", 4, true),
        ("13-horizon-checker-texture", 16, false),
        ("transparent-layers", 32, true),
    ];
    with_chunks(Some(8), |gpu| {
        let mut render = |(name, spp, force_effects): (&str, u32, bool)| {
            let s = RenderSettings {
                force_effects,
                ..settings(SamplerKind::Random, spp, size)
            };
            gpu.render(&scene(name), &s, &NoProgress).expect("render")
        };
        let first: Vec<_> = frames.iter().map(|&f| render(f)).collect();
        assert!(first.iter().any(|image| image.stats.chunks > 1));
        assert!(first.iter().any(|image| image.stats.chunks == 1));
        for (&frame, image) in frames.iter().rev().zip(first.iter().rev()) {
            let again = render(frame);
            assert_eq!(bits(&again), bits(image), "{} again", frame.0);
            assert_eq!(again.stats.hits, image.stats.hits, "{}", frame.0);
        }
    });
}

/// Before its first chunk a frame's snapshot is black with no samples, whether the frame keeps
/// running totals (several chunks) or writes its one chunk's image directly; afterwards the
/// one-chunk frame gives the render's image.
#[test]
fn snapshots_before_the_first_chunk_are_black() {
    let scene = scene("03-billboard-defocus");
    let s = settings(SamplerKind::Random, 8, [24, 16]);
    for (cap, chunks) in [(None, 1), (Some(4), 2)] {
        with_chunks(cap, |gpu| {
            let mut frame = gpu.begin(&scene, &s, &NoProgress).expect("begin");
            assert_eq!(frame.status().chunks, chunks);
            let empty = frame.snapshot().expect("snapshot");
            assert_eq!(empty.stats.spp, 0, "{chunks} chunks");
            assert!(
                empty.pixels.iter().all(|p| *p == [0.0; 3]),
                "{chunks} chunks"
            );
            let image = frame.finish(&NoProgress).expect("finish");
            assert!(
                image.pixels.iter().any(|p| *p != [0.0; 3]),
                "{chunks} chunks"
            );
        });
    }
}

/// The CPU backend streams the same way; chunking changes only the order of its f64 sums.
#[test]
fn cpu_frames_refine_to_the_one_piece_image() {
    let scene = scene("03-billboard-defocus");
    // 16×12 pixels at 32768 spp: two CPU chunks of 2^22 samples at most.
    let s = settings(SamplerKind::Random, 32768, [16, 12]);
    let mut cpu = Renderer::Cpu;
    let mut frame = cpu.begin(&scene, &s, &NoProgress).expect("begin");
    assert_eq!(frame.status().chunks, 2);
    let zero = Budget::Time(std::time::Duration::ZERO);
    assert!(frame.advance(zero, &NoProgress).expect("one chunk"));
    let half = frame.snapshot().expect("snapshot");
    assert_eq!(half.stats.spp, frame.status().spp_done);
    let streamed = frame.finish(&NoProgress).expect("finish");
    let direct_half = cpu
        .render(
            &scene,
            &settings(SamplerKind::Random, half.stats.spp, [16, 12]),
            &NoProgress,
        )
        .expect("render");
    assert!(max_abs_diff(&half.pixels, &direct_half.pixels) < 1e-6);
    let gpu_whole = render_gpu_with_bounds(&scene, &s, false);
    assert!(max_abs_diff(&streamed.pixels, &gpu_whole.pixels) < 1e-4);
}

/// Totals accumulate on the device in compensated f32: after 2048 one-sample chunks of a
/// colour that f32 cannot hold exactly, the mean is still the colour to f32 precision, where
/// plain f32 accumulation drifts by orders of magnitude more.
#[test]
fn device_totals_stay_exact_over_thousands_of_chunks() {
    let scene = Scene::from_toml(
        "grey",
        r#"
description = "an empty view of a grey background"
background = [0.1, 0.3, 0.7]
[camera]
position = [0.0, 0.0, 5.0]
look_at = [0.0, 0.0, 0.0]
fov_y = 40.0
resolution = [4, 4]
"#,
    )
    .expect("scene");
    let chunks = 2048;
    let image = with_chunks(Some(1), |gpu| {
        gpu.render(
            &scene,
            &settings(SamplerKind::Random, chunks, [4, 4]),
            &NoProgress,
        )
        .expect("render")
    });
    assert_eq!(image.stats.chunks, chunks);
    for (c, &v) in [0.1f32, 0.3, 0.7].iter().enumerate() {
        let naive = (0..chunks).fold(0.0f32, |s, _| s + v) / chunks as f32;
        let naive_error = (naive as f64 - v as f64).abs() / v as f64;
        for p in &image.pixels {
            let error = (p[c] as f64 - v as f64).abs() / v as f64;
            assert!(error <= 6e-8, "channel {c}: {} vs {v}", p[c]);
            assert!(
                naive_error > 50.0 * error.max(1e-9),
                "the test can fail: {naive_error}"
            );
        }
    }
}

/// No chunk is read back: the host sees the two list lengths of each batch, then the finished
/// image (RGB f32) and the frame's counts once at the end, however many chunks there are.
#[test]
fn readback_is_independent_of_the_chunk_count() {
    let scene = scene("01-billboard-motion");
    let (w, h) = (16u64, 12u64);
    for (cap, chunks) in [(None, 1), (Some(2), 32)] {
        let image = with_chunks(cap, |gpu| {
            gpu.render(
                &scene,
                &settings(SamplerKind::Random, 64, [16, 12]),
                &NoProgress,
            )
            .expect("render")
        });
        assert_eq!(image.stats.chunks, chunks);
        assert_eq!(
            image.stats.readback_bytes,
            20 + 12 * w * h + 16,
            "{chunks} chunks"
        );
    }
}

/// `force_effects` compiles motion, defocus, transparency, textures, every material kind and
/// filter and the axis permutation in, and the raster's own shading and resolve, the
/// skipping of empty tiles and the packing of pixels at 1–8 spp out: the same image from the
/// general pipeline, on scenes that use none or some. At 3 spp a packed pixel leaves a slot
/// of its four idle; at 40 spp in chunks of 16 the specialised raster adds each chunk into
/// the compensated totals itself (the last one partial), the forced one through the resolve
/// pass.
#[test]
fn forcing_every_effect_gives_the_same_image() {
    for name in [
        "static-checker",
        "03-billboard-defocus",
        "01-billboard-motion",
        "transparent-layers",
        "13-horizon-checker-texture",
        "20-car-defocus",
    ] {
        let scene = scene(name);
        for (spp, chunk_cap) in [
            (1, None),
            (2, None),
            (3, None),
            (8, None),
            (16, None),
            (40, Some(16)),
        ] {
            let s = settings(SamplerKind::Stratified, spp, [32, 24]);
            let knobs = Knobs {
                chunk_cap,
                ..Knobs::default()
            };
            let specialised = render_gpu_knobs(&scene, &s, knobs);
            let forced = RenderSettings {
                force_effects: true,
                ..s.clone()
            };
            let forced = render_gpu_knobs(&scene, &forced, knobs);
            assert_eq!(
                specialised.stats.chunks, forced.stats.chunks,
                "{name} {spp} spp"
            );
            let (a, b) = (bits(&specialised), bits(&forced));
            let differ = a.iter().zip(&b).filter(|(x, y)| x != y).count();
            assert_eq!(
                differ,
                0,
                "{name} {spp} spp: {differ} of {} values differ",
                a.len()
            );
        }
    }
}

/// Lanes sharing the tile-list entries they load (subgroup operations, raster.wgsl
/// `test_list`) give the image of single lanes bit for bit: on partial tiles (the pixels past
/// the image stay in the loop with nothing live), time cells (lanes past a cell's samples
/// likewise), packed groups at 1–2 spp, transparency, and lists cut into slices that end
/// inside a block of entries.
#[test]
fn shared_entries_give_the_image_of_single_lanes() {
    let mut gpu = gpu().lock().unwrap_or_else(|e| e.into_inner());
    let cases = [
        ("01-billboard-motion", 16, None),
        ("02-billboard-motion-defocus", 8, Some(3)),
        ("03-billboard-defocus", 1, None),
        ("transparent-layers", 2, None),
        ("17-forest", 4, None),
        ("17-forest", 16, Some(5)),
        ("18-car-defocus-motion", 16, None),
    ];
    let mut render = |subgroups: bool| -> Option<Vec<Vec<u32>>> {
        let mut images = Vec::new();
        for &(name, spp, slice_cap) in &cases {
            if let Renderer::Gpu(g) = &mut *gpu {
                g.set_subgroups(subgroups)
                    .expect("switch the raster's lanes");
                if subgroups && !g.subgroups() {
                    eprintln!("skipped: {} has no subgroup operations", g.adapter_name());
                    return None;
                }
                g.set_raster_slice_cap(slice_cap);
            }
            let s = settings(SamplerKind::Random, spp, [27, 21]);
            let image = gpu.render(&scene(name), &s, &NoProgress);
            if let Renderer::Gpu(g) = &mut *gpu {
                g.set_raster_slice_cap(None);
            }
            images.push(bits(&image.expect("render")));
        }
        Some(images)
    };
    let single = render(false).expect("single lanes always render");
    let Some(shared) = render(true) else {
        return;
    };
    for ((name, spp, _), (a, b)) in cases.iter().zip(single.iter().zip(&shared)) {
        let differ = a.iter().zip(b).filter(|(x, y)| x != y).count();
        assert_eq!(
            differ,
            0,
            "{name} {spp} spp: {differ} of {} values differ",
            a.len()
        );
    }
}
