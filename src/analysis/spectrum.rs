//! Frequency analysis of sampling patterns (study §3.6): the periodogram of a 2-D
//! projection, its radially averaged power and anisotropy (Ulichney).
//!
//! P(f) = |Σ_k e^(−2πi f·p_k)|² / n for integer frequency vectors f, points p_k in [0, 1)²;
//! white noise has P ≈ 1 everywhere. Radial power averages P over rings |f| ∈ [r − ½, r + ½);
//! anisotropy is the ring's variance over its squared mean in dB: about 0 dB when a ring
//! varies like white noise's, well above for directional structure.

use rayon::prelude::*;

/// The periodogram on the (2F + 1)² integer frequencies −F … F, row-major (fy, fx).
pub fn periodogram(points: &[[f64; 2]], max_frequency: i64) -> Vec<f64> {
    let side = 2 * max_frequency + 1;
    let n = points.len() as f64;
    (0..side * side)
        .into_par_iter()
        .map(|i| {
            let fx = (i % side - max_frequency) as f64;
            let fy = (i / side - max_frequency) as f64;
            let (mut re, mut im) = (0.0, 0.0);
            for p in points {
                let phase = -2.0 * std::f64::consts::PI * (fx * p[0] + fy * p[1]);
                re += phase.cos();
                im += phase.sin();
            }
            (re * re + im * im) / n
        })
        .collect()
}

/// One ring of the radial statistics.
#[derive(Debug, Clone, Copy)]
pub struct Ring {
    pub radius: f64,
    pub mean_power: f64,
    pub anisotropy_db: f64,
}

/// Radial mean power and anisotropy for rings r = 1 … F (the DC term is left out).
pub fn radial_statistics(power: &[f64], max_frequency: i64) -> Vec<Ring> {
    let side = 2 * max_frequency + 1;
    let mut rings: Vec<Vec<f64>> = vec![Vec::new(); max_frequency as usize + 1];
    for (i, &p) in power.iter().enumerate() {
        let fx = (i as i64 % side - max_frequency) as f64;
        let fy = (i as i64 / side - max_frequency) as f64;
        let r = (fx * fx + fy * fy).sqrt().round() as usize;
        if r >= 1 && r <= max_frequency as usize {
            rings[r].push(p);
        }
    }
    rings
        .iter()
        .enumerate()
        .skip(1)
        .map(|(r, values)| {
            let n = values.len() as f64;
            let mean = values.iter().sum::<f64>() / n;
            let var = values.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (n - 1.0).max(1.0);
            Ring {
                radius: r as f64,
                mean_power: mean,
                anisotropy_db: 10.0 * (var / (mean * mean)).log10(),
            }
        })
        .collect()
}
