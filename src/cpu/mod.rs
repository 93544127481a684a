//! The CPU oracle: the same camera, samples, visibility test and box resolve as the GPU
//! pipeline, but brute force over every triangle with no bounds and no binning, so a GPU
//! bug in setup or binning shows up as a difference. Also `--backend cpu`.

pub mod raster;

use std::time::Instant;

use rayon::prelude::*;

use crate::render::{Progress, RenderImage, RenderStats, Timings};
use crate::sampling::SampleSource;
use crate::scene::FrameGeometry;

use raster::{NO_HIT, intersect, is_nearer, sample_ray, shade};

/// Renders `frame` with `spp` samples per pixel. With `record_ids`, also returns the nearest
/// triangle id of every sample (`NO_HIT` for background), pixel-major.
pub fn render(
    frame: &FrameGeometry,
    source: &SampleSource,
    spp: u32,
    record_ids: bool,
    progress: &Progress,
) -> RenderImage {
    let start = Instant::now();
    let cam = frame.camera;
    let (w, h) = (cam.width, cam.height);
    let defocus = frame.effects.defocus;
    let moving: Vec<bool> = frame.triangles.iter().map(|t| t.is_moving()).collect();
    progress.start(h as u64, "cpu raster rows");

    let rows: Vec<(Vec<[f64; 3]>, Vec<u32>, u64)> = (0..h)
        .into_par_iter()
        .map(|py| {
            let mut colours = Vec::with_capacity(w as usize);
            let mut ids = Vec::new();
            let mut hits = 0u64;
            for px in 0..w {
                let mut sum = [0.0f64; 3];
                for s in 0..spp {
                    let sample = source.sample(px, py, s);
                    let ray = sample_ray(&cam, px, py, &sample, defocus);
                    let mut best = (f32::MAX, NO_HIT, None);
                    for (id, tri) in frame.triangles.iter().enumerate() {
                        if let Some(hit) = intersect(tri, &ray, moving[id], cam.near) {
                            hits += 1;
                            if is_nearer(hit.depth, id as u32, best.0, best.1) {
                                best = (hit.depth, id as u32, Some(hit));
                            }
                        }
                    }
                    let rgb = match best.2 {
                        Some(hit) => {
                            shade(&frame.triangles[best.1 as usize], &hit, &frame.materials)
                        }
                        None => frame.background,
                    };
                    for c in 0..3 {
                        sum[c] += rgb[c] as f64;
                    }
                    if record_ids {
                        ids.push(best.1);
                    }
                }
                colours.push(sum);
            }
            progress.inc(1);
            (colours, ids, hits)
        })
        .collect();
    progress.finish();

    let raster_ms = start.elapsed().as_secs_f64() * 1e3;
    let resolve_start = Instant::now();
    let mut pixels = Vec::with_capacity((w * h) as usize);
    let mut sample_ids = record_ids.then(Vec::new);
    let mut hits = 0;
    for (colours, ids, row_hits) in rows {
        pixels.extend(colours.iter().map(|c| c.map(|v| (v / spp as f64) as f32)));
        if let Some(all) = &mut sample_ids {
            all.extend(ids);
        }
        hits += row_hits;
    }
    let samples = w as u64 * h as u64 * spp as u64;
    let stats = RenderStats {
        backend: "cpu".into(),
        adapter: format!("rayon, {} threads", rayon::current_num_threads()),
        samples,
        sample_tests: samples * frame.triangles.len() as u64,
        hits,
        chunks: 1,
        triangle_batches: 1,
        tile_list_entries: 0,
        timings: Timings {
            raster_ms,
            resolve_ms: resolve_start.elapsed().as_secs_f64() * 1e3,
            ..Timings::default()
        },
        ..RenderStats::new(frame)
    };
    RenderImage {
        width: w,
        height: h,
        pixels,
        sample_ids,
        stats,
    }
}
