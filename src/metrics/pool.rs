//! Reused f32 buffers for the metrics' temporary planes. A study or a benchmark evaluates
//! the metrics over and over, and every plane of a 1024×768 pair is 3 MB: fresh from the
//! allocator each time, each is new memory from the kernel, and its page faults cost more
//! than the arithmetic (a quarter of FLIP's time).

use std::ops::{Deref, DerefMut};
use std::sync::Mutex;

use rayon::prelude::*;

use super::blur::Plane;

/// Free buffers; the pool keeps at most this many bytes and drops the rest.
static FREE: Mutex<Vec<Vec<f32>>> = Mutex::new(Vec::new());
const MAX_BYTES: usize = 256 << 20;

/// A zeroed buffer of `len` floats, a pooled one when one is large enough.
pub fn zeroed(len: usize) -> Vec<f32> {
    let reused = {
        let mut free = FREE.lock().unwrap_or_else(|e| e.into_inner());
        // The smallest that fits, so that large buffers stay for large planes.
        let best = free
            .iter()
            .enumerate()
            .filter(|(_, b)| b.capacity() >= len)
            .min_by_key(|(_, b)| b.capacity())
            .map(|(i, _)| i);
        best.map(|i| free.swap_remove(i))
    };
    match reused {
        Some(mut buffer) => {
            buffer.clear();
            buffer.resize(len, 0.0);
            buffer
        }
        None => vec![0.0; len],
    }
}

/// Gives `buffer` back to the pool (or drops it when the pool is full).
pub fn recycle(buffer: Vec<f32>) {
    let bytes = buffer.capacity() * std::mem::size_of::<f32>();
    let mut free = FREE.lock().unwrap_or_else(|e| e.into_inner());
    let held: usize = free
        .iter()
        .map(|b| b.capacity() * std::mem::size_of::<f32>())
        .sum();
    if bytes > 0 && held + bytes <= MAX_BYTES {
        free.push(buffer);
    }
}

/// A zeroed plane whose buffer goes back to the pool when it is dropped.
pub struct ScratchPlane(Plane);

impl ScratchPlane {
    pub fn new(width: usize, height: usize) -> Self {
        Self(Plane::new(width, height, zeroed(width * height)))
    }

    /// Three planes filled in parallel, `chunk` values at a time: `fill(i, [a, b, c])`
    /// writes chunk i of each (the last may be shorter).
    pub fn three(
        width: usize,
        height: usize,
        chunk: usize,
        fill: impl Fn(usize, [&mut [f32]; 3]) + Sync,
    ) -> [Self; 3] {
        let mut planes = [0, 1, 2].map(|_| Self::new(width, height));
        let [a, b, c] = &mut planes;
        a.data
            .par_chunks_mut(chunk)
            .zip(b.data.par_chunks_mut(chunk))
            .zip(c.data.par_chunks_mut(chunk))
            .enumerate()
            .for_each(|(i, ((a, b), c))| fill(i, [a, b, c]));
        planes
    }
}

impl Deref for ScratchPlane {
    type Target = Plane;
    fn deref(&self) -> &Plane {
        &self.0
    }
}

impl DerefMut for ScratchPlane {
    fn deref_mut(&mut self) -> &mut Plane {
        &mut self.0
    }
}

impl Drop for ScratchPlane {
    fn drop(&mut self) {
        recycle(std::mem::take(&mut self.0.data));
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pooled_buffers_come_back_zeroed_and_sized() {
        let mut a = ScratchPlane::new(64, 3);
        a.data.fill(7.0);
        drop(a);
        // Smaller and larger requests: both zeroed, of the asked length.
        for (w, h) in [(10, 3), (64, 3), (65, 4)] {
            let b = ScratchPlane::new(w, h);
            assert_eq!(b.data.len(), w * h);
            assert!(b.data.iter().all(|&v| v == 0.0));
        }
    }
}
