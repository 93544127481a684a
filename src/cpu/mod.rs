//! The CPU oracle: the same camera, samples and box resolve as the GPU pipeline, but its own
//! f64 visibility (triangle-by-triangle volumes, not the shader's sheared f32 edge functions;
//! see `raster`), brute force over every triangle with no bounds and no binning, so a GPU bug
//! in setup, binning or the f32 test shows up as a difference. Also `--backend cpu`.

pub mod raster;

use std::time::Instant;

use rayon::prelude::*;

use crate::render::{Progress, RenderImage, RenderStats, Timings};
use crate::sampling::SampleSource;
use crate::scene::FrameGeometry;

use raster::{sample_ray, shade, visible};

/// `RenderImage::sample_flags` bit: f32 arithmetic within the error bound may see another
/// triangle (or none) at this sample — near an edge, a depth tie or the near plane.
pub const AMBIGUOUS_VISIBILITY: u8 = 1;
/// `RenderImage::sample_flags` bit: f32 barycentrics may land in another checker cell or
/// move a gradient colour by more than 10⁻⁶.
pub const AMBIGUOUS_SHADING: u8 = 2;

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

    let near = cam.near as f64;
    type Row = (Vec<[f64; 3]>, Vec<u32>, Vec<u8>, u64);
    let rows: Vec<Row> = (0..h)
        .into_par_iter()
        .map(|py| {
            let mut colours = Vec::with_capacity(w as usize);
            let mut ids = Vec::new();
            let mut flags = Vec::new();
            let mut hits = 0u64;
            let mut scratch = Vec::new();
            for px in 0..w {
                let mut sum = [0.0f64; 3];
                for s in 0..spp {
                    let sample = source.sample(px, py, s);
                    let ray = sample_ray(&cam, px, py, &sample, defocus);
                    let seen = visible(&frame.triangles, &moving, &ray, near, &mut scratch);
                    hits += seen.hits as u64;
                    let (rgb, shading_ambiguous) = match &seen.hit {
                        Some(hit) => {
                            shade(&frame.triangles[seen.id as usize], hit, &frame.materials)
                        }
                        None => (frame.background.map(f64::from), false),
                    };
                    for c in 0..3 {
                        sum[c] += rgb[c];
                    }
                    if record_ids {
                        ids.push(seen.id);
                        flags.push(
                            (seen.ambiguous as u8 * AMBIGUOUS_VISIBILITY)
                                | (shading_ambiguous as u8 * AMBIGUOUS_SHADING),
                        );
                    }
                }
                colours.push(sum);
            }
            progress.inc(1);
            (colours, ids, flags, hits)
        })
        .collect();
    progress.finish();

    let raster_ms = start.elapsed().as_secs_f64() * 1e3;
    let resolve_start = Instant::now();
    let mut pixels = Vec::with_capacity((w * h) as usize);
    let mut sample_ids = record_ids.then(Vec::new);
    let mut sample_flags = record_ids.then(Vec::new);
    let mut hits = 0;
    for (colours, ids, flags, row_hits) in rows {
        pixels.extend(colours.iter().map(|c| c.map(|v| (v / spp as f64) as f32)));
        if let (Some(all), Some(all_flags)) = (&mut sample_ids, &mut sample_flags) {
            all.extend(ids);
            all_flags.extend(flags);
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
        sample_flags,
        stats,
    }
}
