//! The metric commands of the CLI: `compare`, `weights`, `dither`.

use std::path::PathBuf;
use std::time::Instant;

use anyhow::{Context, Result, bail};

use strata::analysis::dither::{self, DitherMethod};
use strata::image_io::{self, read_image};
use strata::metrics::bpmse::{self, BANDS, ColourMode};
use strata::metrics::weights;
use strata::metrics::{Metric, PairMetrics, heatmap};

#[derive(clap::Args)]
pub struct CompareArgs {
    /// Reference image (EXR linear, or PNG sRGB).
    reference: PathBuf,
    /// Test image, same size.
    test: PathBuf,
    /// Metric: all, bpmse, mono-bpmse, mse, rmse, psnr, psqnr, ssim, mssim, msssim, flip.
    #[arg(long, default_value = "all")]
    metric: String,
    /// BPMSE band weights: csf, evolved, or W1,…,W6.
    #[arg(long, default_value = "csf")]
    weights: String,
    /// Use luminance only for BPMSE (same as --metric mono-bpmse).
    #[arg(long)]
    mono: bool,
    /// Write the per-pixel weighted band error: PNG with a colour bar, or EXR values.
    #[arg(long)]
    heatmap: Option<PathBuf>,
    /// Print JSON instead of a table.
    #[arg(long)]
    json: bool,
}

pub fn compare(args: &CompareArgs) -> Result<()> {
    if let Some(heatmap) = &args.heatmap {
        image_io::check_outputs(&[&args.reference, &args.test], &[heatmap])?;
    }
    let reference = read_image(&args.reference)?;
    let test = read_image(&args.test)?;
    bpmse::check_same_size(&reference, &test)
        .with_context(|| format!("{} vs {}", args.reference.display(), args.test.display()))?;
    let weights = weights::parse_weights(&args.weights).context("--weights")?;
    let mut metrics = Metric::parse_list(&args.metric)?;
    if args.mono {
        metrics
            .iter_mut()
            .filter(|m| **m == Metric::Bpmse)
            .for_each(|m| *m = Metric::MonoBpmse);
        metrics.dedup();
    }
    let mut results = serde_json::Map::new();
    let mut rows = Vec::new();
    let several = metrics.len() > 1;
    // Work several metrics share is done once, and timed with the first that needs it.
    let pair = PairMetrics::new(&reference, &test)?;
    for metric in metrics {
        let start = Instant::now();
        let value = pair.value(metric, &weights).and_then(|v| {
            if v.is_nan() {
                Err(strata::Error::bad_input(format!(
                    "{} is not defined for {}×{} images",
                    metric.name(),
                    reference.width,
                    reference.height
                )))
            } else {
                Ok(v)
            }
        });
        let ms = start.elapsed().as_secs_f64() * 1e3;
        let value = match value {
            Ok(v) => v,
            // With several metrics, one that does not apply is reported, not fatal.
            Err(e) if several => {
                results.insert(
                    metric.name().into(),
                    serde_json::json!({ "error": e.to_string() }),
                );
                rows.push((metric.name(), Err(e.to_string()), ms));
                continue;
            }
            Err(e) => return Err(e.into()),
        };
        // JSON has no infinity: PSNR of identical images is written as the string "inf".
        let json_value = if value.is_finite() {
            serde_json::json!(value)
        } else {
            serde_json::json!(if value > 0.0 { "inf" } else { "-inf" })
        };
        results.insert(
            metric.name().into(),
            serde_json::json!({ "value": json_value, "ms": ms }),
        );
        rows.push((metric.name(), Ok(value), ms));
    }
    let mode = if args.mono {
        ColourMode::Mono
    } else {
        ColourMode::Rgb
    };
    let bands = pair.band_errors(mode)?;
    results.insert("frmse".into(), serde_json::json!(bands.0));
    results.insert("weights".into(), serde_json::json!(weights));
    if let Some(path) = &args.heatmap {
        let map = bpmse::heatmap(&reference, &test, &weights, mode)?;
        heatmap::write_heatmap(path, &map)?;
    }
    if args.json {
        println!("{}", serde_json::to_string_pretty(&results)?);
    } else {
        println!("{:<12} {:>14} {:>10}", "metric", "value", "time ms");
        for (name, value, ms) in rows {
            match value {
                Ok(value) => println!("{name:<12} {value:>14.6} {ms:>10.1}"),
                Err(why) => println!("{name:<12} {:>14} {ms:>10.1}  ({why})", "n/a"),
            }
        }
        if several {
            println!("(work metrics share is timed with the first that needs it)");
        }
        let list: Vec<String> = bands.0.iter().map(|e| format!("{e:.6}")).collect();
        println!("FRMSE per band (σ ½…16): {}", list.join(" "));
    }
    Ok(())
}

/// Bounds on `weights --fit` work: f0 grid points and hill-climbing steps.
const MAX_F0_STEPS: f64 = 1e5;
const MAX_ITERATIONS: u32 = 10_000_000;

#[derive(clap::Args)]
pub struct WeightsArgs {
    /// Print the CSF-derived weights for --ppd and --f0.
    #[arg(long, conflicts_with = "fit")]
    csf: bool,
    /// Fit f0 and evolve weights against a CSV of `ref,test,score[,score2]` rows
    /// (paths relative to the CSV).
    #[arg(long)]
    fit: Option<PathBuf>,
    #[arg(long, default_value_t = weights::DEFAULT_PPD)]
    ppd: f64,
    #[arg(long, default_value_t = weights::DEFAULT_F0)]
    f0: f64,
    /// f0 search range for --fit (cycles per degree).
    #[arg(long, num_args = 2, default_values_t = [3.0, 5.0])]
    f0_range: Vec<f64>,
    #[arg(long, default_value_t = 0.01)]
    f0_step: f64,
    /// Hill-climbing iterations after the f0 search.
    #[arg(long, default_value_t = 2000)]
    iterations: u32,
    #[arg(long, default_value_t = 0)]
    seed: u64,
}

fn format_weights(w: &[f64; BANDS]) -> String {
    w.iter()
        .map(|v| format!("{v:.3e}"))
        .collect::<Vec<_>>()
        .join(", ")
}

pub fn weights(args: &WeightsArgs) -> Result<()> {
    for (flag, v) in [("--ppd", args.ppd), ("--f0", args.f0)] {
        if !(v.is_finite() && v > 0.0) {
            bail!("{flag} {v}: must be a positive number");
        }
    }
    let Some(csv) = &args.fit else {
        let w = weights::csf_weights(args.ppd, args.f0);
        println!("CSF weights (ppd {}, f0 {}):", args.ppd, args.f0);
        for (k, v) in w.iter().enumerate() {
            println!(
                "  band {} (σ {} → {}): {v:.3}",
                k + 1,
                bpmse::SIGMAS[k],
                bpmse::SIGMAS[k + 1]
            );
        }
        return Ok(());
    };
    let (lo, hi) = (args.f0_range[0], args.f0_range[1]);
    let steps = (hi - lo) / args.f0_step;
    if !(lo > 0.0 && hi >= lo && hi.is_finite() && args.f0_step > 0.0 && steps <= MAX_F0_STEPS) {
        bail!(
            "--f0-range {lo} {hi} --f0-step {}: need 0 < lo ≤ hi, both finite, a positive step and at most {MAX_F0_STEPS} steps",
            args.f0_step
        );
    }
    if args.iterations > MAX_ITERATIONS {
        bail!("--iterations {}: at most {MAX_ITERATIONS}", args.iterations);
    }
    let pairs = weights::read_scored_pairs(csv)?;
    if pairs.len() < 3 {
        bail!(
            "{}: {} scored pairs; fitting needs at least 3",
            csv.display(),
            pairs.len()
        );
    }
    let default = weights::csf_weights(args.ppd, weights::DEFAULT_F0);
    let (f0, _) = weights::fit_f0(&pairs, args.ppd, (lo, hi), args.f0_step);
    let fitted = weights::csf_weights(args.ppd, f0);
    let (evolved, _) = weights::evolve(&pairs, fitted, args.iterations, args.seed);
    for (label, w) in [
        (format!("CSF f0 {}", weights::DEFAULT_F0), default),
        (format!("CSF fitted f0 {f0:.2}"), fitted),
        ("evolved".to_string(), evolved),
    ] {
        println!(
            "{label:<22} |ρ_s| {:.4}  fitness {:.4}  weights [{}]",
            weights::main_correlation(&pairs, &w),
            weights::fitness(&pairs, &w),
            format_weights(&w)
        );
    }
    Ok(())
}

#[derive(clap::Args)]
pub struct DitherArgs {
    /// Image to dither (EXR or PNG).
    image: PathBuf,
    /// Grey levels: n + 1 matches a render at n spp.
    #[arg(long)]
    levels: u32,
    /// ostromoukhov or floyd-steinberg.
    #[arg(long, default_value = "ostromoukhov")]
    method: String,
    /// Dither the transposed image (the study does this for horizontal gradients).
    #[arg(long)]
    transpose: bool,
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Output: .exr (linear levels) or .png.
    #[arg(short, long)]
    output: PathBuf,
}

pub fn dither(args: &DitherArgs) -> Result<()> {
    image_io::check_outputs(&[&args.image], &[&args.output])?;
    let method = match args.method.as_str() {
        "ostromoukhov" => DitherMethod::Ostromoukhov,
        "floyd-steinberg" => DitherMethod::FloydSteinberg,
        m => bail!("unknown dither method '{m}': choose ostromoukhov or floyd-steinberg"),
    };
    if args.levels < 2 {
        bail!("--levels {}: at least 2 grey levels", args.levels);
    }
    let image = read_image(&args.image)?;
    let result = if args.transpose {
        dither::transpose(&dither::dither(
            &dither::transpose(&image),
            args.levels,
            method,
            args.seed,
        ))
    } else {
        dither::dither(&image, args.levels, method, args.seed)
    };
    image_io::write_image(&args.output, &result)?;
    Ok(())
}
