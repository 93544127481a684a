//! Reference quality at CI size (study Table 6.1): two padded stratified references with
//! different seeds agree to a PSNR above a floor, and the PSNR grows by about 3 dB per
//! doubling of spp (noise power ∝ 1/spp), with the references cached for a second call.

use strata::study::quality::{self, Batch};
use strata::{Backend, NoProgress, Renderer, Scene};

#[test]
fn reference_psnr_clears_its_floor_and_grows_about_3_db_per_doubling() {
    let tmp = tempfile::tempdir().expect("temp dir");
    let mut renderer = Renderer::new(Backend::Cpu, None).expect("cpu");
    for name in ["02-billboard-motion-defocus", "03-billboard-defocus"] {
        let scene = Scene::load(format!("{}/scenes/{name}.toml", env!("CARGO_MANIFEST_DIR")))
            .expect("scene");
        let at = |spp, renderer: &mut Renderer| {
            let batch = Batch {
                size: Some([64, 48]),
                spp,
                seeds: [0, 1],
            };
            quality::measure(renderer, &scene, batch, tmp.path(), &NoProgress).expect("measure")
        };
        let (low, high) = (at(64, &mut renderer), at(256, &mut renderer));
        // Measured 44.6 and 45.3 dB at 256 spp; 64×48 is far below the study's 1024 wide.
        assert!(high.psnr > 42.0, "{name}: {:.2} dB at 256 spp", high.psnr);
        let per_doubling = (high.psnr - low.psnr) / 2.0;
        assert!(
            (2.5..=4.5).contains(&per_doubling),
            "{name}: {per_doubling:.2} dB per doubling ({:.2} → {:.2})",
            low.psnr,
            high.psnr
        );
        assert!(
            high.study_psnr.is_some(),
            "{name} is one of the study's scenes"
        );
        let again = at(256, &mut renderer);
        assert_eq!(
            again.psnr, high.psnr,
            "the cached references give the same value"
        );
    }
    quality::write_table(tmp.path(), &[]).expect("empty table");
}
