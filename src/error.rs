//! One error type for the library, split by whose fault it is (image-rs style).

use std::path::PathBuf;

/// Everything that can go wrong in strata. Messages are one sentence naming what and where.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// The user gave something malformed: a scene file, a flag value, an image.
    #[error("{0}")]
    BadInput(String),
    /// A request that is well-formed but beyond what this build or device can do.
    #[error("{0}")]
    Limits(String),
    /// No usable GPU, or the GPU reported an error.
    #[error("{0}")]
    Device(String),
    /// A render stopped early on request (`RenderSettings::stop_after_chunks`); its
    /// checkpoint lets the next run resume.
    #[error("stopped after {done} of {total} sample chunks; run the same command again to resume from {}", checkpoint.display())]
    Interrupted {
        done: u32,
        total: u32,
        checkpoint: PathBuf,
    },
    /// A study folder already holds results of the same study: `StudyOptions::resume`
    /// continues it.
    #[error("{} already holds this study's results; resume the study to continue it, or choose another folder", dir.display())]
    StudyStarted { dir: PathBuf },
    /// Reading or writing a file failed.
    #[error("{}: {cause}", path.display())]
    Io {
        path: PathBuf,
        cause: std::io::Error,
    },
}

pub type Result<T, E = Error> = std::result::Result<T, E>;

impl Error {
    pub fn bad_input(msg: impl Into<String>) -> Self {
        Self::BadInput(msg.into())
    }

    /// The same error, of the same kind, with `what: ` before its message: where a caller
    /// took the value from (a binary's flag, a file).
    pub fn prefixed(self, what: &str) -> Self {
        match self {
            Self::BadInput(msg) => Self::BadInput(format!("{what}: {msg}")),
            Self::Limits(msg) => Self::Limits(format!("{what}: {msg}")),
            Self::Device(msg) => Self::Device(format!("{what}: {msg}")),
            e => e,
        }
    }

    pub fn io(path: impl Into<PathBuf>, cause: std::io::Error) -> Self {
        Self::Io {
            path: path.into(),
            cause,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_prefix_names_where_and_keeps_the_kind() {
        let limits = Error::Limits("too many samples per pixel (70000)".into()).prefixed("--spp");
        assert!(
            matches!(&limits, Error::Limits(m) if m == "--spp: too many samples per pixel (70000)")
        );
        let bad = Error::bad_input("0 samples per pixel").prefixed("--spp");
        assert!(matches!(&bad, Error::BadInput(m) if m == "--spp: 0 samples per pixel"));
        let io = Error::io("a.exr", std::io::Error::other("gone")).prefixed("--spp");
        assert_eq!(io.to_string(), "a.exr: gone");
    }
}
