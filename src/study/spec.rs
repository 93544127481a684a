//! The study file (`studies/*.toml`): which scenes, samplers, sample counts and seeds to
//! measure, validated like scene files (unknown keys, unknown names, empty lists and
//! nonsense values are one error naming the file, the field and the value).

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};
use crate::sampling::SamplerKind;
use crate::scene::Scene;

/// Largest spp a study run may ask for (the renderer's 16384-spp references are separate).
pub const MAX_SPP: u32 = 16384;
/// Largest number of runs one study may hold (scenes × samplers × spp levels × seeds).
pub const MAX_RUNS: u64 = 1_000_000;
/// Largest image a study renders: 4096 × 4096 pixels.
pub const MAX_PIXELS: u64 = 4096 * 4096;

/// The study file as written.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StudyFile {
    #[serde(default)]
    pub description: String,
    /// Scene files, relative to the study file.
    pub scenes: Vec<PathBuf>,
    pub samplers: Vec<String>,
    pub spp: Vec<u32>,
    pub seeds: Vec<u32>,
    /// Render every scene this wide, keeping its aspect ratio; absent: the scene's size.
    #[serde(default)]
    pub width: Option<u32>,
    /// Extra metrics beyond BPMSE (RGB and mono, CSF and evolved weights), which every run
    /// records; absent: all of them.
    #[serde(default)]
    pub metrics: Option<Vec<String>>,
    #[serde(default)]
    pub reference: ReferenceSpec,
    #[serde(default)]
    pub report: ReportSpec,
}

/// How references are rendered: padded stratified sampling (study §6.3).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ReferenceSpec {
    #[serde(default = "default_reference_spp")]
    pub spp: u32,
    /// Kept apart from the run seeds so no run shares its samples with the reference.
    #[serde(default = "default_reference_seed")]
    pub seed: u32,
}

fn default_reference_spp() -> u32 {
    4096
}

fn default_reference_seed() -> u32 {
    0x5eed_0000
}

impl Default for ReferenceSpec {
    fn default() -> Self {
        Self {
            spp: default_reference_spp(),
            seed: default_reference_seed(),
        }
    }
}

/// What the report shows beyond the fixed sections.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ReportSpec {
    /// BPMSE a run must reach for "time to quality"; absent: each scene's reference against
    /// itself quantised to 8 bits (what an 8-bit display cannot show anyway).
    #[serde(default)]
    pub target_bpmse: Option<f64>,
    /// spp of the render crops shown next to their heatmaps; absent: the largest spp ≤ 16.
    #[serde(default)]
    pub crop_spp: Option<u32>,
    /// Star discrepancy of 1×1 … 4×4 pixel tiles against normalised BPMSE (Fig. 6.5), for
    /// spp levels up to this (the measurement grows steeply with the point count); 0: off.
    #[serde(default = "default_discrepancy_max_spp")]
    pub discrepancy_max_spp: u32,
    /// Ostromoukhov dithering of each reference to spp + 1 levels as a lower bound (§6.5).
    #[serde(default = "default_true")]
    pub dither: bool,
}

fn default_discrepancy_max_spp() -> u32 {
    16
}

fn default_true() -> bool {
    true
}

impl Default for ReportSpec {
    fn default() -> Self {
        Self {
            target_bpmse: None,
            crop_spp: None,
            discrepancy_max_spp: default_discrepancy_max_spp(),
            dither: true,
        }
    }
}

/// One scene of a study, as loaded: its name, file and a fingerprint of the file's bytes,
/// so results keyed by it change when the scene does.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StudyScene {
    pub name: String,
    pub path: PathBuf,
    pub fingerprint: String,
    pub size: [u32; 2],
}

/// A validated study: what determines every result. Saved in the output folder
/// (`study.json`) so resume and merge can refuse results of another study.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Study {
    pub name: String,
    pub description: String,
    pub scenes: Vec<StudyScene>,
    pub samplers: Vec<String>,
    pub spp: Vec<u32>,
    pub seeds: Vec<u32>,
    pub metrics: Vec<String>,
    pub reference: ReferenceSpec,
    pub report: ReportSpec,
}

/// The metrics a study can record besides BPMSE, which it always records.
pub const EXTRA_METRICS: [&str; 8] = [
    "mse", "rmse", "psnr", "psqnr", "ssim", "mssim", "msssim", "flip",
];

impl Study {
    /// Reads and validates a study file; scene paths are relative to it.
    pub fn load(path: &Path) -> Result<Self> {
        let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
        let file_name = path.display().to_string();
        let file: StudyFile = toml::from_str(&text)
            .map_err(|e| Error::bad_input(format!("{file_name}: {}", e.to_string().trim_end())))?;
        let name = path
            .file_stem()
            .map_or_else(|| "study".into(), |s| s.to_string_lossy().into_owned());
        let base = path.parent().unwrap_or(Path::new("."));
        Self::from_file(file, &name, base, &file_name)
    }

    fn from_file(file: StudyFile, name: &str, base: &Path, file_name: &str) -> Result<Self> {
        let fail =
            |field: &str, why: String| Error::bad_input(format!("{file_name}: {field}: {why}"));
        for (field, empty) in [
            ("scenes", file.scenes.is_empty()),
            ("samplers", file.samplers.is_empty()),
            ("spp", file.spp.is_empty()),
            ("seeds", file.seeds.is_empty()),
        ] {
            if empty {
                return Err(fail(
                    field,
                    "the list is empty; a study needs at least one".into(),
                ));
            }
        }
        for sampler in &file.samplers {
            sampler
                .parse::<SamplerKind>()
                .map_err(|e| fail("samplers", e.to_string()))?;
        }
        if let Some(&bad) = file.spp.iter().find(|&&s| s == 0 || s > MAX_SPP) {
            return Err(fail(
                "spp",
                format!("{bad}: each level must be in 1..={MAX_SPP}"),
            ));
        }
        if !(1..=MAX_SPP).contains(&file.reference.spp) {
            return Err(fail(
                "reference.spp",
                format!("{}: must be in 1..={MAX_SPP}", file.reference.spp),
            ));
        }
        if let Some(&max) = file.spp.iter().max()
            && max >= file.reference.spp
        {
            return Err(fail(
                "reference.spp",
                format!(
                    "{} is not above the largest run ({max} spp): a reference must be far better than what it measures",
                    file.reference.spp
                ),
            ));
        }
        if let Some(target) = file.report.target_bpmse
            && !(target.is_finite() && target > 0.0)
        {
            return Err(fail(
                "report.target_bpmse",
                format!("{target}: must be a positive number"),
            ));
        }
        if let Some(crop) = file.report.crop_spp
            && !file.spp.contains(&crop)
        {
            return Err(fail(
                "report.crop_spp",
                format!("{crop} is not one of the spp levels"),
            ));
        }
        // 4×4-pixel tiles of the largest level must stay measurable.
        let discrepancy_cap = (crate::analysis::discrepancy::MAX_POINTS_PER_TILE / 16) as u32;
        if file.report.discrepancy_max_spp > discrepancy_cap {
            return Err(fail(
                "report.discrepancy_max_spp",
                format!(
                    "{}: at most {discrepancy_cap} (4×4-pixel tiles of {} points each)",
                    file.report.discrepancy_max_spp,
                    crate::analysis::discrepancy::MAX_POINTS_PER_TILE
                ),
            ));
        }
        if file.width == Some(0) {
            return Err(fail("width", "0: must be at least 1 pixel".into()));
        }
        for (field, list) in [("samplers", &file.samplers)] {
            if let Some(dup) = first_duplicate(list) {
                return Err(fail(field, format!("'{dup}' is listed twice")));
            }
        }
        if let Some(dup) = first_duplicate(&file.spp) {
            return Err(fail("spp", format!("{dup} is listed twice")));
        }
        if let Some(dup) = first_duplicate(&file.seeds) {
            return Err(fail("seeds", format!("{dup} is listed twice")));
        }
        if file.seeds.contains(&file.reference.seed) {
            return Err(fail(
                "reference.seed",
                format!(
                    "{} is also a run seed: runs would share the reference's samples",
                    file.reference.seed
                ),
            ));
        }
        let metrics = match file.metrics {
            None => EXTRA_METRICS.iter().map(|m| m.to_string()).collect(),
            Some(list) => {
                if let Some(bad) = list.iter().find(|m| !EXTRA_METRICS.contains(&m.as_str())) {
                    return Err(fail(
                        "metrics",
                        format!(
                            "unknown metric '{bad}': choose from {} (BPMSE is always recorded)",
                            EXTRA_METRICS.join(", ")
                        ),
                    ));
                }
                if let Some(dup) = first_duplicate(&list) {
                    return Err(fail("metrics", format!("'{dup}' is listed twice")));
                }
                list
            }
        };
        let mut scenes = Vec::new();
        for relative in &file.scenes {
            let path = base.join(relative);
            let bytes = std::fs::read(&path)
                .map_err(|e| fail("scenes", format!("{}: {e}", path.display())))?;
            let scene = Scene::load(&path)?;
            let size = file
                .width
                .map_or(scene.resolution(), |w| scene.size_at_width(w));
            if size[0] as u64 * size[1] as u64 > MAX_PIXELS {
                return Err(fail(
                    "width",
                    format!(
                        "{}×{} for {}: more than {MAX_PIXELS} pixels",
                        size[0], size[1], scene.name
                    ),
                ));
            }
            if scenes.iter().any(|s: &StudyScene| s.name == scene.name) {
                return Err(fail(
                    "scenes",
                    format!("two scenes are named '{}'", scene.name),
                ));
            }
            scenes.push(StudyScene {
                name: scene.name,
                path,
                fingerprint: format!(
                    "{:016x}",
                    crate::checkpoint::fingerprint([bytes.as_slice()])
                ),
                size,
            });
        }
        let runs = scenes.len() as u64
            * file.samplers.len() as u64
            * file.spp.len() as u64
            * file.seeds.len() as u64;
        if runs > MAX_RUNS {
            return Err(fail(
                "scenes",
                format!("{runs} runs in all: more than {MAX_RUNS}"),
            ));
        }
        Ok(Self {
            name: name.into(),
            description: file.description,
            scenes,
            samplers: file.samplers,
            spp: file.spp,
            seeds: file.seeds,
            metrics,
            reference: file.reference,
            report: file.report,
        })
    }

    /// The spp of the crops in the report.
    pub fn crop_spp(&self) -> u32 {
        self.report.crop_spp.unwrap_or_else(|| {
            let mut levels = self.spp.clone();
            levels.sort_unstable();
            levels
                .iter()
                .rev()
                .copied()
                .find(|&s| s <= 16)
                .unwrap_or(levels[0])
        })
    }

    /// Everything that must agree for two result folders to be parts of one study: the
    /// study minus scene file locations (shards may run from different checkouts).
    pub fn identity(&self) -> serde_json::Value {
        let mut copy = self.clone();
        for scene in &mut copy.scenes {
            scene.path = PathBuf::new();
        }
        serde_json::to_value(copy).unwrap_or_default()
    }
}

fn first_duplicate<T: PartialEq + Clone>(list: &[T]) -> Option<T> {
    list.iter()
        .enumerate()
        .find(|(i, v)| list[..*i].contains(v))
        .map(|(_, v)| v.clone())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse(text: &str) -> Result<Study> {
        let file: StudyFile = toml::from_str(text).map_err(|e| Error::bad_input(e.to_string()))?;
        let scenes = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes");
        Study::from_file(file, "t", &scenes, "t.toml")
    }

    const GOOD: &str = r#"
        scenes = ["01-billboard-motion.toml"]
        samplers = ["random", "hwlds"]
        spp = [1, 4]
        seeds = [0]
        width = 128
    "#;

    #[test]
    fn a_good_study_loads_with_scaled_sizes() {
        let study = parse(GOOD).expect("valid");
        assert_eq!(study.scenes[0].size, [128, 96]);
        assert_eq!(study.metrics.len(), EXTRA_METRICS.len());
        assert_eq!(study.crop_spp(), 4);
    }

    #[test]
    fn bad_studies_name_the_field_and_value() {
        for (edit, expected) in [
            (
                GOOD.replace("spp = [1, 4]", "spp = []"),
                "spp: the list is empty",
            ),
            (
                GOOD.replace("\"hwlds\"", "\"hwldz\""),
                "unknown sampler 'hwldz'",
            ),
            (GOOD.replace("spp = [1, 4]", "spp = [1, 0]"), "spp: 0"),
            (
                GOOD.replace("spp = [1, 4]", "spp = [4, 4]"),
                "4 is listed twice",
            ),
            (
                GOOD.replace(
                    "width = 128",
                    "width = 128\nmetrics = [\"psnr\", \"lpips\"]",
                ),
                "unknown metric 'lpips'",
            ),
            (
                GOOD.replace("width = 128", "widht = 128"),
                "unknown field `widht`",
            ),
            (
                GOOD.replace("01-billboard-motion", "99-missing"),
                "99-missing.toml",
            ),
            (
                GOOD.replace("width = 128", "width = 128\n[reference]\nspp = 4"),
                "reference.spp: 4 is not above",
            ),
            (
                GOOD.replace("width = 128", "width = 128\n[reference]\nseed = 0"),
                "reference.seed: 0 is also a run seed",
            ),
        ] {
            let error = parse(&edit).expect_err(expected).to_string();
            assert!(
                error.contains(expected),
                "{error:?} should contain {expected:?}"
            );
        }
    }
}
