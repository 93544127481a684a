//! Best-candidate sampling in 5-D (study §3.12, §6.2 items 4–5): each new sample is the one
//! of 64 candidates farthest from all samples so far. Candidates are drawn in one pixel at a
//! time (pixels in random order, one round per sample index) so every pixel gets exactly spp
//! samples. Distances are toroidal over the repeating tile in x, y (pixel units) and over
//! [0, 1) in t, u, v: Euclidean, or the study's Σ √|Δ| (eq. 3.14).
//!
//! Nearest-sample queries use a uniform grid over (x, y, t) whose cells hold about two
//! samples, searched in growing shells until no farther shell can hold a nearer sample.

use super::{Pcg32, Sample, sample_from_unit};
use crate::progress::Progress;

pub const CANDIDATES: usize = 64;

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Distance {
    Euclidean,
    SqrtSum,
}

/// Samples a best-candidate table may hold (generation is O(n · candidates · neighbours)).
pub const BEST_CANDIDATE_BUDGET: u64 = 1 << 14;

/// Tile width for best-candidate tables: a smaller budget than other tables.
pub fn tile_size(spp: u32) -> u32 {
    let mut n = 16u32;
    while n > 1 && (n as u64 * n as u64) * spp as u64 > BEST_CANDIDATE_BUDGET {
        n /= 2;
    }
    n
}

fn wrap(d: f64, period: f64) -> f64 {
    let d = d.abs() % period;
    d.min(period - d)
}

struct Grid {
    tile: f64,
    /// Cells per pixel along x and y, and along t over [0, 1).
    per_pixel: usize,
    cells_xy: usize,
    cells_t: usize,
    cells: Vec<Vec<[f64; 5]>>,
}

impl Grid {
    fn new(tile: u32, spp: u32) -> Self {
        // About two samples per cell once the tile is full.
        let per_pixel = ((spp as f64 / 2.0).cbrt().round() as usize).max(1);
        let cells_xy = tile as usize * per_pixel;
        let cells_t = per_pixel;
        Self {
            tile: tile as f64,
            per_pixel,
            cells_xy,
            cells_t,
            cells: vec![Vec::new(); cells_xy * cells_xy * cells_t],
        }
    }

    fn cell_of(&self, p: &[f64; 5]) -> [usize; 3] {
        let c = |v: f64, scale: f64, n: usize| ((v * scale) as usize).min(n - 1);
        [
            c(p[0], self.per_pixel as f64, self.cells_xy),
            c(p[1], self.per_pixel as f64, self.cells_xy),
            c(p[2], self.cells_t as f64, self.cells_t),
        ]
    }

    fn index(&self, c: [usize; 3]) -> usize {
        (c[2] * self.cells_xy + c[1]) * self.cells_xy + c[0]
    }

    fn insert(&mut self, p: [f64; 5]) {
        let i = self.index(self.cell_of(&p));
        self.cells[i].push(p);
    }

    fn distance(&self, a: &[f64; 5], b: &[f64; 5], metric: Distance) -> f64 {
        let d = [
            wrap(a[0] - b[0], self.tile),
            wrap(a[1] - b[1], self.tile),
            wrap(a[2] - b[2], 1.0),
            wrap(a[3] - b[3], 1.0),
            wrap(a[4] - b[4], 1.0),
        ];
        match metric {
            Distance::Euclidean => d.iter().map(|v| v * v).sum::<f64>().sqrt(),
            Distance::SqrtSum => d.iter().map(|v| v.sqrt()).sum(),
        }
    }

    /// Distance from `p` to its nearest sample, or ∞; stops early once it is below `give_up`
    /// (that candidate cannot win).
    fn nearest(&self, p: &[f64; 5], metric: Distance, give_up: f64) -> f64 {
        let home = self.cell_of(p);
        let (nxy, nt) = (self.cells_xy as i64, self.cells_t as i64);
        // Offsets covering each residue once: −(n−1)/2 ..= n/2.
        let range = |n: i64| (-(n - 1) / 2, n / 2);
        let (xlo, xhi) = range(nxy);
        let (tlo, thi) = range(nt);
        let max_shell = xhi.max(-xlo).max(thi).max(-tlo);
        // One cell step is at least this far in real units (x, y: 1/per_pixel px; t: 1/cells_t).
        let step = (1.0 / self.per_pixel as f64).min(1.0 / self.cells_t as f64);
        let mut best = f64::INFINITY;
        for shell in 0..=max_shell {
            let gap = (shell - 1).max(0) as f64 * step;
            let bound = match metric {
                Distance::Euclidean => gap,
                Distance::SqrtSum => gap.sqrt(),
            };
            if bound >= best || best < give_up {
                break;
            }
            for dt in tlo.max(-shell)..=thi.min(shell) {
                for dy in xlo.max(-shell)..=xhi.min(shell) {
                    for dx in xlo.max(-shell)..=xhi.min(shell) {
                        if dx.abs().max(dy.abs()).max(dt.abs()) != shell {
                            continue;
                        }
                        let c = [
                            (home[0] as i64 + dx).rem_euclid(nxy) as usize,
                            (home[1] as i64 + dy).rem_euclid(nxy) as usize,
                            (home[2] as i64 + dt).rem_euclid(nt) as usize,
                        ];
                        for q in &self.cells[self.index(c)] {
                            best = best.min(self.distance(p, q, metric));
                        }
                    }
                }
            }
        }
        best
    }
}

/// Generates a `tile × tile` table with `spp` samples per pixel, in pixel row order.
pub fn tile_samples(
    tile: u32,
    spp: u32,
    seed: u32,
    metric: Distance,
    progress: &dyn Progress,
) -> Vec<Sample> {
    let mut rng = Pcg32::new(seed as u64, 0xbe57);
    let pixels = (tile * tile) as usize;
    let mut grid = Grid::new(tile, spp);
    let mut per_pixel: Vec<Vec<[f64; 6]>> = vec![Vec::with_capacity(spp as usize); pixels];
    let mut order: Vec<usize> = (0..pixels).collect();
    progress.start(spp as u64, "best-candidate rounds");
    for _ in 0..spp {
        rng.shuffle(&mut order);
        for &p in &order {
            let (px, py) = ((p % tile as usize) as f64, (p / tile as usize) as f64);
            let mut best = ([0.0; 5], f64::NEG_INFINITY);
            for _ in 0..CANDIDATES {
                let c = [
                    px + rng.next_f64(),
                    py + rng.next_f64(),
                    rng.next_f64(),
                    rng.next_f64(),
                    rng.next_f64(),
                ];
                let d = grid.nearest(&c, metric, best.1);
                if d > best.1 {
                    best = (c, d);
                }
            }
            grid.insert(best.0);
            let b = best.0;
            per_pixel[p].push([b[0] - px, b[1] - py, b[2], b[3], b[4], rng.next_f64()]);
        }
        progress.inc(1);
    }
    progress.finish();
    per_pixel
        .iter()
        .flatten()
        .map(|s| sample_from_unit(s[0], s[1], s[2], s[3], s[4], s[5]))
        .collect()
}
