//! The runs of a study (scene × sampler × spp × seed), their keys and their split into
//! shards of about equal cost.

use crate::checkpoint::fingerprint;
use crate::error::{Error, Result};

use super::spec::Study;

/// One render + comparison of a study.
#[derive(Debug, Clone, PartialEq)]
pub struct Run {
    pub scene: usize,
    pub sampler: String,
    pub spp: u32,
    pub seed: u32,
    /// Everything that determines the run's result, hashed: its row's identity.
    pub key: String,
}

impl Run {
    /// Expected cost in sample-evaluations (render) plus pixels (metrics, ≈ 100 sample
    /// tests' worth each): enough to balance shards.
    pub fn cost(&self, study: &Study) -> u64 {
        let [w, h] = study.scenes[self.scene].size;
        w as u64 * h as u64 * (self.spp as u64 + 100)
    }
}

/// The study's runs in a fixed order: scenes, then samplers, spp levels and seeds.
pub fn runs(study: &Study, backend: &str) -> Vec<Run> {
    let mut runs = Vec::new();
    for (index, scene) in study.scenes.iter().enumerate() {
        for sampler in &study.samplers {
            for &spp in &study.spp {
                for &seed in &study.seeds {
                    let identity = format!(
                        "strata {} | scene {} {} {}x{} | {sampler} {spp} spp seed {seed} | {backend} | reference {} spp seed {} | metrics {}",
                        env!("CARGO_PKG_VERSION"),
                        scene.name,
                        scene.fingerprint,
                        scene.size[0],
                        scene.size[1],
                        study.reference.spp,
                        study.reference.seed,
                        study.metrics.join(","),
                    );
                    runs.push(Run {
                        scene: index,
                        sampler: sampler.clone(),
                        spp,
                        seed,
                        key: format!("{:016x}", fingerprint([identity.as_bytes()])),
                    });
                }
            }
        }
    }
    runs
}

/// Shard K of N (1-based, as `--shard K/N` is written).
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct Shard {
    pub index: u32,
    pub count: u32,
}

impl std::str::FromStr for Shard {
    type Err = Error;

    fn from_str(text: &str) -> Result<Self> {
        let bad = || {
            Error::bad_input(format!(
                "'{text}' is not a shard: expected K/N with 1 ≤ K ≤ N ≤ 10000, e.g. 2/8"
            ))
        };
        let (k, n) = text.split_once('/').ok_or_else(bad)?;
        let (index, count): (u32, u32) =
            (k.parse().map_err(|_| bad())?, n.parse().map_err(|_| bad())?);
        if index == 0 || index > count || count > 10_000 {
            return Err(bad());
        }
        Ok(Self { index, count })
    }
}

impl std::fmt::Display for Shard {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}/{}", self.index, self.count)
    }
}

/// The runs of `shard`: largest first onto the least-loaded shard (ties to the lowest
/// shard), so every machine gets about the same work whatever the list's order. The same
/// study always splits the same way; the result keeps the study's order.
pub fn shard_runs(study: &Study, runs: Vec<Run>, shard: Shard) -> Vec<Run> {
    let mut order: Vec<usize> = (0..runs.len()).collect();
    order.sort_by_key(|&i| (std::cmp::Reverse(runs[i].cost(study)), i));
    let mut load = vec![0u64; shard.count as usize];
    let mut owner = vec![0usize; runs.len()];
    for i in order {
        let least = (0..load.len()).min_by_key(|&s| (load[s], s)).unwrap_or(0);
        load[least] += runs[i].cost(study);
        owner[i] = least;
    }
    runs.into_iter()
        .enumerate()
        .filter(|(i, _)| owner[*i] == shard.index as usize - 1)
        .map(|(_, r)| r)
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::study::spec::{ReferenceSpec, ReportSpec, StudyScene};

    fn study() -> Study {
        let scene = |name: &str, size| StudyScene {
            name: name.into(),
            path: Default::default(),
            fingerprint: "0".into(),
            size,
        };
        Study {
            name: "t".into(),
            description: String::new(),
            scenes: vec![scene("a", [64, 48]), scene("b", [128, 96])],
            samplers: vec!["random".into(), "hwlds".into(), "latin".into()],
            spp: vec![1, 4, 16, 64],
            seeds: vec![0, 1],
            metrics: vec![],
            reference: ReferenceSpec::default(),
            report: ReportSpec::default(),
        }
    }

    #[test]
    fn shards_partition_the_runs_with_balanced_cost() {
        let s = study();
        let all = runs(&s, "gpu");
        assert_eq!(all.len(), 2 * 3 * 4 * 2);
        let mut keys: Vec<_> = all.iter().map(|r| r.key.clone()).collect();
        keys.sort();
        keys.dedup();
        assert_eq!(keys.len(), all.len(), "keys are unique");
        let total: u64 = all.iter().map(|r| r.cost(&s)).sum();
        let mut seen = Vec::new();
        for index in 1..=3 {
            let part = shard_runs(&s, all.clone(), Shard { index, count: 3 });
            let cost: u64 = part.iter().map(|r| r.cost(&s)).sum();
            assert!(
                (cost as f64 - total as f64 / 3.0).abs() < 0.1 * total as f64,
                "shard {index} has cost {cost} of {total}"
            );
            seen.extend(part.into_iter().map(|r| r.key));
        }
        seen.sort();
        assert_eq!(seen, keys, "every run in exactly one shard");
    }

    #[test]
    fn shard_syntax_is_checked() {
        assert_eq!(
            "2/8".parse::<Shard>().ok(),
            Some(Shard { index: 2, count: 8 })
        );
        for bad in ["0/3", "4/3", "3", "a/b", "1/0"] {
            assert!(bad.parse::<Shard>().is_err(), "{bad}");
        }
    }
}
