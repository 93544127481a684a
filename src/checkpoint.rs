//! Resumable long renders: the device's running totals after a finished sample chunk are
//! kept in a checkpoint file, so an interrupted 16384-spp reference continues where it
//! stopped, bit for bit.
//!
//! A checkpoint is keyed by a hash of everything that determines the image (geometry,
//! camera, materials, samples, spp, chunk size), so a stale one is never resumed. It is data
//! from disk, so it is verified before use: a checksum over header and body, a chunk count
//! that matches the render with fewer chunks done than it has, and finite sums. A file that
//! fails is reported and the render starts afresh. It is written atomically at most every few
//! seconds and removed when the render completes.

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use crate::error::{Error, Result};
use crate::gpu::layout::PixelTotal;
use crate::image_io::write_atomically;

/// The format and sample definitions: 3 since the hashed samplers' lens map changed (its
/// points moved by up to 10⁻⁷), 4 since keys and checksums are [`wide_fingerprint`]s; older
/// checkpoints start afresh.
const MAGIC: &[u8; 16] = b"strata-resume-4\n";
/// Magic, key, chunks, chunks done, pixels, tests, hits.
const HEADER: usize = MAGIC.len() + 8 + 4 + 4 + 8 + 8 + 8;
/// Checkpoints are written at most this often (a 1024×768 one is 25 MB).
const INTERVAL: Duration = Duration::from_secs(10);

/// The resolve's running state: the chunks done, each pixel's colour totals, and the
/// frame's exact tests and hits.
#[derive(Debug, Clone, PartialEq)]
pub struct Accumulation {
    pub chunks_done: u32,
    pub totals: Vec<PixelTotal>,
    pub tests: u64,
    pub hits: u64,
}

/// FNV-1a over byte slices: a stable 64-bit fingerprint (studies key their caches and check
/// their images with it, so it never changes).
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

/// A stable 64-bit fingerprint of large inputs — a render's geometry runs to hundreds of MB
/// (a 2 M-triangle grid: 268 MB, ≈ 0.35 s of FNV-1a, whose one multiply per byte is a chain
/// the CPU cannot overlap): four lanes take 8-byte little-endian words in turn, each mixed
/// in by xxHash64's round (multiply, add, rotate, multiply), near memory speed. Each part's
/// tail is zero-padded and its length mixed in, so parts ("ab", "c") and ("a", "bc") differ.
/// Not cryptographic; checkpoints (keys and checksums) use it, so a change to it needs a new
/// [`MAGIC`].
pub fn wide_fingerprint<'a>(parts: impl IntoIterator<Item = &'a [u8]>) -> u64 {
    const P1: u64 = 0x9e37_79b1_85eb_ca87;
    const P2: u64 = 0xc2b2_ae3d_27d4_eb4f;
    const P3: u64 = 0x1656_67b1_9e37_79f9;
    let round = |acc: u64, w: u64| {
        acc.wrapping_add(w.wrapping_mul(P2))
            .rotate_left(31)
            .wrapping_mul(P1)
    };
    let word = |b: &[u8]| u64::from_le_bytes(b.try_into().expect("8 bytes"));
    let add_block = |lanes: &mut [u64; 4], block: &[u8]| {
        for (lane, w) in lanes.iter_mut().zip(block.chunks_exact(8)) {
            *lane = round(*lane, word(w));
        }
    };
    let mut lanes = [1u64, 2, 3, 4].map(|i| i.wrapping_mul(P1));
    for part in parts {
        let mut blocks = part.chunks_exact(32);
        for block in &mut blocks {
            add_block(&mut lanes, block);
        }
        let mut tail = [0u8; 32];
        tail[..blocks.remainder().len()].copy_from_slice(blocks.remainder());
        add_block(&mut lanes, &tail);
        lanes[0] = round(lanes[0], part.len() as u64);
    }
    // Fold the lanes, then xxHash64's avalanche, so every lane reaches every bit.
    let mut h = lanes.iter().fold(P3, |h, &lane| round(h, lane));
    h = (h ^ (h >> 33)).wrapping_mul(P2);
    h = (h ^ (h >> 29)).wrapping_mul(P3);
    h ^ (h >> 32)
}

/// What a checkpoint file held.
#[derive(Debug, PartialEq)]
pub enum Loaded {
    /// No file, or another render's: render from the start.
    Nothing,
    /// This render's state.
    Resume(Accumulation),
    /// This render's file, or one claiming to be, that fails verification: why. The render
    /// starts afresh and overwrites it.
    Rejected(String),
}

pub struct Checkpoint {
    path: PathBuf,
    key: u64,
    chunks: u32,
    last_write: Option<Instant>,
    /// Whether the file at `path` is this render's (loaded or written by it): another
    /// render's checkpoint is left alone.
    owned: bool,
}

impl Checkpoint {
    /// A checkpoint at `path` for a render of `chunks` chunks; renders shorter than the
    /// write interval never write it.
    pub fn new(path: &Path, key: u64, chunks: u32) -> Self {
        Self {
            path: path.to_path_buf(),
            key,
            chunks,
            last_write: Some(Instant::now()),
            owned: false,
        }
    }

    /// The saved state of this render, if the file exists, belongs to it and verifies.
    pub fn load(&mut self, pixels: usize) -> Loaded {
        let Ok(bytes) = std::fs::read(&self.path) else {
            return Loaded::Nothing;
        };
        if !bytes.starts_with(MAGIC) || bytes.len() < HEADER + 8 {
            return Loaded::Nothing;
        }
        let u32_at = |o: usize| u32::from_le_bytes(bytes[o..o + 4].try_into().expect("4 bytes"));
        let u64_at = |o: usize| u64::from_le_bytes(bytes[o..o + 8].try_into().expect("8 bytes"));
        let m = MAGIC.len();
        if u64_at(m) != self.key {
            return Loaded::Nothing;
        }
        // From here on the file claims to be this render's: it is this render's to replace.
        self.owned = true;
        let (chunks, chunks_done, stored_pixels) = (u32_at(m + 8), u32_at(m + 12), u64_at(m + 16));
        let body = size_of::<PixelTotal>() * pixels;
        let reject = |why: String| Loaded::Rejected(format!("{}: {why}", self.path.display()));
        if stored_pixels != pixels as u64 || bytes.len() != HEADER + body + 8 {
            return reject(format!(
                "{} bytes for {stored_pixels} pixels, expected {} for {pixels}",
                bytes.len(),
                HEADER + body + 8
            ));
        }
        let (data, sum) = bytes.split_at(HEADER + body);
        if wide_fingerprint([data]) != u64::from_le_bytes(sum.try_into().expect("8 bytes")) {
            return reject("checksum mismatch (the file was changed or cut)".into());
        }
        if chunks != self.chunks || chunks_done == 0 || chunks_done >= chunks {
            return reject(format!(
                "{chunks_done} of {chunks} chunks done, this render has {}",
                self.chunks
            ));
        }
        let totals: Vec<PixelTotal> = bytemuck::pod_collect_to_vec(&data[HEADER..]);
        if let Some(i) = totals
            .iter()
            .position(|t| !t.sum.iter().chain(&t.compensation).all(|v| v.is_finite()))
        {
            return reject(format!("pixel {i} has a non-finite sum"));
        }
        Loaded::Resume(Accumulation {
            chunks_done,
            totals,
            tests: u64_at(m + 24),
            hits: u64_at(m + 32),
        })
    }

    /// Writes the state now.
    pub fn save(&mut self, acc: &Accumulation) -> Result<()> {
        let body: &[u8] = bytemuck::cast_slice(&acc.totals);
        let mut bytes = Vec::with_capacity(HEADER + body.len() + 8);
        bytes.extend_from_slice(MAGIC);
        bytes.extend_from_slice(&self.key.to_le_bytes());
        bytes.extend_from_slice(&self.chunks.to_le_bytes());
        bytes.extend_from_slice(&acc.chunks_done.to_le_bytes());
        bytes.extend_from_slice(&(acc.totals.len() as u64).to_le_bytes());
        bytes.extend_from_slice(&acc.tests.to_le_bytes());
        bytes.extend_from_slice(&acc.hits.to_le_bytes());
        bytes.extend_from_slice(body);
        let sum = wide_fingerprint([&bytes[..]]);
        bytes.extend_from_slice(&sum.to_le_bytes());
        write_atomically(&self.path, |tmp| {
            std::fs::write(tmp, &bytes).map_err(|e| Error::io(tmp, e))
        })?;
        self.last_write = Some(Instant::now());
        self.owned = true;
        Ok(())
    }

    /// Whether the last write is long enough ago for another.
    pub fn due(&self) -> bool {
        self.last_write.is_none_or(|t| t.elapsed() >= INTERVAL)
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

    fn total(v: f32) -> PixelTotal {
        PixelTotal {
            sum: [v, 2.0 * v, -v, 0.0],
            compensation: [1e-9, 0.0, -1e-9, 0.0],
        }
    }

    #[test]
    fn checkpoints_round_trip_and_reject_other_renders() {
        let dir = tempfile::tempdir().expect("tempdir");
        let path = dir.path().join("r.exr.partial");
        let acc = Accumulation {
            chunks_done: 3,
            totals: vec![total(1.5), total(1e-30)],
            tests: 1 << 40,
            hits: 12345,
        };
        let mut cp = Checkpoint::new(&path, 42, 4);
        cp.save(&acc).expect("save");
        assert_eq!(cp.load(2), Loaded::Resume(acc));
        let other = Checkpoint::new(&path, 43, 4);
        let mut probe = Checkpoint::new(&path, 43, 4);
        assert_eq!(
            probe.load(2),
            Loaded::Nothing,
            "another render's checkpoint"
        );
        other.remove();
        assert!(path.exists(), "another render's checkpoint is left alone");
        assert!(matches!(cp.load(3), Loaded::Rejected(_)), "another size");
        cp.remove();
        assert!(!path.exists());
    }

    /// Issue 9's cases: an edited body, impossible chunk counts and NaN sums are reported,
    /// never resumed.
    #[test]
    fn damaged_checkpoints_are_rejected() {
        let dir = tempfile::tempdir().expect("tempdir");
        let path = dir.path().join("r.exr.partial");
        let save = |acc: &Accumulation| {
            let mut cp = Checkpoint::new(&path, 42, 4);
            cp.save(acc).expect("save");
            std::fs::read(&path).expect("read")
        };
        let good = Accumulation {
            chunks_done: 2,
            totals: vec![total(0.25); 3],
            tests: 99,
            hits: 9,
        };
        let load = || Checkpoint::new(&path, 42, 4).load(3);

        let mut bytes = save(&good);
        bytes[HEADER + 5] ^= 0x40;
        std::fs::write(&path, &bytes).expect("write");
        assert!(matches!(load(), Loaded::Rejected(m) if m.contains("checksum")));

        for done in [0, 4, u32::MAX] {
            save(&Accumulation {
                chunks_done: done,
                ..good.clone()
            });
            assert!(
                matches!(load(), Loaded::Rejected(m) if m.contains("chunks")),
                "{done} chunks done"
            );
        }
        let mut nan = good.clone();
        nan.totals[1].sum[2] = f32::NAN;
        save(&nan);
        assert!(matches!(load(), Loaded::Rejected(m) if m.contains("non-finite")));

        let bytes = save(&good);
        std::fs::write(&path, &bytes[..bytes.len() - 1]).expect("write");
        assert!(matches!(load(), Loaded::Rejected(_)), "a cut file");
        save(&good);
        assert_eq!(load(), Loaded::Resume(good));
    }

    #[test]
    fn fingerprints_separate_parts() {
        type Hash = fn([&[u8]; 2]) -> u64;
        let both: [Hash; 2] = [|p| fingerprint(p), |p| wide_fingerprint(p)];
        for f in both {
            assert_ne!(f([b"ab", b"c"]), f([b"a", b"bc"]));
            assert_ne!(f([b"ab", b""]), f([b"ab\0", b""]), "zero padding");
            assert_eq!(f([b"ab", b"c"]), f([b"ab", b"c"]));
        }
    }

    /// Every single-bit change of an input, in the 32-byte blocks and in the tail, and every
    /// length from 0 to 100, gives its own fingerprint.
    #[test]
    fn wide_fingerprints_tell_every_bit_and_length_apart() {
        let data: Vec<u8> = (0..100u32).map(|i| (i * 37 + 11) as u8).collect();
        let mut seen = std::collections::HashSet::new();
        for len in 0..=data.len() {
            assert!(
                seen.insert(wide_fingerprint([&data[..len]])),
                "length {len}"
            );
        }
        for bit in 0..data.len() * 8 {
            let mut changed = data.clone();
            changed[bit / 8] ^= 1 << (bit % 8);
            assert!(seen.insert(wide_fingerprint([&changed[..]])), "bit {bit}");
        }
    }

    /// Checkpoints written by one run are resumed by the next, so the fingerprint of given
    /// bytes must not change without a new MAGIC (this pins it).
    #[test]
    fn wide_fingerprint_is_stable() {
        let data: Vec<u8> = (0..=255u8).collect();
        assert_eq!(
            wide_fingerprint([&data[..], b"strata"]),
            0xef7c_365a_fc3d_e2a8
        );
    }
}
