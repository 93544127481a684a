//! strata-viewer: render, reference and error map side by side, refining live, with an
//! error-vs-time plot. `main.rs` only parses arguments and opens the window; the app is a
//! library so the headless tests (`tests/ui.rs`, egui_kittest) drive the same code.

pub mod app;
mod controls;
pub mod images;
mod pattern;
mod plot;
mod save;
pub mod worker;

pub use app::{Settings, ViewerApp};
