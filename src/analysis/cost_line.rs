//! What a frame costs against its sample count: the line `fixed + per_sample · spp` that
//! meets every measured point within the smallest relative error (a minimax, or Chebyshev,
//! fit in relative terms), which is how `strata bench` reports whether time grows linearly
//! with spp and what a frame costs before its first sample.

/// A fitted cost line and how well it meets the points it was fitted to.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CostLine {
    /// Time of a frame of no samples (ms): setup, binning, passes' launches, readback.
    pub fixed_ms: f64,
    /// Time per sample per pixel (ms per spp).
    pub per_spp_ms: f64,
    /// The largest `|line(spp) − time| / time` over the points.
    pub max_relative_error: f64,
}

impl CostLine {
    /// The line's time at `spp`.
    pub fn at(&self, spp: f64) -> f64 {
        self.fixed_ms + self.per_spp_ms * spp
    }

    /// The fixed part as a fraction of the line's frame at `spp`.
    pub fn fixed_fraction(&self, spp: f64) -> f64 {
        self.fixed_ms / self.at(spp)
    }
}

/// The line through `(spp, ms)` points that minimises the largest relative error, with a
/// fixed part ≥ 0; `None` for fewer than two distinct sample counts or a time that is not
/// positive and finite.
///
/// The largest relative error is a convex function of (fixed, per-spp), so nested ternary
/// searches find its minimum: for each fixed part the best slope, and over fixed parts the
/// best of those.
pub fn fit_cost_line(points: &[(f64, f64)]) -> Option<CostLine> {
    if points
        .iter()
        .any(|&(s, t)| !(s.is_finite() && s > 0.0 && t.is_finite() && t > 0.0))
    {
        return None;
    }
    let first = points.first()?.0;
    if points.iter().all(|&(s, _)| s == first) {
        return None;
    }
    let error = |fixed: f64, slope: f64| {
        points
            .iter()
            .map(|&(s, t)| ((fixed + slope * s) - t).abs() / t)
            .fold(0.0, f64::max)
    };
    let t_max = points.iter().map(|p| p.1).fold(0.0, f64::max);
    let s_min = points.iter().map(|p| p.0).fold(f64::INFINITY, f64::min);
    let best_slope = |fixed: f64| minimise(0.0, t_max / s_min, |slope| error(fixed, slope));
    let fixed = minimise(0.0, t_max, |fixed| error(fixed, best_slope(fixed)));
    let per_spp = best_slope(fixed);
    Some(CostLine {
        fixed_ms: fixed,
        per_spp_ms: per_spp,
        max_relative_error: error(fixed, per_spp),
    })
}

/// The minimiser of a convex `f` on [lo, hi], by ternary search to ≈ 1e-12 of the range.
fn minimise(mut lo: f64, mut hi: f64, f: impl Fn(f64) -> f64) -> f64 {
    for _ in 0..80 {
        let a = lo + (hi - lo) / 3.0;
        let b = hi - (hi - lo) / 3.0;
        if f(a) < f(b) {
            hi = b;
        } else {
            lo = a;
        }
    }
    0.5 * (lo + hi)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn points_on_a_line_give_that_line_exactly() {
        let points: Vec<(f64, f64)> = [1.0, 2.0, 4.0, 16.0, 256.0]
            .iter()
            .map(|&s| (s, 12.5 + 3.25 * s))
            .collect();
        let line = fit_cost_line(&points).expect("a line");
        assert!((line.fixed_ms - 12.5).abs() < 1e-6, "{line:?}");
        assert!((line.per_spp_ms - 3.25).abs() < 1e-6, "{line:?}");
        assert!(line.max_relative_error < 1e-7, "{line:?}");
        assert!((line.fixed_fraction(16.0) - 12.5 / 64.5).abs() < 1e-7);
    }

    #[test]
    fn the_fit_equalises_the_worst_relative_errors() {
        // Points no line meets: the fit must be as good as the best of a fine grid of
        // lines (and not much better, which would mean its error is misreported).
        let points = [(1.0, 1.0), (2.0, 1.5), (4.0, 2.0), (8.0, 4.5)];
        let line = fit_cost_line(&points).expect("a line");
        let error = |a: f64, b: f64| {
            points
                .iter()
                .map(|&(s, t): &(f64, f64)| (a + b * s - t).abs() / t)
                .fold(0.0, f64::max)
        };
        let mut grid_best = f64::INFINITY;
        for i in 0..=400 {
            for j in 0..=400 {
                grid_best = grid_best.min(error(i as f64 * 0.005, j as f64 * 0.0025));
            }
        }
        assert!(
            line.max_relative_error <= grid_best + 1e-9,
            "{line:?} {grid_best}"
        );
        assert!(
            line.max_relative_error > grid_best - 0.01,
            "{line:?} {grid_best}"
        );
        assert!((error(line.fixed_ms, line.per_spp_ms) - line.max_relative_error).abs() < 1e-12);
    }

    #[test]
    fn a_point_off_the_line_shows_in_the_error() {
        let mut points: Vec<(f64, f64)> = [1.0, 2.0, 4.0, 8.0, 16.0, 32.0]
            .iter()
            .map(|&s| (s, 10.0 + s))
            .collect();
        points[3].1 *= 1.5;
        let line = fit_cost_line(&points).expect("a line");
        assert!(line.max_relative_error > 0.05, "{line:?}");
    }

    #[test]
    fn degenerate_inputs_have_no_line() {
        assert_eq!(fit_cost_line(&[]), None);
        assert_eq!(fit_cost_line(&[(4.0, 3.0), (4.0, 5.0)]), None);
        assert_eq!(fit_cost_line(&[(1.0, 3.0), (2.0, 0.0)]), None);
        assert_eq!(fit_cost_line(&[(1.0, 3.0), (2.0, f64::NAN)]), None);
    }
}
