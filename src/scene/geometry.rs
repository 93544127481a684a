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
    /// `TRIANGLE_*` bits: what the raster must do beyond the depth test.
    pub flags: u32,
}

/// `Triangle::flags` bit: a hit counts only where the material's coverage keeps the sample
/// (alpha mask or stochastic transparency).
pub const TRIANGLE_COVERAGE: u32 = 1;
/// `Triangle::flags` bit: that coverage varies over the triangle (a texture's alpha), so
/// the raster looks it up per hit; without it the coverage is the material constant.
pub const TRIANGLE_TEXTURE_COVERAGE: u32 = 2;

impl Triangle {
    pub fn is_moving(&self) -> bool {
        self.open != self.close
    }
}

pub const MATERIAL_SOLID: u32 = 0;
pub const MATERIAL_GRADIENT: u32 = 1;
pub const MATERIAL_CHECKER: u32 = 2;
/// `a.rgb` times a filtered texture (`texture`).
pub const MATERIAL_TEXTURE: u32 = 3;

/// Every hit counts.
pub const ALPHA_OPAQUE: u32 = 0;
/// A hit counts where the coverage is at least `cutoff` (glTF MASK).
pub const ALPHA_MASK: u32 = 1;
/// Stochastic transparency (study §3.3.1): a hit counts where the sample's transparency
/// threshold, scrambled with the triangle id, is below the coverage (glTF BLEND).
pub const ALPHA_BLEND: u32 = 2;

/// A material: a procedural pattern evaluated exactly at the hit's uv, or a filtered
/// texture, with a coverage (alpha) and how it decides visibility.
#[repr(C)]
#[derive(Debug, Clone, Copy, Pod, Zeroable, PartialEq)]
pub struct Material {
    /// One of the `MATERIAL_*` constants.
    pub kind: u32,
    /// Checker cells per uv unit.
    pub cells: u32,
    /// Gradient axis: 0 = u, 1 = v.
    pub axis: u32,
    /// One of the `ALPHA_*` constants.
    pub alpha_mode: u32,
    /// Solid colour, gradient start, checker cell (0, 0) or texture tint; linear RGB. w is
    /// the coverage (opacity), multiplied by the texture's alpha when there is one.
    pub a: [f32; 4],
    /// Gradient end or the other checker colour.
    pub b: [f32; 4],
    /// The texture of `MATERIAL_TEXTURE`.
    pub texture: TextureRef,
    /// Coverage threshold of `ALPHA_MASK`.
    pub cutoff: f32,
    pub _pad: [u32; 3],
}

/// Where a material's texture lies in [`Textures`] and how it is filtered.
#[repr(C)]
#[derive(Debug, Clone, Copy, Pod, Zeroable, PartialEq, Default)]
pub struct TextureRef {
    /// Index of its level 0 in `Textures::levels`.
    pub first_level: u32,
    /// Mip levels (level 0 is the image itself).
    pub levels: u32,
    /// One of the `FILTER_*` constants.
    pub filter_mode: u32,
    /// `WRAP_*` of u in bits 0–3 and of v in bits 4–7.
    pub wrap: u32,
    /// Texture coordinates are the triangle's uv times this (tiling).
    pub scale: [f32; 2],
    pub _pad: [u32; 2],
}

pub const FILTER_NEAREST: u32 = 0;
pub const FILTER_BILINEAR: u32 = 1;
pub const FILTER_TRILINEAR: u32 = 2;
pub const WRAP_REPEAT: u32 = 0;
pub const WRAP_CLAMP: u32 = 1;
pub const WRAP_MIRROR: u32 = 2;

/// One mip level: where its texels start in `Textures::texels`, and its size.
#[repr(C)]
#[derive(Debug, Clone, Copy, Pod, Zeroable, PartialEq)]
pub struct TextureLevel {
    pub offset: u32,
    pub width: u32,
    pub height: u32,
    /// 1 when every texel of the texture (all levels) has alpha 1.
    pub opaque: u32,
}

/// Every texture of a frame in two flat tables (two GPU bindings however many textures):
/// mip levels, and their linear RGBA texels row by row.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Textures {
    pub levels: Vec<TextureLevel>,
    pub texels: Vec<[f32; 4]>,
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
    /// Some triangle's coverage decides visibility (alpha mask or stochastic transparency).
    pub transparency: bool,
    /// Some material looks up a texture.
    pub textures: bool,
}

impl Effects {
    /// Every effect on: what `--force-effects` simulates.
    pub const ALL: Self = Self {
        motion: true,
        defocus: true,
        transparency: true,
        textures: true,
    };
}

/// Everything needed to render one frame.
#[derive(Debug, Clone)]
pub struct FrameGeometry {
    pub camera: CameraParams,
    pub triangles: Vec<Triangle>,
    pub materials: Vec<Material>,
    pub textures: Textures,
    pub background: [f32; 3],
    pub effects: Effects,
}

impl FrameGeometry {
    pub fn new(
        camera: CameraParams,
        triangles: Vec<Triangle>,
        materials: Vec<Material>,
        textures: Textures,
        background: [f32; 3],
    ) -> Self {
        let effects = Effects {
            motion: triangles.iter().any(Triangle::is_moving),
            defocus: camera.aperture > 0.0,
            transparency: triangles.iter().any(|t| t.flags & TRIANGLE_COVERAGE != 0),
            textures: materials.iter().any(|m| m.kind == MATERIAL_TEXTURE),
        };
        Self {
            camera,
            triangles,
            materials,
            textures,
            background,
            effects,
        }
    }
}
