//! The CPU oracle: the same camera, samples and box resolve as the GPU pipeline, but its own
//! f64 visibility (triangle-by-triangle volumes, not the shader's sheared f32 edge functions;
//! see `raster`), brute force over every triangle with no bounds and no binning, so a GPU bug
//! in setup, binning or the f32 test shows up as a difference. Also `--backend cpu`.

pub mod material;
pub mod raster;

use std::time::Instant;

use rayon::prelude::*;

use crate::error::{Error, Result};
use crate::progress::Progress;
use crate::render::{RenderImage, RenderStats, Timings};
use crate::sampling::SampleSource;
use crate::scene::FrameGeometry;

use material::{SampleAt, keeps, surface};
use raster::{Candidate, sample_ray, visible};

/// `RenderImage::sample_flags` bit: f32 arithmetic within the error bound may see another
/// triangle (or none) at this sample — near an edge, a depth tie or the near plane.
pub const AMBIGUOUS_VISIBILITY: u8 = 1;
/// `RenderImage::sample_flags` bit: f32 barycentrics may land in another checker cell or
/// move a gradient colour by more than 10⁻⁶.
pub const AMBIGUOUS_SHADING: u8 = 2;

/// Samples one CPU chunk holds at most (pixels × chunk spp): a chunk is the unit a
/// streaming caller sees refine.
const SAMPLES_PER_CHUNK: u64 = 1 << 22;
/// Recorded ids at most (W·H·spp words of host memory).
const MAX_RECORDED_IDS: u64 = 1 << 30;

/// One CPU render in progress, chunk by chunk of samples per pixel (the same image however
/// it is cut: each pixel sums its samples in index order in f64).
pub struct CpuFrame {
    frame: FrameGeometry,
    source: SampleSource,
    moving: Vec<bool>,
    spp: u32,
    chunk_spp: u32,
    chunks_done: u32,
    record_ids: bool,
    sums: Vec<[f64; 3]>,
    ids: Vec<u32>,
    flags: Vec<u8>,
    hits: u64,
    raster_ms: f64,
}

type Row = (Vec<[f64; 3]>, Vec<u32>, Vec<u8>, u64);

impl CpuFrame {
    /// A render of `frame` with `spp` samples per pixel; with `record_ids`, also the nearest
    /// triangle id of every sample (`NO_HIT` for background), pixel-major.
    pub fn new(
        frame: FrameGeometry,
        source: SampleSource,
        spp: u32,
        record_ids: bool,
    ) -> Result<Self> {
        let pixels = frame.camera.width as u64 * frame.camera.height as u64;
        let ids = if record_ids { pixels * spp as u64 } else { 0 };
        if ids > MAX_RECORDED_IDS {
            return Err(Error::Limits(format!(
                "recording {ids} sample ids: at most {MAX_RECORDED_IDS}"
            )));
        }
        let chunk_spp = (SAMPLES_PER_CHUNK / pixels.max(1)).clamp(1, spp.max(1) as u64) as u32;
        Ok(Self {
            moving: frame.triangles.iter().map(|t| t.is_moving()).collect(),
            sums: vec![[0.0; 3]; pixels as usize],
            ids: vec![0; ids as usize],
            flags: vec![0; ids as usize],
            frame,
            source,
            spp,
            chunk_spp,
            chunks_done: 0,
            record_ids,
            hits: 0,
            raster_ms: 0.0,
        })
    }

    pub fn chunks(&self) -> u32 {
        self.spp.div_ceil(self.chunk_spp)
    }

    pub fn chunks_done(&self) -> u32 {
        self.chunks_done
    }

    pub fn spp_done(&self) -> u32 {
        (self.chunks_done * self.chunk_spp).min(self.spp)
    }

    /// Image rows of the chunks left (the progress length).
    pub fn rows_left(&self) -> u64 {
        (self.chunks() - self.chunks_done) as u64 * self.frame.camera.height as u64
    }

    /// Renders the next chunk of samples for every pixel, rows in parallel.
    pub fn render_chunk(&mut self, progress: &dyn Progress) {
        let start = Instant::now();
        let first = self.spp_done();
        let samples = first..(first + self.chunk_spp).min(self.spp);
        let frame = &self.frame;
        let cam = frame.camera;
        let (w, h) = (cam.width, cam.height);
        let defocus = frame.effects.defocus;
        let near = cam.near as f64;
        let record_ids = self.record_ids;
        let spp = self.spp;
        let (source, moving) = (&self.source, &self.moving);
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
                    for s in samples.clone() {
                        let sample = source.sample(px, py, s);
                        let ray = sample_ray(&cam, px, py, &sample, defocus);
                        let s_index = s;
                        let coverage = |id: u32, c: &Candidate| {
                            let s = surface(frame, &frame.triangles[id as usize], c, &ray);
                            keeps(
                                frame,
                                id,
                                &s,
                                &SampleAt {
                                    pixel: [px, py],
                                    index: s_index,
                                    spp,
                                    alpha: ray.alpha,
                                },
                            )
                        };
                        let seen = visible(
                            &frame.triangles,
                            moving,
                            &ray,
                            near,
                            &coverage,
                            &mut scratch,
                        );
                        hits += seen.hits as u64;
                        let (rgb, shading_ambiguous) = match &seen.hit {
                            Some(hit) => {
                                let tri = &frame.triangles[seen.id as usize];
                                let s = surface(frame, tri, hit, &ray);
                                (s.rgb, s.colour_ambiguous)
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
        let n = samples.len();
        for (py, (colours, ids, flags, hits)) in rows.into_iter().enumerate() {
            let row = py * w as usize;
            for (px, c) in colours.iter().enumerate() {
                let total = &mut self.sums[row + px];
                for k in 0..3 {
                    total[k] += c[k];
                }
                if record_ids {
                    let at = (row + px) * self.spp as usize + samples.start as usize;
                    self.ids[at..at + n].copy_from_slice(&ids[px * n..(px + 1) * n]);
                    self.flags[at..at + n].copy_from_slice(&flags[px * n..(px + 1) * n]);
                }
            }
            self.hits += hits;
        }
        self.chunks_done += 1;
        self.raster_ms += start.elapsed().as_secs_f64() * 1e3;
    }

    /// The image of the chunks done so far: each pixel the mean of its samples so far.
    pub fn snapshot(&self) -> RenderImage {
        let start = Instant::now();
        let spp_done = self.spp_done();
        let scale = 1.0 / spp_done.max(1) as f64;
        let pixels = self
            .sums
            .iter()
            .map(|c| c.map(|v| (v * scale) as f32))
            .collect();
        let cam = &self.frame.camera;
        let samples = cam.width as u64 * cam.height as u64 * spp_done as u64;
        let complete = self.chunks_done == self.chunks();
        let stats = RenderStats {
            backend: crate::Backend::Cpu.name().into(),
            adapter: format!("rayon, {} threads", rayon::current_num_threads()),
            samples,
            sample_tests: samples * self.frame.triangles.len() as u64,
            hits: self.hits,
            chunks: self.chunks(),
            triangle_batches: 1,
            tile_list_entries: 0,
            timings: Timings {
                raster_ms: self.raster_ms,
                resolve_ms: start.elapsed().as_secs_f64() * 1e3,
                ..Timings::default()
            },
            ..RenderStats::new(&self.frame)
        };
        let recorded = self.record_ids && complete;
        RenderImage {
            width: cam.width,
            height: cam.height,
            pixels,
            sample_ids: recorded.then(|| self.ids.clone()),
            sample_flags: recorded.then(|| self.flags.clone()),
            stats,
        }
    }
}
