//! Image metrics: BPMSE (the study's band-pass pyramid MSE) with heatmaps and weight fitting,
//! MSE/RMSE/PSNR/PSQNR, the SSIM family, and FLIP as an outside reference.

pub mod basic;
pub mod blur;
pub mod bpmse;
pub mod flip;
pub mod heatmap;
pub mod pool;
pub mod simd;
pub mod ssim;
pub mod weights;

use std::cell::OnceCell;

use serde::Serialize;

use crate::error::{Error, Result};
use crate::image_io::Image;
use blur::Plane;
use bpmse::{BANDS, BandErrors, ColourMode};

/// The metrics `strata compare` knows, by name.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Metric {
    Bpmse,
    MonoBpmse,
    Mse,
    Rmse,
    Psnr,
    Psqnr,
    Ssim,
    Mssim,
    Msssim,
    Flip,
}

impl Metric {
    pub const ALL: [Metric; 10] = [
        Metric::Bpmse,
        Metric::MonoBpmse,
        Metric::Mse,
        Metric::Rmse,
        Metric::Psnr,
        Metric::Psqnr,
        Metric::Ssim,
        Metric::Mssim,
        Metric::Msssim,
        Metric::Flip,
    ];

    pub fn name(self) -> &'static str {
        match self {
            Metric::Bpmse => "bpmse",
            Metric::MonoBpmse => "mono-bpmse",
            Metric::Mse => "mse",
            Metric::Rmse => "rmse",
            Metric::Psnr => "psnr",
            Metric::Psqnr => "psqnr",
            Metric::Ssim => "ssim",
            Metric::Mssim => "mssim",
            Metric::Msssim => "msssim",
            Metric::Flip => "flip",
        }
    }

    /// `all` or one name.
    pub fn parse_list(text: &str) -> Result<Vec<Metric>> {
        if text == "all" {
            return Ok(Self::ALL.to_vec());
        }
        Self::ALL
            .into_iter()
            .find(|m| m.name() == text)
            .map(|m| vec![m])
            .ok_or_else(|| {
                let names: Vec<_> = Self::ALL.iter().map(|m| m.name()).collect();
                Error::bad_input(format!(
                    "unknown metric '{text}': choose all or one of {}",
                    names.join(", ")
                ))
            })
    }

    /// The metric of `test` against `reference`; BPMSE variants use `weights`. For several
    /// metrics of one pair, [`PairMetrics`] shares their common work.
    pub fn evaluate(self, reference: &Image, test: &Image, weights: &[f64; BANDS]) -> Result<f64> {
        PairMetrics::new(reference, test)?.value(self, weights)
    }
}

/// The metrics of one reference–test pair, computing what several of them share once: the
/// band errors (RGB and luminance come from one pyramid, whatever the weights), the MSE behind RMSE and PSNR,
/// the 8-bit sRGB codes PSQNR and FLIP compare, the display luminance planes of the SSIM
/// family, and the full-resolution SSIM terms, which are both SSIM and MS-SSIM's first
/// scale. The values are those of each metric's
/// own function, bit for bit.
pub struct PairMetrics<'a> {
    reference: &'a Image,
    test: &'a Image,
    bands: OnceCell<(BandErrors, BandErrors)>,
    mse: OnceCell<f64>,
    luminance: OnceCell<(Plane, Plane)>,
    ssim_terms: OnceCell<(f64, f64, f64)>,
    srgb8: OnceCell<(Vec<u8>, Vec<u8>)>,
}

/// `cell`'s value, computed by `f` the first time.
fn cached<T: Clone>(cell: &OnceCell<T>, f: impl FnOnce() -> Result<T>) -> Result<T> {
    if let Some(value) = cell.get() {
        return Ok(value.clone());
    }
    let value = f()?;
    Ok(cell.get_or_init(|| value).clone())
}

impl<'a> PairMetrics<'a> {
    /// Fails if the images differ in size.
    pub fn new(reference: &'a Image, test: &'a Image) -> Result<Self> {
        bpmse::check_same_size(reference, test)?;
        Ok(Self {
            reference,
            test,
            bands: OnceCell::new(),
            mse: OnceCell::new(),
            luminance: OnceCell::new(),
            ssim_terms: OnceCell::new(),
            srgb8: OnceCell::new(),
        })
    }

    /// FRMSE_1 … FRMSE_6 in `mode`.
    pub fn band_errors(&self, mode: ColourMode) -> Result<BandErrors> {
        let (rgb, mono) = cached(&self.bands, || {
            bpmse::band_errors_rgb_and_mono(self.reference, self.test)
        })?;
        Ok(match mode {
            ColourMode::Rgb => rgb,
            ColourMode::Mono => mono,
        })
    }

    fn mse(&self) -> Result<f64> {
        cached(&self.mse, || basic::mse(self.reference, self.test))
    }

    fn luminance(&self) -> &(Plane, Plane) {
        self.luminance.get_or_init(|| {
            (
                ssim::display_luminance(self.reference),
                ssim::display_luminance(self.test),
            )
        })
    }

    /// Both images' 8-bit sRGB codes, which PSQNR and FLIP compare.
    fn srgb8(&self) -> &(Vec<u8>, Vec<u8>) {
        self.srgb8.get_or_init(|| {
            (
                crate::image_io::to_srgb8(&self.reference.pixels),
                crate::image_io::to_srgb8(&self.test.pixels),
            )
        })
    }

    fn ssim_terms(&self) -> (f64, f64, f64) {
        *self.ssim_terms.get_or_init(|| {
            let (x, y) = self.luminance();
            ssim::ssim_terms(x, y)
        })
    }

    /// `metric`'s value; BPMSE variants use `weights`.
    pub fn value(&self, metric: Metric, weights: &[f64; BANDS]) -> Result<f64> {
        match metric {
            Metric::Bpmse => Ok(self.band_errors(ColourMode::Rgb)?.weighted(weights)),
            Metric::MonoBpmse => Ok(self.band_errors(ColourMode::Mono)?.weighted(weights)),
            Metric::Mse => self.mse(),
            Metric::Rmse => Ok(self.mse()?.sqrt()),
            Metric::Psnr => Ok(basic::psnr_of_mse(self.mse()?)),
            Metric::Psqnr => {
                let (a, b) = self.srgb8();
                Ok(basic::psqnr_of_codes(a, b))
            }
            Metric::Ssim => Ok(self.ssim_terms().2),
            Metric::Mssim => {
                let (x, y) = self.luminance();
                Ok(ssim::mssim_planes(x, y))
            }
            Metric::Msssim => {
                let (x, y) = self.luminance();
                ssim::ms_ssim_planes(x, y, self.ssim_terms())
            }
            Metric::Flip => {
                let (a, b) = self.srgb8();
                let (w, h) = (self.reference.width, self.reference.height);
                Ok(flip::mean(&flip::flip_map_of_codes(
                    w as usize, h as usize, a, b,
                )))
            }
        }
    }
}
