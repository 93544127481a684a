//! Long renders resume: stopping after some sample chunks leaves a checkpoint, and the run
//! that resumes from it gives the bit-identical image an uninterrupted render gives.

mod common;

use common::*;
use strata::{Error, SamplerKind};

#[test]
fn interrupted_render_resumes_to_the_identical_image() {
    let scene = scene("02-billboard-motion-defocus");
    let dir = tempfile::tempdir().expect("tempdir");
    let checkpoint = dir.path().join("ref.exr.partial");
    let base = settings(SamplerKind::Stratified, 1024, [16, 12]);
    let whole = render_gpu(&scene, &base);
    assert_eq!(whole.stats.chunks, 4, "1024 spp run in chunks of 256");

    let mut s = base.clone();
    s.checkpoint = Some(checkpoint.clone());
    s.stop_after_chunks = Some(1);
    let mut gpu = gpu().lock().unwrap_or_else(|e| e.into_inner());
    let progress = strata::NoProgress;
    match gpu.render(&scene, &s, &progress) {
        Err(Error::Interrupted {
            done: 1, total: 4, ..
        }) => {}
        other => panic!(
            "expected a stop after 1 of 4 chunks, got {:?}",
            other.map(|i| i.stats.chunks)
        ),
    }
    assert!(checkpoint.exists(), "the stop leaves a checkpoint");
    s.stop_after_chunks = Some(2);
    match gpu.render(&scene, &s, &progress) {
        Err(Error::Interrupted { done: 3, .. }) => {}
        other => panic!(
            "expected a stop after 3 chunks, got {:?}",
            other.map(|i| i.stats.chunks)
        ),
    }
    // A checkpoint of another render (another seed) is neither resumed nor removed.
    let mut other = s.clone();
    other.seed = 9;
    other.stop_after_chunks = None;
    let other_image = gpu.render(&scene, &other, &progress).expect("render");
    assert_eq!(other_image.stats.resumed_chunks, 0);
    assert!(checkpoint.exists());

    s.stop_after_chunks = None;
    let resumed = gpu.render(&scene, &s, &progress).expect("resumed render");
    assert_eq!(resumed.stats.resumed_chunks, 3);
    let bits = |p: &[[f32; 3]]| {
        p.iter()
            .flat_map(|c| c.map(f32::to_bits))
            .collect::<Vec<_>>()
    };
    assert!(
        bits(&resumed.pixels) == bits(&whole.pixels),
        "resumed image differs"
    );
    assert_eq!(resumed.stats.hits, whole.stats.hits);
    assert!(
        !checkpoint.exists(),
        "a finished render removes its checkpoint"
    );
}

/// A checkpoint is data from disk: one flipped byte and it is reported and rendered afresh,
/// never resumed (issue 9).
#[test]
fn damaged_checkpoint_is_reported_and_rendered_afresh() {
    let scene = scene("01-billboard-motion");
    let dir = tempfile::tempdir().expect("tempdir");
    let checkpoint = dir.path().join("ref.exr.partial");
    let base = settings(SamplerKind::Stratified, 1024, [16, 12]);
    let whole = render_gpu(&scene, &base);
    let mut s = base.clone();
    s.checkpoint = Some(checkpoint.clone());
    s.stop_after_chunks = Some(2);
    let mut gpu = gpu().lock().unwrap_or_else(|e| e.into_inner());
    let progress = strata::NoProgress;
    assert!(matches!(
        gpu.render(&scene, &s, &progress),
        Err(Error::Interrupted { done: 2, .. })
    ));
    let mut bytes = std::fs::read(&checkpoint).expect("checkpoint");
    let middle = bytes.len() / 2;
    bytes[middle] ^= 0x01;
    std::fs::write(&checkpoint, &bytes).expect("write");
    s.stop_after_chunks = None;
    let image = gpu.render(&scene, &s, &progress).expect("render");
    assert_eq!(image.stats.resumed_chunks, 0);
    let why = image
        .stats
        .rejected_checkpoint
        .as_deref()
        .expect("reported");
    assert!(why.contains("checksum"), "{why}");
    assert_eq!(image.stats.hits, whole.stats.hits);
    assert!(!checkpoint.exists(), "the finished render removes it");
}
