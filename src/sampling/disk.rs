//! Concentric square-to-disk map (Shirley & Chiu 1997), study §3.8.
//!
//! Area-preserving and continuous, so stratification of (u, v) carries over to the lens.

use std::f64::consts::FRAC_PI_4;

/// Maps (u, v) in [0, 1)² to the unit disk.
pub fn concentric_disk(u: f64, v: f64) -> [f64; 2] {
    let a = 2.0 * u - 1.0;
    let b = 2.0 * v - 1.0;
    if a == 0.0 && b == 0.0 {
        return [0.0, 0.0];
    }
    let (r, phi) = if a.abs() > b.abs() {
        (a, FRAC_PI_4 * (b / a))
    } else {
        (b, 2.0 * FRAC_PI_4 - FRAC_PI_4 * (a / b))
    };
    [r * phi.cos(), r * phi.sin()]
}

/// The same map in f32, written exactly as `concentric_disk` in `shaders/common.wgsl`.
pub fn concentric_disk_f32(u: f32, v: f32) -> [f32; 2] {
    let a = 2.0 * u - 1.0;
    let b = 2.0 * v - 1.0;
    if a == 0.0 && b == 0.0 {
        return [0.0, 0.0];
    }
    let quarter = std::f32::consts::FRAC_PI_4;
    let (r, phi) = if a.abs() > b.abs() {
        (a, quarter * (b / a))
    } else {
        (b, 2.0 * quarter - quarter * (a / b))
    };
    [r * phi.cos(), r * phi.sin()]
}
