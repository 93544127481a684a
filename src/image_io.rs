//! Image files: 32-bit float linear RGB EXR for renders, 8-bit sRGB PNG for previews.
//! Every write goes to a temporary file next to the target and is renamed into place, so a
//! failed or interrupted run never leaves a half-written image.

use std::path::{Path, PathBuf};

use crate::error::{Error, Result};

/// A linear RGB image, row-major.
#[derive(Debug, Clone, PartialEq)]
pub struct Image {
    pub width: u32,
    pub height: u32,
    pub pixels: Vec<[f32; 3]>,
}

impl Image {
    pub fn new(width: u32, height: u32, pixels: Vec<[f32; 3]>) -> Self {
        assert_eq!(
            pixels.len(),
            width as usize * height as usize,
            "pixel count"
        );
        Self {
            width,
            height,
            pixels,
        }
    }

    /// Rec. 709 luminance of each pixel.
    pub fn luminance(&self) -> Vec<f32> {
        self.pixels.iter().map(|p| luminance(*p)).collect()
    }

    /// One channel as a plane.
    pub fn channel(&self, c: usize) -> Vec<f32> {
        self.pixels.iter().map(|p| p[c]).collect()
    }
}

pub fn luminance(p: [f32; 3]) -> f32 {
    0.2126 * p[0] + 0.7152 * p[1] + 0.0722 * p[2]
}

/// Reads an EXR (linear) or a PNG/other 8-bit image (sRGB, decoded to linear), and rejects
/// NaN or infinite pixels.
pub fn read_image(path: &Path) -> Result<Image> {
    let image = if is_exr(path) {
        if !path.exists() {
            return Err(Error::bad_input(format!(
                "{}: no such file",
                path.display()
            )));
        }
        let (w, h, pixels) = read_exr(path)?;
        Image::new(w, h, pixels)
    } else {
        let decoded = image::open(path)
            .map_err(|e| Error::bad_input(format!("{}: cannot read image: {e}", path.display())))?
            .to_rgb8();
        let (w, h) = decoded.dimensions();
        let pixels = decoded
            .pixels()
            .map(|p| p.0.map(|v| srgb_to_linear(v as f32 / 255.0)))
            .collect();
        Image::new(w, h, pixels)
    };
    if let Some((i, p)) = image
        .pixels
        .iter()
        .enumerate()
        .find(|(_, p)| p.iter().any(|v| !v.is_finite()))
    {
        return Err(Error::bad_input(format!(
            "{}: pixel ({}, {}) is {:?}: images must hold finite values",
            path.display(),
            i as u32 % image.width,
            i as u32 / image.width,
            p
        )));
    }
    Ok(image)
}

/// Inverse of [`linear_to_srgb`].
pub fn srgb_to_linear(v: f32) -> f32 {
    if v <= 0.040_45 {
        v / 12.92
    } else {
        ((v + 0.055) / 1.055).powf(2.4)
    }
}

/// Whether `path` names an EXR file (by extension); other images are 8-bit sRGB.
pub fn is_exr(path: &Path) -> bool {
    path.extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("exr"))
}

/// Writes an image by extension: `.exr` as linear f32, anything else as an sRGB PNG.
pub fn write_image(path: &Path, image: &Image) -> Result<()> {
    if is_exr(path) {
        write_exr(path, image.width, image.height, &image.pixels)
    } else {
        write_png(path, image.width, image.height, &image.pixels)
    }
}

/// Where writing `path` lands: `path`, or for a symlink the file it points to. A target that
/// exists and is not a regular file (a device such as /dev/null, a folder, a pipe) is refused:
/// renaming over it would replace it.
pub fn output_target(path: &Path) -> Result<PathBuf> {
    let not_regular = |p: &Path| {
        Error::bad_input(format!(
            "{}: exists and is not a regular file (a device, folder or pipe); strata writes \
             only regular files",
            p.display()
        ))
    };
    match std::fs::symlink_metadata(path) {
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(path.to_path_buf()),
        Err(e) => Err(Error::io(path, e)),
        Ok(meta) if meta.file_type().is_symlink() => {
            let resolved = std::fs::canonicalize(path).map_err(|_| {
                Error::bad_input(format!(
                    "{}: a symbolic link to nothing; give the file itself",
                    path.display()
                ))
            })?;
            if resolved.is_file() {
                Ok(resolved)
            } else {
                Err(not_regular(path))
            }
        }
        Ok(meta) if meta.is_file() => Ok(path.to_path_buf()),
        Ok(_) => Err(not_regular(path)),
    }
}

/// The folder a file path lies in ("." for a bare name).
fn folder_of(path: &Path) -> &Path {
    path.parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."))
}

/// The folder `target` (where writing `path` lands) lies in, which must exist.
fn existing_folder<'a>(path: &Path, target: &'a Path) -> Result<&'a Path> {
    let dir = folder_of(target);
    if !dir.is_dir() {
        return Err(Error::bad_input(format!(
            "{}: the folder {} does not exist",
            path.display(),
            dir.display()
        )));
    }
    Ok(dir)
}

/// A path's identity for comparing files that may not exist yet: the canonical folder and
/// the file name.
fn identity(path: &Path) -> Option<PathBuf> {
    let target = output_target(path).unwrap_or_else(|_| path.to_path_buf());
    let folder = std::fs::canonicalize(folder_of(&target)).ok()?;
    Some(folder.join(target.file_name()?))
}

/// Checks a command's outputs before any work: each in an existing folder and not an existing
/// non-regular file, no two the same file, and none the same file as an input.
pub fn check_outputs(inputs: &[&Path], outputs: &[&Path]) -> Result<()> {
    let mut seen: Vec<(PathBuf, &Path)> = Vec::new();
    for &output in outputs {
        let target = output_target(output)?;
        let dir = existing_folder(output, &target)?;
        if let Some(name) = target.file_name() {
            let tmp = temp_sibling(dir, &name.to_string_lossy());
            probe_folder(output, dir, &tmp)?;
            let _ = std::fs::remove_file(&tmp);
        }
        let id = identity(output)
            .ok_or_else(|| Error::bad_input(format!("{}: not a file name", output.display())))?;
        if let Some(input) = inputs.iter().find(|i| identity(i).as_ref() == Some(&id)) {
            return Err(Error::bad_input(format!(
                "{}: the same file as the input {}; it would be overwritten",
                output.display(),
                input.display()
            )));
        }
        if let Some((_, other)) = seen.iter().find(|(s, _)| *s == id) {
            return Err(Error::bad_input(format!(
                "{} and {}: the same file given for two outputs",
                other.display(),
                output.display()
            )));
        }
        seen.push((id, output));
    }
    Ok(())
}

/// Removes temporary siblings `.NAME.tmp-PID` of `name` in `dir` left by processes that no
/// longer run (killed while writing). Only where /proc tells which processes run.
/// Whether process `pid` runs (Linux `/proc`; elsewhere every process counts as alive).
pub fn process_alive(pid: u32) -> bool {
    !Path::new("/proc/self").exists() || Path::new(&format!("/proc/{pid}")).exists()
}

fn remove_stale_temps(dir: &Path, name: &str) {
    if !Path::new("/proc/self").exists() {
        return;
    }
    let prefix = format!(".{name}.tmp-");
    let Ok(entries) = std::fs::read_dir(dir) else {
        return;
    };
    for entry in entries.flatten() {
        let file = entry.file_name();
        let Some(pid) = file.to_str().and_then(|f| f.strip_prefix(&prefix)) else {
            continue;
        };
        if !pid.parse::<u32>().is_ok_and(process_alive)
            && entry.file_type().is_ok_and(|t| t.is_file())
        {
            let _ = std::fs::remove_file(entry.path());
        }
    }
}

/// The temporary file a write to `name` in `dir` goes through.
fn temp_sibling(dir: &Path, name: &str) -> PathBuf {
    dir.join(format!(".{name}.tmp-{}", std::process::id()))
}

/// Creates `tmp`, so "cannot create files here" is said as such before any work (a folder
/// such as /proc exists but takes no new files).
fn probe_folder(path: &Path, dir: &Path, tmp: &Path) -> Result<()> {
    std::fs::File::create(tmp).map(drop).map_err(|e| {
        Error::bad_input(format!(
            "{}: cannot create a file in {}: {e}",
            path.display(),
            if dir.as_os_str().is_empty() {
                Path::new(".")
            } else {
                dir
            }
            .display()
        ))
    })
}

/// Writes `path` atomically: `write` fills a temporary sibling, which is then renamed. A
/// symlink is written through (its target replaced, the link kept); a target that is not a
/// regular file is refused; stale temporary siblings of killed runs are removed first.
pub fn write_atomically(path: &Path, write: impl FnOnce(&Path) -> Result<()>) -> Result<()> {
    let target = output_target(path)?;
    let dir = existing_folder(path, &target)?;
    let name = target
        .file_name()
        .ok_or_else(|| Error::bad_input(format!("{}: not a file name", path.display())))?
        .to_string_lossy()
        .into_owned();
    remove_stale_temps(dir, &name);
    let tmp = temp_sibling(dir, &name);
    probe_folder(path, dir, &tmp)?;
    let result =
        write(&tmp).and_then(|()| std::fs::rename(&tmp, &target).map_err(|e| Error::io(path, e)));
    if result.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    result
}

/// Linear RGB, row-major, `width × height` pixels.
pub fn write_exr(path: &Path, width: u32, height: u32, pixels: &[[f32; 3]]) -> Result<()> {
    check_size(path, width, height, pixels)?;
    write_atomically(path, |tmp| {
        exr::prelude::write_rgb_file(tmp, width as usize, height as usize, |x, y| {
            let p = pixels[y * width as usize + x];
            (p[0], p[1], p[2])
        })
        .map_err(|e| Error::bad_input(format!("{}: cannot write EXR: {e}", path.display())))
    })
}

/// Largest image strata reads: 2^28 pixels (16384 × 16384, 3 GiB as f32 RGB).
pub const MAX_IMAGE_PIXELS: u64 = 1 << 28;
/// Pixels an EXR may claim per byte of file: beyond what its compressions reach on any
/// content (zlib's limit is ≈ 1032:1 on 2-byte channels), so a header claiming more is lying.
const MAX_EXR_PIXELS_PER_BYTE: u64 = 1024;

/// Reads an RGB(A) EXR as linear RGB. The size in the header is checked against
/// [`MAX_IMAGE_PIXELS`] and the file's length before anything is allocated.
pub fn read_exr(path: &Path) -> Result<(u32, u32, Vec<[f32; 3]>)> {
    let (w, h, pixels) = read_exr_rgba(path)?;
    Ok((
        w,
        h,
        pixels.into_iter().map(|[r, g, b, _]| [r, g, b]).collect(),
    ))
}

/// [`read_exr`] with the alpha channel (1 where the file has none).
pub fn read_exr_rgba(path: &Path) -> Result<(u32, u32, Vec<[f32; 4]>)> {
    use exr::prelude::read_first_rgba_layer_from_file;
    let bad = |why: String| Error::bad_input(format!("{}: cannot read EXR: {why}", path.display()));
    let file_bytes = std::fs::metadata(path)
        .map_err(|e| Error::io(path, e))?
        .len();
    let meta = exr::meta::MetaData::read_from_file(path, false).map_err(|e| bad(e.to_string()))?;
    for header in &meta.headers {
        let size = header.layer_size;
        let pixels = size.width() as u64 * size.height() as u64;
        if pixels > MAX_IMAGE_PIXELS || pixels > file_bytes.saturating_mul(MAX_EXR_PIXELS_PER_BYTE)
        {
            return Err(bad(format!(
                "the header claims {}×{} pixels, too many for a {file_bytes}-byte file (at most {MAX_IMAGE_PIXELS} pixels, {MAX_EXR_PIXELS_PER_BYTE} per byte)",
                size.width(),
                size.height(),
            )));
        }
    }
    let image = read_first_rgba_layer_from_file(
        path,
        |resolution, _| {
            (
                resolution.width(),
                vec![[0.0f32; 4]; resolution.width() * resolution.height()],
            )
        },
        |(width, pixels), pos, (r, g, b, a): (f32, f32, f32, f32)| {
            pixels[pos.y() * *width + pos.x()] = [r, g, b, a];
        },
    )
    .map_err(|e| {
        let found: Vec<String> = meta
            .headers
            .iter()
            .flat_map(|h| h.channels.list.iter().map(|c| c.name.to_string()))
            .collect();
        if e.to_string().contains("no layer") {
            bad(format!(
                "expected a layer with R, G and B channels, found channels {}",
                found.join(", ")
            ))
        } else {
            bad(e.to_string())
        }
    })?;
    let size = image.layer_data.size;
    let (_, pixels) = image.layer_data.channel_data.pixels;
    Ok((size.width() as u32, size.height() as u32, pixels))
}

/// The sRGB transfer function (IEC 61966-2-1) of a linear value clamped to [0, 1].
pub fn linear_to_srgb(v: f32) -> f32 {
    let v = v.clamp(0.0, 1.0);
    if v <= 0.003_130_8 {
        12.92 * v
    } else {
        1.055 * v.powf(1.0 / 2.4) - 0.055
    }
}

/// 8-bit sRGB code of a linear value, as a display shows it: the definition, one `powf`.
pub fn srgb8_direct(v: f32) -> u8 {
    (linear_to_srgb(v) * 255.0 + 0.5) as u8
}

/// The same code as [`srgb8_direct`] without the `powf`. The code only grows with `v`, so
/// it is the number of the 255 thresholds at or below `v`, each the smallest f32 whose code
/// reaches n, found once by bisection over the bit patterns of [0, 1]. A lookup by the top
/// 16 bits of `v` (bits order as values for v ≥ 0) gives the code of the first of its 2¹⁶
/// neighbours and the next threshold; no run of neighbours holds two thresholds (the code
/// grows by less than one across any of them, checked when the table is made).
#[inline]
pub fn srgb8(v: f32) -> u8 {
    // NaN, negative values (−0 too) and values above 1 fall outside the buckets.
    if v.to_bits() > 1.0f32.to_bits() {
        return srgb8_direct(v);
    }
    let (code, next) = srgb8_buckets()[(v.to_bits() >> 16) as usize];
    code + u8::from(next <= v)
}

/// Per run of 2¹⁶ floats in [0, 1]: the code of its first float and the threshold of the
/// next code (infinite after 255).
fn srgb8_buckets() -> &'static [(u8, f32)] {
    static BUCKETS: std::sync::OnceLock<Vec<(u8, f32)>> = std::sync::OnceLock::new();
    BUCKETS.get_or_init(|| {
        let thresholds: Vec<f32> = (1..=255u8)
            .map(|code| {
                let (mut lo, mut hi) = (0u32, 1.0f32.to_bits());
                while lo < hi {
                    let mid = lo + (hi - lo) / 2;
                    if srgb8_direct(f32::from_bits(mid)) >= code {
                        hi = mid;
                    } else {
                        lo = mid + 1;
                    }
                }
                f32::from_bits(lo)
            })
            .collect();
        let last = 1.0f32.to_bits() >> 16;
        let buckets: Vec<(u8, f32)> = (0..=last)
            .map(|i| {
                let code = srgb8_direct(f32::from_bits(i << 16));
                let next = thresholds.get(code as usize).copied();
                (code, next.unwrap_or(f32::INFINITY))
            })
            .collect();
        // One step at most: the next run starts at most one code higher.
        for pair in buckets.windows(2) {
            let step = u16::from(pair[1].0) - u16::from(pair[0].0);
            assert!(step <= 1, "sRGB code table: two codes in one run");
        }
        buckets
    })
}

/// 8-bit sRGB bytes of a linear image (the PNG preview and the viewer's textures).
pub fn to_srgb8(pixels: &[[f32; 3]]) -> Vec<u8> {
    use rayon::prelude::*;
    let mut bytes = vec![0u8; pixels.len() * 3];
    bytes
        .par_chunks_mut(3 * 4096)
        .zip(pixels.par_chunks(4096))
        .for_each(|(bytes, pixels)| {
            for (b, p) in bytes.chunks_exact_mut(3).zip(pixels) {
                b[0] = srgb8(p[0]);
                b[1] = srgb8(p[1]);
                b[2] = srgb8(p[2]);
            }
        });
    bytes
}

pub fn write_png(path: &Path, width: u32, height: u32, pixels: &[[f32; 3]]) -> Result<()> {
    check_size(path, width, height, pixels)?;
    write_rgb8_png(path, width, height, &to_srgb8(pixels))
}

/// Writes 8-bit RGB bytes, row-major, as a PNG (atomically).
pub fn write_rgb8_png(path: &Path, width: u32, height: u32, bytes: &[u8]) -> Result<()> {
    write_atomically(path, |tmp| {
        image::save_buffer_with_format(
            tmp,
            bytes,
            width,
            height,
            image::ExtendedColorType::Rgb8,
            image::ImageFormat::Png,
        )
        .map_err(|e| Error::bad_input(format!("{}: cannot write PNG: {e}", path.display())))
    })
}

fn check_size(path: &Path, width: u32, height: u32, pixels: &[[f32; 3]]) -> Result<()> {
    if pixels.len() != width as usize * height as usize {
        return Err(Error::bad_input(format!(
            "{}: {} pixels given for a {width}×{height} image",
            path.display(),
            pixels.len()
        )));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn srgb8_by_thresholds_equals_the_definition() {
        let agree =
            |v: f32| assert_eq!(srgb8(v), srgb8_direct(v), "v = {v:e} ({:#x})", v.to_bits());
        for v in [
            f32::NAN,
            -f32::INFINITY,
            f32::INFINITY,
            -1.0,
            -0.0,
            0.0,
            1.0,
            2.0,
        ] {
            agree(v);
        }
        // Every 97th float of [0, 1] (11 million), and every float near a code boundary,
        // where a rounding wobble of powf would show.
        for bits in (0..=1.0f32.to_bits()).step_by(97) {
            agree(f32::from_bits(bits));
        }
        let mut edges = 0;
        for bits in (0..1.0f32.to_bits() - 4099).step_by(4099) {
            let (a, b) = (f32::from_bits(bits), f32::from_bits(bits + 4099));
            if srgb8_direct(a) != srgb8_direct(b) {
                // A code boundary lies in (a, b]: check every float around it.
                edges += 1;
                for near in bits.saturating_sub(4096)..bits + 8192 {
                    agree(f32::from_bits(near));
                }
            }
        }
        assert!(edges >= 255, "found {edges} code boundaries");
    }
}
