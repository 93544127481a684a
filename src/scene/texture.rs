//! Texture images: PNG (8 or 16 bit, sRGB or linear) and OpenEXR decoded to linear RGBA
//! f32, their box-filtered mip pyramids, and the frame's two flat texture tables.
//!
//! Both backends read these same texels; each filters them its own way (the shader in f32,
//! the oracle in f64).

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use super::format::ColorSpace;
use super::geometry::{TextureLevel, Textures};
use crate::error::{Error, Result};
use crate::image_io;

/// Texels of every level of every texture of a scene together: 2²³ RGBA f32 texels are
/// 128 MiB, one storage binding on lavapipe.
pub const MAX_TEXELS: u64 = 1 << 23;
/// Largest texture side.
pub const MAX_TEXTURE_SIZE: u32 = 16384;

/// A decoded image: linear RGBA, rows top to bottom.
#[derive(Debug, Clone, PartialEq)]
pub struct TextureImage {
    pub width: u32,
    pub height: u32,
    pub texels: Vec<[f32; 4]>,
}

impl TextureImage {
    /// The next mip level: half the size (at least 1), each texel the mean of the 2×2
    /// block above it (of the 2×1 or 1×2 block where a side is 1; odd sides drop their
    /// last row or column, as most GPU mip generators do).
    fn half(&self) -> Self {
        let (w, h) = ((self.width / 2).max(1), (self.height / 2).max(1));
        let at = |x: u32, y: u32| {
            self.texels[(y.min(self.height - 1) * self.width + x.min(self.width - 1)) as usize]
        };
        let (dx, dy) = ((self.width > 1) as u32, (self.height > 1) as u32);
        let mut texels = Vec::with_capacity((w * h) as usize);
        for y in 0..h {
            for x in 0..w {
                let (sx, sy) = (x * 2, y * 2);
                let block = [
                    at(sx, sy),
                    at(sx + dx, sy),
                    at(sx, sy + dy),
                    at(sx + dx, sy + dy),
                ];
                texels.push(std::array::from_fn(|c| {
                    (block.iter().map(|t| t[c] as f64).sum::<f64>() * 0.25) as f32
                }));
            }
        }
        Self {
            width: w,
            height: h,
            texels,
        }
    }

    /// Levels 0 (this image) … 1×1.
    pub fn mip_chain(self) -> Vec<Self> {
        let mut levels = vec![self];
        while let Some(last) = levels.last().filter(|l| l.width > 1 || l.height > 1) {
            let next = last.half();
            levels.push(next);
        }
        levels
    }
}

/// Reads a PNG or EXR texture (by extension); `space` says how a PNG's colour maps to linear
/// (sRGB unless told; EXR is linear and may not say otherwise).
pub fn load_image(path: &Path, space: Option<ColorSpace>) -> Result<TextureImage> {
    let bad = |why: String| Error::bad_input(format!("{}: {why}", path.display()));
    if !path.is_file() {
        return Err(bad("no such texture file".into()));
    }
    if image_io::is_exr(path) {
        if space == Some(ColorSpace::Srgb) {
            return Err(bad(
                "an EXR texture is linear; it cannot be color_space = \"srgb\"".into(),
            ));
        }
        // The header's size against the texel cap before anything is decoded.
        let meta = exr::meta::MetaData::read_from_file(path, false)
            .map_err(|e| bad(format!("cannot read EXR: {e}")))?;
        if let Some(h) = meta
            .headers
            .iter()
            .find(|h| h.layer_size.width() as u64 * h.layer_size.height() as u64 > MAX_TEXELS)
        {
            return Err(bad(format!(
                "{}×{} texels: a texture may have at most {MAX_TEXELS}",
                h.layer_size.width(),
                h.layer_size.height()
            )));
        }
        let (width, height, texels) = image_io::read_exr_rgba(path)?;
        return checked(
            path,
            TextureImage {
                width,
                height,
                texels,
            },
        );
    }
    let bytes = std::fs::read(path).map_err(|e| Error::io(path, e))?;
    decode_png(
        &bytes,
        space.unwrap_or(ColorSpace::Srgb),
        &path.display().to_string(),
    )
}

/// Decodes PNG bytes (a file, or an image embedded in a glTF buffer) named `what` in errors.
pub fn decode_png(bytes: &[u8], space: ColorSpace, what: &str) -> Result<TextureImage> {
    let bad = |why: String| Error::bad_input(format!("{what}: {why}"));
    let mut reader = image::ImageReader::new(std::io::Cursor::new(bytes))
        .with_guessed_format()
        .map_err(|e| bad(format!("cannot read image: {e}")))?;
    if reader.format() != Some(image::ImageFormat::Png) {
        return Err(bad(format!(
            "textures must be PNG or EXR; this is {}",
            reader
                .format()
                .map_or("an unknown format".to_string(), |f| format!("{f:?}"))
        )));
    }
    let mut limits = image::Limits::default();
    limits.max_image_width = Some(MAX_TEXTURE_SIZE);
    limits.max_image_height = Some(MAX_TEXTURE_SIZE);
    limits.max_alloc = Some(MAX_TEXELS * 16);
    reader.limits(limits);
    let decoded = reader
        .decode()
        .map_err(|e| bad(format!("cannot decode PNG: {e}")))?
        .into_rgba32f();
    let (width, height) = decoded.dimensions();
    let colour = |v: f32| match space {
        ColorSpace::Srgb => image_io::srgb_to_linear(v),
        ColorSpace::Linear => v,
    };
    let texels = decoded
        .pixels()
        .map(|p| [colour(p.0[0]), colour(p.0[1]), colour(p.0[2]), p.0[3]])
        .collect();
    checked(
        Path::new(what),
        TextureImage {
            width,
            height,
            texels,
        },
    )
}

fn checked(path: &Path, image: TextureImage) -> Result<TextureImage> {
    let bad = |why: String| Error::bad_input(format!("{}: {why}", path.display()));
    if image.width == 0 || image.height == 0 {
        return Err(bad("the texture is empty".into()));
    }
    if image.width > MAX_TEXTURE_SIZE || image.height > MAX_TEXTURE_SIZE {
        return Err(bad(format!(
            "{}×{} texels: each side must be at most {MAX_TEXTURE_SIZE}",
            image.width, image.height
        )));
    }
    if let Some(i) = image
        .texels
        .iter()
        .position(|t| t.iter().any(|v| !v.is_finite()))
    {
        return Err(bad(format!(
            "texel ({}, {}) is {:?}: textures must hold finite values",
            i as u32 % image.width,
            i as u32 / image.width,
            image.texels[i]
        )));
    }
    Ok(image)
}

/// What identifies a texture among a scene's: the same file in the same colour space is
/// loaded once.
#[derive(Debug, Clone, PartialEq, Eq, Hash)]
pub struct TextureKey {
    pub source: PathBuf,
    pub space: ColorSpace,
}

/// The textures of a scene as they are added: each a run of mip levels in the flat tables.
#[derive(Debug, Default)]
pub struct TextureSet {
    pub tables: Textures,
    known: HashMap<TextureKey, (u32, u32)>,
}

impl TextureSet {
    /// First level and level count of the texture `key`, loading it with `load` the first
    /// time; refuses to grow past [`MAX_TEXELS`].
    pub fn add(
        &mut self,
        key: TextureKey,
        load: impl FnOnce() -> Result<TextureImage>,
    ) -> Result<(u32, u32)> {
        if let Some(&found) = self.known.get(&key) {
            return Ok(found);
        }
        let levels = load()?.mip_chain();
        let texels: u64 = levels.iter().map(|l| l.texels.len() as u64).sum();
        let total = self.tables.texels.len() as u64 + texels;
        if total > MAX_TEXELS {
            return Err(Error::Limits(format!(
                "{}: the scene's textures with their mip levels need {total} texels, more than the {MAX_TEXELS} one binding holds",
                key.source.display()
            )));
        }
        let first = self.tables.levels.len() as u32;
        let opaque = levels[0].texels.iter().all(|t| t[3] == 1.0) as u32;
        for level in levels {
            self.tables.levels.push(TextureLevel {
                offset: self.tables.texels.len() as u32,
                width: level.width,
                height: level.height,
                opaque,
            });
            self.tables.texels.extend(level.texels);
        }
        let found = (first, self.tables.levels.len() as u32 - first);
        self.known.insert(key, found);
        Ok(found)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn mip_chain_averages_blocks_down_to_one_texel() {
        let texels = (0..8 * 4).map(|i| [i as f32, 0.0, 0.0, 1.0]).collect();
        let levels = TextureImage {
            width: 8,
            height: 4,
            texels,
        }
        .mip_chain();
        let sizes: Vec<_> = levels.iter().map(|l| (l.width, l.height)).collect();
        assert_eq!(sizes, [(8, 4), (4, 2), (2, 1), (1, 1)]);
        // Level 1 texel (0, 0) = mean of 0, 1, 8, 9.
        assert_eq!(levels[1].texels[0][0], 4.5);
        // The 1×1 level is the mean of all (a power-of-two image loses nothing).
        assert_eq!(levels[3].texels[0][0], 15.5);
    }

    #[test]
    fn a_texture_is_loaded_once_and_the_cap_holds() {
        let mut set = TextureSet::default();
        let key = TextureKey {
            source: "a.png".into(),
            space: ColorSpace::Srgb,
        };
        let image = || {
            Ok(TextureImage {
                width: 4,
                height: 4,
                texels: vec![[0.5; 4]; 16],
            })
        };
        assert_eq!(set.add(key.clone(), image).expect("added"), (0, 3));
        assert_eq!(
            set.add(key, || panic!("loaded twice")).expect("known"),
            (0, 3)
        );
        assert_eq!(set.tables.texels.len(), 16 + 4 + 1);
        let huge = TextureKey {
            source: "huge.png".into(),
            space: ColorSpace::Linear,
        };
        let err = set
            .add(huge, || {
                Ok(TextureImage {
                    width: 4096,
                    height: 4096,
                    texels: vec![[0.0; 4]; 4096 * 4096],
                })
            })
            .expect_err("over the cap");
        assert!(err.to_string().contains("huge.png"), "{err}");
    }
}
