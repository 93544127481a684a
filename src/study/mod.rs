//! `strata study`: scenes × samplers × spp levels × seeds, each run rendered and compared
//! with its scene's reference by every metric, with the time of each stage — the error a
//! sampler reaches and what it costs (study chapter 6).
//!
//! A study writes into one folder: `study.json` (what determines every result, so a
//! resumed or merged folder cannot mix studies), `results.jsonl` / `results.csv` (one row
//! per run, keyed by everything that determines it), `references/` (cached, checksummed),
//! `crops/` (renders and heatmaps for the report) and `report.html` / `report.md`.
//! Runs can be split over machines with [`Shard`]s and the folders joined with [`merge`].

mod figures;
pub mod quality;
pub mod reference;
pub mod report;
pub mod results;
pub mod runs;
pub mod spec;

use std::collections::{BTreeMap, HashMap};
use std::path::{Path, PathBuf};
use std::time::Instant;

use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};
use crate::image_io::{self, Image, write_atomically};
use crate::metrics::bpmse::{self, ColourMode};
use crate::metrics::{Metric, PairMetrics, heatmap, weights};
use crate::progress::Progress;
use crate::render::{RenderSettings, Renderer};
use crate::scene::Scene;

pub use results::Row;
pub use runs::{Run, Shard};
pub use spec::Study;

/// The manifest of a study folder.
pub const MANIFEST: &str = "study.json";
pub const CROPS: &str = "crops";
/// Largest crop of a render shown in the report (the centre of the image).
const CROP_MAX: [u32; 2] = [256, 192];

/// `study.json`: the study and how this folder ran it.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Manifest {
    pub strata_version: String,
    pub study: Study,
    pub backend: String,
    /// The shard this folder holds, `None` for a whole (or merged) study.
    pub shard: Option<Shard>,
}

impl Manifest {
    pub fn read(dir: &Path) -> Result<Option<Self>> {
        let path = dir.join(MANIFEST);
        match std::fs::read_to_string(&path) {
            Ok(text) => serde_json::from_str(&text).map(Some).map_err(|e| {
                Error::bad_input(format!("{}: not a study manifest ({e})", path.display()))
            }),
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(None),
            Err(e) => Err(Error::io(&path, e)),
        }
    }

    fn write(&self, dir: &Path) -> Result<()> {
        let json =
            serde_json::to_string_pretty(self).map_err(|e| Error::bad_input(e.to_string()))?;
        let path = dir.join(MANIFEST);
        write_atomically(&path, |tmp| {
            std::fs::write(tmp, json).map_err(|e| Error::io(tmp, e))
        })
    }

    /// Why `other` holds results of a different study, if it does.
    fn mismatch(&self, other: &Manifest) -> Option<String> {
        if self.study.identity() != other.study.identity() {
            return Some("the study files differ (scenes, samplers, spp, seeds, metrics, reference or report settings)".into());
        }
        if self.backend != other.backend {
            return Some(format!("backend {} vs {}", self.backend, other.backend));
        }
        if self.strata_version != other.strata_version {
            return Some(format!(
                "strata {} vs {}",
                self.strata_version, other.strata_version
            ));
        }
        None
    }
}

/// Hears what a study is doing; the command line draws bars, tests hear nothing.
pub trait StudyObserver: Sync {
    /// Run `done + 1` of `total` starts (`label` names it); `done == total` at the end.
    fn run(&self, done: usize, total: usize, label: &str) {
        let _ = (done, total, label);
    }
    /// Something the user should know (a cache not used, a resumed folder).
    fn note(&self, message: &str) {
        let _ = message;
    }
    /// Progress of the render under way.
    fn render_progress(&self) -> &dyn Progress {
        &crate::progress::NoProgress
    }
}

/// Reports nothing.
pub struct Silent;
impl StudyObserver for Silent {}

/// How to run a study.
#[derive(Debug, Clone, Default)]
pub struct StudyOptions {
    pub shard: Option<Shard>,
    /// Continue a folder that holds part of this study.
    pub resume: bool,
    /// Stop after this many new runs (tests of resume; `None`: all).
    pub stop_after_runs: Option<usize>,
}

/// What a study call did.
#[derive(Debug)]
pub struct StudyOutcome {
    pub runs: usize,
    pub done_before: usize,
    pub done_now: usize,
    pub complete: bool,
    /// Seconds per stage over the runs of this call: references, sample tables, renders,
    /// metrics (and the report, when written).
    pub stage_seconds: BTreeMap<String, f64>,
}

/// Runs `study` into `dir` (created if missing).
pub fn run_study(
    study: &Study,
    dir: &Path,
    renderer: &mut Renderer,
    options: &StudyOptions,
    observer: &dyn StudyObserver,
) -> Result<StudyOutcome> {
    let backend = renderer.backend_name();
    let manifest = Manifest {
        strata_version: env!("CARGO_PKG_VERSION").into(),
        study: study.clone(),
        backend: backend.into(),
        shard: options.shard,
    };
    prepare_folder(dir, &manifest, options.resume)?;
    let _lock = FolderLock::acquire(dir)?;
    let mut all = runs::runs(study, backend);
    if let Some(shard) = options.shard {
        all = runs::shard_runs(study, all, shard);
    }
    let existing = results::read_rows(dir, true)?;
    let wanted: HashMap<&str, &Run> = all.iter().map(|r| (r.key.as_str(), r)).collect();
    if let Some(stray) = existing
        .iter()
        .find(|r| !wanted.contains_key(r.key.as_str()))
    {
        return Err(Error::bad_input(format!(
            "{}: row {} ({} {} {} spp seed {}) is not a run of this study{}",
            dir.join(results::JSONL).display(),
            stray.key,
            stray.scene,
            stray.sampler,
            stray.spp,
            stray.seed,
            if options.shard.is_some() {
                " shard"
            } else {
                ""
            }
        )));
    }
    let done: std::collections::HashSet<String> = existing.iter().map(|r| r.key.clone()).collect();
    if !existing.is_empty() {
        observer.note(&format!(
            "resuming {}: {} of {} runs already done",
            dir.display(),
            done.len(),
            all.len()
        ));
    }
    let mut log = results::ResultsLog::new(dir, &study.metrics, existing)?;
    let todo: Vec<&Run> = all.iter().filter(|r| !done.contains(&r.key)).collect();
    let mut stages: BTreeMap<String, f64> = BTreeMap::new();
    // Each scene's reference and scene, loaded when its first run comes.
    let mut loaded: BTreeMap<usize, (reference::Reference, Scene)> = BTreeMap::new();
    let mut done_now = 0;
    for run in &todo {
        if options
            .stop_after_runs
            .is_some_and(|limit| done_now >= limit)
        {
            break;
        }
        let scene_info = &study.scenes[run.scene];
        observer.run(
            done.len() + done_now,
            all.len(),
            &format!(
                "{} {} {} spp seed {}",
                scene_info.name, run.sampler, run.spp, run.seed
            ),
        );
        let (reference, scene) = match loaded.entry(run.scene) {
            std::collections::btree_map::Entry::Occupied(entry) => entry.into_mut(),
            std::collections::btree_map::Entry::Vacant(entry) => {
                let start = Instant::now();
                let r = reference::load_or_render(
                    renderer,
                    study,
                    run.scene,
                    dir,
                    observer.render_progress(),
                    &|m| observer.note(m),
                )?;
                *stages.entry("reference".into()).or_default() += start.elapsed().as_secs_f64();
                write_reference_crop(dir, &scene_info.name, &r.image)?;
                entry.insert((r, Scene::load(&scene_info.path)?))
            }
        };
        let row = measure(study, run, scene, reference, renderer, dir, observer)?;
        *stages.entry("samples".into()).or_default() += row.sample_ms * 1e-3;
        *stages.entry("render".into()).or_default() += row.render_ms * 1e-3;
        *stages.entry("compile".into()).or_default() += row.compile_ms * 1e-3;
        *stages.entry("metrics".into()).or_default() += row.metrics_ms * 1e-3;
        log.append(row)?;
        done_now += 1;
    }
    let complete = log.rows().len() == all.len();
    observer.run(log.rows().len(), all.len(), "");
    if complete && options.shard.is_none() {
        let start = Instant::now();
        report::write(dir, &manifest, log.rows())?;
        stages.insert("report".into(), start.elapsed().as_secs_f64());
    }
    Ok(StudyOutcome {
        runs: all.len(),
        done_before: done.len(),
        done_now,
        complete,
        stage_seconds: stages,
    })
}

/// `DIR/.lock`, held while a study runs in a folder: a second process on the same folder
/// (a requeued cluster task while the first still runs) would duplicate rows. A lock left
/// by a killed process (its PID gone) is taken over.
struct FolderLock(PathBuf);

impl FolderLock {
    fn acquire(dir: &Path) -> Result<Self> {
        let path = dir.join(".lock");
        for _ in 0..2 {
            match std::fs::OpenOptions::new()
                .write(true)
                .create_new(true)
                .open(&path)
            {
                Ok(mut file) => {
                    use std::io::Write;
                    let _ = write!(file, "{}", std::process::id());
                    return Ok(Self(path));
                }
                Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => {
                    let holder = std::fs::read_to_string(&path).unwrap_or_default();
                    match holder.trim().parse::<u32>() {
                        Ok(pid) if image_io::process_alive(pid) => {
                            return Err(Error::bad_input(format!(
                                "{}: a study is already running in this folder (process {pid}); wait for it or stop it",
                                dir.display()
                            )));
                        }
                        _ => {
                            let _ = std::fs::remove_file(&path);
                        }
                    }
                }
                Err(e) => return Err(Error::io(&path, e)),
            }
        }
        Err(Error::bad_input(format!(
            "{}: cannot take the folder's lock",
            dir.display()
        )))
    }
}

impl Drop for FolderLock {
    fn drop(&mut self) {
        let _ = std::fs::remove_file(&self.0);
    }
}

/// Creates `dir` or checks it holds this study (and may be continued).
fn prepare_folder(dir: &Path, manifest: &Manifest, resume: bool) -> Result<()> {
    if dir.exists() && !dir.is_dir() {
        return Err(Error::bad_input(format!(
            "-o {}: exists and is not a folder",
            dir.display()
        )));
    }
    match Manifest::read(dir)? {
        Some(old) => {
            if let Some(why) = old.mismatch(manifest) {
                return Err(Error::bad_input(format!(
                    "{} holds results of another study ({why}); choose another folder",
                    dir.display()
                )));
            }
            if old.shard != manifest.shard {
                let show =
                    |s: Option<Shard>| s.map_or("the whole study".into(), |s| format!("shard {s}"));
                return Err(Error::bad_input(format!(
                    "{} holds {}, not {}",
                    dir.display(),
                    show(old.shard),
                    show(manifest.shard)
                )));
            }
            if !resume {
                return Err(Error::StudyStarted { dir: dir.into() });
            }
            Ok(())
        }
        None => {
            if dir.is_dir()
                && std::fs::read_dir(dir)
                    .map_err(|e| Error::io(dir, e))?
                    .next()
                    .is_some()
            {
                return Err(Error::bad_input(format!(
                    "{} is not empty and holds no study; choose a new or empty folder",
                    dir.display()
                )));
            }
            std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, e))?;
            manifest.write(dir)
        }
    }
}

/// Renders one run and measures it against the reference.
fn measure(
    study: &Study,
    run: &Run,
    scene: &Scene,
    reference: &reference::Reference,
    renderer: &mut Renderer,
    dir: &Path,
    observer: &dyn StudyObserver,
) -> Result<Row> {
    let info = &study.scenes[run.scene];
    let mut settings = RenderSettings::new(run.sampler.parse()?, run.spp);
    settings.seed = run.seed;
    settings.size = Some(info.size);
    let rendered = renderer.render(scene, &settings, observer.render_progress())?;
    let stats = rendered.stats.clone();
    let image = Image::new(rendered.width, rendered.height, rendered.pixels);
    let start = Instant::now();
    let csf = weights::csf_weights(weights::DEFAULT_PPD, weights::DEFAULT_F0);
    let pair = PairMetrics::new(&reference.image, &image)?;
    let rgb = pair.band_errors(ColourMode::Rgb)?;
    let mono = pair.band_errors(ColourMode::Mono)?;
    let mut metrics = BTreeMap::new();
    for name in &study.metrics {
        let metric = Metric::parse_list(name)?[0];
        // A metric that does not apply (MS-SSIM below 32×32) or is not finite is left out
        // of the row, as the CSV's empty cell says.
        if let Ok(value) = pair.value(metric, &csf)
            && value.is_finite()
        {
            metrics.insert(name.clone(), value);
        }
    }
    let metrics_ms = start.elapsed().as_secs_f64() * 1e3;
    if run.spp == study.crop_spp() && run.seed == study.seeds[0] {
        write_run_crops(
            dir,
            &info.name,
            &run.sampler,
            &reference.image,
            &image,
            &csf,
        )?;
    }
    let sample_ms = stats.timings.sample_table_ms;
    Ok(Row {
        key: run.key.clone(),
        scene: info.name.clone(),
        sampler: run.sampler.clone(),
        spp: run.spp,
        seed: run.seed,
        width: image.width,
        height: image.height,
        backend: stats.backend.clone(),
        bpmse: rgb.weighted(&csf),
        mono_bpmse: mono.weighted(&csf),
        bpmse_evolved: rgb.weighted(&weights::EVOLVED),
        mono_bpmse_evolved: mono.weighted(&weights::EVOLVED),
        mono_bands: mono.0,
        metrics,
        sample_tests: stats.sample_tests,
        hits: stats.hits,
        sample_ms,
        render_ms: (stats.timings.total_ms - sample_ms - stats.timings.compile_ms).max(0.0),
        compile_ms: stats.timings.compile_ms,
        metrics_ms,
        adapter: stats.adapter.clone(),
        sample_bounds: stats.sample_bounds,
    })
}

/// The centre of `image`, at most [`CROP_MAX`]: (x, y, width, height).
fn crop_rect(width: u32, height: u32) -> [u32; 4] {
    let (w, h) = (width.min(CROP_MAX[0]), height.min(CROP_MAX[1]));
    [(width - w) / 2, (height - h) / 2, w, h]
}

fn crop(image: &Image) -> Image {
    let [x0, y0, w, h] = crop_rect(image.width, image.height);
    let pixels = (y0..y0 + h)
        .flat_map(|y| (x0..x0 + w).map(move |x| (x, y)))
        .map(|(x, y)| image.pixels[(y * image.width + x) as usize])
        .collect();
    Image::new(w, h, pixels)
}

pub fn crop_path(dir: &Path, scene: &str, what: &str) -> PathBuf {
    dir.join(CROPS).join(format!("{scene}-{what}.png"))
}

fn write_reference_crop(dir: &Path, scene: &str, image: &Image) -> Result<()> {
    let folder = dir.join(CROPS);
    std::fs::create_dir_all(&folder).map_err(|e| Error::io(&folder, e))?;
    let c = crop(image);
    image_io::write_png(
        &crop_path(dir, scene, "reference"),
        c.width,
        c.height,
        &c.pixels,
    )
}

fn write_run_crops(
    dir: &Path,
    scene: &str,
    sampler: &str,
    reference: &Image,
    image: &Image,
    weights: &[f64; bpmse::BANDS],
) -> Result<()> {
    let c = crop(image);
    image_io::write_png(
        &crop_path(dir, scene, sampler),
        c.width,
        c.height,
        &c.pixels,
    )?;
    let map = bpmse::heatmap(&crop(reference), &c, weights, ColourMode::Rgb)?;
    heatmap::write_heatmap(&crop_path(dir, scene, &format!("{sampler}-heatmap")), &map)
}

/// Joins shard folders into `out`: refuses folders of different studies or backends, and
/// rows that disagree; keeps each run once; copies references and crops. Returns the
/// number of rows and how many runs are still missing.
pub fn merge(inputs: &[PathBuf], out: &Path) -> Result<(usize, usize)> {
    let mut first: Option<(PathBuf, Manifest)> = None;
    let mut rows: BTreeMap<String, (Row, PathBuf)> = BTreeMap::new();
    for dir in inputs {
        if dir == out {
            return Err(Error::bad_input(format!(
                "merge: {} is both an input and the output",
                dir.display()
            )));
        }
        let manifest = Manifest::read(dir)?.ok_or_else(|| {
            Error::bad_input(format!(
                "{}: no {MANIFEST}; not a study folder",
                dir.display()
            ))
        })?;
        if let Some((first_dir, m)) = &first
            && let Some(why) = m.mismatch(&manifest)
        {
            return Err(Error::bad_input(format!(
                "merge: {} and {} are not parts of one study: {why}",
                first_dir.display(),
                dir.display()
            )));
        }
        for row in results::read_rows(dir, false)? {
            match rows.get(&row.key) {
                Some((kept, from)) if !kept.same_results(&row) => {
                    return Err(Error::bad_input(format!(
                        "merge: run {} ({} {} {} spp seed {}) has different results in {} and {}",
                        row.key,
                        row.scene,
                        row.sampler,
                        row.spp,
                        row.seed,
                        from.display(),
                        dir.display()
                    )));
                }
                Some(_) => {}
                None => {
                    rows.insert(row.key.clone(), (row, dir.clone()));
                }
            }
        }
        if first.is_none() {
            first = Some((dir.clone(), manifest));
        }
    }
    let Some((_, mut manifest)) = first else {
        return Err(Error::bad_input("merge: no input folders"));
    };
    manifest.shard = None;
    if out.exists()
        && (!out.is_dir()
            || std::fs::read_dir(out)
                .map_err(|e| Error::io(out, e))?
                .next()
                .is_some())
    {
        return Err(Error::bad_input(format!(
            "merge -o {}: must be a new or empty folder",
            out.display()
        )));
    }
    std::fs::create_dir_all(out).map_err(|e| Error::io(out, e))?;
    manifest.write(out)?;
    // Rows in the study's run order, so a merge equals the unsharded run's file order.
    let order: HashMap<String, usize> = runs::runs(&manifest.study, &manifest.backend)
        .into_iter()
        .enumerate()
        .map(|(i, r)| (r.key, i))
        .collect();
    let mut merged: Vec<Row> = rows.into_values().map(|(r, _)| r).collect();
    if let Some(stray) = merged.iter().find(|r| !order.contains_key(&r.key)) {
        return Err(Error::bad_input(format!(
            "merge: row {} is not a run of the study",
            stray.key
        )));
    }
    merged.sort_by_key(|r| order[&r.key]);
    let mut log = results::ResultsLog::new(out, &manifest.study.metrics, Vec::new())?;
    for row in &merged {
        log.append(row.clone())?;
    }
    for dir in inputs {
        for folder in [reference::FOLDER, CROPS] {
            copy_missing_files(&dir.join(folder), &out.join(folder))?;
        }
        let cache = dir.join(report::DISCREPANCY_CACHE);
        if cache.is_file() && !out.join(report::DISCREPANCY_CACHE).exists() {
            std::fs::copy(&cache, out.join(report::DISCREPANCY_CACHE))
                .map_err(|e| Error::io(&cache, e))?;
        }
    }
    let missing = order.len() - merged.len();
    if missing == 0 {
        report::write(out, &manifest, &merged)?;
    }
    Ok((merged.len(), missing))
}

/// Copies the regular files of `from` that `to` lacks (references and crops are the same
/// in every shard that made them).
fn copy_missing_files(from: &Path, to: &Path) -> Result<()> {
    let Ok(entries) = std::fs::read_dir(from) else {
        return Ok(());
    };
    std::fs::create_dir_all(to).map_err(|e| Error::io(to, e))?;
    for entry in entries.flatten() {
        let source = entry.path();
        let name = entry.file_name();
        let is_temp =
            name.to_string_lossy().starts_with('.') || name.to_string_lossy().ends_with(".partial");
        let target = to.join(&name);
        if entry.file_type().is_ok_and(|t| t.is_file()) && !is_temp && !target.exists() {
            std::fs::copy(&source, &target).map_err(|e| Error::io(&target, e))?;
        }
    }
    Ok(())
}

/// Writes the report of a finished study folder again (after a merge, or with a newer
/// strata); refuses a folder whose runs are not all done.
pub fn report_folder(dir: &Path) -> Result<()> {
    let manifest = Manifest::read(dir)?.ok_or_else(|| {
        Error::bad_input(format!(
            "{}: no {MANIFEST}; not a study folder",
            dir.display()
        ))
    })?;
    let rows = results::read_rows(dir, false)?;
    let runs = runs::runs(&manifest.study, &manifest.backend);
    let keys: std::collections::HashSet<&str> = rows.iter().map(|r| r.key.as_str()).collect();
    let missing = runs
        .iter()
        .filter(|r| !keys.contains(r.key.as_str()))
        .count();
    if missing > 0 {
        return Err(Error::bad_input(format!(
            "{}: {missing} of {} runs are missing; resume the study to finish it, or merge all its shards first",
            dir.display(),
            runs.len()
        )));
    }
    report::write(dir, &manifest, &rows)
}
