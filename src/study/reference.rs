//! References of a study's scenes: padded stratified renders at the study's reference spp,
//! cached in `DIR/references/` next to a sidecar that holds their key and a checksum of the
//! image file, so a stale or damaged reference is rendered again rather than trusted.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::checkpoint::fingerprint;
use crate::error::{Error, Result};
use crate::image_io::{self, Image, write_atomically};
use crate::metrics::{bpmse, weights};
use crate::progress::Progress;
use crate::render::{RenderSettings, Renderer};
use crate::sampling::SamplerKind;
use crate::scene::Scene;

use super::spec::Study;

pub const FOLDER: &str = "references";

/// A scene's reference with what the report needs of it.
pub struct Reference {
    pub image: Image,
    /// BPMSE (RGB, CSF weights) of the reference quantised to 8-bit sRGB: the error an
    /// 8-bit display shows anyway, the default "time to quality" target.
    pub quantised_bpmse: f64,
    pub render_ms: f64,
}

#[derive(Serialize, Deserialize)]
struct Sidecar {
    key: String,
    image_checksum: String,
    quantised_bpmse: f64,
    render_ms: f64,
}

/// Where scene `index`'s reference lives in `dir`.
pub fn path(dir: &Path, study: &Study, index: usize) -> PathBuf {
    let scene = &study.scenes[index];
    dir.join(FOLDER).join(format!(
        "{}-{}x{}-{}spp.exr",
        scene.name, scene.size[0], scene.size[1], study.reference.spp
    ))
}

fn key(study: &Study, index: usize, backend: &str) -> String {
    let scene = &study.scenes[index];
    let identity = format!(
        "strata {} | {} {} {}x{} | reference {} spp seed {} | {backend}",
        env!("CARGO_PKG_VERSION"),
        scene.name,
        scene.fingerprint,
        scene.size[0],
        scene.size[1],
        study.reference.spp,
        study.reference.seed
    );
    format!("{:016x}", fingerprint([identity.as_bytes()]))
}

fn sidecar_path(image: &Path) -> PathBuf {
    image.with_extension("json")
}

/// Loads scene `index`'s reference if its sidecar matches, else renders it (resuming an
/// interrupted reference render from its checkpoint). `note` hears why a cached file was
/// not used.
pub fn load_or_render(
    renderer: &mut Renderer,
    study: &Study,
    index: usize,
    dir: &Path,
    progress: &dyn Progress,
    note: &dyn Fn(&str),
) -> Result<Reference> {
    let backend = renderer.backend_name();
    let image_path = path(dir, study, index);
    let key = key(study, index, backend);
    match load(&image_path, &key) {
        Ok(Some(reference)) => return Ok(reference),
        Ok(None) => {}
        Err(why) => note(&format!(
            "reference {} not used, rendering it again: {why}",
            image_path.display()
        )),
    }
    let scene = Scene::load(&study.scenes[index].path)?;
    let mut settings = RenderSettings::new(SamplerKind::Stratified, study.reference.spp);
    settings.seed = study.reference.seed;
    settings.size = Some(study.scenes[index].size);
    let mut partial = image_path.clone().into_os_string();
    partial.push(".partial");
    settings.checkpoint = Some(partial.into());
    let folder = dir.join(FOLDER);
    std::fs::create_dir_all(&folder).map_err(|e| Error::io(&folder, e))?;
    let rendered = renderer.render(&scene, &settings, progress)?;
    let image = Image::new(rendered.width, rendered.height, rendered.pixels);
    store(&image_path, &key, image, rendered.stats.timings.total_ms)
}

/// Writes `image` as the cached reference at `image_path` with its sidecar (`key`, the
/// image file's checksum), so [`load`] can verify it later.
pub fn store(image_path: &Path, key: &str, image: Image, render_ms: f64) -> Result<Reference> {
    let reference = Reference {
        quantised_bpmse: quantised_bpmse(&image)?,
        render_ms,
        image,
    };
    let r = &reference.image;
    image_io::write_exr(image_path, r.width, r.height, &r.pixels)?;
    let bytes = std::fs::read(image_path).map_err(|e| Error::io(image_path, e))?;
    let sidecar = Sidecar {
        key: key.into(),
        image_checksum: format!("{:016x}", fingerprint([bytes.as_slice()])),
        quantised_bpmse: reference.quantised_bpmse,
        render_ms: reference.render_ms,
    };
    let json =
        serde_json::to_string_pretty(&sidecar).map_err(|e| Error::bad_input(e.to_string()))?;
    let side = sidecar_path(image_path);
    write_atomically(&side, |tmp| {
        std::fs::write(tmp, json).map_err(|e| Error::io(tmp, e))
    })?;
    Ok(reference)
}

/// The cached reference at `image_path` if its sidecar holds `key` and the image matches its
/// checksum; `None` when there is none, or why it cannot be trusted.
pub fn load(image_path: &Path, key: &str) -> std::result::Result<Option<Reference>, String> {
    let side = sidecar_path(image_path);
    let Ok(text) = std::fs::read_to_string(&side) else {
        return Ok(None);
    };
    let sidecar: Sidecar =
        serde_json::from_str(&text).map_err(|e| format!("{}: {e}", side.display()))?;
    if sidecar.key != key {
        return Err("it was rendered for other settings".into());
    }
    let bytes = std::fs::read(image_path).map_err(|e| e.to_string())?;
    if format!("{:016x}", fingerprint([bytes.as_slice()])) != sidecar.image_checksum {
        return Err("the image does not match its checksum".into());
    }
    let (width, height, pixels) = image_io::read_exr(image_path).map_err(|e| e.to_string())?;
    Ok(Some(Reference {
        image: Image::new(width, height, pixels),
        quantised_bpmse: sidecar.quantised_bpmse,
        render_ms: sidecar.render_ms,
    }))
}

/// A loaded reference of an existing study folder (for reports), checked like the cache.
pub fn load_existing(dir: &Path, study: &Study, index: usize, backend: &str) -> Option<Reference> {
    load(&path(dir, study, index), &key(study, index, backend))
        .ok()
        .flatten()
}

/// BPMSE of `image` against itself rounded to 8-bit sRGB.
pub fn quantised_bpmse(image: &Image) -> Result<f64> {
    let quantised = Image::new(
        image.width,
        image.height,
        image
            .pixels
            .iter()
            .map(|p| p.map(|v| image_io::srgb_to_linear(image_io::srgb8(v) as f32 / 255.0)))
            .collect(),
    );
    let w = weights::csf_weights(weights::DEFAULT_PPD, weights::DEFAULT_F0);
    bpmse::bpmse(image, &quantised, &w, bpmse::ColourMode::Rgb)
}
