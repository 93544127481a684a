//! The study report: `report.md` (tables, figures linked from `figures/`) and a
//! self-contained `report.html` (the same, figures inline as SVG, crops as PNG data).
//!
//! Every section is computed from the result rows and the cached references, so a merged
//! folder gives the same report as an unsharded one.

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::Path;

use crate::analysis::discrepancy::{Discrepancy, tile_discrepancies};
use crate::analysis::dither::{self, DitherMethod};
use crate::analysis::stats::{kendall_tau_b, normalise_per_scene, pearson, spearman};
use crate::error::{Error, Result};
use crate::image_io::write_atomically;
use crate::metrics::bpmse::{self, BandErrors, ColourMode};
use crate::metrics::weights::{self, ScoredPair};
use crate::progress::NoProgress;
use crate::sampling::{SampleSource, SamplerKind};

use super::figures::{Axes, Series, plot};
use super::{Manifest, Row, reference};

pub const HTML: &str = "report.html";
pub const MD: &str = "report.md";
pub const FIGURES: &str = "figures";
/// Eq. 6.1's stabilising constant C (BPMSE values are ≈ 1e-4 … 1e-1).
const NORMALISATION_C: f64 = 1e-6;
/// The Fig. 6.5 measurement: 9 tiles of each size, averaged.
const DISCREPANCY_TILES: u32 = 9;

/// Mean and the half-width of its 95 % confidence interval (Student's t); the half-width is
/// `None` for fewer than two values.
pub fn mean_ci(values: &[f64]) -> (f64, Option<f64>) {
    let n = values.len();
    let mean = values.iter().sum::<f64>() / n.max(1) as f64;
    if n < 2 {
        return (mean, None);
    }
    let var = values.iter().map(|v| (v - mean) * (v - mean)).sum::<f64>() / (n - 1) as f64;
    (mean, Some(student_t95(n - 1) * (var / n as f64).sqrt()))
}

/// Two-sided 95 % quantile of Student's t with `df` degrees of freedom.
fn student_t95(df: usize) -> f64 {
    const T: [f64; 30] = [
        12.706, 4.303, 3.182, 2.776, 2.571, 2.447, 2.365, 2.306, 2.262, 2.228, 2.201, 2.179, 2.160,
        2.145, 2.131, 2.120, 2.110, 2.101, 2.093, 2.086, 2.080, 2.074, 2.069, 2.064, 2.060, 2.056,
        2.052, 2.048, 2.045, 2.042,
    ];
    T.get(df.wrapping_sub(1)).copied().unwrap_or(1.96)
}

/// Mean BPMSE and time of one (scene, sampler, spp) over seeds.
#[derive(Debug, Clone)]
struct Point {
    spp: u32,
    bpmse: f64,
    ci: Option<f64>,
    time_ms: f64,
}

/// Where a curve first reaches `target`, interpolated log–log between the levels around it:
/// (spp, time ms), or `None` when it never does.
pub fn time_to_quality(points: &[(u32, f64, f64)], target: f64) -> Option<(f64, f64)> {
    let i = points.iter().position(|p| p.1 <= target)?;
    if i == 0 {
        return Some((points[0].0 as f64, points[0].2));
    }
    let (a, b) = (points[i - 1], points[i]);
    let f = if a.1 > b.1 {
        (a.1.ln() - target.ln()) / (a.1.ln() - b.1.ln())
    } else {
        1.0
    };
    let lerp = |x: f64, y: f64| (x.ln() + f * (y.ln() - x.ln())).exp();
    Some((lerp(a.0 as f64, b.0 as f64), lerp(a.2, b.2)))
}

/// Beyond the last level: the error's power law through the last two points, when it still
/// falls, and time growing in proportion to spp from the last level (sample work dominates
/// there; timings of cheap runs are too noisy for a slope). (spp, time ms).
pub fn extrapolate(points: &[(u32, f64, f64)], target: f64) -> Option<(f64, f64)> {
    let [.., a, b] = points else { return None };
    if !(b.0 > a.0 && b.1 < a.1 && b.1 > 0.0 && b.2 > 0.0) {
        return None;
    }
    let error_slope = (b.1 / a.1).ln() / (b.0 as f64 / a.0 as f64).ln();
    let spp = b.0 as f64 * (target / b.1).powf(1.0 / error_slope);
    Some((spp, b.2 * spp / b.0 as f64))
}

fn duration(ms: f64) -> String {
    if ms < 1000.0 {
        format!("{ms:.0} ms")
    } else if ms < 120_000.0 {
        format!("{:.1} s", ms * 1e-3)
    } else {
        format!("{:.0} min", ms / 60_000.0)
    }
}

struct Report<'a> {
    manifest: &'a Manifest,
    rows: &'a [Row],
    md: String,
    html: String,
    figures: Vec<(String, String)>,
}

impl Report<'_> {
    fn heading(&mut self, text: &str) {
        let _ = write!(self.md, "\n## {text}\n\n");
        let _ = writeln!(self.html, "<h2>{}</h2>", escape(text));
    }

    fn para(&mut self, text: &str) {
        let _ = write!(self.md, "{text}\n\n");
        let _ = writeln!(self.html, "<p>{}</p>", escape(text));
    }

    fn table(&mut self, header: &[String], rows: &[Vec<String>]) {
        let _ = writeln!(self.md, "| {} |", header.join(" | "));
        let _ = writeln!(self.md, "|{}", "---|".repeat(header.len()));
        for r in rows {
            let _ = writeln!(self.md, "| {} |", r.join(" | "));
        }
        self.md.push('\n');
        self.html.push_str("<table><tr>");
        for h in header {
            let _ = write!(self.html, "<th>{}</th>", escape(h));
        }
        self.html.push_str("</tr>\n");
        for r in rows {
            self.html.push_str("<tr>");
            for c in r {
                let _ = write!(self.html, "<td>{}</td>", escape(c));
            }
            self.html.push_str("</tr>\n");
        }
        self.html.push_str("</table>\n");
    }

    fn figure(&mut self, file: &str, svg: String) {
        let _ = write!(self.md, "![{file}]({FIGURES}/{file}.svg)\n\n");
        let _ = writeln!(self.html, "<div class=\"fig\">{svg}</div>");
        self.figures.push((format!("{file}.svg"), svg));
    }

    fn scenes(&self) -> impl Iterator<Item = &str> {
        self.manifest.study.scenes.iter().map(|s| s.name.as_str())
    }

    fn samplers(&self) -> &[String] {
        &self.manifest.study.samplers
    }

    fn spp_levels(&self) -> Vec<u32> {
        let mut levels = self.manifest.study.spp.clone();
        levels.sort_unstable();
        levels
    }

    fn select<'r>(
        &'r self,
        scene: &'r str,
        sampler: &'r str,
    ) -> impl Iterator<Item = &'r Row> + 'r {
        self.rows
            .iter()
            .filter(move |r| r.scene == scene && r.sampler == sampler)
    }

    /// A sampler's curve on a scene, over seeds, by spp.
    fn curve(&self, scene: &str, sampler: &str) -> Vec<Point> {
        self.spp_levels()
            .into_iter()
            .filter_map(|spp| {
                let runs: Vec<&Row> = self
                    .select(scene, sampler)
                    .filter(|r| r.spp == spp)
                    .collect();
                if runs.is_empty() {
                    return None;
                }
                let (bpmse, ci) = mean_ci(&runs.iter().map(|r| r.bpmse).collect::<Vec<_>>());
                let time_ms = runs.iter().map(|r| r.time_ms()).sum::<f64>() / runs.len() as f64;
                Some(Point {
                    spp,
                    bpmse,
                    ci,
                    time_ms,
                })
            })
            .collect()
    }

    /// Eq. 6.1 per scene, then per (sampler, spp): the mean over scenes for each seed.
    fn normalised(&self) -> BTreeMap<(String, u32), Vec<f64>> {
        let mut by_seed: BTreeMap<(String, u32, u32), Vec<f64>> = BTreeMap::new();
        for scene in self.scenes() {
            let rows: Vec<&Row> = self.rows.iter().filter(|r| r.scene == scene).collect();
            let values: Vec<f64> = rows.iter().map(|r| r.bpmse).collect();
            for (r, n) in rows
                .iter()
                .zip(normalise_per_scene(&values, NORMALISATION_C))
            {
                by_seed
                    .entry((r.sampler.clone(), r.spp, r.seed))
                    .or_default()
                    .push(n);
            }
        }
        let mut out: BTreeMap<(String, u32), Vec<f64>> = BTreeMap::new();
        for ((sampler, spp, _), values) in by_seed {
            out.entry((sampler, spp))
                .or_default()
                .push(values.iter().sum::<f64>() / values.len() as f64);
        }
        out
    }
}

fn escape(text: &str) -> String {
    text.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
}

fn sci(v: f64) -> String {
    format!("{v:.3e}")
}

fn with_ci(mean: f64, ci: Option<f64>) -> String {
    match ci {
        Some(h) => format!("{} ± {:.1e}", sci(mean), h),
        None => sci(mean),
    }
}

/// Writes `report.md`, `report.html` and `figures/` into `dir`.
pub fn write(dir: &Path, manifest: &Manifest, rows: &[Row]) -> Result<()> {
    let study = &manifest.study;
    let mut r = Report {
        manifest,
        rows,
        md: String::new(),
        html: String::new(),
        figures: Vec::new(),
    };
    let references: Vec<Option<reference::Reference>> = (0..study.scenes.len())
        .map(|i| reference::load_existing(dir, study, i, &manifest.backend))
        .collect();
    let _ = write!(r.md, "# Study `{}`\n\n", study.name);
    let _ = writeln!(
        r.html,
        "<!DOCTYPE html><html><head><meta charset=\"utf-8\"><title>strata study {0}</title><style>body{{font-family:sans-serif;max-width:1100px;margin:auto;padding:1em}}table{{border-collapse:collapse;margin:1em 0}}td,th{{border:1px solid #ccc;padding:2px 6px;font-size:90%}}.fig{{display:inline-block}}img{{image-rendering:pixelated}}</style></head><body><h1>Study <code>{0}</code></h1>",
        escape(&study.name)
    );
    summary(&mut r);
    error_curves(&mut r);
    time_to_quality_section(&mut r, &references);
    rankings(&mut r);
    ratio_and_correlations(&mut r);
    let discrepancy = discrepancy_section(&mut r, dir);
    dither_section(&mut r, &references);
    crops(&mut r, dir);
    weight_fit(&mut r);
    findings(&mut r, discrepancy);
    r.html.push_str("</body></html>\n");
    let figures = dir.join(FIGURES);
    std::fs::create_dir_all(&figures).map_err(|e| Error::io(&figures, e))?;
    for (name, svg) in &r.figures {
        let path = figures.join(name);
        write_atomically(&path, |tmp| {
            std::fs::write(tmp, svg).map_err(|e| Error::io(tmp, e))
        })?;
    }
    for (name, text) in [(MD, &r.md), (HTML, &r.html)] {
        let path = dir.join(name);
        write_atomically(&path, |tmp| {
            std::fs::write(tmp, text).map_err(|e| Error::io(tmp, e))
        })?;
    }
    Ok(())
}

fn summary(r: &mut Report) {
    let study = &r.manifest.study;
    if !study.description.is_empty() {
        r.para(&study.description.clone());
    }
    let total = |f: fn(&Row) -> f64| r.rows.iter().map(f).sum::<f64>() * 1e-3;
    let text = format!(
        "{} runs: {} scenes × {} samplers × spp {:?} × {} seeds, backend {}, references {} spp (padded stratified). Time in all: sample tables {:.1} s, renders {:.1} s, pipeline compilation {:.1} s (once per pipeline variant), metrics {:.1} s. Error is BPMSE (RGB, CSF weights) unless named; time is sample-table generation plus render, per run, without pipeline compilation.",
        r.rows.len(),
        study.scenes.len(),
        study.samplers.len(),
        r.spp_levels(),
        study.seeds.len(),
        r.manifest.backend,
        study.reference.spp,
        total(|x| x.sample_ms),
        total(|x| x.render_ms),
        total(|x| x.compile_ms),
        total(|x| x.metrics_ms),
    );
    r.para(&text);
    let devices = devices(r.rows);
    r.para(&devices);
}

/// Where the runs rendered: timings (and exact-test counts) compare only within one.
fn devices(rows: &[Row]) -> String {
    let mut counts: BTreeMap<(String, Option<bool>), usize> = BTreeMap::new();
    for row in rows {
        *counts
            .entry((row.adapter.clone(), row.sample_bounds))
            .or_default() += 1;
    }
    let parts: Vec<String> = counts
        .iter()
        .map(|((adapter, bounds), n)| {
            let adapter = if adapter.is_empty() {
                "an unrecorded device"
            } else {
                adapter
            };
            let bounds = match bounds {
                Some(true) => ", per-sample bounds on",
                Some(false) => ", per-sample bounds off",
                None => "",
            };
            format!("{adapter}{bounds} ({n} runs)")
        })
        .collect();
    let mixed = if parts.len() > 1 {
        " — timings compare only between runs of one of these"
    } else {
        ""
    };
    format!("Rendered on {}{mixed}.", parts.join("; "))
}

fn error_curves(r: &mut Report) {
    r.heading("Error against time and against samples per pixel");
    r.para("Mean over seeds; the band is the 95 % confidence interval of the mean (absent with one seed). Log–log.");
    let scenes: Vec<String> = r.scenes().map(String::from).collect();
    for scene in &scenes {
        let mut by_time = Vec::new();
        let mut by_spp = Vec::new();
        for sampler in r.samplers().to_vec() {
            let curve = r.curve(scene, &sampler);
            let band = |x: &dyn Fn(&Point) -> f64| {
                curve
                    .iter()
                    .filter_map(|p| {
                        p.ci.map(|h| (x(p), (p.bpmse - h).max(p.bpmse * 0.05), p.bpmse + h))
                    })
                    .collect::<Vec<_>>()
            };
            let mut t = Series::line(
                &sampler,
                curve.iter().map(|p| (p.time_ms, p.bpmse)).collect(),
            );
            t.band = band(&|p| p.time_ms);
            let mut s = Series::line(
                &sampler,
                curve.iter().map(|p| (p.spp as f64, p.bpmse)).collect(),
            );
            s.band = band(&|p| p.spp as f64);
            by_time.push(t);
            by_spp.push(s);
        }
        let title = format!("{scene}: error vs time");
        r.figure(
            &format!("{scene}-error-vs-time"),
            plot(
                &Axes {
                    title: &title,
                    x: "time per run (ms)",
                    y: "BPMSE",
                    log: true,
                },
                &by_time,
            ),
        );
        let title = format!("{scene}: error vs spp");
        r.figure(
            &format!("{scene}-error-vs-spp"),
            plot(
                &Axes {
                    title: &title,
                    x: "samples per pixel",
                    y: "BPMSE",
                    log: true,
                },
                &by_spp,
            ),
        );
    }
}

fn time_to_quality_section(r: &mut Report, references: &[Option<reference::Reference>]) {
    r.heading("Time to quality");
    let fixed = r.manifest.study.report.target_bpmse;
    r.para(&match fixed {
        Some(t) => format!("Time and spp each sampler needs to reach BPMSE {}, interpolated log–log between the measured levels (beyond the last level: the error extrapolated along the last two levels, time in proportion to spp).", sci(t)),
        None => "Time and spp each sampler needs to reach the BPMSE of its scene's reference quantised to 8-bit sRGB (an error an 8-bit display shows anyway), interpolated log–log between the measured levels (beyond the last level: the error extrapolated along the last two levels, time in proportion to spp).".into(),
    });
    let mut header = vec!["scene".to_string(), "target".to_string()];
    header.extend(r.samplers().iter().cloned());
    let mut rows = Vec::new();
    let scenes: Vec<(usize, String)> = r.scenes().map(String::from).enumerate().collect();
    for (i, scene) in scenes {
        let target = fixed.or_else(|| references[i].as_ref().map(|x| x.quantised_bpmse));
        let Some(target) = target else {
            rows.push(vec![scene, "no reference in this folder".into()]);
            continue;
        };
        let mut row = vec![scene.clone(), sci(target)];
        for sampler in r.samplers().to_vec() {
            let curve: Vec<(u32, f64, f64)> = r
                .curve(&scene, &sampler)
                .iter()
                .map(|p| (p.spp, p.bpmse, p.time_ms))
                .collect();
            row.push(match time_to_quality(&curve, target) {
                Some((spp, ms)) => format!("{} ({spp:.0} spp)", duration(ms)),
                None => match extrapolate(&curve, target) {
                    Some((spp, ms)) => format!("≈ {} ({spp:.0} spp), extrapolated", duration(ms)),
                    None => {
                        let best = curve.iter().map(|p| p.1).fold(f64::INFINITY, f64::min);
                        format!("not reached (best {})", sci(best))
                    }
                },
            });
        }
        rows.push(row);
    }
    r.table(&header, &rows);
}

fn rankings(r: &mut Report) {
    r.heading("Rankings by normalised BPMSE");
    r.para("Per spp level, samplers ordered by BPMSE normalised per scene (eq. 6.1) and averaged over scenes, with the 95 % confidence interval over seeds. ≈ marks a sampler whose interval overlaps the next one's: the two are not distinguishable with these seeds.");
    let normalised = r.normalised();
    let mut rows = Vec::new();
    for spp in r.spp_levels() {
        let mut entries: Vec<(String, f64, Option<f64>)> = r
            .samplers()
            .iter()
            .filter_map(|s| {
                normalised.get(&(s.clone(), spp)).map(|v| {
                    let (m, ci) = mean_ci(v);
                    (s.clone(), m, ci)
                })
            })
            .collect();
        entries.sort_by(|a, b| a.1.total_cmp(&b.1));
        let text: Vec<String> = entries
            .iter()
            .enumerate()
            .map(|(i, (s, m, ci))| {
                let tied = entries.get(i + 1).is_some_and(|next| match (ci, next.2) {
                    (Some(a), Some(b)) => m + a >= next.1 - b,
                    _ => false,
                });
                format!(
                    "{}. {s} {}{}",
                    i + 1,
                    with_ci(*m, *ci),
                    if tied { " ≈" } else { "" }
                )
            })
            .collect();
        rows.push(vec![spp.to_string(), text.join("; ")]);
    }
    r.table(
        &["spp".into(), "ranking (mean normalised BPMSE)".into()],
        &rows,
    );
    let series: Vec<Series> = r
        .samplers()
        .iter()
        .map(|s| {
            let pts = r
                .spp_levels()
                .into_iter()
                .filter_map(|spp| {
                    normalised
                        .get(&(s.clone(), spp))
                        .map(|v| (spp as f64, mean_ci(v).0))
                })
                .collect();
            Series::line(s, pts)
        })
        .collect();
    r.figure(
        "normalised-bpmse",
        plot(
            &Axes {
                title: "mean normalised BPMSE over scenes",
                x: "samples per pixel",
                y: "normalised BPMSE",
                log: false,
            },
            &series,
        ),
    );
    r.heading("Per-scene rankings");
    let mut rows = Vec::new();
    let scenes: Vec<String> = r.scenes().map(String::from).collect();
    for scene in &scenes {
        for spp in r.spp_levels() {
            let mut entries: Vec<(String, f64)> = r
                .samplers()
                .iter()
                .filter_map(|s| {
                    r.curve(scene, s)
                        .into_iter()
                        .find(|p| p.spp == spp)
                        .map(|p| (s.clone(), p.bpmse))
                })
                .collect();
            entries.sort_by(|a, b| a.1.total_cmp(&b.1));
            let order: Vec<String> = entries
                .iter()
                .map(|(s, v)| format!("{s} {}", sci(*v)))
                .collect();
            rows.push(vec![scene.clone(), spp.to_string(), order.join(" < ")]);
        }
    }
    r.table(
        &[
            "scene".into(),
            "spp".into(),
            "samplers by mean BPMSE".into(),
        ],
        &rows,
    );
}

/// Mean RGB/mono BPMSE ratio over the runs.
fn rgb_mono_ratio(rows: &[&Row]) -> f64 {
    let ratios: Vec<f64> = rows
        .iter()
        .filter(|r| r.mono_bpmse > 0.0)
        .map(|r| r.bpmse / r.mono_bpmse)
        .collect();
    ratios.iter().sum::<f64>() / ratios.len().max(1) as f64
}

fn ratio_and_correlations(r: &mut Report) {
    r.heading("RGB against luminance BPMSE");
    let all: Vec<&Row> = r.rows.iter().collect();
    let mut rows = vec![vec![
        "all runs".to_string(),
        format!("{:.3}", rgb_mono_ratio(&all)),
    ]];
    for s in r.samplers() {
        let runs: Vec<&Row> = r.rows.iter().filter(|x| &x.sampler == s).collect();
        rows.push(vec![s.clone(), format!("{:.3}", rgb_mono_ratio(&runs))]);
    }
    r.table(&["runs".into(), "mean BPMSE RGB / mono".into()], &rows);
    r.heading("Correlation of BPMSE with the other metrics");
    r.para("Over all runs. SSIM-family metrics rise as error falls, so their correlations are negative.");
    let bpmse: Vec<f64> = r.rows.iter().map(|x| x.bpmse).collect();
    let mut columns: Vec<(String, Vec<f64>)> = vec![
        (
            "mono-bpmse".into(),
            r.rows.iter().map(|x| x.mono_bpmse).collect(),
        ),
        (
            "bpmse (evolved weights)".into(),
            r.rows.iter().map(|x| x.bpmse_evolved).collect(),
        ),
    ];
    for m in &r.manifest.study.metrics {
        let values: Option<Vec<f64>> = r.rows.iter().map(|x| x.metrics.get(m).copied()).collect();
        if let Some(values) = values {
            columns.push((m.clone(), values));
        }
    }
    let rows: Vec<Vec<String>> = columns
        .iter()
        .map(|(name, v)| {
            vec![
                name.clone(),
                format!("{:.3}", spearman(&bpmse, v)),
                format!("{:.3}", kendall_tau_b(&bpmse, v)),
                format!("{:.3}", pearson(&bpmse, v)),
            ]
        })
        .collect();
    r.table(
        &[
            "metric".into(),
            "Spearman ρ".into(),
            "Kendall τ-b".into(),
            "Pearson r".into(),
        ],
        &rows,
    );
}

/// Fig. 6.5: per tile width, Spearman's ρ between tile star discrepancy and mean normalised
/// BPMSE over (sampler, spp) points; returns (tile, ρ) for the findings.
fn discrepancy_section(r: &mut Report, dir: &Path) -> Vec<(u32, f64)> {
    let max_spp = r.manifest.study.report.discrepancy_max_spp;
    let levels: Vec<u32> = r
        .spp_levels()
        .into_iter()
        .filter(|&s| s <= max_spp)
        .collect();
    if levels.is_empty() {
        return Vec::new();
    }
    r.heading("Star discrepancy of pixel tiles against normalised BPMSE (Fig. 6.5)");
    r.para(&format!(
        "5-D star discrepancy of the samples in {DISCREPANCY_TILES} tiles of K×K pixels (exact where affordable, else the mean of its bounds), averaged, against the mean normalised BPMSE, over every sampler at spp ≤ {max_spp}."
    ));
    let normalised = r.normalised();
    let seed = r.manifest.study.seeds[0];
    let mut cache = DiscrepancyCache::load(dir);
    let mut points: Vec<(String, u32, [f64; 4])> = Vec::new();
    for s in r.samplers().to_vec() {
        let Ok(kind) = s.parse::<SamplerKind>() else {
            continue;
        };
        for &spp in &levels {
            let key = format!("{s} {spp} spp seed {seed}");
            if let Some(&d) = cache.values.get(&key) {
                points.push((s.clone(), spp, d));
                continue;
            }
            let Ok(source) = SampleSource::new(kind, spp, seed, &NoProgress) else {
                continue;
            };
            let mut d = [0.0; 4];
            for (k, slot) in d.iter_mut().enumerate() {
                let values =
                    tile_discrepancies(&source, spp, k as u32 + 1, DISCREPANCY_TILES, &NoProgress);
                *slot = values
                    .iter()
                    .map(|v| match *v {
                        Discrepancy::Exact(x) => x,
                        Discrepancy::Bounds { lower, upper } => 0.5 * (lower + upper),
                    })
                    .sum::<f64>()
                    / values.len() as f64;
            }
            cache.values.insert(key, d);
            cache.changed = true;
            points.push((s.clone(), spp, d));
        }
    }
    cache.save(dir);
    let quality: Vec<f64> = points
        .iter()
        .map(|(s, spp, _)| {
            normalised
                .get(&(s.clone(), *spp))
                .map_or(f64::NAN, |v| mean_ci(v).0)
        })
        .collect();
    let mut rows = Vec::new();
    let mut rho = Vec::new();
    for k in 0..4 {
        let d: Vec<f64> = points.iter().map(|p| p.2[k]).collect();
        let s = spearman(&d, &quality);
        rho.push((k as u32 + 1, s));
        rows.push(vec![
            format!("{0}×{0}", k + 1),
            format!("{s:.3}"),
            format!("{:.3}", kendall_tau_b(&d, &quality)),
            format!("{:.3}", pearson(&d, &quality)),
        ]);
    }
    r.table(
        &[
            "tile".into(),
            "Spearman ρ".into(),
            "Kendall τ-b".into(),
            "Pearson r".into(),
        ],
        &rows,
    );
    let series: Vec<Series> = r
        .samplers()
        .iter()
        .map(|s| {
            let mut series = Series::line(
                s,
                points
                    .iter()
                    .zip(&quality)
                    .filter(|(p, _)| &p.0 == s)
                    .map(|(p, q)| (p.2[1], *q))
                    .collect(),
            );
            series.scatter = true;
            series
        })
        .collect();
    r.figure(
        "discrepancy-2x2",
        plot(
            &Axes {
                title: "2×2-pixel tile star discrepancy vs mean normalised BPMSE",
                x: "star discrepancy",
                y: "normalised BPMSE",
                log: false,
            },
            &series,
        ),
    );
    rho
}

/// `DIR/discrepancy.json`: tile discrepancies already measured, by sampler, spp and seed, so
/// writing a report again (or after a merge) does not measure them again. Data from disk: a
/// file of another strata version or with a value outside [0, 1] is ignored.
#[derive(Default, serde::Serialize, serde::Deserialize)]
struct DiscrepancyCache {
    version: String,
    values: BTreeMap<String, [f64; 4]>,
    #[serde(skip)]
    changed: bool,
}

pub const DISCREPANCY_CACHE: &str = "discrepancy.json";

impl DiscrepancyCache {
    fn load(dir: &Path) -> Self {
        std::fs::read_to_string(dir.join(DISCREPANCY_CACHE))
            .ok()
            .and_then(|text| serde_json::from_str::<Self>(&text).ok())
            .filter(|c| {
                c.version == env!("CARGO_PKG_VERSION")
                    && c.values.values().flatten().all(|v| (0.0..=1.0).contains(v))
            })
            .unwrap_or_default()
    }

    /// Writes the cache if it grew; a cache that cannot be written is skipped.
    fn save(mut self, dir: &Path) {
        if !self.changed {
            return;
        }
        self.version = env!("CARGO_PKG_VERSION").into();
        if let Ok(json) = serde_json::to_string_pretty(&self) {
            let path = dir.join(DISCREPANCY_CACHE);
            let _ = write_atomically(&path, |tmp| {
                std::fs::write(tmp, json).map_err(|e| Error::io(tmp, e))
            });
        }
    }
}

fn dither_section(r: &mut Report, references: &[Option<reference::Reference>]) {
    if !r.manifest.study.report.dither {
        return;
    }
    r.heading("Dithering as a lower bound (§6.5)");
    r.para("BPMSE of each reference dithered (Ostromoukhov, serpentine) to spp + 1 levels per channel — an image with as many distinct values per pixel as an spp-sample box filter can make, and near-optimal error distribution — next to the best sampler at that spp.");
    let csf = weights::csf_weights(weights::DEFAULT_PPD, weights::DEFAULT_F0);
    let mut rows = Vec::new();
    let scenes: Vec<(usize, String)> = r.scenes().map(String::from).enumerate().collect();
    for (i, scene) in scenes {
        let Some(reference) = &references[i] else {
            continue;
        };
        for spp in r.spp_levels() {
            let dithered = dither::dither(&reference.image, spp + 1, DitherMethod::Ostromoukhov, 0);
            let Ok(value) = bpmse::bpmse(&reference.image, &dithered, &csf, ColourMode::Rgb) else {
                continue;
            };
            let best = r
                .samplers()
                .iter()
                .filter_map(|s| {
                    r.curve(&scene, s)
                        .into_iter()
                        .find(|p| p.spp == spp)
                        .map(|p| (s.clone(), p.bpmse))
                })
                .min_by(|a, b| a.1.total_cmp(&b.1));
            rows.push(vec![
                scene.clone(),
                spp.to_string(),
                sci(value),
                best.map_or("–".into(), |(s, v)| format!("{s} {}", sci(v))),
            ]);
        }
    }
    r.table(
        &[
            "scene".into(),
            "spp".into(),
            "dithered BPMSE".into(),
            "best sampler".into(),
        ],
        &rows,
    );
}

fn crops(r: &mut Report, dir: &Path) {
    let spp = r.manifest.study.crop_spp();
    r.heading(&format!(
        "Crops at {spp} spp, first seed: reference, each render and its BPMSE heatmap"
    ));
    let scenes: Vec<String> = r.scenes().map(String::from).collect();
    for scene in &scenes {
        let _ = write!(
            r.md,
            "**{scene}**: ![reference](crops/{scene}-reference.png)"
        );
        let _ = write!(
            r.html,
            "<h3>{}</h3><table><tr><td>reference<br>{}</td>",
            escape(scene),
            embed_png(&super::crop_path(dir, scene, "reference"))
        );
        for s in r.samplers().to_vec() {
            let _ = write!(
                r.md,
                " {s}: ![{s}](crops/{scene}-{s}.png) ![{s} heatmap](crops/{scene}-{s}-heatmap.png)"
            );
            let _ = write!(
                r.html,
                "<td>{}<br>{}<br>{}</td>",
                escape(&s),
                embed_png(&super::crop_path(dir, scene, &s)),
                embed_png(&super::crop_path(dir, scene, &format!("{s}-heatmap")))
            );
        }
        r.md.push_str("\n\n");
        r.html.push_str("</tr></table>\n");
    }
}

fn embed_png(path: &Path) -> String {
    match std::fs::read(path) {
        Ok(bytes) => format!("<img src=\"data:image/png;base64,{}\">", base64(&bytes)),
        Err(_) => "(missing)".into(),
    }
}

fn base64(bytes: &[u8]) -> String {
    const ALPHABET: &[u8; 64] = b"ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
    let mut out = String::with_capacity(bytes.len().div_ceil(3) * 4);
    for chunk in bytes.chunks(3) {
        let n = chunk
            .iter()
            .enumerate()
            .fold(0u32, |n, (i, &b)| n | (b as u32) << (16 - 8 * i));
        for i in 0..4 {
            out.push(if i <= chunk.len() {
                ALPHABET[(n >> (18 - 6 * i) & 63) as usize] as char
            } else {
                '='
            });
        }
    }
    out
}

fn weight_fit(r: &mut Report) {
    r.heading("BPMSE weights fitted to FLIP and MS-SSIM (§6.7)");
    let pairs: Vec<ScoredPair> = r
        .rows
        .iter()
        .filter_map(|x| {
            Some(ScoredPair {
                bands: BandErrors(x.mono_bands),
                score: *x.metrics.get("flip")?,
                second_score: Some(*x.metrics.get("msssim")?),
            })
        })
        .collect();
    if pairs.len() < 3 {
        r.para("Needs the flip and msssim metrics on at least 3 runs.");
        return;
    }
    let ppd = weights::DEFAULT_PPD;
    let default = weights::csf_weights(ppd, weights::DEFAULT_F0);
    let (f0, _) = weights::fit_f0(&pairs, ppd, (3.0, 5.0), 0.01);
    let fitted = weights::csf_weights(ppd, f0);
    let (evolved, _) = weights::evolve(&pairs, fitted, 2000, 0);
    let correlation = |w: &[f64; 6], second: bool| {
        let values: Vec<f64> = pairs.iter().map(|p| p.bands.weighted(w)).collect();
        let scores: Vec<f64> = pairs
            .iter()
            .map(|p| {
                if second {
                    p.second_score.unwrap_or(0.0)
                } else {
                    p.score
                }
            })
            .collect();
        spearman(&values, &scores).abs()
    };
    let rows: Vec<Vec<String>> = [
        (format!("CSF, f0 {}", weights::DEFAULT_F0), default),
        (format!("CSF, fitted f0 {f0:.2}"), fitted),
        ("evolved from these runs".to_string(), evolved),
        ("the study's evolved weights".to_string(), weights::EVOLVED),
    ]
    .into_iter()
    .map(|(name, w)| {
        vec![
            name,
            format!("{:.4}", correlation(&w, false)),
            format!("{:.4}", correlation(&w, true)),
            w.iter()
                .map(|v| format!("{v:.3}"))
                .collect::<Vec<_>>()
                .join(", "),
        ]
    })
    .collect();
    r.para(&format!("{} runs; luminance BPMSE; fitness 5·|ρ_s(FLIP)| + |ρ_s(MS-SSIM)|, f0 searched over 3–5 cycles/degree by 0.01, then 2000 hill-climbing steps.", pairs.len()));
    r.table(
        &[
            "weights".into(),
            "ρ_s FLIP (abs)".into(),
            "ρ_s MS-SSIM (abs)".into(),
            "w1…w6".into(),
        ],
        &rows,
    );
}

fn findings(r: &mut Report, discrepancy: Vec<(u32, f64)>) {
    r.heading("Findings next to the study's");
    let normalised = r.normalised();
    let levels = r.spp_levels();
    let (low, high) = (levels[0], levels[levels.len() - 1]);
    let order = |spp: u32| -> Vec<String> {
        let mut e: Vec<(String, f64)> = r
            .samplers()
            .iter()
            .filter_map(|s| {
                normalised
                    .get(&(s.clone(), spp))
                    .map(|v| (s.clone(), mean_ci(v).0))
            })
            .collect();
        e.sort_by(|a, b| a.1.total_cmp(&b.1));
        e.into_iter().map(|x| x.0).collect()
    };
    let rank = |spp: u32, s: &str| order(spp).iter().position(|x| x == s).map(|i| i + 1);
    let has = |s: &str| r.samplers().iter().any(|x| x == s);
    let show_rank = |s: &str| match (rank(low, s), rank(high, s)) {
        (Some(a), Some(b)) => format!(
            "{s}: rank {a} at {low} spp, {b} at {high} spp of {}",
            r.samplers().len()
        ),
        _ => format!("{s}: not in this study"),
    };
    let mut rows = Vec::new();
    let best_low = order(low).first().cloned().unwrap_or_default();
    rows.push(vec![
        "HWLDS is best at low spp".into(),
        format!("best at {low} spp: {best_low}"),
        verdict(has("hwlds"), best_low == "hwlds"),
    ]);
    let catch_up = ["latin", "stratified"].iter().filter(|s| has(s)).all(|s| {
        match (rank(high, s), rank(high, "hwlds")) {
            (Some(a), Some(b)) => a < b,
            _ => false,
        }
    });
    rows.push(vec![
        "Latin hypercube and padded stratified catch up with HWLDS around 256 spp".into(),
        format!(
            "{}; {}; {}",
            show_rank("latin"),
            show_rank("stratified"),
            show_rank("hwlds")
        ),
        verdict(
            has("hwlds") && (has("latin") || has("stratified")),
            catch_up,
        ),
    ]);
    let bc_falls = match (rank(low, "best-candidate"), rank(high, "best-candidate")) {
        (Some(a), Some(b)) => b > a,
        _ => false,
    };
    rows.push(vec![
        "Best-candidate falls behind at high spp".into(),
        show_rank("best-candidate"),
        verdict(has("best-candidate"), bc_falls),
    ]);
    let all: Vec<&Row> = r.rows.iter().collect();
    let ratio = rgb_mono_ratio(&all);
    let grey_runs = all
        .iter()
        .filter(|x| x.mono_bpmse > 0.0 && (x.bpmse / x.mono_bpmse - 3f64.sqrt()).abs() < 1e-6)
        .count();
    rows.push(vec![
        "RGB BPMSE ≈ 1.5 × mono".into(),
        if grey_runs * 2 > all.len() {
            format!("{ratio:.3}; {grey_runs} of {} runs exactly √3: grey scenes, where RGB BPMSE (the Euclidean norm over three equal channel errors, eq. 5.18) is √3 × mono by definition — a ratio of 1.5 needs coloured content", all.len())
        } else {
            format!("{ratio:.2}")
        },
        verdict(true, (1.3..=1.7).contains(&ratio)),
    ]);
    let best_tile = discrepancy
        .iter()
        .max_by(|a, b| a.1.abs().total_cmp(&b.1.abs()));
    rows.push(vec![
        "2×2-pixel tiles give the best discrepancy–BPMSE correlation".into(),
        best_tile.map_or("not measured".into(), |(k, rho)| {
            format!("best: {k}×{k} (ρ {rho:.3})")
        }),
        verdict(best_tile.is_some(), best_tile.is_some_and(|t| t.0 == 2)),
    ]);
    for modern in ["sobol-owen", "zsobol", "pmj02", "halton"] {
        if has(modern) {
            rows.push(vec![
                format!("where {modern} ranks (not in the study)"),
                show_rank(modern),
                "new".into(),
            ]);
        }
    }
    r.table(
        &["the study found".into(), "here".into(), "agrees?".into()],
        &rows,
    );
    let study = &r.manifest.study;
    let mut caveats = Vec::new();
    if high < 256 {
        caveats.push(format!("spp stops at {high}, where the study went to 256: trends the study saw at high spp may not show yet"));
    }
    if study.seeds.len() < 3 {
        caveats.push(format!(
            "{} seed(s): rank differences without a confidence interval may be noise",
            study.seeds.len()
        ));
    }
    let small = study.scenes.iter().any(|s| s.size[0] < 512);
    if small {
        caveats.push("images narrower than 512 pixels: the study measured at 1024 wide, and BPMSE's coarse bands see less of a small image".into());
    }
    if study.scenes.len() < 10 {
        caveats.push(format!(
            "{} of the study's 20 scenes: averages over scenes weigh these alone",
            study.scenes.len()
        ));
    }
    let measured = study.report.discrepancy_max_spp;
    if measured > 0 && measured < high {
        caveats.push(format!("tile discrepancies are measured for spp ≤ {measured} only (the exact 5-D measure is costly), so their correlation rests on those levels"));
    }
    if !caveats.is_empty() {
        let text = format!(
            "Where these results can differ from the study's: {}.",
            caveats.join("; ")
        );
        r.para(&text);
    }
}

fn verdict(applies: bool, agrees: bool) -> String {
    match (applies, agrees) {
        (false, _) => "not measured".into(),
        (true, true) => "yes".into(),
        (true, false) => "no".into(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn time_to_quality_interpolates_log_log() {
        // BPMSE halves per 4× spp; time doubles.
        let curve = [(1, 0.4, 10.0), (4, 0.2, 20.0), (16, 0.1, 40.0)];
        let (spp, ms) = time_to_quality(&curve, 0.2f64.sqrt() * 0.1f64.sqrt()).expect("reached");
        assert!((spp - 8.0).abs() < 1e-9, "{spp}");
        assert!((ms - 20.0 * 2f64.sqrt()).abs() < 1e-9, "{ms}");
        assert_eq!(time_to_quality(&curve, 0.5), Some((1.0, 10.0)));
        assert_eq!(time_to_quality(&curve, 0.01), None);
        // Error ∝ spp^-½ from the last two levels: 0.01 needs 16·100 spp, at 40 ms per 16.
        let (spp, ms) = extrapolate(&curve, 0.01).expect("falling");
        assert!(
            (spp - 1600.0).abs() < 1e-6 && (ms - 4000.0).abs() < 1e-6,
            "{spp} {ms}"
        );
    }

    #[test]
    fn confidence_interval_of_the_mean() {
        let (m, h) = mean_ci(&[1.0, 2.0, 3.0]);
        assert_eq!(m, 2.0);
        // s = 1, n = 3, t(2) = 4.303.
        assert!((h.expect("ci") - 4.303 / 3f64.sqrt()).abs() < 1e-12);
        assert_eq!(mean_ci(&[5.0]), (5.0, None));
    }

    #[test]
    fn base64_matches_rfc_4648() {
        for (text, code) in [
            ("", ""),
            ("f", "Zg=="),
            ("fo", "Zm8="),
            ("foo", "Zm9v"),
            ("foobar", "Zm9vYmFy"),
        ] {
            assert_eq!(base64(text.as_bytes()), code);
        }
    }
}
