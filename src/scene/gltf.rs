//! glTF 2.0 meshes (`.gltf` with `.bin` files, or `.glb`) through the `gltf` crate: every
//! triangle primitive of the default scene with its node transforms, texture coordinates
//! and base-colour material (factor, texture, sampler, alpha mode).
//!
//! What strata cannot render faithfully is refused by name instead of ignored: skins,
//! morph targets, required extensions (Draco among them), non-triangle primitives, texture
//! transforms, data URIs, JPEG images and texture coordinate sets other than 0.

use std::path::Path;

use glam::{DMat4, DVec2, DVec3};
use gltf::mesh::Mode;
use gltf::texture::{MinFilter, WrappingMode};

use super::format::{AlphaModeSpec, ColorSpace, FilterSpec, WrapSpec};
use super::texture::{self, TextureKey, TextureSet};
use crate::error::{Error, Result};

/// Largest glTF file or buffer read (bytes).
pub const MAX_GLTF_BYTES: u64 = 1 << 30;

/// One primitive of the file in the file's model space (node transforms applied).
#[derive(Debug, Clone)]
pub struct GltfPart {
    pub positions: Vec<DVec3>,
    pub uvs: Vec<DVec2>,
    pub indices: Vec<[u32; 3]>,
    pub material: GltfMaterial,
}

/// A glTF material as strata uses it: unlit base colour.
#[derive(Debug, Clone, PartialEq)]
pub struct GltfMaterial {
    /// Linear RGBA base-colour factor.
    pub base_color: [f64; 4],
    /// The base-colour texture: first level and level count in the scene's texture set.
    pub texture: Option<GltfTexture>,
    pub alpha_mode: AlphaModeSpec,
    pub cutoff: f64,
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GltfTexture {
    pub first_level: u32,
    pub levels: u32,
    pub filter: FilterSpec,
    pub wrap: [WrapSpec; 2],
}

/// Loads every triangle primitive of `path`'s default scene (or its first), adding its
/// textures to `textures`.
pub fn load(path: &Path, textures: &mut TextureSet) -> Result<Vec<GltfPart>> {
    let name = path.display().to_string();
    let bad = |why: String| Error::bad_input(format!("{name}: {why}"));
    let bytes = read_capped(path)?;
    let raw = gltf::Gltf::from_slice_without_validation(&bytes)
        .map_err(|e| bad(format!("cannot read glTF: {e}")))?;
    // Checked before validation, which would only call them "unsupported".
    if let Some(ext) = raw.extensions_required().next() {
        return Err(bad(format!(
            "requires the glTF extension {ext}, which strata does not support{}",
            if ext == "KHR_draco_mesh_compression" {
                " (Draco-compressed meshes: export them uncompressed)"
            } else {
                ""
            }
        )));
    }
    let gltf = gltf::Gltf::from_slice(&bytes).map_err(|e| bad(format!("invalid glTF: {e}")))?;
    let dir = path.parent().unwrap_or(Path::new("."));
    let buffers = gltf
        .buffers()
        .map(|buffer| {
            let data = match buffer.source() {
                gltf::buffer::Source::Bin => gltf.blob.clone().ok_or_else(|| {
                    bad("buffer 0 refers to a GLB binary chunk the file lacks".into())
                })?,
                gltf::buffer::Source::Uri(uri) => read_uri(&name, dir, uri)?,
            };
            if (data.len() as u64) < buffer.length() as u64 {
                return Err(bad(format!(
                    "buffer {} holds {} bytes, less than the {} it declares",
                    buffer.index(),
                    data.len(),
                    buffer.length()
                )));
            }
            Ok(data)
        })
        .collect::<Result<Vec<_>>>()?;

    let scene = gltf
        .default_scene()
        .or_else(|| gltf.scenes().next())
        .ok_or_else(|| bad("has no scene".into()))?;
    let mut parts = Vec::new();
    let mut stack: Vec<(gltf::Node, DMat4)> = scene.nodes().map(|n| (n, DMat4::IDENTITY)).collect();
    // Node graphs are trees in valid glTF; the visit count caps a malformed cyclic one.
    let mut visits = 0usize;
    while let Some((node, parent)) = stack.pop() {
        visits += 1;
        if visits > gltf.nodes().len() {
            return Err(bad("its node hierarchy has a cycle".into()));
        }
        let node_name = node
            .name()
            .map_or(format!("node {}", node.index()), |n| format!("node '{n}'"));
        if node.skin().is_some() {
            return Err(bad(format!(
                "{node_name} is skinned; skins are not supported"
            )));
        }
        let matrix =
            DMat4::from_cols_array_2d(&node.transform().matrix().map(|c| c.map(f64::from)));
        let transform = parent * matrix;
        if let Some(mesh) = node.mesh() {
            for primitive in mesh.primitives() {
                let what = format!(
                    "{node_name}, mesh {} primitive {}",
                    mesh.index(),
                    primitive.index()
                );
                parts.push(primitive_part(
                    &name, &what, &primitive, &buffers, transform, dir, textures,
                )?);
            }
        }
        stack.extend(node.children().map(|c| (c, transform)));
    }
    Ok(parts)
}

fn primitive_part(
    file: &str,
    what: &str,
    primitive: &gltf::Primitive,
    buffers: &[Vec<u8>],
    transform: DMat4,
    dir: &Path,
    textures: &mut TextureSet,
) -> Result<GltfPart> {
    let bad = |why: String| Error::bad_input(format!("{file}: {what}: {why}"));
    if primitive.mode() != Mode::Triangles {
        return Err(bad(format!(
            "is drawn as {:?}; only triangle lists are supported",
            primitive.mode()
        )));
    }
    if primitive.morph_targets().len() > 0 {
        return Err(bad("has morph targets, which are not supported".into()));
    }
    let reader = primitive.reader(|b| buffers.get(b.index()).map(Vec::as_slice));
    let positions: Vec<DVec3> = reader
        .read_positions()
        .ok_or_else(|| bad("has no readable POSITION attribute".into()))?
        .map(|p| transform.transform_point3(DVec3::new(p[0] as f64, p[1] as f64, p[2] as f64)))
        .collect();
    if let Some(i) = positions.iter().position(|p| !p.is_finite()) {
        return Err(bad(format!(
            "vertex {i} is at {:?}: positions must be finite",
            positions[i].to_array()
        )));
    }
    let uvs: Vec<DVec2> = match reader.read_tex_coords(0) {
        Some(t) => t
            .into_f32()
            .map(|[u, v]| DVec2::new(u as f64, v as f64))
            .collect(),
        None => vec![DVec2::ZERO; positions.len()],
    };
    if uvs.len() != positions.len() || uvs.iter().any(|uv| !uv.is_finite()) {
        return Err(bad(
            "its TEXCOORD_0 does not give one finite uv per vertex".into()
        ));
    }
    let flat: Vec<u32> = match reader.read_indices() {
        Some(i) => i.into_u32().collect(),
        None => (0..positions.len() as u32).collect(),
    };
    if !flat.len().is_multiple_of(3) {
        return Err(bad(format!(
            "has {} indices, not a multiple of 3",
            flat.len()
        )));
    }
    if let Some(&k) = flat.iter().find(|&&k| k as usize >= positions.len()) {
        return Err(bad(format!(
            "index {k} is past its {} vertices",
            positions.len()
        )));
    }
    let indices = flat.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect();
    Ok(GltfPart {
        positions,
        uvs,
        indices,
        material: material(file, what, &primitive.material(), buffers, dir, textures)?,
    })
}

fn material(
    file: &str,
    what: &str,
    m: &gltf::Material,
    buffers: &[Vec<u8>],
    dir: &Path,
    textures: &mut TextureSet,
) -> Result<GltfMaterial> {
    let bad = |why: String| Error::bad_input(format!("{file}: {what}: {why}"));
    let pbr = m.pbr_metallic_roughness();
    let texture = match pbr.base_color_texture() {
        None => None,
        Some(info) => {
            if info.tex_coord() != 0 {
                return Err(bad(format!(
                    "its base-colour texture uses TEXCOORD_{}; only set 0 is supported",
                    info.tex_coord()
                )));
            }
            if let Some(t) = info.texture_transform()
                && (t.offset() != [0.0, 0.0] || t.rotation() != 0.0 || t.scale() != [1.0, 1.0])
            {
                return Err(bad(
                    "its base-colour texture has a KHR_texture_transform, which is not supported"
                        .into(),
                ));
            }
            let texture = info.texture();
            let image = texture.source();
            let (key, bytes) = match image.source() {
                gltf::image::Source::Uri { uri, .. } => {
                    let path = uri_path(file, dir, uri)?;
                    (path.clone(), None)
                }
                gltf::image::Source::View { view, mime_type } => {
                    if mime_type != "image/png" {
                        return Err(bad(format!(
                            "embeds a {mime_type} image; textures must be PNG"
                        )));
                    }
                    let data = buffers
                        .get(view.buffer().index())
                        .and_then(|b| b.get(view.offset()..view.offset() + view.length()))
                        .ok_or_else(|| {
                            bad(format!("image {} lies outside its buffer", image.index()))
                        })?;
                    (
                        Path::new(file).join(format!("#image{}", image.index())),
                        Some(data),
                    )
                }
            };
            let key = TextureKey {
                source: key,
                space: ColorSpace::Srgb,
            };
            let load = || match bytes {
                Some(data) => {
                    texture::decode_png(data, ColorSpace::Srgb, &key.source.display().to_string())
                }
                None => texture::load_image(&key.source, Some(ColorSpace::Srgb)),
            };
            let (first_level, levels) = textures.add(key.clone(), load)?;
            let sampler = texture.sampler();
            let filter = match sampler.min_filter() {
                Some(MinFilter::Nearest | MinFilter::NearestMipmapNearest) => FilterSpec::Nearest,
                Some(MinFilter::Linear) => FilterSpec::Bilinear,
                _ => FilterSpec::Trilinear,
            };
            let wrap = |w: WrappingMode| match w {
                WrappingMode::ClampToEdge => WrapSpec::Clamp,
                WrappingMode::MirroredRepeat => WrapSpec::Mirror,
                WrappingMode::Repeat => WrapSpec::Repeat,
            };
            Some(GltfTexture {
                first_level,
                levels,
                filter,
                wrap: [wrap(sampler.wrap_s()), wrap(sampler.wrap_t())],
            })
        }
    };
    let alpha_mode = match m.alpha_mode() {
        gltf::material::AlphaMode::Opaque => AlphaModeSpec::Opaque,
        gltf::material::AlphaMode::Mask => AlphaModeSpec::Mask,
        gltf::material::AlphaMode::Blend => AlphaModeSpec::Blend,
    };
    Ok(GltfMaterial {
        base_color: pbr.base_color_factor().map(f64::from),
        texture,
        alpha_mode,
        cutoff: m.alpha_cutoff().unwrap_or(0.5) as f64,
    })
}

fn read_capped(path: &Path) -> Result<Vec<u8>> {
    let len = std::fs::metadata(path)
        .map_err(|e| Error::io(path, e))?
        .len();
    if len > MAX_GLTF_BYTES {
        return Err(Error::Limits(format!(
            "{}: {len} bytes, more than the {MAX_GLTF_BYTES} a glTF file may have",
            path.display()
        )));
    }
    std::fs::read(path).map_err(|e| Error::io(path, e))
}

/// The file a relative URI names, next to the glTF file.
fn uri_path(file: &str, dir: &Path, uri: &str) -> Result<std::path::PathBuf> {
    if uri.starts_with("data:") {
        return Err(Error::bad_input(format!(
            "{file}: embeds data in a data: URI, which is not supported; use a .bin file or a .glb"
        )));
    }
    if uri.contains("://") || uri.contains('%') {
        return Err(Error::bad_input(format!(
            "{file}: refers to '{uri}': only plain relative file paths are supported"
        )));
    }
    Ok(dir.join(uri))
}

fn read_uri(file: &str, dir: &Path, uri: &str) -> Result<Vec<u8>> {
    read_capped(&uri_path(file, dir, uri)?)
}
