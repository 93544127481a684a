//! L∞ star discrepancy (study §3.5) of point sets in [0, 1)^d.
//!
//! D*(P) = sup over anchored boxes [0, b) of |#(P ∩ box)/n − vol(box)|. The supremum is
//! reached at boxes whose corner coordinates are point coordinates or 1, counting points
//! on the box's far faces in (closed) or out (open). [`star_discrepancy_exact`] enumerates
//! those critical boxes over the first d − 1 dimensions and sweeps the last one:
//! O(n^d log n), exact, used while that is affordable. Beyond it, [`star_discrepancy_bounds`]
//! gives a lower bound from a local search over critical boxes and an upper bound from
//! bracketing every box between two boxes of a regular grid.

use rayon::prelude::*;

use super::patterns::{region_samples, unit_coordinates};
use crate::sampling::{Pcg32, SampleSource};

/// Largest (n + 1)^(d − 1) · n for which the exact enumeration runs (seconds on 2 cores).
pub const EXACT_WORK_LIMIT: f64 = 3e9;

/// What kind of value a discrepancy result is.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Discrepancy {
    Exact(f64),
    /// Lower bound by search and upper bound by grid bracketing.
    Bounds {
        lower: f64,
        upper: f64,
    },
}

/// The 5-D star discrepancy of the samples of `tiles` regions of `tile`×`tile` pixels (x, y
/// normalised over the region), on a grid whose stride is no multiple of a table's width
/// (a power of two), so the regions sample different parts of a repeating pattern.
/// `progress` counts tiles. Sizes are checked ([`check_tiles`]) by the callers.
pub fn tile_discrepancies(
    source: &SampleSource,
    spp: u32,
    tile: u32,
    tiles: u32,
    progress: &dyn crate::Progress,
) -> Vec<Discrepancy> {
    let size = [tile, tile];
    let per_row = (tiles as f64).sqrt().ceil() as u32;
    let stride = tile + 3;
    progress.start(tiles as u64, "discrepancy tiles");
    let values = (0..tiles)
        .map(|k| {
            let origin = [(k % per_row) * stride, (k / per_row) * stride];
            let points: Vec<Vec<f64>> = region_samples(source, spp, origin, size)
                .iter()
                .map(|s| unit_coordinates(s, origin, size).to_vec())
                .collect();
            let d = star_discrepancy(&points, k as u64);
            progress.inc(1);
            d
        })
        .collect();
    progress.finish();
    values
}

/// Largest tile width, tile count and points per tile the discrepancy commands accept: the
/// bounds take about a second at 4096 points and grow faster than linearly.
pub const MAX_TILE: u32 = 64;
pub const MAX_TILES: u32 = 1024;
pub const MAX_POINTS_PER_TILE: u64 = 16384;

/// Refuses tile sizes and counts whose measurement would not fit or not end.
pub fn check_tiles(spp: u32, tile: u32, tiles: u32) -> crate::Result<()> {
    let points = (tile as u64 * tile as u64).saturating_mul(spp as u64);
    if tile == 0 || tiles == 0 {
        return Err(crate::Error::bad_input(
            "tile width and tile count must be ≥ 1",
        ));
    }
    if tile > MAX_TILE || tiles > MAX_TILES || points > MAX_POINTS_PER_TILE {
        return Err(crate::Error::Limits(format!(
            "{tiles} tiles {tile} pixels wide at {spp} spp: {points} points per tile; at most {MAX_TILE} pixels wide, {MAX_TILES} tiles and {MAX_POINTS_PER_TILE} points per tile"
        )));
    }
    Ok(())
}

pub fn exact_is_affordable(n: usize, d: usize) -> bool {
    ((n + 1) as f64).powi(d as i32 - 1) * n as f64 <= EXACT_WORK_LIMIT
}

/// Exact if affordable, bounds otherwise.
pub fn star_discrepancy(points: &[Vec<f64>], seed: u64) -> Discrepancy {
    let d = points.first().map_or(1, Vec::len);
    if exact_is_affordable(points.len(), d) {
        Discrepancy::Exact(star_discrepancy_exact(points))
    } else {
        let (lower, upper) = star_discrepancy_bounds(points, seed);
        Discrepancy::Bounds { lower, upper }
    }
}

/// Candidate corner coordinates per dimension: the point coordinates and 1, ascending.
fn critical_coordinates(points: &[Vec<f64>], d: usize) -> Vec<Vec<f64>> {
    (0..d)
        .map(|j| {
            let mut c: Vec<f64> = points.iter().map(|p| p[j]).collect();
            c.push(1.0);
            c.sort_by(f64::total_cmp);
            c.dedup();
            c
        })
        .collect()
}

/// Local discrepancy at the corner (open and closed counts): max(vol − open/n, closed/n − vol).
fn local(vol: f64, open: usize, closed: usize, n: f64) -> f64 {
    (vol - open as f64 / n).max(closed as f64 / n - vol)
}

pub fn star_discrepancy_exact(points: &[Vec<f64>]) -> f64 {
    let n = points.len();
    if n == 0 {
        return 1.0;
    }
    let d = points[0].len();
    let grid = critical_coordinates(points, d);
    // Points in ascending order of the last coordinate: filtering keeps that order, so the
    // final sweep needs no sort.
    let mut order: Vec<usize> = (0..n).collect();
    order.sort_by(|&a, &b| points[a][d - 1].total_cmp(&points[b][d - 1]));
    // A search's lower bound lets the enumeration skip boxes that cannot beat it.
    let (start, _) = search_lower_bound(points, &grid, 0, 8);
    let best = std::sync::atomic::AtomicU64::new(start.to_bits());
    let ctx = Context {
        points,
        grid: &grid,
        n: n as f64,
        best: &best,
    };
    grid[0].par_iter().for_each(|&c0| {
        let closed: Vec<usize> = order
            .iter()
            .copied()
            .filter(|&i| points[i][0] <= c0)
            .collect();
        let open: Vec<usize> = order
            .iter()
            .copied()
            .filter(|&i| points[i][0] < c0)
            .collect();
        let found = ctx.recurse(1, c0, &closed, &open);
        best.fetch_max(found.to_bits(), std::sync::atomic::Ordering::Relaxed);
    });
    f64::from_bits(best.into_inner())
}

struct Context<'a> {
    points: &'a [Vec<f64>],
    grid: &'a [Vec<f64>],
    n: f64,
    /// Best value found by any thread, as f64 bits (non-negative floats order like their bits).
    best: &'a std::sync::atomic::AtomicU64,
}

impl Context<'_> {
    fn best(&self) -> f64 {
        f64::from_bits(self.best.load(std::sync::atomic::Ordering::Relaxed))
    }

    /// The largest local discrepancy of boxes that extend the corner chosen so far.
    fn recurse(&self, dim: usize, vol: f64, closed: &[usize], open: &[usize]) -> f64 {
        let d = self.grid.len();
        if dim == d {
            return local(vol, open.len(), closed.len(), self.n);
        }
        // Deeper corners only shrink the volume and the counts, so no box below here beats
        // max(vol, closed/n); an empty box is best completed with coordinates 1.
        if vol.max(closed.len() as f64 / self.n) <= self.best() {
            return 0.0;
        }
        if closed.is_empty() {
            return vol;
        }
        if dim == d - 1 {
            let (mut ci, mut oi) = (0, 0);
            let mut worst = 0.0f64;
            for &c in &self.grid[dim] {
                while ci < closed.len() && self.points[closed[ci]][dim] <= c {
                    ci += 1;
                }
                while oi < open.len() && self.points[open[oi]][dim] < c {
                    oi += 1;
                }
                worst = worst.max(local(vol * c, oi, ci, self.n));
            }
            return worst;
        }
        let mut worst = 0.0f64;
        let mut closed_c = Vec::with_capacity(closed.len());
        let mut open_c = Vec::with_capacity(open.len());
        for &c in &self.grid[dim] {
            closed_c.clear();
            open_c.clear();
            closed_c.extend(closed.iter().copied().filter(|&i| self.points[i][dim] <= c));
            open_c.extend(open.iter().copied().filter(|&i| self.points[i][dim] < c));
            worst = worst.max(self.recurse(dim + 1, vol * c, &closed_c, &open_c));
            if worst > self.best() {
                self.best
                    .fetch_max(worst.to_bits(), std::sync::atomic::Ordering::Relaxed);
            }
        }
        worst
    }
}

fn local_at(points: &[Vec<f64>], corner: &[f64]) -> f64 {
    let n = points.len() as f64;
    let vol: f64 = corner.iter().product();
    let closed = points
        .iter()
        .filter(|p| p.iter().zip(corner).all(|(x, c)| x <= c))
        .count();
    let open = points
        .iter()
        .filter(|p| p.iter().zip(corner).all(|(x, c)| x < c))
        .count();
    local(vol, open, closed, n)
}

/// (lower, upper) bounds on D*. Lower: the best of random critical boxes improved by
/// coordinate-wise local search (a simplified threshold-accepting search after Gnewuch,
/// Wahlström & Winzen 2012). Upper: any box lies between two corners of an m^d grid, so
/// D* ≤ max over grid cells of max(vol(upper) − #(lower)/n, #(upper)/n − vol(lower)).
pub fn star_discrepancy_bounds(points: &[Vec<f64>], seed: u64) -> (f64, f64) {
    let d = points[0].len();
    let grid = critical_coordinates(points, d);
    let (lower, _) = search_lower_bound(points, &grid, seed, 64);
    (lower, grid_upper_bound(points, d))
}

/// Best local discrepancy found from `starts` random critical corners, each improved by
/// coordinate-wise moves while that helps; returns (value, evaluations).
fn search_lower_bound(
    points: &[Vec<f64>],
    grid: &[Vec<f64>],
    seed: u64,
    starts: usize,
) -> (f64, usize) {
    let d = grid.len();
    let mut rng = Pcg32::new(seed, 0xd15c);
    let mut lower = 0.0f64;
    let mut evaluations = 0;
    for _ in 0..starts {
        let mut idx: Vec<usize> = grid
            .iter()
            .map(|g| rng.below(g.len() as u32) as usize)
            .collect();
        let mut best = local_at(
            points,
            &idx.iter().zip(grid).map(|(&i, g)| g[i]).collect::<Vec<_>>(),
        );
        let mut improved = true;
        while improved {
            improved = false;
            for j in 0..d {
                for step in [-8i64, -3, -1, 1, 3, 8] {
                    let k = idx[j] as i64 + step;
                    if k < 0 || k as usize >= grid[j].len() {
                        continue;
                    }
                    let old = idx[j];
                    idx[j] = k as usize;
                    let corner: Vec<f64> = idx.iter().zip(grid).map(|(&i, g)| g[i]).collect();
                    let v = local_at(points, &corner);
                    evaluations += 1;
                    if v > best {
                        best = v;
                        improved = true;
                    } else {
                        idx[j] = old;
                    }
                }
            }
        }
        lower = lower.max(best);
    }
    (lower, evaluations)
}

/// The bracketing upper bound on an m^d grid, m chosen so the grid has about 2^22 cells.
fn grid_upper_bound(points: &[Vec<f64>], d: usize) -> f64 {
    let m = ((1u64 << 22) as f64).powf(1.0 / d as f64).floor().max(2.0) as usize;
    let n = points.len() as f64;
    let cells = m.pow(d as u32);
    // Histogram of points per cell, then a d-dimensional inclusive prefix sum: counts of
    // points with every coordinate below the cell's upper corner.
    let mut count = vec![0u32; cells];
    for p in points {
        let mut index = 0;
        for j in (0..d).rev() {
            // Cells are (k/m, (k+1)/m], so a point on a grid line counts for the cell below.
            let k = ((p[j] * m as f64).ceil() as usize)
                .saturating_sub(1)
                .min(m - 1);
            index = index * m + k;
        }
        count[index] += 1;
    }
    let mut stride = 1;
    for _ in 0..d {
        for i in 0..cells {
            if (i / stride) % m != 0 {
                count[i] += count[i - stride];
            }
        }
        stride *= m;
    }
    // For cell c with corners lo = c/m and hi = (c+1)/m: boxes [0, b) with lo < b ≤ hi
    // hold at least the points below lo (the prefix up to c − 1 in every coordinate) and at
    // most those below hi (prefix up to c).
    let mut worst = 0.0f64;
    for i in 0..cells {
        let mut digits = vec![0usize; d];
        let mut r = i;
        for digit in digits.iter_mut() {
            *digit = r % m;
            r /= m;
        }
        let vol_hi: f64 = digits.iter().map(|&k| (k + 1) as f64 / m as f64).product();
        let vol_lo: f64 = digits.iter().map(|&k| k as f64 / m as f64).product();
        let upper_count = count[i] as f64;
        let lower_count = if digits.iter().all(|&k| k > 0) {
            let mut j = 0;
            for &k in digits.iter().rev() {
                j = j * m + (k - 1);
            }
            count[j] as f64
        } else {
            0.0
        };
        worst = worst.max((vol_hi - lower_count / n).max(upper_count / n - vol_lo));
    }
    worst.min(1.0)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn centred_1d_points_have_discrepancy_one_over_2n() {
        for n in [1usize, 4, 10] {
            let points: Vec<Vec<f64>> = (0..n)
                .map(|i| vec![(2 * i + 1) as f64 / (2 * n) as f64])
                .collect();
            let d = star_discrepancy_exact(&points);
            assert!((d - 1.0 / (2 * n) as f64).abs() < 1e-12, "n = {n}: {d}");
        }
    }

    #[test]
    fn one_centred_2d_point_has_discrepancy_three_quarters() {
        assert!((star_discrepancy_exact(&[vec![0.5, 0.5]]) - 0.75).abs() < 1e-12);
    }

    #[test]
    fn bounds_bracket_the_exact_value() {
        let mut rng = Pcg32::new(3, 3);
        let points: Vec<Vec<f64>> = (0..40)
            .map(|_| (0..3).map(|_| rng.next_f64()).collect())
            .collect();
        let exact = star_discrepancy_exact(&points);
        let (lower, upper) = star_discrepancy_bounds(&points, 1);
        assert!(
            lower <= exact + 1e-12 && exact <= upper + 1e-12,
            "{lower} ≤ {exact} ≤ {upper}"
        );
        assert!(
            lower > 0.7 * exact,
            "the search finds most of it: {lower} vs {exact}"
        );
    }

    #[test]
    fn exact_matches_brute_force_on_small_sets() {
        let mut rng = Pcg32::new(5, 5);
        let points: Vec<Vec<f64>> = (0..9)
            .map(|_| (0..3).map(|_| rng.next_f64()).collect())
            .collect();
        let grid = critical_coordinates(&points, 3);
        let mut brute = 0.0f64;
        for &a in &grid[0] {
            for &b in &grid[1] {
                for &c in &grid[2] {
                    brute = brute.max(local_at(&points, &[a, b, c]));
                }
            }
        }
        assert!((star_discrepancy_exact(&points) - brute).abs() < 1e-12);
    }
}
