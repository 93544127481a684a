//! Table-driven sampler properties (after pbrt-v4's samplers_test): ranges, consistency,
//! stratification, (0, 2)-net elementary intervals, standard positions, the disk map, and
//! discrepancy and distance sanity.

mod common;

use strata::analysis::discrepancy::star_discrepancy_exact;
use strata::sampling::{Sample, SampleSource, SamplerKind, concentric_disk, standard_positions};
use strata::{NoProgress, Renderer};

fn source(kind: SamplerKind, spp: u32, seed: u32) -> SampleSource {
    SampleSource::new(kind, spp, seed, &NoProgress).expect("sampler")
}

fn pixel(source: &SampleSource, px: u32, py: u32, spp: u32) -> Vec<Sample> {
    (0..spp).map(|i| source.sample(px, py, i)).collect()
}

#[test]
fn every_sampler_stays_in_range_and_is_consistent() {
    for kind in SamplerKind::ALL {
        for spp in [1, 4, 7, 16] {
            let a = source(kind, spp, 5);
            let b = source(kind, spp, 5);
            for (px, py) in [(0, 0), (3, 1), (17, 40), (1023, 767)] {
                for i in 0..spp {
                    let s = a.sample(px, py, i);
                    for (name, v) in [
                        ("x", s.x),
                        ("y", s.y),
                        ("t", s.t),
                        ("alpha", s.alpha),
                        ("u", s.square[0]),
                        ("v", s.square[1]),
                    ] {
                        assert!((0.0..1.0).contains(&v), "{kind} {spp} spp: {name} = {v}");
                    }
                    assert!(
                        s.lens[0].hypot(s.lens[1]) <= 1.0 + 1e-6,
                        "{kind}: lens outside the disk"
                    );
                    assert_eq!(
                        s,
                        a.sample(px, py, i),
                        "{kind}: revisiting a sample changes it"
                    );
                    assert_eq!(
                        s,
                        b.sample(px, py, i),
                        "{kind}: same seed, different sample"
                    );
                }
            }
        }
    }
}

#[test]
fn seeds_change_every_randomised_sampler() {
    for kind in SamplerKind::ALL
        .into_iter()
        .filter(|&k| k != SamplerKind::Grid)
    {
        let a = pixel(&source(kind, 16, 1), 2, 3, 16);
        let b = pixel(&source(kind, 16, 2), 2, 3, 16);
        assert_ne!(a, b, "{kind} ignores its seed");
    }
}

/// Count of samples per stratum of one dimension.
fn strata_counts(values: impl Iterator<Item = f32>, n: u32) -> Vec<u32> {
    let mut counts = vec![0; n as usize];
    for v in values {
        counts[(v * n as f32) as usize] += 1;
    }
    counts
}

#[test]
fn latin_hypercube_puts_one_sample_in_every_stratum_of_every_dimension() {
    for spp in [3, 8, 16, 33] {
        let src = source(SamplerKind::Latin, spp, 2);
        for (px, py) in [(0, 0), (5, 9)] {
            let s = pixel(&src, px, py, spp);
            let dims: [fn(&Sample) -> f32; 6] = [
                |s| s.x,
                |s| s.y,
                |s| s.t,
                |s| s.square[0],
                |s| s.square[1],
                |s| s.alpha,
            ];
            for (d, get) in dims.iter().enumerate() {
                let counts = strata_counts(s.iter().map(get), spp);
                assert!(
                    counts.iter().all(|&c| c == 1),
                    "latin {spp} spp, dimension {d}: {counts:?}"
                );
            }
        }
    }
}

/// Every elementary interval of area 1/n (shapes 2^a × 2^b, a + b = log2 n) holds one point.
fn is_02_net(points: &[[f32; 2]]) -> bool {
    let n = points.len();
    let m = n.trailing_zeros();
    (0..=m).all(|a| {
        let (cols, rows) = (1usize << a, 1usize << (m - a));
        let mut seen = vec![false; n];
        points.iter().all(|p| {
            let cell = ((p[1] * rows as f32) as usize) * cols + (p[0] * cols as f32) as usize;
            !std::mem::replace(&mut seen[cell], true)
        })
    })
}

#[test]
fn progressive_samplers_are_02_nets_at_every_power_of_two() {
    for kind in [
        SamplerKind::Pmj02,
        SamplerKind::SobolOwen,
        SamplerKind::Zsobol,
    ] {
        let spp = 64;
        let src = source(kind, spp, 3);
        for (px, py) in [(0, 0), (6, 2), (13, 11)] {
            let s = pixel(&src, px, py, spp);
            for m in 0..=6 {
                let prefix = 1usize << m;
                let xy: Vec<[f32; 2]> = s[..prefix].iter().map(|s| [s.x, s.y]).collect();
                let uv: Vec<[f32; 2]> = s[..prefix].iter().map(|s| s.square).collect();
                // zsobol's order is a scrambled Morton order over pixels: only the full
                // pixel is guaranteed to be a net.
                if kind == SamplerKind::Zsobol && prefix != spp as usize {
                    continue;
                }
                assert!(
                    is_02_net(&xy),
                    "{kind}: x, y of the first {prefix} samples of pixel ({px}, {py})"
                );
                assert!(
                    is_02_net(&uv),
                    "{kind}: u, v of the first {prefix} samples of pixel ({px}, {py})"
                );
            }
        }
    }
}

#[test]
fn hwlds_uses_the_standard_positions_and_stratified_time() {
    for spp in [1u32, 2, 4, 8, 16] {
        let src = source(SamplerKind::Hwlds, spp, 4);
        let positions = standard_positions(spp).expect("standard spp");
        for (px, py) in [(0, 0), (7, 3), (100, 50)] {
            let s = pixel(&src, px, py, spp);
            for (i, (dx, dy)) in positions.iter().enumerate() {
                assert_eq!(s[i].x, 0.5 + *dx as f32 / 16.0, "{spp} spp sample {i} x");
                assert_eq!(s[i].y, 0.5 + *dy as f32 / 16.0, "{spp} spp sample {i} y");
            }
            let t = strata_counts(s.iter().map(|s| s.t), spp);
            assert!(t.iter().all(|&c| c == 1), "{spp} spp: t strata {t:?}");
        }
    }
    // The D3D11 16-sample pattern, spot-checked against the table.
    let p16 = standard_positions(16).expect("16");
    assert_eq!((p16[0], p16[12], p16[15]), ((1, 1), (-8, 0), (-7, -8)));
}

#[test]
fn concentric_map_is_area_preserving_and_continuous() {
    // Random points: a regular grid is aligned with the map's square rings and counts them
    // in whole rows of cells.
    let mut rng = strata::sampling::Pcg32::new(9, 9);
    let n = 1024;
    let rings = 8;
    let sectors = 16;
    let mut ring_counts = vec![0u32; rings];
    let mut sector_counts = vec![0u32; sectors];
    let mut worst_jump = 0.0f64;
    for _ in 0..n {
        for _ in 0..n {
            let (u, v) = (rng.next_f64() * (1.0 - 1.0 / n as f64), rng.next_f64());
            let [x, y] = concentric_disk(u, v);
            let r2 = x * x + y * y;
            ring_counts[((r2 * rings as f64) as usize).min(rings - 1)] += 1;
            let angle = y.atan2(x).rem_euclid(std::f64::consts::TAU);
            sector_counts
                [((angle / std::f64::consts::TAU * sectors as f64) as usize).min(sectors - 1)] += 1;
            let [x2, y2] = concentric_disk(u + 1.0 / n as f64, v);
            worst_jump = worst_jump.max((x2 - x).hypot(y2 - y));
        }
    }
    let per_ring = (n * n) as f64 / rings as f64;
    for c in ring_counts {
        assert!(
            (c as f64 - per_ring).abs() / per_ring < 0.015,
            "equal-area rings hold {c} vs {per_ring}"
        );
    }
    let per_sector = (n * n) as f64 / sectors as f64;
    for c in sector_counts {
        assert!(
            (c as f64 - per_sector).abs() / per_sector < 0.015,
            "sectors hold {c} vs {per_sector}"
        );
    }
    // A map that is not area-preserving fails by far: r = 2u − 1 along an axis would put
    // 35 % of the points in the innermost eighth of the area.
    // Continuous: a step of 1/n moves the image by at most a few times that.
    assert!(worst_jump < 4.0 / n as f64, "largest jump {worst_jump}");
}

fn min_distance(points: &[[f64; 5]], tile: f64) -> f64 {
    let wrap = |d: f64, p: f64| {
        let d = d.abs() % p;
        d.min(p - d)
    };
    let mut best = f64::INFINITY;
    for i in 0..points.len() {
        for j in i + 1..points.len() {
            let (a, b) = (points[i], points[j]);
            let d2: f64 = (0..5)
                .map(|k| wrap(a[k] - b[k], if k < 2 { tile } else { 1.0 }).powi(2))
                .sum();
            best = best.min(d2);
        }
    }
    best.sqrt()
}

fn tile_points(src: &SampleSource, tile: u32, spp: u32) -> Vec<[f64; 5]> {
    let mut points = Vec::new();
    for py in 0..tile {
        for px in 0..tile {
            for s in pixel(src, px, py, spp) {
                let u = s.unit();
                points.push([px as f64 + u[0], py as f64 + u[1], u[2], u[3], u[4]]);
            }
        }
    }
    points
}

#[test]
fn best_candidate_spreads_samples_farther_than_random() {
    let spp = 8;
    let tile = SamplerKind::BestCandidate.tile_size(spp);
    let bc = min_distance(
        &tile_points(&source(SamplerKind::BestCandidate, spp, 1), tile, spp),
        tile as f64,
    );
    let sqrt = min_distance(
        &tile_points(&source(SamplerKind::BestCandidateSqrt, spp, 1), tile, spp),
        tile as f64,
    );
    let random = min_distance(
        &tile_points(&source(SamplerKind::Random, spp, 1), tile, spp),
        tile as f64,
    );
    assert!(
        bc > 2.0 * random,
        "best-candidate min distance {bc} vs random {random}"
    );
    assert!(
        sqrt > random,
        "best-candidate-sqrt min distance {sqrt} vs random {random}"
    );
}

#[test]
fn stratified_has_lower_discrepancy_than_random_at_64_spp() {
    let spp = 64;
    let mean = |kind| {
        let seeds = [1u32, 2, 3];
        seeds
            .iter()
            .map(|&seed| {
                let points: Vec<Vec<f64>> = pixel(&source(kind, spp, seed), 0, 0, spp)
                    .iter()
                    .map(|s| s.unit().to_vec())
                    .collect();
                star_discrepancy_exact(&points)
            })
            .sum::<f64>()
            / seeds.len() as f64
    };
    let (stratified, random) = (mean(SamplerKind::Stratified), mean(SamplerKind::Random));
    assert!(
        stratified < random,
        "stratified {stratified} vs random {random}"
    );
}

/// Every sampler's (x, y, t, u, v, threshold) and lens point are bit-identical on the GPU
/// (lavapipe in CI) and the CPU: tables are uploaded, hashed samplers hash and map the lens
/// in integer arithmetic on both.
#[test]
fn every_sampler_gives_bit_identical_samples_on_gpu_and_cpu() {
    let mut gpu = common::gpu().lock().unwrap_or_else(|e| e.into_inner());
    let Renderer::Gpu(gpu) = &mut *gpu else {
        panic!("GPU renderer")
    };
    let size = [37, 21];
    for kind in SamplerKind::ALL {
        for (spp, seed) in [(4, 0), (16, 9)] {
            let src = source(kind, spp, seed);
            // Hashed samplers have no table: also far along the sequence.
            let firsts: &[u32] = if kind.is_hashed() {
                &[0, 1 << 20]
            } else {
                &[0]
            };
            for &first in firsts {
                let device = gpu
                    .device_samples(&src, size, first, spp)
                    .expect("device samples");
                let mut differ = 0;
                for py in 0..size[1] {
                    for px in 0..size[0] {
                        for i in 0..spp {
                            let d = device[((py * size[0] + px) * spp + i) as usize];
                            let c = src.sample(px, py, first + i);
                            let bits = |s: &Sample| {
                                [
                                    s.x,
                                    s.y,
                                    s.t,
                                    s.alpha,
                                    s.lens[0],
                                    s.lens[1],
                                    s.square[0],
                                    s.square[1],
                                ]
                                .map(f32::to_bits)
                            };
                            differ += (bits(&d) != bits(&c)) as u32;
                        }
                    }
                }
                assert_eq!(
                    differ, 0,
                    "{kind} spp {spp} seed {seed} from {first}: {differ} samples differ"
                );
            }
        }
    }
}

/// The shader's disk map (`concentric_disk_bits` in common.wgsl, branch-free and with an f32
/// quotient corrected in integers) gives the CPU's lens points bit for bit where the
/// sampler test above rarely lands: the centre, both axes, the diagonals |u − ½| = |v − ½|,
/// the ends of the range, 100 000 pairs whose uncorrected quotient is wrong and 100 000 others.
#[test]
fn shader_disk_map_equals_the_cpu_one_on_edge_cases() {
    let mut inputs: Vec<[u32; 2]> = Vec::new();
    let centre = 1u32 << 23;
    let edges = [
        0,
        1,
        2,
        centre - 1,
        centre,
        centre + 1,
        (1 << 24) - 2,
        (1 << 24) - 1,
    ];
    for &u in &edges {
        for &v in &edges {
            inputs.push([u, v]);
        }
    }
    for k in [1u32, 2, 3, 1000, 1 << 20, centre - 1] {
        for (u, v) in [
            (centre + k, centre + k),
            (centre + k, centre - k),
            (centre - k, centre + k),
        ] {
            inputs.push([u, v]);
        }
    }
    let mut inputs: Vec<[u32; 2]> = inputs
        .iter()
        .map(|&[u, v]| [u << 8, v << 8 | 0xab])
        .collect();
    // The ratio's f32 quotient alone, uncorrected, is wrong for many pairs: keep 100 000 of
    // those and as many others among 2 M pseudo-random ones.
    let uncorrected_is_wrong = |hu: u32, hv: u32| {
        let axis = |h: u32| ((h >> 8) as i32 - (1 << 23)).unsigned_abs();
        let (n, d) = (axis(hu).min(axis(hv)), axis(hu).max(axis(hv)));
        if d == 0 {
            return false;
        }
        let exact = ((n as u64) << 24) / d as u64;
        let estimate = (n as f32 * (1.0 / d as f32) * 16_777_216.0) as u64;
        estimate != exact
    };
    let (mut wrong, mut others) = (0, 0);
    let mut x = 0x9e37_79b9_u32;
    for _ in 0..2_000_000 {
        x ^= x << 13;
        x ^= x >> 17;
        x ^= x << 5;
        let pair = [x, x.rotate_left(13) ^ 0x5bd1_e995];
        if uncorrected_is_wrong(pair[0], pair[1]) {
            if wrong < 100_000 {
                wrong += 1;
                inputs.push(pair);
            }
        } else if others < 100_000 {
            others += 1;
            inputs.push(pair);
        }
    }
    assert!(wrong > 10, "only {wrong} pairs need the correction");
    let outputs: Vec<[f32; 2]> = common::run_common_kernel(
        "vec2<u32>",
        "vec2<f32>",
        "concentric_disk_bits(input.x, input.y)",
        &inputs,
    );
    let differ: Vec<_> = inputs
        .iter()
        .zip(&outputs)
        .filter(|&(&[hu, hv], out)| {
            strata::sampling::concentric_disk_bits(hu, hv).map(f32::to_bits)
                != out.map(f32::to_bits)
        })
        .take(5)
        .collect();
    assert!(
        differ.is_empty(),
        "GPU and CPU lens points differ: {differ:?}"
    );
}
