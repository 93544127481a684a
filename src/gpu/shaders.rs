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
/// The raster stage with the material code it shades with, for devices without subgroup
/// operations: each invocation loads the tile-list entries it tests.
pub const RASTER: &str = concat!(
    include_str!("../../shaders/lanes_single.wgsl"),
    include_str!("../../shaders/material.wgsl"),
    include_str!("../../shaders/raster.wgsl")
);
/// The raster stage for devices with subgroup operations: the lanes of a subgroup share the
/// entries they load (same results).
pub const RASTER_SUBGROUPS: &str = concat!(
    include_str!("../../shaders/lanes_subgroup.wgsl"),
    include_str!("../../shaders/material.wgsl"),
    include_str!("../../shaders/raster.wgsl")
);
pub const RESOLVE: &str = include_str!("../../shaders/resolve.wgsl");

/// The stages by name, as the shader files and the stats call them.
pub const STAGES: [(&str, &str); 5] = [
    ("setup", SETUP),
    ("bin", BIN),
    ("raster", RASTER),
    ("raster-subgroups", RASTER_SUBGROUPS),
    ("resolve", RESOLVE),
];

/// The raster stage for a device with (`true`) or without subgroup operations.
pub fn raster(subgroups: bool) -> &'static str {
    if subgroups { RASTER_SUBGROUPS } else { RASTER }
}

/// Full source of a stage.
pub fn stage_source(stage: &str) -> String {
    format!("{COMMON}\n{stage}")
}
