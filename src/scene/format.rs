//! The TOML scene format (`scenes/*.toml`) and its validation.
//!
//! Every table rejects unknown keys, and [`SceneFile::validate`] rejects values that parse but
//! make no sense (NaN, negative aperture, zero resolution), naming the field and the value.

use serde::Deserialize;

use crate::error::{Error, Result};

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SceneFile {
    /// One line describing what the scene tests.
    #[serde(default)]
    pub description: String,
    pub camera: CameraSpec,
    /// Linear RGB seen where no object is hit.
    #[serde(default)]
    pub background: [f64; 3],
    #[serde(default, rename = "object")]
    pub objects: Vec<ObjectSpec>,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CameraSpec {
    pub position: [f64; 3],
    pub look_at: [f64; 3],
    #[serde(default = "default_up")]
    pub up: [f64; 3],
    /// Vertical field of view in degrees.
    pub fov_y: f64,
    /// Width and height in pixels.
    pub resolution: [u32; 2],
    /// Distance from the lens to the plane in focus, in scene units.
    #[serde(default = "default_focal_distance")]
    pub focal_distance: f64,
    /// Lens radius in scene units; 0 is a pinhole.
    #[serde(default)]
    pub aperture: f64,
    /// Shutter open and close, in animation time: the `open`/`close` transforms of objects
    /// and the camera's `motion` are keys at times 0 and 1, and motion between them is
    /// linear, so `[0.25, 0.75]` exposes the middle half of the movement.
    #[serde(default = "default_shutter")]
    pub shutter: [f64; 2],
    /// Camera-space depth below which nothing is visible.
    #[serde(default = "default_near")]
    pub near: f64,
    /// Camera pose at animation time 1 (the pose above is time 0); absent: no motion.
    #[serde(default)]
    pub motion: Option<CameraMotion>,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CameraMotion {
    pub position: [f64; 3],
    pub look_at: [f64; 3],
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ObjectSpec {
    #[serde(default)]
    pub name: String,
    pub shape: ShapeSpec,
    /// The material of a quad, grid or inline mesh; a glTF shape brings its own materials
    /// and must not name one.
    #[serde(default)]
    pub material: Option<MaterialSpec>,
    /// Multiplies the coverage of every material of the object (1: as the material says).
    #[serde(default = "default_opacity")]
    pub opacity: f64,
    /// How coverage decides visibility. Default: a glTF material's own mode; otherwise
    /// `blend` (stochastic transparency) when `opacity` < 1, else `opaque`.
    #[serde(default)]
    pub alpha_mode: Option<AlphaModeSpec>,
    /// Threshold of `alpha_mode = "mask"` (default: the glTF material's, else 0.5).
    #[serde(default)]
    pub alpha_cutoff: Option<f64>,
    /// Transform at animation time 0 (shutter open with the default shutter).
    #[serde(default)]
    pub open: TransformSpec,
    /// Transform at animation time 1; absent means the object does not move.
    #[serde(default)]
    pub close: Option<TransformSpec>,
    /// Copies of the object, copy k moved by k × `offset` in the scene (stacks of layers,
    /// rows of trees).
    #[serde(default)]
    pub repeat: Option<RepeatSpec>,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RepeatSpec {
    pub count: u32,
    pub offset: [f64; 3],
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields, tag = "type", rename_all = "lowercase")]
pub enum ShapeSpec {
    /// A `size[0]` × `size[1]` rectangle in the XY plane, centred at the origin, facing +Z.
    /// u runs left to right, v top to bottom.
    Quad { size: [f64; 2] },
    /// The same rectangle tessellated into `divisions[0]` × `divisions[1]` cells of two
    /// triangles each (watertightness tests).
    Grid { size: [f64; 2], divisions: [u32; 2] },
    /// Inline triangles: `positions`, `indices` (three per triangle), optional per-vertex `uvs`.
    Mesh {
        positions: Vec<[f64; 3]>,
        indices: Vec<[u32; 3]>,
        #[serde(default)]
        uvs: Option<Vec<[f64; 2]>>,
    },
    /// The meshes of a glTF 2.0 file (`.gltf` or `.glb`, path relative to the scene file)
    /// with their node transforms and materials, placed by the object's transforms.
    Gltf { path: String },
}

/// How a material's coverage decides visibility (glTF's `alphaMode`).
#[derive(Debug, Clone, Copy, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "lowercase")]
pub enum AlphaModeSpec {
    Opaque,
    Mask,
    Blend,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields, tag = "type", rename_all = "lowercase")]
pub enum MaterialSpec {
    Solid {
        color: [f64; 3],
    },
    /// Linear blend from `from` at coordinate 0 to `to` at 1 along `axis` ("u" or "v").
    Gradient {
        from: [f64; 3],
        to: [f64; 3],
        #[serde(default)]
        axis: GradientAxis,
    },
    /// `cells` × `cells` checkerboard over the unit uv square; cell (0, 0) has colour `a`.
    Checker {
        a: [f64; 3],
        b: [f64; 3],
        cells: u32,
    },
    /// An image (PNG or OpenEXR, path relative to the scene file) times `tint`, filtered.
    Texture {
        image: String,
        #[serde(default = "default_tint")]
        tint: [f64; 3],
        /// How the PNG's values map to linear RGB: "srgb" (default for PNG) or "linear"
        /// (EXR is always linear). Alpha is always linear.
        #[serde(default)]
        color_space: Option<ColorSpace>,
        #[serde(default)]
        filter: FilterSpec,
        #[serde(default)]
        wrap: WrapSpec,
        /// Texture coordinates are uv times this (tiling).
        #[serde(default = "default_uv_scale")]
        scale: [f64; 2],
    },
}

#[derive(Debug, Clone, Copy, Deserialize, PartialEq, Eq, Hash)]
#[serde(rename_all = "lowercase")]
pub enum ColorSpace {
    Srgb,
    Linear,
}

/// Texture filtering: the nearest texel of level 0, bilinear on level 0, or trilinear
/// between the two mip levels around the sample's level of detail.
#[derive(Debug, Clone, Copy, Default, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "lowercase")]
pub enum FilterSpec {
    Nearest,
    Bilinear,
    #[default]
    Trilinear,
}

/// What texture coordinates outside [0, 1) see.
#[derive(Debug, Clone, Copy, Default, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "lowercase")]
pub enum WrapSpec {
    #[default]
    Repeat,
    Clamp,
    Mirror,
}

impl Default for MaterialSpec {
    fn default() -> Self {
        Self::Solid { color: [1.0; 3] }
    }
}

#[derive(Debug, Clone, Copy, Default, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "lowercase")]
pub enum GradientAxis {
    #[default]
    U,
    V,
}

/// Scale, then rotate (XYZ Euler angles in degrees, applied X first), then translate.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TransformSpec {
    #[serde(default)]
    pub translate: [f64; 3],
    #[serde(default)]
    pub rotate: [f64; 3],
    #[serde(default = "default_scale")]
    pub scale: [f64; 3],
}

impl Default for TransformSpec {
    fn default() -> Self {
        Self {
            translate: [0.0; 3],
            rotate: [0.0; 3],
            scale: default_scale(),
        }
    }
}

fn default_up() -> [f64; 3] {
    [0.0, 1.0, 0.0]
}
fn default_focal_distance() -> f64 {
    1.0
}
fn default_shutter() -> [f64; 2] {
    [0.0, 1.0]
}
fn default_near() -> f64 {
    1e-3
}
fn default_scale() -> [f64; 3] {
    [1.0; 3]
}
fn default_opacity() -> f64 {
    1.0
}
fn default_tint() -> [f64; 3] {
    [1.0; 3]
}
fn default_uv_scale() -> [f64; 2] {
    [1.0; 2]
}

/// Resolution limit: keeps every per-pixel buffer index inside u32.
pub const MAX_RESOLUTION: u32 = 16384;
/// Most cells of one grid shape (two triangles each).
pub const MAX_GRID_CELLS: u64 = 1 << 23;
/// Most triangles of a whole scene.
pub const MAX_SCENE_TRIANGLES: u64 = 1 << 24;

/// A number as written in messages: scientific notation when very large or small.
fn show(v: f64) -> String {
    if v != 0.0 && !(1e-4..1e7).contains(&v.abs()) {
        format!("{v:e}")
    } else {
        v.to_string()
    }
}

/// Largest magnitude of a coordinate, size or scale in a scene file.
pub const MAX_COORDINATE: f64 = 1e6;
/// Largest colour component (linear; HDR values are fine).
pub const MAX_COLOUR: f64 = 1e9;
/// Most checker cells per side: the shaders take cell parity from an i32 floor.
pub const MAX_CHECKER_CELLS: u32 = 1 << 24;

/// Fixed-size arrays and their lengths: serde reads the first N elements of a longer TOML
/// array and ignores the rest, so `resolution = [32, 24, 3]` must be refused here.
const ARRAY_LENGTHS: [(&str, usize); 24] = [
    ("camera.position", 3),
    ("camera.look_at", 3),
    ("camera.up", 3),
    ("camera.resolution", 2),
    ("camera.shutter", 2),
    ("camera.motion.position", 3),
    ("camera.motion.look_at", 3),
    ("background", 3),
    ("shape.size", 2),
    ("shape.divisions", 2),
    ("shape.positions[]", 3),
    ("shape.indices[]", 3),
    ("shape.uvs[]", 2),
    ("material.color", 3),
    ("material.from", 3),
    ("material.to", 3),
    ("material.a", 3),
    ("material.b", 3),
    ("material.tint", 3),
    ("material.scale", 2),
    ("open.translate", 3),
    ("open.rotate", 3),
    ("open.scale", 3),
    ("repeat.offset", 3),
];

/// Refuses a fixed-size array written with the wrong number of elements, naming it.
fn check_array_lengths(root: &toml::Table, file: &str) -> Result<()> {
    let objects: Vec<&toml::Table> = root
        .get("object")
        .and_then(|o| o.as_array())
        .map(|a| a.iter().filter_map(|o| o.as_table()).collect())
        .unwrap_or_default();
    let wrong = |field: String, len: usize, want: usize| {
        Error::bad_input(format!(
            "{file}: {field} has {len} elements; it needs exactly {want}"
        ))
    };
    for (path, want) in ARRAY_LENGTHS {
        let (path, each) = path.strip_suffix("[]").map_or((path, false), |p| (p, true));
        // Object fields apply to every object, and open.* also to close.*.
        let per_object = !path.starts_with("camera") && path != "background";
        let tables: Vec<(String, &toml::Table)> = if per_object {
            objects
                .iter()
                .enumerate()
                .map(|(i, t)| (format!("object[{i}]."), *t))
                .collect()
        } else {
            vec![(String::new(), root)]
        };
        let paths: Vec<String> = if let Some(rest) = path.strip_prefix("open.") {
            vec![path.to_string(), format!("close.{rest}")]
        } else {
            vec![path.to_string()]
        };
        for (prefix, table) in &tables {
            for path in &paths {
                let mut node: Option<&toml::Value> = None;
                let mut current = Some(*table);
                for key in path.split('.') {
                    node = current.and_then(|t| t.get(key));
                    current = node.and_then(|n| n.as_table());
                }
                let Some(array) = node.and_then(|n| n.as_array()) else {
                    continue;
                };
                let items: Vec<(String, &toml::Value)> = if each {
                    array
                        .iter()
                        .enumerate()
                        .map(|(i, v)| (format!("{prefix}{path}[{i}]"), v))
                        .collect()
                } else {
                    vec![(format!("{prefix}{path}"), node.expect("found above"))]
                };
                for (field, value) in items {
                    if let Some(a) = value.as_array()
                        && a.len() != want
                    {
                        return Err(wrong(field, a.len(), want));
                    }
                }
            }
        }
    }
    Ok(())
}

/// Collects the first problem found, phrased as `field = value: reason`.
struct Checker<'a> {
    file: &'a str,
}

impl Checker<'_> {
    fn fail(&self, field: &str, value: impl std::fmt::Display, why: &str) -> Error {
        Error::bad_input(format!("{}: {field} = {value}: {why}", self.file))
    }

    /// Every value finite and, unless 0, not so small that it becomes 0 as the f32 the
    /// renderer uses.
    fn finite(&self, field: &str, values: &[f64]) -> Result<()> {
        for &v in values {
            if !v.is_finite() || v.abs() > f32::MAX as f64 {
                return Err(self.fail(field, show(v), "must be a finite number (as an f32 too)"));
            }
            if v != 0.0 && v.abs() < f32::MIN_POSITIVE as f64 {
                return Err(self.fail(
                    field,
                    show(v),
                    "is 0 as an f32; write 0 or a value ≥ 1.2e-38",
                ));
            }
        }
        Ok(())
    }

    /// [`Checker::finite`] and within ±[`MAX_COORDINATE`]: positions, sizes, scales.
    fn coordinates(&self, field: &str, values: &[f64]) -> Result<()> {
        self.finite(field, values)?;
        match values.iter().find(|v| v.abs() > MAX_COORDINATE) {
            Some(&v) => Err(self.fail(
                field,
                show(v),
                &format!("must be within ±{MAX_COORDINATE:e} (the f32 edge tests multiply three coordinates)"),
            )),
            None => Ok(()),
        }
    }
}

impl SceneFile {
    /// Parses TOML text; `file` names the source in error messages.
    pub fn parse(text: &str, file: &str) -> Result<Self> {
        let scene: SceneFile = toml::from_str(text)
            .map_err(|e| Error::bad_input(format!("{file}: {}", e.to_string().trim_end())))?;
        if let Ok(value) = text.parse::<toml::Table>() {
            check_array_lengths(&value, file)?;
        }
        scene.validate(file)?;
        Ok(scene)
    }

    pub fn validate(&self, file: &str) -> Result<()> {
        let check = Checker { file };
        let cam = &self.camera;
        check.coordinates("camera.position", &cam.position)?;
        check.coordinates("camera.look_at", &cam.look_at)?;
        // A direction, normalised in f64 before anything becomes f32: any finite length.
        if let Some(v) = cam.up.iter().find(|v| !v.is_finite()) {
            return Err(check.fail("camera.up", v, "must be a finite number"));
        }
        check.finite("background", &self.background)?;
        for (field, v) in [
            ("camera.fov_y", cam.fov_y),
            ("camera.focal_distance", cam.focal_distance),
            ("camera.aperture", cam.aperture),
            ("camera.near", cam.near),
        ] {
            check.coordinates(field, &[v])?;
        }
        check.finite("camera.shutter", &cam.shutter)?;
        if !(cam.fov_y > 0.0 && cam.fov_y < 180.0) {
            return Err(check.fail("camera.fov_y", cam.fov_y, "must be in (0, 180) degrees"));
        }
        let [w, h] = cam.resolution;
        if w == 0 || h == 0 || w > MAX_RESOLUTION || h > MAX_RESOLUTION {
            return Err(check.fail(
                "camera.resolution",
                format!("[{w}, {h}]"),
                &format!("width and height must be in 1..={MAX_RESOLUTION}"),
            ));
        }
        if cam.focal_distance <= 0.0 {
            return Err(check.fail("camera.focal_distance", cam.focal_distance, "must be > 0"));
        }
        if cam.aperture < 0.0 {
            return Err(check.fail("camera.aperture", cam.aperture, "must be ≥ 0"));
        }
        if cam.near <= 0.0 {
            return Err(check.fail("camera.near", cam.near, "must be > 0"));
        }
        if cam.shutter[1] < cam.shutter[0] {
            return Err(check.fail(
                "camera.shutter",
                format!("[{}, {}]", cam.shutter[0], cam.shutter[1]),
                "close must not be before open",
            ));
        }
        view_basis(&check, "camera", cam.position, cam.look_at, cam.up)?;
        if let Some(m) = &cam.motion {
            check.coordinates("camera.motion.position", &m.position)?;
            check.coordinates("camera.motion.look_at", &m.look_at)?;
            view_basis(&check, "camera.motion", m.position, m.look_at, cam.up)?;
        }
        for (i, obj) in self.objects.iter().enumerate() {
            obj.validate(&check, &format!("object[{i}]"))?;
        }
        Ok(())
    }
}

impl ObjectSpec {
    fn validate(&self, check: &Checker, at: &str) -> Result<()> {
        match &self.shape {
            ShapeSpec::Quad { size } => positive_size(check, &format!("{at}.shape.size"), size)?,
            ShapeSpec::Grid { size, divisions } => {
                positive_size(check, &format!("{at}.shape.size"), size)?;
                // Counted in u64: [65536, 65536] must not wrap to 0 cells.
                let cells = divisions[0] as u64 * divisions[1] as u64;
                if divisions[0] == 0 || divisions[1] == 0 || cells > MAX_GRID_CELLS {
                    return Err(check.fail(
                        &format!("{at}.shape.divisions"),
                        format!("{divisions:?}"),
                        &format!("each must be ≥ 1 with at most {MAX_GRID_CELLS} cells"),
                    ));
                }
            }
            ShapeSpec::Mesh {
                positions,
                indices,
                uvs,
            } => {
                for (j, p) in positions.iter().enumerate() {
                    check.coordinates(&format!("{at}.shape.positions[{j}]"), p)?;
                }
                if let Some(uvs) = uvs {
                    if uvs.len() != positions.len() {
                        return Err(check.fail(
                            &format!("{at}.shape.uvs"),
                            format!("{} entries", uvs.len()),
                            &format!("needs one per position ({})", positions.len()),
                        ));
                    }
                    for (j, uv) in uvs.iter().enumerate() {
                        check.finite(&format!("{at}.shape.uvs[{j}]"), uv)?;
                    }
                }
                for (j, tri) in indices.iter().enumerate() {
                    if let Some(&bad) = tri.iter().find(|&&k| k as usize >= positions.len()) {
                        return Err(check.fail(
                            &format!("{at}.shape.indices[{j}]"),
                            bad,
                            &format!("must index one of the {} positions", positions.len()),
                        ));
                    }
                }
            }
            ShapeSpec::Gltf { path } => {
                if self.material.is_some() {
                    return Err(check.fail(
                        &format!("{at}.material"),
                        "…",
                        &format!("a glTF shape ({path}) brings its own materials; use opacity and alpha_mode to change their coverage"),
                    ));
                }
            }
        }
        if !(0.0..=1.0).contains(&self.opacity) {
            return Err(check.fail(
                &format!("{at}.opacity"),
                show(self.opacity),
                "must be in [0, 1]",
            ));
        }
        if let Some(c) = self.alpha_cutoff
            && !(0.0..=1.0).contains(&c)
        {
            return Err(check.fail(&format!("{at}.alpha_cutoff"), show(c), "must be in [0, 1]"));
        }
        if self.alpha_cutoff.is_some() && self.alpha_mode != Some(AlphaModeSpec::Mask) {
            return Err(check.fail(
                &format!("{at}.alpha_cutoff"),
                show(self.alpha_cutoff.unwrap_or_default()),
                "applies only with alpha_mode = \"mask\"",
            ));
        }
        let Some(material) = &self.material else {
            return self.validate_transforms(check, at);
        };
        match material {
            MaterialSpec::Texture {
                image, tint, scale, ..
            } => {
                if image.is_empty() {
                    return Err(check.fail(
                        &format!("{at}.material.image"),
                        "\"\"",
                        "names no file",
                    ));
                }
                colour(check, &format!("{at}.material.tint"), tint)?;
                check.coordinates(&format!("{at}.material.scale"), scale)?;
            }
            MaterialSpec::Solid { color } => {
                colour(check, &format!("{at}.material.color"), color)?;
            }
            MaterialSpec::Gradient { from, to, .. } => {
                colour(check, &format!("{at}.material.from"), from)?;
                colour(check, &format!("{at}.material.to"), to)?;
            }
            MaterialSpec::Checker { a, b, cells } => {
                colour(check, &format!("{at}.material.a"), a)?;
                colour(check, &format!("{at}.material.b"), b)?;
                if *cells == 0 || *cells > MAX_CHECKER_CELLS {
                    return Err(check.fail(
                        &format!("{at}.material.cells"),
                        cells,
                        &format!(
                            "must be in 1..={MAX_CHECKER_CELLS} (cell parity is computed in i32)"
                        ),
                    ));
                }
            }
        }
        self.validate_transforms(check, at)
    }

    fn validate_transforms(&self, check: &Checker, at: &str) -> Result<()> {
        if let Some(r) = &self.repeat {
            if r.count == 0 || r.count as u64 > MAX_SCENE_TRIANGLES {
                return Err(check.fail(
                    &format!("{at}.repeat.count"),
                    r.count,
                    &format!("must be in 1..={MAX_SCENE_TRIANGLES}"),
                ));
            }
            check.coordinates(&format!("{at}.repeat.offset"), &r.offset)?;
            let reach = r.offset.iter().fold(0.0f64, |m, v| m.max(v.abs())) * r.count as f64;
            if reach > MAX_COORDINATE {
                return Err(check.fail(
                    &format!("{at}.repeat"),
                    format!("{} × {:?}", r.count, r.offset),
                    &format!("the last copy would be moved {reach:e}, beyond ±{MAX_COORDINATE:e}"),
                ));
            }
        }
        for (name, t) in [("open", Some(&self.open)), ("close", self.close.as_ref())] {
            if let Some(t) = t {
                check.coordinates(&format!("{at}.{name}.translate"), &t.translate)?;
                check.finite(&format!("{at}.{name}.rotate"), &t.rotate)?;
                check.coordinates(&format!("{at}.{name}.scale"), &t.scale)?;
            }
        }
        Ok(())
    }
}

fn positive_size(check: &Checker, field: &str, size: &[f64; 2]) -> Result<()> {
    check.coordinates(field, size)?;
    if size[0] <= 0.0 || size[1] <= 0.0 {
        return Err(check.fail(field, format!("{size:?}"), "both must be > 0"));
    }
    Ok(())
}

fn colour(check: &Checker, field: &str, c: &[f64; 3]) -> Result<()> {
    check.finite(field, c)?;
    if c.iter().any(|&v| !(0.0..=MAX_COLOUR).contains(&v)) {
        return Err(check.fail(
            field,
            format!("{c:?}"),
            &format!(
                "components must be in [0, {MAX_COLOUR:e}] (f32 sums of 65536 samples stay finite)"
            ),
        ));
    }
    Ok(())
}

/// A view direction must exist and must not be parallel to `up`.
/// Fails unless the pose `at` (camera or camera.motion) has a well-defined basis, naming the
/// field at fault.
fn view_basis(
    check: &Checker,
    at: &str,
    position: [f64; 3],
    look_at: [f64; 3],
    up: [f64; 3],
) -> Result<()> {
    match camera_basis(position, look_at, up) {
        Ok(_) => Ok(()),
        Err("look_at") => Err(check.fail(
            &format!("{at}.look_at"),
            format!("{look_at:?}"),
            &format!("must differ from {at}.position {position:?} by a finite vector"),
        )),
        Err("up") => Err(check.fail("camera.up", format!("{up:?}"), "must be non-zero")),
        Err(_) => Err(check.fail(
            "camera.up",
            format!("{up:?}"),
            &format!(
                "must not be parallel to the view direction from {at}.position to {at}.look_at"
            ),
        )),
    }
}

/// The camera's right, down and forward axes, or why there are none: the basis is built
/// from rescaled vectors, so huge but finite inputs neither overflow nor collapse it.
pub(crate) fn camera_basis(
    position: [f64; 3],
    look_at: [f64; 3],
    up: [f64; 3],
) -> std::result::Result<[glam::DVec3; 3], &'static str> {
    let unit = |v: glam::DVec3| {
        let scale = v.abs().max_element();
        (scale > 0.0 && scale.is_finite()).then(|| (v / scale).normalize())
    };
    let view = glam::DVec3::from(look_at) - glam::DVec3::from(position);
    let forward = unit(view).ok_or("look_at")?;
    let up = unit(glam::DVec3::from(up)).ok_or("up")?;
    let side = forward.cross(up);
    // Parallel (or nearly: the basis would lose its precision) view and up.
    if side.length().is_nan() || side.length() <= 1e-9 {
        return Err("parallel");
    }
    let right = side.normalize();
    let down = forward.cross(right);
    Ok([right, down, forward])
}
