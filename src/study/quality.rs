//! Reference quality (study §6.3, Table 6.1): each scene's padded stratified reference
//! rendered with two seeds, and the PSNR between the two. References are cached next to
//! the table with checksummed sidecars and render resumably, so a full-size 16384-spp batch
//! can be stopped and continued.

use std::path::{Path, PathBuf};

use crate::checkpoint::fingerprint;
use crate::error::{Error, Result};
use crate::image_io::{Image, write_atomically};
use crate::metrics::basic;
use crate::progress::Progress;
use crate::render::{RenderSettings, Renderer};
use crate::sampling::SamplerKind;
use crate::scene::Scene;

use super::reference;

/// Table 6.1 of the study: scene number, name, PSNR (dB) between its two references.
pub const TABLE_6_1: [(u32, &str, f64); 20] = [
    (1, "Blank billboard in motion", 71.87),
    (2, "Blank billboard in motion and defocus", 48.38),
    (3, "Blank billboard in 1x defocus", 68.22),
    (4, "Blank billboard in 2x defocus", 66.89),
    (5, "Blank billboard in 3x defocus", 65.66),
    (6, "Blank billboard with camera zooming", 70.22),
    (7, "8x8 checkerboarded billboard with camera zooming", 61.54),
    (8, "8x8 checkerboarded billboard in defocus", 60.46),
    (9, "16x16 checkerboarded billboard in defocus", 56.97),
    (10, "32x32 checkerboarded billboard in defocus", 53.94),
    (11, "64x64 checkerboarded billboard in defocus", 51.06),
    (12, "Checkerboard in partial defocus", 53.10),
    (
        13,
        "Checkerboard in partial defocus with texture filtering",
        59.03,
    ),
    (
        14,
        "Checkerboard with high amount of parallel motion",
        53.87,
    ),
    (15, "Checkerboard with low amount of parallel motion", 54.31),
    (16, "Checkerboard in focus", 69.67),
    (17, "Fairy Forest", 66.76),
    (18, "Mustang in defocus and motion", 63.50),
    (19, "Mustang in motion", 71.05),
    (20, "Mustang in defocus", 71.21),
];

/// The study's number of a bundled scene file (`NN-name.toml`), if it has one.
pub fn study_number(scene: &Scene) -> Option<u32> {
    scene.name.split('-').next()?.parse().ok()
}

/// One scene's reference quality.
#[derive(Debug, Clone)]
pub struct Quality {
    pub scene: String,
    pub size: [u32; 2],
    pub spp: u32,
    pub psnr: f64,
    pub psqnr: f64,
    /// The study's Table 6.1 value for this scene, if it is one of the study's.
    pub study_psnr: Option<f64>,
    pub render_ms: f64,
}

/// What to measure: the image size (`None`: the scene's), spp and the two seeds.
#[derive(Debug, Clone, Copy)]
pub struct Batch {
    pub size: Option<[u32; 2]>,
    pub spp: u32,
    pub seeds: [u32; 2],
}

/// Renders (or loads) `scene`'s two references into `dir` and measures them against each
/// other.
pub fn measure(
    renderer: &mut Renderer,
    scene: &Scene,
    batch: Batch,
    dir: &Path,
    progress: &dyn Progress,
) -> Result<Quality> {
    let Batch { size, spp, seeds } = batch;
    // The cache key covers the scene file's bytes, so an edited scene renders again.
    let scene_bytes = match &scene.path {
        Some(path) => std::fs::read(path).map_err(|e| Error::io(path, e))?,
        None => scene.name.clone().into_bytes(),
    };
    let scene_bytes = scene_bytes.as_slice();
    if seeds[0] == seeds[1] {
        return Err(Error::bad_input(format!(
            "seeds {} and {}: a reference's quality is measured between two different seeds",
            seeds[0], seeds[1]
        )));
    }
    std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, e))?;
    let [w, h] = size.unwrap_or(scene.resolution());
    let mut images: Vec<Image> = Vec::new();
    let mut render_ms = 0.0;
    for seed in seeds {
        let path = dir.join(format!("{}-{w}x{h}-{spp}spp-seed{seed}.exr", scene.name));
        let key = format!(
            "{:016x}",
            fingerprint([
                scene_bytes,
                env!("CARGO_PKG_VERSION").as_bytes(),
                renderer.backend_name().as_bytes(),
                &w.to_le_bytes(),
                &h.to_le_bytes(),
                &spp.to_le_bytes(),
                &seed.to_le_bytes(),
            ])
        );
        if let Ok(Some(cached)) = reference::load(&path, &key) {
            render_ms += cached.render_ms;
            images.push(cached.image);
            continue;
        }
        let mut settings = RenderSettings::new(SamplerKind::Stratified, spp);
        settings.seed = seed;
        settings.size = Some([w, h]);
        let mut partial = path.clone().into_os_string();
        partial.push(".partial");
        settings.checkpoint = Some(PathBuf::from(partial));
        let image = renderer.render(scene, &settings, progress)?;
        let ms = image.stats.timings.total_ms;
        let image = Image::new(image.width, image.height, image.pixels);
        render_ms += ms;
        images.push(reference::store(&path, &key, image, ms)?.image);
    }
    Ok(Quality {
        scene: scene.name.clone(),
        size: [w, h],
        spp,
        psnr: basic::psnr(&images[0], &images[1])?,
        psqnr: basic::psqnr(&images[0], &images[1])?,
        study_psnr: study_number(scene)
            .and_then(|n| TABLE_6_1.iter().find(|t| t.0 == n))
            .map(|t| t.2),
        render_ms,
    })
}

/// Writes `reference-quality.csv` and `.md` (the table next to the study's) into `dir`.
pub fn write_table(dir: &Path, rows: &[Quality]) -> Result<()> {
    let mut csv = String::from("scene,width,height,spp,psnr_db,psqnr_db,study_psnr_db,render_ms\n");
    let mut md = String::from(
        "| scene | size | spp | PSNR (dB) | PSQNR (dB) | study (Table 6.1) | difference |\n|---|---|---|---|---|---|---|\n",
    );
    for q in rows {
        let study = q.study_psnr.map_or(String::new(), |v| format!("{v:.2}"));
        csv += &format!(
            "{},{},{},{},{:.3},{:.3},{study},{:.0}\n",
            q.scene, q.size[0], q.size[1], q.spp, q.psnr, q.psqnr, q.render_ms
        );
        md += &format!(
            "| {} | {}×{} | {} | {:.2} | {:.2} | {} | {} |\n",
            q.scene,
            q.size[0],
            q.size[1],
            q.spp,
            q.psnr,
            q.psqnr,
            if study.is_empty() {
                "–".into()
            } else {
                study
            },
            q.study_psnr
                .map_or("–".into(), |v| format!("{:+.2}", q.psnr - v))
        );
    }
    for (name, text) in [("reference-quality.csv", csv), ("reference-quality.md", md)] {
        let path = dir.join(name);
        write_atomically(&path, |tmp| {
            std::fs::write(tmp, &text).map_err(|e| Error::io(tmp, e))
        })?;
    }
    Ok(())
}
