//! The renderer's input: camera-space triangles at shutter open and close.
//!
//! These structs are read by both backends. Keep in sync with `shaders/common.wgsl`; the test
//! `gpu_structs_match_wgsl_layout` compares sizes and offsets with naga's reflection.

use bytemuck::{Pod, Zeroable};

/// One triangle with its camera-space vertices at shutter open and close (linear motion).
#[repr(C)]
#[derive(Debug, Clone, Copy, Pod, Zeroable, PartialEq)]
pub struct Triangle {
    /// xyz at shutter open; w is 1 and unused.
    pub open: [[f32; 4]; 3],
    /// xyz at shutter close; equal to `open` for a static triangle.
    pub close: [[f32; 4]; 3],
    /// Texture coordinates per vertex.
    pub uv: [[f32; 2]; 3],
    /// Index into the material table.
    pub material: u32,
    pub _pad: u32,
}

impl Triangle {
    pub fn is_moving(&self) -> bool {
        self.open != self.close
    }
}

pub const MATERIAL_SOLID: u32 = 0;
pub const MATERIAL_GRADIENT: u32 = 1;
pub const MATERIAL_CHECKER: u32 = 2;

/// A procedural material, evaluated exactly at the hit's uv.
#[repr(C)]
#[derive(Debug, Clone, Copy, Pod, Zeroable, PartialEq)]
pub struct Material {
    /// One of the `MATERIAL_*` constants.
    pub kind: u32,
    /// Checker cells per uv unit.
    pub cells: u32,
    /// Gradient axis: 0 = u, 1 = v.
    pub axis: u32,
    pub _pad: u32,
    /// Solid colour, gradient start, or checker cell (0, 0); linear RGB, w unused.
    pub a: [f32; 4],
    /// Gradient end or the other checker colour.
    pub b: [f32; 4],
}

/// The thin-lens camera reduced to what a sample needs, in f32: the GPU computes with these
/// values and the oracle takes the same values exactly, in f64.
///
/// A raster position (x, y) in pixels maps to the focal-plane point
/// `((x - half_width) * film_per_pixel * zf, (y - half_height) * film_per_pixel * zf, zf)`;
/// the ray starts at the lens point `aperture * disk(u, v)` on the z = 0 plane (study §2.3).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CameraParams {
    pub width: u32,
    pub height: u32,
    pub half_width: f32,
    pub half_height: f32,
    /// tan(fov_y / 2) / (height / 2): film units (depth 1) per pixel.
    pub film_per_pixel: f32,
    pub focal_distance: f32,
    pub aperture: f32,
    pub near: f32,
}

/// Which effects a frame needs; the GPU pipeline is specialised on these.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default, serde::Serialize)]
pub struct Effects {
    pub motion: bool,
    pub defocus: bool,
}

/// Everything needed to render one frame.
#[derive(Debug, Clone)]
pub struct FrameGeometry {
    pub camera: CameraParams,
    pub triangles: Vec<Triangle>,
    pub materials: Vec<Material>,
    pub background: [f32; 3],
    pub effects: Effects,
}

impl FrameGeometry {
    pub fn new(
        camera: CameraParams,
        triangles: Vec<Triangle>,
        materials: Vec<Material>,
        background: [f32; 3],
    ) -> Self {
        let effects = Effects {
            motion: triangles.iter().any(Triangle::is_moving),
            defocus: camera.aperture > 0.0,
        };
        Self {
            camera,
            triangles,
            materials,
            background,
            effects,
        }
    }
}
