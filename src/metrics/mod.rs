//! Image metrics: BPMSE (the study's band-pass pyramid MSE) with heatmaps and weight fitting,
//! MSE/RMSE/PSNR/PSQNR, the SSIM family, and FLIP as an outside reference.

pub mod basic;
pub mod blur;
pub mod bpmse;
pub mod flip;
pub mod heatmap;
pub mod ssim;
pub mod weights;

use serde::Serialize;

use crate::error::{Error, Result};
use crate::image_io::Image;
use bpmse::{BANDS, ColourMode};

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

    /// The metric of `test` against `reference`; BPMSE variants use `weights`.
    pub fn evaluate(self, reference: &Image, test: &Image, weights: &[f64; BANDS]) -> Result<f64> {
        match self {
            Metric::Bpmse => bpmse::bpmse(reference, test, weights, ColourMode::Rgb),
            Metric::MonoBpmse => bpmse::bpmse(reference, test, weights, ColourMode::Mono),
            Metric::Mse => basic::mse(reference, test),
            Metric::Rmse => basic::rmse(reference, test),
            Metric::Psnr => basic::psnr(reference, test),
            Metric::Psqnr => basic::psqnr(reference, test),
            Metric::Ssim => ssim::ssim(reference, test),
            Metric::Mssim => ssim::mssim(reference, test),
            Metric::Msssim => ssim::ms_ssim(reference, test),
            Metric::Flip => flip::flip(reference, test),
        }
    }
}
