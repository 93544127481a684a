//! The sampling-laboratory commands of the CLI: `samples`, `discrepancy`, `spectrum`.

use std::path::PathBuf;
use std::time::Instant;

use anyhow::{Context, Result, bail};

use strata::Error;
use strata::analysis::discrepancy::{Discrepancy, tile_discrepancies};
use strata::analysis::patterns::{self, region_samples, unit_coordinates};
use strata::analysis::spectrum;
use strata::image_io::write_atomically;
use strata::sampling::{SampleSource, SamplerKind};

use crate::progress_bar::TerminalProgress;

/// Most samples one `samples` export or `spectrum` analyses (16 M: a CSV of ≈ 1 GB).
const MAX_EXPORT_SAMPLES: u64 = 1 << 24;
/// Highest `spectrum --max-frequency` and most frequency–point terms (minutes at worst).
const MAX_FREQUENCY: i64 = 1024;
const MAX_SPECTRUM_WORK: u64 = 20_000_000_000;

fn source(sampler: &str, spp: u32, seed: u32) -> Result<(SamplerKind, SampleSource)> {
    let kind: SamplerKind = sampler.parse()?;
    crate::check_spp_flag(spp)?;
    Ok((
        kind,
        SampleSource::new(kind, spp, seed, &TerminalProgress::new())?,
    ))
}

#[derive(clap::Args)]
pub struct SamplesArgs {
    #[arg(long)]
    sampler: String,
    #[arg(long)]
    spp: u32,
    /// Region of pixels to export, WxH from pixel (0, 0).
    #[arg(long, default_value = "4x4")]
    pixels: String,
    #[arg(long, default_value_t = 0)]
    seed: u32,
    /// Export u, v in the unit square, before the concentric map to the lens disk.
    #[arg(long)]
    square: bool,
    /// CSV output: px,py,i,x,y,t,u,v with x, y absolute pixel coordinates.
    #[arg(short, long)]
    output: Option<PathBuf>,
    /// Also draw the 10 two-dimensional projections of the region's samples.
    #[arg(long)]
    plot: Option<PathBuf>,
}

pub fn samples(args: &SamplesArgs) -> Result<()> {
    let outputs: Vec<&std::path::Path> = [args.output.as_deref(), args.plot.as_deref()]
        .into_iter()
        .flatten()
        .collect();
    strata::image_io::check_outputs(&[], &outputs)?;
    let size = strata::parse_size("--pixels", &args.pixels)?;
    let count = size[0] as u64 * size[1] as u64 * args.spp as u64;
    if count > MAX_EXPORT_SAMPLES {
        return Err(Error::Limits(format!(
            "--pixels {} at --spp {}: {count} samples; at most {MAX_EXPORT_SAMPLES} in one export",
            args.pixels, args.spp
        ))
        .into());
    }
    let (kind, source) = source(&args.sampler, args.spp, args.seed)?;
    let samples = region_samples(&source, args.spp, [0, 0], size);
    if args.output.is_none() && args.plot.is_none() {
        bail!("nothing to write: give -o samples.csv and/or --plot figure.png");
    }
    if let Some(path) = &args.output {
        let csv = patterns::samples_csv(&samples, args.square);
        write_atomically(path, |tmp| {
            std::fs::write(tmp, &csv).map_err(|e| Error::io(tmp, e))
        })?;
    }
    if let Some(path) = &args.plot {
        let points: Vec<[f64; 5]> = samples
            .iter()
            .map(|s| unit_coordinates(s, [0, 0], size))
            .collect();
        let title = format!(
            "{kind} {} spp, {}x{} pixels, seed {}",
            args.spp, size[0], size[1], args.seed
        );
        patterns::projection_figure(&points, &title, 220).write_png(path)?;
    }
    Ok(())
}

#[derive(clap::Args)]
pub struct DiscrepancyArgs {
    #[arg(long)]
    sampler: String,
    #[arg(long)]
    spp: u32,
    /// Tile width K in pixels: the samples of K×K pixels, x, y normalised over the tile.
    #[arg(long, default_value_t = 2)]
    tile: u32,
    /// Number of tiles averaged, spread over the pattern.
    #[arg(long, default_value_t = 9)]
    tiles: u32,
    #[arg(long, default_value_t = 0)]
    seed: u32,
}

pub fn discrepancy(args: &DiscrepancyArgs) -> Result<()> {
    strata::analysis::discrepancy::check_tiles(args.spp, args.tile, args.tiles)
        .with_context(|| format!("--tile {} --tiles {}", args.tile, args.tiles))?;
    let (kind, source) = source(&args.sampler, args.spp, args.seed)?;
    let start = Instant::now();
    let values = tile_discrepancies(
        &source,
        args.spp,
        args.tile,
        args.tiles,
        &TerminalProgress::new(),
    );
    let n = args.tile * args.tile * args.spp;
    let ms = start.elapsed().as_secs_f64() * 1e3;
    let exact: Vec<f64> = values
        .iter()
        .filter_map(|v| match v {
            Discrepancy::Exact(d) => Some(*d),
            _ => None,
        })
        .collect();
    if exact.len() == values.len() {
        let mean = exact.iter().sum::<f64>() / exact.len() as f64;
        println!(
            "{kind} {} spp, {}x{} tiles ({n} points, 5-D): exact star discrepancy {mean:.6} (mean of {}; min {:.6}, max {:.6}) in {ms:.0} ms",
            args.spp,
            args.tile,
            args.tile,
            values.len(),
            exact.iter().copied().fold(f64::INFINITY, f64::min),
            exact.iter().copied().fold(0.0, f64::max),
        );
    } else {
        let (mut lo, mut hi) = (0.0, 0.0);
        for v in &values {
            if let Discrepancy::Bounds { lower, upper } = v {
                lo += lower;
                hi += upper;
            }
        }
        let count = values.len() as f64;
        println!(
            "{kind} {} spp, {}x{} tiles ({n} points, 5-D): too many points for the exact algorithm; \
             bounds averaged over {} tiles: lower (search) {:.6}, upper (grid bracketing) {:.6}, in {ms:.0} ms",
            args.spp,
            args.tile,
            args.tile,
            values.len(),
            lo / count,
            hi / count
        );
    }
    Ok(())
}

#[derive(clap::Args)]
pub struct SpectrumArgs {
    #[arg(long)]
    sampler: String,
    #[arg(long)]
    spp: u32,
    /// The 2-D projection: two of x, y, t, u, v.
    #[arg(long, default_value = "x,y")]
    dims: String,
    /// Square region of pixels whose samples are analysed.
    #[arg(long, default_value_t = 16)]
    pixels: u32,
    /// Highest integer frequency per axis (cycles over the region).
    #[arg(long, default_value_t = 64)]
    max_frequency: i64,
    #[arg(long, default_value_t = 0)]
    seed: u32,
    /// PNG figure; the radial statistics go to the same name with .csv.
    #[arg(short, long)]
    output: PathBuf,
}

pub fn spectrum(args: &SpectrumArgs) -> Result<()> {
    // The figure goes to -o and the radial statistics beside it as .csv: two files.
    let csv_out = args.output.with_extension("csv");
    strata::image_io::check_outputs(&[], &[&args.output, &csv_out])?;
    let dims: Vec<usize> = args
        .dims
        .split(',')
        .map(|d| patterns::dimension_index(d.trim()))
        .collect::<Option<_>>()
        .filter(|d: &Vec<usize>| d.len() == 2 && d[0] != d[1])
        .with_context(|| {
            format!(
                "--dims {}: expected two different names of x, y, t, u, v",
                args.dims
            )
        })?;
    if args.pixels == 0 || args.max_frequency < 1 {
        bail!("--pixels and --max-frequency must be ≥ 1");
    }
    // The periodogram evaluates (2F + 1)² frequencies for every point.
    let points = args.pixels as u64 * args.pixels as u64 * args.spp as u64;
    let side = 2 * args.max_frequency.unsigned_abs() + 1;
    let work = side.saturating_mul(side).saturating_mul(points);
    if args.max_frequency > MAX_FREQUENCY || points > MAX_EXPORT_SAMPLES || work > MAX_SPECTRUM_WORK
    {
        return Err(Error::Limits(format!(
            "--max-frequency {} over {}×{} pixels at {} spp: {work} frequency–point terms; at most frequency {MAX_FREQUENCY} and {MAX_SPECTRUM_WORK:.0e} terms",
            args.max_frequency, args.pixels, args.pixels, args.spp
        ))
        .into());
    }
    let (kind, source) = source(&args.sampler, args.spp, args.seed)?;
    let size = [args.pixels, args.pixels];
    let points: Vec<[f64; 2]> = region_samples(&source, args.spp, [0, 0], size)
        .iter()
        .map(|s| {
            let u = unit_coordinates(s, [0, 0], size);
            [u[dims[0]], u[dims[1]]]
        })
        .collect();
    let power = spectrum::periodogram(&points, args.max_frequency);
    let rings = spectrum::radial_statistics(&power, args.max_frequency);
    let title = format!(
        "{kind} {} spp, dims {}, {}x{} pixels",
        args.spp, args.dims, args.pixels, args.pixels
    );
    patterns::spectrum_figure(&power, args.max_frequency, &rings, &title)
        .write_png(&args.output)?;
    let mut csv = String::from("radius,mean_power,anisotropy_db\n");
    for r in &rings {
        csv += &format!("{},{},{}\n", r.radius, r.mean_power, r.anisotropy_db);
    }
    let csv_path = args.output.with_extension("csv");
    write_atomically(&csv_path, |tmp| {
        std::fs::write(tmp, &csv).map_err(|e| Error::io(tmp, e))
    })?;
    Ok(())
}
