//! WGSL sources: each stage is `common.wgsl` followed by the stage file (no preprocessor).

pub const COMMON: &str = include_str!("../../shaders/common.wgsl");
/// Setup and binning with the bounds they share.
pub const SETUP: &str = concat!(
    include_str!("../../shaders/bounds.wgsl"),
    include_str!("../../shaders/setup.wgsl")
);
pub const BIN: &str = concat!(
    include_str!("../../shaders/bounds.wgsl"),
    include_str!("../../shaders/bin.wgsl")
);
/// The raster stage with the material code it shades with.
pub const RASTER: &str = concat!(
    include_str!("../../shaders/material.wgsl"),
    include_str!("../../shaders/raster.wgsl")
);
pub const RESOLVE: &str = include_str!("../../shaders/resolve.wgsl");

/// The stages by name, as the shader files and the stats call them.
pub const STAGES: [(&str, &str); 4] = [
    ("setup", SETUP),
    ("bin", BIN),
    ("raster", RASTER),
    ("resolve", RESOLVE),
];

/// Full source of a stage.
pub fn stage_source(stage: &str) -> String {
    format!("{COMMON}\n{stage}")
}
