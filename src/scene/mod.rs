//! Scenes: the TOML format, procedural shapes, and their reduction to camera-space triangles.

mod format;
mod geometry;

pub use format::{
    CameraMotion, CameraSpec, GradientAxis, MAX_GRID_CELLS, MAX_RESOLUTION, MAX_SCENE_TRIANGLES,
    MaterialSpec, ObjectSpec, SceneFile, ShapeSpec, TransformSpec,
};
pub use geometry::{
    CameraParams, Effects, FrameGeometry, MATERIAL_CHECKER, MATERIAL_GRADIENT, MATERIAL_SOLID,
    Material, Triangle,
};

use std::path::{Path, PathBuf};

use glam::{DMat4, DQuat, DVec2, DVec3, EulerRot};

use crate::error::{Error, Result};

/// A parsed, validated scene and where it came from.
#[derive(Debug, Clone)]
pub struct Scene {
    pub name: String,
    pub path: Option<PathBuf>,
    pub file: SceneFile,
}

impl Scene {
    /// Loads a scene file; errors name the file, the field and the value.
    pub fn load(path: impl AsRef<Path>) -> Result<Self> {
        let path = path.as_ref();
        let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
        let file = SceneFile::parse(&text, &path.display().to_string())?;
        let name = path
            .file_stem()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_default();
        Ok(Self {
            name,
            path: Some(path.to_path_buf()),
            file,
        })
    }

    /// Parses scene text that has no file (tests, the viewer).
    pub fn from_toml(name: &str, text: &str) -> Result<Self> {
        Ok(Self {
            name: name.to_string(),
            path: None,
            file: SceneFile::parse(text, name)?,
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

        let count: u64 = self
            .file
            .objects
            .iter()
            .map(|o| o.shape.triangle_count())
            .sum();
        if count > MAX_SCENE_TRIANGLES {
            return Err(Error::Limits(format!(
                "{}: {count} triangles, more than the {MAX_SCENE_TRIANGLES} a scene may have",
                self.name
            )));
        }
        let mut triangles = Vec::with_capacity(count as usize);
        let mut materials = Vec::new();
        for obj in &self.file.objects {
            let material = materials.len() as u32;
            materials.push(material_of(&obj.material));
            let model_open = transform_of(&obj.open);
            let model_close = obj.close.as_ref().map_or(model_open, transform_of);
            let to_start = view_open * model_open;
            let to_end = view_close * model_close;
            let [t0, t1] = cam.shutter;
            let (positions, uvs, indices) = shape_mesh(&obj.shape);
            for tri in indices {
                // Camera-space position at animation time t, linear between the keys.
                let corner = |k: usize, t: f64| {
                    let p0 = to_start.transform_point3(positions[tri[k] as usize]);
                    let p1 = to_end.transform_point3(positions[tri[k] as usize]);
                    let p = if t == 0.0 {
                        p0
                    } else if t == 1.0 {
                        p1
                    } else {
                        p0.lerp(p1, t)
                    };
                    [p.x as f32, p.y as f32, p.z as f32, 1.0]
                };
                triangles.push(Triangle {
                    open: [0, 1, 2].map(|k| corner(k, t0)),
                    close: [0, 1, 2].map(|k| corner(k, t1)),
                    uv: [0, 1, 2].map(|k| {
                        let uv = uvs[tri[k] as usize];
                        [uv.x as f32, uv.y as f32]
                    }),
                    material,
                    _pad: 0,
                });
            }
        }
        let bg = self.file.background.map(|c| c as f32);
        Ok(FrameGeometry::new(camera, triangles, materials, bg))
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

fn material_of(spec: &MaterialSpec) -> Material {
    let rgb = |c: &[f64; 3]| [c[0] as f32, c[1] as f32, c[2] as f32, 0.0];
    let (kind, cells, axis, a, b) = match spec {
        MaterialSpec::Solid { color } => (MATERIAL_SOLID, 0, 0, rgb(color), rgb(color)),
        MaterialSpec::Gradient { from, to, axis } => (
            MATERIAL_GRADIENT,
            0,
            (*axis == GradientAxis::V) as u32,
            rgb(from),
            rgb(to),
        ),
        MaterialSpec::Checker { a, b, cells } => (MATERIAL_CHECKER, *cells, 0, rgb(a), rgb(b)),
    };
    Material {
        kind,
        cells,
        axis,
        _pad: 0,
        a,
        b,
    }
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
