//! Progress of long work, reported through a small trait so the library stays free of any
//! terminal code: the command-line tool draws a bar, the viewer a widget, tests nothing.

/// Receives the progress of one piece of work at a time: `start`, any number of `inc`,
/// `finish`. Called from worker threads, hence `Sync`.
pub trait Progress: Sync {
    /// New work of `len` steps, described by `what` (e.g. "gpu raster dispatches").
    fn start(&self, len: u64, what: &'static str) {
        let _ = (len, what);
    }
    /// `steps` more steps are done.
    fn inc(&self, steps: u64) {
        let _ = steps;
    }
    /// The work is done (or stopped).
    fn finish(&self) {}
}

/// Reports nothing.
pub struct NoProgress;

impl Progress for NoProgress {}
