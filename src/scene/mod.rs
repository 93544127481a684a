//! Scenes: the TOML format, procedural shapes, and their reduction to camera-space triangles.

mod format;
mod geometry;
pub mod gltf;
pub mod texture;

pub use format::{
    AlphaModeSpec, CameraMotion, CameraSpec, ColorSpace, FilterSpec, GradientAxis, MAX_GRID_CELLS,
    MAX_RESOLUTION, MAX_SCENE_TRIANGLES, MaterialSpec, ObjectSpec, SceneFile, ShapeSpec,
    TransformSpec, WrapSpec,
};
pub use geometry::{
    ALPHA_BLEND, ALPHA_MASK, ALPHA_OPAQUE, CameraParams, Effects, FILTER_BILINEAR, FILTER_NEAREST,
    FILTER_TRILINEAR, FrameGeometry, MATERIAL_CHECKER, MATERIAL_GRADIENT, MATERIAL_SOLID,
    MATERIAL_TEXTURE, Material, TRIANGLE_COVERAGE, TRIANGLE_TEXTURE_COVERAGE, TextureLevel,
    TextureRef, Textures, Triangle, WRAP_CLAMP, WRAP_MIRROR, WRAP_REPEAT,
};

use std::path::{Path, PathBuf};
use std::sync::Arc;

use bytemuck::Zeroable;
use glam::{DMat4, DQuat, DVec2, DVec3, EulerRot};
use rayon::prelude::*;

use crate::error::{Error, Result};
use gltf::GltfPart;
use texture::{TextureKey, TextureSet};

/// A parsed, validated scene and where it came from, with its meshes and textures loaded.
#[derive(Debug, Clone)]
pub struct Scene {
    pub name: String,
    pub path: Option<PathBuf>,
    pub file: SceneFile,
    assets: Arc<Assets>,
}

/// What a scene's files bring: loaded once, when the scene is.
#[derive(Debug, Default)]
struct Assets {
    /// Per object: the parts of its glTF file (empty for other shapes).
    parts: Vec<Vec<GltfPart>>,
    /// Per object: the texture of its texture material (first level, level count).
    texture_levels: Vec<Option<(u32, u32)>>,
    textures: Textures,
}

impl Scene {
    /// Loads a scene file and the assets it names (relative to its folder); errors name the
    /// file, the field and the value.
    pub fn load(path: impl AsRef<Path>) -> Result<Self> {
        let path = path.as_ref();
        let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
        let shown = path.display().to_string();
        let file = SceneFile::parse(&text, &shown)?;
        let name = path
            .file_stem()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_default();
        let dir = path.parent().unwrap_or(Path::new(""));
        let assets = Arc::new(load_assets(&file, dir, &shown)?);
        Ok(Self {
            name,
            path: Some(path.to_path_buf()),
            file,
            assets,
        })
    }

    /// Parses scene text that has no file (tests, the viewer); asset paths are relative to
    /// the working directory.
    pub fn from_toml(name: &str, text: &str) -> Result<Self> {
        let file = SceneFile::parse(text, name)?;
        let assets = Arc::new(load_assets(&file, Path::new(""), name)?);
        Ok(Self {
            name: name.to_string(),
            path: None,
            file,
            assets,
        })
    }

    pub fn resolution(&self) -> [u32; 2] {
        self.file.camera.resolution
    }

    /// The image size `width` pixels wide with the scene's aspect ratio (height ≥ 1).
    pub fn size_at_width(&self, width: u32) -> [u32; 2] {
        let [w, h] = self.resolution();
        [
            width,
            ((width as f64 * h as f64 / w as f64).round() as u32).max(1),
        ]
    }

    /// Camera-space triangles at shutter open and close for an image of `width` × `height`
    /// (the scene's own resolution when `None`). The vertical field of view is kept.
    pub fn geometry(&self, size: Option<[u32; 2]>) -> Result<FrameGeometry> {
        let cam = &self.file.camera;
        let [width, height] = size.unwrap_or(cam.resolution);
        if width == 0 || height == 0 || width > MAX_RESOLUTION || height > MAX_RESOLUTION {
            return Err(Error::bad_input(format!(
                "image size {width}×{height}: width and height must be in 1..={MAX_RESOLUTION}"
            )));
        }
        let tan_half = (cam.fov_y.to_radians() * 0.5).tan();
        let camera = CameraParams {
            width,
            height,
            half_width: width as f32 * 0.5,
            half_height: height as f32 * 0.5,
            film_per_pixel: (tan_half / (height as f64 * 0.5)) as f32,
            focal_distance: cam.focal_distance as f32,
            aperture: cam.aperture as f32,
            near: cam.near as f32,
        };
        let up = DVec3::from(cam.up);
        let view_open = world_to_camera(cam.position.into(), cam.look_at.into(), up);
        let view_close = match &cam.motion {
            Some(m) => world_to_camera(m.position.into(), m.look_at.into(), up),
            None => view_open,
        };

        let count = triangle_count(&self.file, &self.assets);
        if count > MAX_SCENE_TRIANGLES {
            return Err(Error::Limits(format!(
                "{}: {count} triangles, more than the {MAX_SCENE_TRIANGLES} a scene may have",
                self.name
            )));
        }
        let mut triangles = Vec::with_capacity(count as usize);
        let mut materials = Vec::new();
        for (i, obj) in self.file.objects.iter().enumerate() {
            let model_open = transform_of(&obj.open);
            let model_close = obj.close.as_ref().map_or(model_open, transform_of);
            let [t0, t1] = cam.shutter;
            let (copies, step) = obj
                .repeat
                .as_ref()
                .map_or((1, DVec3::ZERO), |r| (r.count, DVec3::from(r.offset)));
            let own_mesh;
            type Mesh<'a> = (&'a [DVec3], &'a [DVec2], &'a [[u32; 3]]);
            let parts: Vec<(Material, Mesh)> = match &obj.shape {
                ShapeSpec::Gltf { .. } => self.assets.parts[i]
                    .iter()
                    .map(|p| {
                        let m = &p.material;
                        let own = Some((m.alpha_mode, m.cutoff));
                        let material = with_coverage(gltf_material(m), obj, own);
                        (material, (&p.positions[..], &p.uvs[..], &p.indices[..]))
                    })
                    .collect(),
                shape => {
                    let spec = obj.material.clone().unwrap_or_default();
                    let material = material_of(&spec, self.assets.texture_levels[i]);
                    own_mesh = shape_mesh(shape);
                    let (p, u, x) = &own_mesh;
                    vec![(with_coverage(material, obj, None), (&p[..], &u[..], &x[..]))]
                }
            };
            for (material_value, (positions, uvs, indices)) in parts {
                let material = materials.len() as u32;
                let flags = triangle_flags(&material_value, &self.assets.textures);
                materials.push(material_value);
                for copy in 0..copies {
                    let shift = DMat4::from_translation(step * copy as f64);
                    let to_start = view_open * shift * model_open;
                    let to_end = view_close * shift * model_close;
                    // Each vertex in camera space at shutter open and close, once (a grid's
                    // vertex is shared by six triangles), in parallel: a 2 M-triangle mesh
                    // took ≈ 0.6 s here transforming corners triangle by triangle.
                    let at = |t: f64| -> Vec<[f32; 4]> {
                        positions
                            .par_iter()
                            .map(|&v| {
                                // Linear between the keys at animation time t.
                                let (p0, p1) =
                                    (to_start.transform_point3(v), to_end.transform_point3(v));
                                let p = if t == 0.0 {
                                    p0
                                } else if t == 1.0 {
                                    p1
                                } else {
                                    p0.lerp(p1, t)
                                };
                                [p.x as f32, p.y as f32, p.z as f32, 1.0]
                            })
                            .collect()
                    };
                    let (open, close) = (at(t0), at(t1));
                    triangles.par_extend(indices.par_iter().map(|tri| {
                        let corner = |k: usize| tri[k] as usize;
                        Triangle {
                            open: [0, 1, 2].map(|k| open[corner(k)]),
                            close: [0, 1, 2].map(|k| close[corner(k)]),
                            uv: [0, 1, 2].map(|k| {
                                let uv = uvs[corner(k)];
                                [uv.x as f32, uv.y as f32]
                            }),
                            material,
                            flags,
                        }
                    }));
                }
            }
        }
        let bg = self.file.background.map(|c| c as f32);
        Ok(FrameGeometry::new(
            camera,
            triangles,
            materials,
            self.assets.textures.clone(),
            bg,
        ))
    }
}

/// Camera space: x right, y down (like pixel rows), z forward along the view direction.
/// The pose was validated with the same basis (`camera_basis`).
fn world_to_camera(position: DVec3, look_at: DVec3, up: DVec3) -> DMat4 {
    let [right, down, forward] = format::camera_basis(position.into(), look_at.into(), up.into())
        .expect("validated camera pose");
    // Rows of the rotation are the camera axes.
    let rotation = DMat4::from_cols(
        glam::DVec4::new(right.x, down.x, forward.x, 0.0),
        glam::DVec4::new(right.y, down.y, forward.y, 0.0),
        glam::DVec4::new(right.z, down.z, forward.z, 0.0),
        glam::DVec4::W,
    );
    rotation * DMat4::from_translation(-position)
}

fn transform_of(t: &TransformSpec) -> DMat4 {
    let [rx, ry, rz] = t.rotate.map(f64::to_radians);
    DMat4::from_scale_rotation_translation(
        t.scale.into(),
        DQuat::from_euler(EulerRot::ZYX, rz, ry, rx),
        t.translate.into(),
    )
}

fn material_of(spec: &MaterialSpec, texture: Option<(u32, u32)>) -> Material {
    let rgb = |c: &[f64; 3]| [c[0] as f32, c[1] as f32, c[2] as f32, 1.0];
    let mut m = Material {
        a: [1.0; 4],
        ..Material::zeroed()
    };
    match spec {
        MaterialSpec::Solid { color } => {
            m.kind = MATERIAL_SOLID;
            m.a = rgb(color);
        }
        MaterialSpec::Gradient { from, to, axis } => {
            m.kind = MATERIAL_GRADIENT;
            m.axis = (*axis == GradientAxis::V) as u32;
            (m.a, m.b) = (rgb(from), rgb(to));
        }
        MaterialSpec::Checker { a, b, cells } => {
            m.kind = MATERIAL_CHECKER;
            m.cells = *cells;
            (m.a, m.b) = (rgb(a), rgb(b));
        }
        MaterialSpec::Texture {
            tint,
            filter,
            wrap,
            scale,
            ..
        } => {
            let (first_level, levels) = texture.expect("texture loaded with the scene");
            m.kind = MATERIAL_TEXTURE;
            m.a = rgb(tint);
            m.texture = texture_ref(first_level, levels, *filter, [*wrap; 2], *scale);
        }
    }
    m
}

fn texture_ref(
    first_level: u32,
    levels: u32,
    filter: FilterSpec,
    wrap: [WrapSpec; 2],
    scale: [f64; 2],
) -> TextureRef {
    let wrap_bits = |w: WrapSpec| match w {
        WrapSpec::Repeat => WRAP_REPEAT,
        WrapSpec::Clamp => WRAP_CLAMP,
        WrapSpec::Mirror => WRAP_MIRROR,
    };
    TextureRef {
        first_level,
        levels,
        filter_mode: match filter {
            FilterSpec::Nearest => FILTER_NEAREST,
            FilterSpec::Bilinear => FILTER_BILINEAR,
            FilterSpec::Trilinear => FILTER_TRILINEAR,
        },
        wrap: wrap_bits(wrap[0]) | (wrap_bits(wrap[1]) << 4),
        scale: scale.map(|s| s as f32),
        _pad: [0; 2],
    }
}

fn gltf_material(g: &gltf::GltfMaterial) -> Material {
    let mut m = Material {
        kind: MATERIAL_SOLID,
        a: g.base_color.map(|c| c as f32),
        ..Material::zeroed()
    };
    if let Some(t) = &g.texture {
        m.kind = MATERIAL_TEXTURE;
        m.texture = texture_ref(t.first_level, t.levels, t.filter, t.wrap, [1.0; 2]);
    }
    m
}

/// The object's coverage settings over the material's: opacity multiplies, an explicit
/// alpha mode and cutoff win over the material's own (`own`, from glTF).
fn with_coverage(mut m: Material, obj: &ObjectSpec, own: Option<(AlphaModeSpec, f64)>) -> Material {
    m.a[3] *= obj.opacity as f32;
    let default_mode = if obj.opacity < 1.0 {
        AlphaModeSpec::Blend
    } else {
        AlphaModeSpec::Opaque
    };
    let mode = obj.alpha_mode.or(own.map(|o| o.0)).unwrap_or(default_mode);
    m.alpha_mode = match mode {
        AlphaModeSpec::Opaque => ALPHA_OPAQUE,
        AlphaModeSpec::Mask => ALPHA_MASK,
        AlphaModeSpec::Blend => ALPHA_BLEND,
    };
    m.cutoff = obj.alpha_cutoff.or(own.map(|o| o.1)).unwrap_or(0.5) as f32;
    m
}

/// What the raster must do for a triangle of material `m`: nothing when every hit counts
/// (opaque, or a constant coverage that keeps every sample), a constant test, or a
/// texture lookup.
fn triangle_flags(m: &Material, textures: &Textures) -> u32 {
    let textured_alpha =
        m.kind == MATERIAL_TEXTURE && textures.levels[m.texture.first_level as usize].opaque == 0;
    let keeps_all = !textured_alpha
        && match m.alpha_mode {
            ALPHA_MASK => m.a[3] >= m.cutoff,
            ALPHA_BLEND => m.a[3] >= 1.0,
            _ => true,
        };
    if m.alpha_mode == ALPHA_OPAQUE || keeps_all {
        0
    } else if textured_alpha {
        TRIANGLE_COVERAGE | TRIANGLE_TEXTURE_COVERAGE
    } else {
        TRIANGLE_COVERAGE
    }
}

fn triangle_count(file: &SceneFile, assets: &Assets) -> u64 {
    file.objects
        .iter()
        .zip(&assets.parts)
        .map(|(o, parts)| {
            let one: u64 = match &o.shape {
                ShapeSpec::Quad { .. } => 2,
                ShapeSpec::Grid { divisions, .. } => 2 * divisions[0] as u64 * divisions[1] as u64,
                ShapeSpec::Mesh { indices, .. } => indices.len() as u64,
                ShapeSpec::Gltf { .. } => parts.iter().map(|p| p.indices.len() as u64).sum(),
            };
            one.saturating_mul(o.repeat.as_ref().map_or(1, |r| r.count as u64))
        })
        .fold(0, u64::saturating_add)
}

/// Loads the glTF files and textures `file` names, relative to `dir`; `shown` names the
/// scene in errors.
fn load_assets(file: &SceneFile, dir: &Path, shown: &str) -> Result<Assets> {
    let mut textures = TextureSet::default();
    let mut assets = Assets::default();
    for (i, obj) in file.objects.iter().enumerate() {
        let in_scene = |e: Error| match e {
            Error::BadInput(m) => Error::bad_input(format!("{shown}: object[{i}]: {m}")),
            Error::Limits(m) => Error::Limits(format!("{shown}: object[{i}]: {m}")),
            other => other,
        };
        let parts: Vec<GltfPart> = match &obj.shape {
            ShapeSpec::Gltf { path } => {
                gltf::load(&dir.join(path), &mut textures).map_err(in_scene)?
            }
            _ => Vec::new(),
        };
        let levels = match &obj.material {
            Some(MaterialSpec::Texture {
                image, color_space, ..
            }) => {
                let path = dir.join(image);
                let is_exr = crate::image_io::is_exr(&path);
                let space = color_space.unwrap_or(if is_exr {
                    ColorSpace::Linear
                } else {
                    ColorSpace::Srgb
                });
                let key = TextureKey {
                    source: path.clone(),
                    space,
                };
                Some(
                    textures
                        .add(key, || texture::load_image(&path, *color_space))
                        .map_err(in_scene)?,
                )
            }
            _ => None,
        };
        let loaded: u64 = assets
            .parts
            .iter()
            .flatten()
            .chain(&parts)
            .map(|p| p.indices.len() as u64)
            .sum();
        if loaded > MAX_SCENE_TRIANGLES {
            return Err(Error::Limits(format!(
                "{shown}: object[{i}]: its glTF brings the scene to {loaded} triangles, more than the {MAX_SCENE_TRIANGLES} a scene may have"
            )));
        }
        assets.parts.push(parts);
        assets.texture_levels.push(levels);
    }
    assets.textures = textures.tables;
    Ok(assets)
}

/// Positions, uvs and triangle indices of a shape in object space.
fn shape_mesh(shape: &ShapeSpec) -> (Vec<DVec3>, Vec<DVec2>, Vec<[u32; 3]>) {
    match shape {
        ShapeSpec::Quad { size } => grid_mesh(*size, [1, 1]),
        ShapeSpec::Grid { size, divisions } => grid_mesh(*size, *divisions),
        ShapeSpec::Mesh {
            positions,
            indices,
            uvs,
        } => {
            let positions: Vec<DVec3> = positions.iter().map(|&p| p.into()).collect();
            let uvs = match uvs {
                Some(uvs) => uvs.iter().map(|&uv| uv.into()).collect(),
                None => vec![DVec2::ZERO; positions.len()],
            };
            (positions, uvs, indices.clone())
        }
        // Its triangles come from the scene's assets.
        ShapeSpec::Gltf { .. } => (Vec::new(), Vec::new(), Vec::new()),
    }
}

/// A rectangle in the XY plane split into cells of two triangles, wound consistently so
/// shared edges are traversed in opposite directions (the fill rule relies on it).
fn grid_mesh(size: [f64; 2], divisions: [u32; 2]) -> (Vec<DVec3>, Vec<DVec2>, Vec<[u32; 3]>) {
    let [nx, ny] = divisions;
    let mut positions = Vec::new();
    let mut uvs = Vec::new();
    for j in 0..=ny {
        for i in 0..=nx {
            let u = i as f64 / nx as f64;
            let v = j as f64 / ny as f64;
            positions.push(DVec3::new((u - 0.5) * size[0], (0.5 - v) * size[1], 0.0));
            uvs.push(DVec2::new(u, v));
        }
    }
    let index = |i: u32, j: u32| j * (nx + 1) + i;
    let mut indices = Vec::new();
    for j in 0..ny {
        for i in 0..nx {
            let (a, b, c, d) = (
                index(i, j),
                index(i + 1, j),
                index(i + 1, j + 1),
                index(i, j + 1),
            );
            indices.push([a, b, c]);
            indices.push([a, c, d]);
        }
    }
    (positions, uvs, indices)
}
