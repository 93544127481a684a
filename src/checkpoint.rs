//! Resumable long renders: the resolve's f64 sums after each finished sample chunk are kept
//! in a checkpoint file, so an interrupted 16384-spp reference continues where it stopped.
//!
//! A checkpoint is keyed by a hash of everything that determines the image (geometry,
//! camera, materials, samples, spp, chunk size), so a stale one is never resumed. It is
//! written atomically at most every few seconds and removed when the render completes.

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use crate::error::{Error, Result};
use crate::image_io::write_atomically;

const MAGIC: &[u8; 16] = b"strata-resume-1\n";
/// Checkpoints are written at most this often (a 1024×768 one is 19 MB).
const INTERVAL: Duration = Duration::from_secs(10);

/// The resolve's running state.
#[derive(Debug, Clone, PartialEq)]
pub struct Accumulation {
    pub chunks_done: u32,
    pub sums: Vec<[f64; 3]>,
    pub tests: u64,
    pub hits: u64,
}

impl Accumulation {
    pub fn new(pixels: usize) -> Self {
        Self {
            chunks_done: 0,
            sums: vec![[0.0; 3]; pixels],
            tests: 0,
            hits: 0,
        }
    }
}

/// FNV-1a over byte slices: a stable 64-bit fingerprint of a render's inputs.
pub fn fingerprint<'a>(parts: impl IntoIterator<Item = &'a [u8]>) -> u64 {
    let mut h = 0xcbf2_9ce4_8422_2325u64;
    for part in parts {
        for &b in part.iter().chain(&(part.len() as u64).to_le_bytes()) {
            h ^= b as u64;
            h = h.wrapping_mul(0x0000_0100_0000_01b3);
        }
    }
    h
}

pub struct Checkpoint {
    path: PathBuf,
    key: u64,
    last_write: Option<Instant>,
    /// Whether the file at `path` is this render's (loaded or written by it): another
    /// render's checkpoint is left alone.
    owned: bool,
}

impl Checkpoint {
    /// A checkpoint at `path`; renders shorter than the write interval never write it.
    pub fn new(path: &Path, key: u64) -> Self {
        Self {
            path: path.to_path_buf(),
            key,
            last_write: Some(Instant::now()),
            owned: false,
        }
    }

    /// The saved state, if the file exists and belongs to this render.
    pub fn load(&mut self, pixels: usize) -> Option<Accumulation> {
        let bytes = std::fs::read(&self.path).ok()?;
        let header = MAGIC.len() + 8 + 4 + 8 + 8;
        if bytes.len() != header + pixels * 24 || !bytes.starts_with(MAGIC) {
            return None;
        }
        let u64_at = |o: usize| u64::from_le_bytes(bytes[o..o + 8].try_into().expect("8 bytes"));
        let m = MAGIC.len();
        if u64_at(m) != self.key {
            return None;
        }
        let chunks_done = u32::from_le_bytes(bytes[m + 8..m + 12].try_into().expect("4 bytes"));
        self.owned = true;
        let sums = bytes[header..]
            .chunks_exact(24)
            .map(|c| {
                [0, 8, 16].map(|o| f64::from_le_bytes(c[o..o + 8].try_into().expect("8 bytes")))
            })
            .collect();
        Some(Accumulation {
            chunks_done,
            sums,
            tests: u64_at(m + 12),
            hits: u64_at(m + 20),
        })
    }

    /// Writes the state now.
    pub fn save(&mut self, acc: &Accumulation) -> Result<()> {
        let mut bytes = Vec::with_capacity(MAGIC.len() + 28 + acc.sums.len() * 24);
        bytes.extend_from_slice(MAGIC);
        bytes.extend_from_slice(&self.key.to_le_bytes());
        bytes.extend_from_slice(&acc.chunks_done.to_le_bytes());
        bytes.extend_from_slice(&acc.tests.to_le_bytes());
        bytes.extend_from_slice(&acc.hits.to_le_bytes());
        for s in &acc.sums {
            for v in s {
                bytes.extend_from_slice(&v.to_le_bytes());
            }
        }
        write_atomically(&self.path, |tmp| {
            std::fs::write(tmp, &bytes).map_err(|e| Error::io(tmp, e))
        })?;
        self.last_write = Some(Instant::now());
        self.owned = true;
        Ok(())
    }

    /// Writes the state if the last write is long enough ago.
    pub fn save_if_due(&mut self, acc: &Accumulation) -> Result<()> {
        if self.last_write.is_none_or(|t| t.elapsed() >= INTERVAL) {
            self.save(acc)?;
        }
        Ok(())
    }

    /// The render completed: its checkpoint is no longer needed.
    pub fn remove(&self) {
        if self.owned {
            let _ = std::fs::remove_file(&self.path);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn checkpoints_round_trip_and_reject_other_renders() {
        let dir = tempfile::tempdir().expect("tempdir");
        let path = dir.path().join("r.exr.partial");
        let acc = Accumulation {
            chunks_done: 3,
            sums: vec![[1.5, 2.25, -0.125], [1e-300, 7.0, 8.0]],
            tests: 1 << 40,
            hits: 12345,
        };
        let mut cp = Checkpoint::new(&path, 42);
        cp.save(&acc).expect("save");
        assert_eq!(cp.load(2), Some(acc));
        let other = Checkpoint::new(&path, 43);
        let mut probe = Checkpoint::new(&path, 43);
        assert_eq!(probe.load(2), None, "another render's checkpoint");
        other.remove();
        assert!(path.exists(), "another render's checkpoint is left alone");
        assert_eq!(cp.load(3), None, "another image size");
        cp.remove();
        assert!(!path.exists());
    }

    #[test]
    fn fingerprints_separate_parts() {
        assert_ne!(
            fingerprint([&b"ab"[..], b"c"]),
            fingerprint([&b"a"[..], b"bc"])
        );
        assert_eq!(fingerprint([&b"ab"[..]]), fingerprint([&b"ab"[..]]));
    }
}
