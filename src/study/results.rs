//! A study's results: one row per run, appended to `results.jsonl` (the record: one JSON
//! object per line, each written by a single append and synced) and mirrored into
//! `results.csv` (rewritten atomically after every row) for spreadsheets and scripts.

use std::collections::BTreeMap;
use std::io::Write;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};
use crate::image_io::write_atomically;
use crate::metrics::bpmse::BANDS;

pub const JSONL: &str = "results.jsonl";
pub const CSV: &str = "results.csv";

/// The measurements of one run. Everything but the `*_ms` timings and `sample_tests` is
/// determined by the run's key (same scene, sampler, spp, seed and backend → the same
/// values); the exact tests, like the time, depend on the device and its per-sample bounds
/// (on by default on GPUs, off on CPU Vulkan, `--sample-bounds`), never the image.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Row {
    pub key: String,
    pub scene: String,
    pub sampler: String,
    pub spp: u32,
    pub seed: u32,
    pub width: u32,
    pub height: u32,
    pub backend: String,
    /// BPMSE with the CSF-derived weights (the study's default), RGB and luminance.
    pub bpmse: f64,
    pub mono_bpmse: f64,
    /// BPMSE with the study's evolved weights.
    pub bpmse_evolved: f64,
    pub mono_bpmse_evolved: f64,
    /// Luminance FRMSE per band (σ ½ … 16), so weights can be refitted from the results.
    pub mono_bands: [f64; BANDS],
    /// The study's other metrics by name; a metric that is not finite (PSNR of an exact
    /// image) or does not apply (MS-SSIM below 32×32 pixels) is left out.
    pub metrics: BTreeMap<String, f64>,
    pub sample_tests: u64,
    pub hits: u64,
    /// Sample table generation (or cache load), the render without it and without
    /// pipeline compilation (paid once per pipeline variant, not per image: kept apart in
    /// `compile_ms`), and all metrics.
    pub sample_ms: f64,
    pub render_ms: f64,
    pub compile_ms: f64,
    pub metrics_ms: f64,
    /// Where the run rendered, which its timings and test counts depend on: the adapter
    /// (the CPU oracle's description on the CPU backend) and whether the GPU raster used
    /// per-sample bounds. Empty and `None` in rows written before they were recorded.
    #[serde(default)]
    pub adapter: String,
    #[serde(default)]
    pub sample_bounds: Option<bool>,
}

impl Row {
    /// Whether two rows agree on every result, timings, exact-test counts and where they
    /// rendered aside.
    pub fn same_results(&self, other: &Row) -> bool {
        let strip = |r: &Row| Row {
            sample_tests: 0,
            adapter: String::new(),
            sample_bounds: None,
            sample_ms: 0.0,
            render_ms: 0.0,
            compile_ms: 0.0,
            metrics_ms: 0.0,
            ..r.clone()
        };
        strip(self) == strip(other)
    }

    /// Wall time of the run: what its error cost.
    pub fn time_ms(&self) -> f64 {
        self.sample_ms + self.render_ms
    }
}

/// Reads `results.jsonl`. A last line without its newline is a row cut off by a kill: it
/// is dropped (and `truncate` removes it from the file). Any other line that does not parse
/// is an error naming the file and line.
pub fn read_rows(dir: &Path, truncate: bool) -> Result<Vec<Row>> {
    let path = dir.join(JSONL);
    let text = match std::fs::read_to_string(&path) {
        Ok(text) => text,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(Vec::new()),
        Err(e) => return Err(Error::io(&path, e)),
    };
    let complete = text.rfind('\n').map_or(0, |i| i + 1);
    if complete < text.len() && truncate {
        let file = std::fs::OpenOptions::new()
            .write(true)
            .open(&path)
            .map_err(|e| Error::io(&path, e))?;
        file.set_len(complete as u64)
            .map_err(|e| Error::io(&path, e))?;
    }
    text[..complete]
        .lines()
        .enumerate()
        .map(|(i, line)| {
            serde_json::from_str(line).map_err(|e| {
                Error::bad_input(format!(
                    "{} line {}: not a result row ({e}); the folder is damaged — move the line away or start a new folder",
                    path.display(),
                    i + 1
                ))
            })
        })
        .collect()
}

/// Appends rows to a result folder.
pub struct ResultsLog {
    dir: PathBuf,
    metrics: Vec<String>,
    rows: Vec<Row>,
}

impl ResultsLog {
    /// Opens `dir`'s log holding `rows` already.
    pub fn new(dir: &Path, metrics: &[String], rows: Vec<Row>) -> Result<Self> {
        let log = Self {
            dir: dir.to_path_buf(),
            metrics: metrics.to_vec(),
            rows,
        };
        log.write_csv()?;
        Ok(log)
    }

    pub fn rows(&self) -> &[Row] {
        &self.rows
    }

    /// Appends one row: a single write of one line, synced, then the CSV.
    pub fn append(&mut self, row: Row) -> Result<()> {
        let path = self.dir.join(JSONL);
        let mut line = serde_json::to_string(&row).map_err(|e| Error::bad_input(e.to_string()))?;
        line.push('\n');
        let mut file = std::fs::OpenOptions::new()
            .create(true)
            .append(true)
            .open(&path)
            .map_err(|e| Error::io(&path, e))?;
        file.write_all(line.as_bytes())
            .and_then(|()| file.sync_data())
            .map_err(|e| Error::io(&path, e))?;
        self.rows.push(row);
        self.write_csv()
    }

    /// Writes every row as `results.csv`, atomically.
    pub fn write_csv(&self) -> Result<()> {
        write_csv(&self.dir.join(CSV), &self.metrics, &self.rows)
    }
}

/// `rows` as CSV: identity, BPMSE, bands, the other metrics, counts, where it rendered, then
/// timings last.
pub fn write_csv(path: &Path, metrics: &[String], rows: &[Row]) -> Result<()> {
    let mut text = String::from(
        "key,scene,sampler,spp,seed,width,height,backend,bpmse,mono_bpmse,bpmse_evolved,mono_bpmse_evolved",
    );
    for band in 1..=BANDS {
        text += &format!(",mono_band{band}");
    }
    for m in metrics {
        text += &format!(",{m}");
    }
    text += ",sample_tests,hits,adapter,sample_bounds,sample_ms,render_ms,compile_ms,metrics_ms\n";
    for r in rows {
        text += &format!(
            "{},{},{},{},{},{},{},{},{},{},{},{}",
            r.key,
            csv_field(&r.scene),
            r.sampler,
            r.spp,
            r.seed,
            r.width,
            r.height,
            r.backend,
            r.bpmse,
            r.mono_bpmse,
            r.bpmse_evolved,
            r.mono_bpmse_evolved
        );
        for band in r.mono_bands {
            text += &format!(",{band}");
        }
        for m in metrics {
            text += &r.metrics.get(m).map_or(",".into(), |v| format!(",{v}"));
        }
        text += &format!(
            ",{},{},{},{},{:.3},{:.3},{:.3},{:.3}\n",
            r.sample_tests,
            r.hits,
            csv_field(&r.adapter),
            r.sample_bounds
                .map_or("", |on| if on { "on" } else { "off" }),
            r.sample_ms,
            r.render_ms,
            r.compile_ms,
            r.metrics_ms
        );
    }
    write_atomically(path, |tmp| {
        std::fs::write(tmp, &text).map_err(|e| Error::io(tmp, e))
    })
}

/// Quotes a field holding a comma or quote (scene names come from file names).
fn csv_field(text: &str) -> String {
    if text.contains([',', '"', '\n']) {
        format!("\"{}\"", text.replace('"', "\"\""))
    } else {
        text.to_string()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn row(key: &str) -> Row {
        Row {
            key: key.into(),
            scene: "a,b".into(),
            sampler: "random".into(),
            spp: 4,
            seed: 0,
            width: 8,
            height: 6,
            backend: "cpu".into(),
            bpmse: 0.1,
            mono_bpmse: 0.05,
            bpmse_evolved: 0.2,
            mono_bpmse_evolved: 0.1,
            mono_bands: [1.0; BANDS],
            metrics: BTreeMap::from([("psnr".to_string(), 30.5)]),
            sample_tests: 10,
            hits: 5,
            sample_ms: 1.0,
            render_ms: 2.0,
            compile_ms: 0.5,
            metrics_ms: 3.0,
            adapter: "llvmpipe (LLVM 15.0.6, 256 bits)".into(),
            sample_bounds: Some(false),
        }
    }

    #[test]
    fn a_row_cut_off_by_a_kill_is_dropped_and_a_damaged_one_named() {
        let dir = tempfile::tempdir().expect("temp dir");
        let metrics = vec!["psnr".to_string()];
        let mut log = ResultsLog::new(dir.path(), &metrics, Vec::new()).expect("log");
        log.append(row("1")).expect("append");
        log.append(row("2")).expect("append");
        let path = dir.path().join(JSONL);
        let mut text = std::fs::read_to_string(&path).expect("read");
        text += "{\"key\":\"3\",\"sce";
        std::fs::write(&path, &text).expect("write");
        let rows = read_rows(dir.path(), true).expect("rows");
        assert_eq!(
            rows,
            vec![row("1"), row("2")],
            "round trip, partial row dropped"
        );
        assert!(
            std::fs::read_to_string(&path)
                .expect("read")
                .ends_with("}\n")
        );
        let csv = std::fs::read_to_string(dir.path().join(CSV)).expect("csv");
        assert_eq!(csv.lines().count(), 3);
        assert!(
            csv.lines()
                .nth(1)
                .expect("row")
                .contains(",\"a,b\",random,4,")
        );
        assert!(
            csv.lines()
                .nth(1)
                .expect("row")
                .contains(",10,5,\"llvmpipe (LLVM 15.0.6, 256 bits)\",off,1.000,"),
            "{csv}"
        );
        std::fs::write(&path, "{}\n").expect("write");
        let error = read_rows(dir.path(), false)
            .expect_err("damaged")
            .to_string();
        assert!(error.contains("line 1: not a result row"), "{error}");
    }

    #[test]
    fn rows_written_before_the_adapter_was_recorded_still_read() {
        let mut old = serde_json::to_value(row("1")).expect("json");
        let fields = old.as_object_mut().expect("object");
        fields.remove("adapter");
        fields.remove("sample_bounds");
        let back: Row = serde_json::from_value(old).expect("an old row parses");
        assert_eq!((back.adapter.as_str(), back.sample_bounds), ("", None));
        assert!(back.same_results(&row("1")));
    }

    #[test]
    fn timings_and_test_counts_do_not_count_as_results() {
        let mut other = row("1");
        other.render_ms = 99.0;
        // A GPU with per-sample bounds makes fewer exact tests for the same image.
        other.sample_tests = 3;
        other.adapter = "NVIDIA H100".into();
        other.sample_bounds = Some(true);
        assert!(row("1").same_results(&other));
        other.hits = 6;
        assert!(!row("1").same_results(&other));
        other.hits = 5;
        other.bpmse = 0.2;
        assert!(!row("1").same_results(&other));
    }
}
