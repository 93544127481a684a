//! Same scene, sampler, spp and seed → bit-identical output on the same backend.

mod common;

use common::*;
use strata::SamplerKind;

#[test]
fn renders_with_the_same_seed_are_bit_identical() {
    let scene = scene("02-billboard-motion-defocus");
    for sampler in [SamplerKind::Stratified, SamplerKind::Random] {
        let mut s = settings(sampler, 16, [96, 72]);
        s.seed = 11;
        let bits = |p: &[[f32; 3]]| {
            p.iter()
                .flat_map(|c| c.map(f32::to_bits))
                .collect::<Vec<_>>()
        };
        let a = render_gpu(&scene, &s);
        let b = render_gpu(&scene, &s);
        assert!(
            bits(&a.pixels) == bits(&b.pixels),
            "{sampler}: two GPU renders differ"
        );
        let c = render_cpu(&scene, &s);
        let d = render_cpu(&scene, &s);
        assert!(
            bits(&c.pixels) == bits(&d.pixels),
            "{sampler}: two CPU renders differ"
        );
        s.seed = 12;
        let other = render_gpu(&scene, &s);
        assert!(
            bits(&a.pixels) != bits(&other.pixels),
            "{sampler}: the seed changes nothing"
        );
    }
}
