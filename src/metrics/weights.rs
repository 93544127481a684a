//! BPMSE band weights (study §6.7): CSF-derived, evolved, or user-given; and fitting them to
//! perceptual scores.

use std::path::Path;

use super::bpmse::{BANDS, BandErrors, ColourMode, SIGMAS, band_errors};
use crate::analysis::stats::spearman;
use crate::error::{Error, Result};
use crate::image_io::read_image;
use crate::sampling::Pcg32;

/// Viewing distance of the study: 30 pixels per degree (a 72 dpi monitor at arm's length).
pub const DEFAULT_PPD: f64 = 30.0;
/// CSF peak parameter f0 the study fitted, in cycles per degree.
pub const DEFAULT_F0: f64 = 3.38;
/// Table 6.3, "Evolved weights".
pub const EVOLVED: [f64; BANDS] = [0.000223, 0.0552, 0.0636, 0.154, 0.00884, 0.718];

/// CSF weights: w_k ∝ (f/f0)·e^(−f/f0) at f = ppd / (2σ_{k+1}), normalised to sum 1.
pub fn csf_weights(ppd: f64, f0: f64) -> [f64; BANDS] {
    let mut w = [0.0; BANDS];
    for (k, wk) in w.iter_mut().enumerate() {
        let f = ppd / (2.0 * SIGMAS[k + 1]);
        *wk = (f / f0) * (-f / f0).exp();
    }
    normalised(w)
}

fn normalised(mut w: [f64; BANDS]) -> [f64; BANDS] {
    let sum: f64 = w.iter().sum();
    if sum > 0.0 {
        w.iter_mut().for_each(|x| *x /= sum);
    }
    w
}

/// Weights by name (`csf`, `evolved`) or as six comma-separated numbers.
pub fn parse_weights(text: &str) -> Result<[f64; BANDS]> {
    match text {
        "csf" => return Ok(csf_weights(DEFAULT_PPD, DEFAULT_F0)),
        "evolved" => return Ok(EVOLVED),
        _ => {}
    }
    let values: Vec<f64> = text
        .split(',')
        .map(|v| v.trim().parse::<f64>())
        .collect::<std::result::Result<_, _>>()
        .map_err(|_| weights_error(text))?;
    let w: [f64; BANDS] = values.try_into().map_err(|_| weights_error(text))?;
    if w.iter().any(|v| !v.is_finite() || *v < 0.0) {
        return Err(weights_error(text));
    }
    Ok(w)
}

fn weights_error(text: &str) -> Error {
    Error::bad_input(format!(
        "'{text}' are not band weights: expected csf, evolved, or six non-negative numbers W1,…,W6"
    ))
}

/// One scored image pair for fitting: its band errors and one or two perceptual scores.
#[derive(Debug, Clone)]
pub struct ScoredPair {
    pub bands: BandErrors,
    pub score: f64,
    pub second_score: Option<f64>,
}

/// The study's fitness: 5·|ρ_s| against the main score plus |ρ_s| against the second.
pub fn fitness(pairs: &[ScoredPair], weights: &[f64; BANDS]) -> f64 {
    let values: Vec<f64> = pairs.iter().map(|p| p.bands.weighted(weights)).collect();
    let main: Vec<f64> = pairs.iter().map(|p| p.score).collect();
    let mut f = 5.0 * spearman(&values, &main).abs();
    if pairs.iter().all(|p| p.second_score.is_some()) {
        let second: Vec<f64> = pairs.iter().filter_map(|p| p.second_score).collect();
        f += spearman(&values, &second).abs();
    }
    f
}

/// |ρ_s| against the main score.
pub fn main_correlation(pairs: &[ScoredPair], weights: &[f64; BANDS]) -> f64 {
    let values: Vec<f64> = pairs.iter().map(|p| p.bands.weighted(weights)).collect();
    let main: Vec<f64> = pairs.iter().map(|p| p.score).collect();
    spearman(&values, &main).abs()
}

/// Grid search of f0 over `range` (inclusive) by `step`, as the study did (3.0–5.0, 0.01).
pub fn fit_f0(pairs: &[ScoredPair], ppd: f64, range: (f64, f64), step: f64) -> (f64, f64) {
    let steps = ((range.1 - range.0) / step).round() as usize;
    (0..=steps)
        .map(|i| range.0 + i as f64 * step)
        .map(|f0| (f0, fitness(pairs, &csf_weights(ppd, f0))))
        .fold((range.0, f64::NEG_INFINITY), |best, c| {
            if c.1 > best.1 { c } else { best }
        })
}

/// Hill climbing (study §6.7): perturb all weights at once by a step size that varies
/// between iterations, keep the change if the fitness improves.
pub fn evolve(
    pairs: &[ScoredPair],
    start: [f64; BANDS],
    iterations: u32,
    seed: u64,
) -> ([f64; BANDS], f64) {
    let mut rng = Pcg32::new(seed, 0x5eed);
    let mut best = start;
    let mut best_fitness = fitness(pairs, &best);
    for _ in 0..iterations {
        // Step sizes from 0.1 % to 30 % of the weights' total, log-uniform.
        let scale = 10f64.powf(-3.0 + 2.5 * rng.next_f64());
        let mut candidate = best;
        for w in &mut candidate {
            *w = (*w + scale * (2.0 * rng.next_f64() - 1.0)).max(0.0);
        }
        let candidate = normalised(candidate);
        let f = fitness(pairs, &candidate);
        if f > best_fitness {
            best = candidate;
            best_fitness = f;
        }
    }
    (best, best_fitness)
}

/// Reads a score file of `ref,test,score[,score2]` rows (image paths relative to the file; a
/// first row that does not parse is a header) and computes each pair's mono band errors.
pub fn read_scored_pairs(csv: &Path) -> Result<Vec<ScoredPair>> {
    let text = std::fs::read_to_string(csv).map_err(|e| Error::io(csv, e))?;
    let base = csv.parent().unwrap_or(Path::new("."));
    let mut pairs = Vec::new();
    for (line_no, line) in text.lines().enumerate() {
        let fields: Vec<&str> = line.split(',').map(str::trim).collect();
        if line.trim().is_empty() {
            continue;
        }
        let score = fields.get(2).and_then(|s| s.parse::<f64>().ok());
        let Some(score) = score else {
            if line_no == 0 {
                continue;
            }
            return Err(Error::bad_input(format!(
                "{}:{}: expected ref,test,score[,score2], got '{line}'",
                csv.display(),
                line_no + 1
            )));
        };
        let second_score = match fields.get(3) {
            Some(s) => Some(s.parse::<f64>().map_err(|_| {
                Error::bad_input(format!(
                    "{}:{}: score2 '{s}' is not a number",
                    csv.display(),
                    line_no + 1
                ))
            })?),
            None => None,
        };
        if let Some(bad) = [Some(score), second_score]
            .into_iter()
            .flatten()
            .find(|v| !v.is_finite())
        {
            return Err(Error::bad_input(format!(
                "{}:{}: score {bad} is not a finite number",
                csv.display(),
                line_no + 1
            )));
        }
        let reference = read_image(&base.join(fields[0]))?;
        let test = read_image(&base.join(fields[1]))?;
        let bands = band_errors(&reference, &test, ColourMode::Mono)
            .map_err(|e| Error::bad_input(format!("{}:{}: {e}", csv.display(), line_no + 1)))?;
        pairs.push(ScoredPair {
            bands,
            score,
            second_score,
        });
    }
    Ok(pairs)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn csf_weights_reproduce_table_6_3() {
        let table = [0.00104, 0.0441, 0.203, 0.308, 0.268, 0.177];
        let w = csf_weights(DEFAULT_PPD, DEFAULT_F0);
        for (k, (ours, theirs)) in w.iter().zip(table).enumerate() {
            // The study rounded to three significant digits.
            assert!(
                (ours - theirs).abs() <= 0.005 * theirs,
                "band {}: {ours:.5} vs {theirs}",
                k + 1
            );
        }
    }

    #[test]
    fn weights_parse_names_and_lists() {
        assert_eq!(parse_weights("evolved").expect("named"), EVOLVED);
        assert_eq!(
            parse_weights("1, 0, 0, 0, 0, 2").expect("list"),
            [1.0, 0.0, 0.0, 0.0, 0.0, 2.0]
        );
        assert!(parse_weights("1,2,3").is_err());
        assert!(parse_weights("1,2,3,4,5,-6").is_err());
    }
}
