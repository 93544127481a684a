//! `strata study` end to end on the bundled `ci` study: the report has every section; a
//! study stopped or killed and resumed, and one split into 3 shards (one stopped and
//! resumed) and merged, give the straight run's results (timings aside); bad study files
//! and folders give one clear error.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::time::{Duration, Instant};

use strata::study::Row;
use strata::study::results::read_rows;

fn strata() -> Command {
    Command::new(env!("CARGO_BIN_EXE_strata"))
}

fn ci_study() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("studies/ci.toml")
}

fn study(out: &Path, extra: &[&str]) -> Output {
    strata()
        .arg("study")
        .arg(ci_study())
        .arg("-o")
        .arg(out)
        .args(extra)
        .output()
        .expect("run strata study")
}

fn ok(out: Output) -> Output {
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    out
}

fn rows(dir: &Path) -> Vec<Row> {
    read_rows(dir, false).expect("rows")
}

/// The rows of `b` are those of `a`, in the same order, timings aside.
fn assert_same_results(a: &[Row], b: &[Row], what: &str) {
    assert_eq!(a.len(), b.len(), "{what}: row count");
    for (x, y) in a.iter().zip(b) {
        assert!(x.same_results(y), "{what}: {x:?}\nvs\n{y:?}");
    }
}

/// results.csv without its timing columns (the last four).
fn csv_results(dir: &Path) -> Vec<String> {
    std::fs::read_to_string(dir.join("results.csv"))
        .expect("csv")
        .lines()
        .map(|l| l.rsplitn(5, ',').last().unwrap_or_default().to_string())
        .collect()
}

#[test]
fn ci_study_reports_resumes_shards_and_merges_to_the_same_results() {
    let tmp = tempfile::tempdir().expect("temp dir");
    let straight = tmp.path().join("straight");
    ok(study(&straight, &[]));
    let reference = rows(&straight);
    assert_eq!(reference.len(), 3 * 3 * 3 * 2, "every run once");
    let report = std::fs::read_to_string(straight.join("report.html")).expect("report");
    for section in [
        "Error against time and against samples per pixel",
        "Time to quality",
        "Rankings by normalised BPMSE",
        "Per-scene rankings",
        "RGB against luminance BPMSE",
        "Correlation of BPMSE with the other metrics",
        "Star discrepancy of pixel tiles",
        "Dithering as a lower bound",
        "Crops at 16 spp",
        "BPMSE weights fitted to FLIP and MS-SSIM",
        "Findings next to the study",
    ] {
        assert!(report.contains(section), "report lacks {section:?}");
    }
    assert!(report.matches("<svg").count() >= 8, "figures inline");
    // Every row says where it rendered, and the report names it.
    let adapter = &reference[0].adapter;
    assert!(!adapter.is_empty() && reference.iter().all(|r| &r.adapter == adapter));
    assert!(
        report.contains(&format!("Rendered on {adapter}")),
        "report lacks the adapter {adapter:?}"
    );
    assert!(report.contains("data:image/png;base64,"), "crops inline");
    assert!(
        straight.join("report.md").exists()
            && straight.join("figures/normalised-bpmse.svg").exists()
    );

    // Stopped after 5 runs (exit 3), then resumed: the same results, each run once.
    let stopped = tmp.path().join("stopped");
    let out = study(&stopped, &["--stop-after-runs", "5"]);
    assert_eq!(
        out.status.code(),
        Some(3),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert_eq!(rows(&stopped).len(), 5);
    let again = study(&stopped, &[]);
    assert!(
        String::from_utf8_lossy(&again.stderr).contains("pass --resume"),
        "a folder with results is not continued without --resume"
    );
    ok(study(&stopped, &["--resume"]));
    assert_same_results(&reference, &rows(&stopped), "stopped + resumed");
    assert_eq!(csv_results(&stopped), csv_results(&straight));

    // Killed (SIGKILL) mid-run, then resumed.
    let killed = tmp.path().join("killed");
    let mut child = strata()
        .arg("study")
        .arg(ci_study())
        .arg("-o")
        .arg(&killed)
        .stderr(std::process::Stdio::null())
        .spawn()
        .expect("spawn");
    let start = Instant::now();
    while read_rows(&killed, false).map_or(0, |r| r.len()) < 3
        && start.elapsed() < Duration::from_secs(120)
    {
        std::thread::sleep(Duration::from_millis(20));
    }
    child.kill().expect("kill");
    child.wait().expect("wait");
    ok(study(&killed, &["--resume"]));
    assert_same_results(&reference, &rows(&killed), "killed + resumed");

    // Three shards as separate processes: 1 and 3 through the Slurm array script as the
    // cluster runs them, 2 stopped and resumed by hand; then merged.
    let results = tmp.path().join("cluster");
    let shards: Vec<PathBuf> = (1..=3)
        .map(|k| results.join(format!("shard-{k}-of-3")))
        .collect();
    let slurm = Path::new(env!("CARGO_MANIFEST_DIR")).join("studies/cluster/slurm.sh");
    for k in [1, 3] {
        ok(Command::new("bash")
            .arg(&slurm)
            .arg(ci_study())
            .arg(&results)
            .env("SLURM_ARRAY_TASK_ID", k.to_string())
            .env("SLURM_ARRAY_TASK_COUNT", "3")
            .env("STRATA", env!("CARGO_BIN_EXE_strata"))
            .output()
            .expect("slurm.sh"));
    }
    let out = study(&shards[1], &["--shard", "2/3", "--stop-after-runs", "2"]);
    assert_eq!(out.status.code(), Some(3));
    ok(study(&shards[1], &["--shard", "2/3", "--resume"]));
    for dir in &shards {
        assert!(
            !dir.join("report.html").exists(),
            "a shard writes no report"
        );
    }
    let sizes: Vec<usize> = shards.iter().map(|d| rows(d).len()).collect();
    assert_eq!(
        sizes.iter().sum::<usize>(),
        reference.len(),
        "shards partition the runs: {sizes:?}"
    );
    let merged = tmp.path().join("merged");
    let partial = strata()
        .args(["study", "merge"])
        .args(&shards[..2])
        .arg("-o")
        .arg(tmp.path().join("partial"))
        .output()
        .expect("merge");
    assert_eq!(
        partial.status.code(),
        Some(3),
        "an incomplete merge is not a success"
    );
    assert!(String::from_utf8_lossy(&partial.stderr).contains("still missing"));
    ok(strata()
        .args(["study", "merge"])
        .args(&shards)
        .arg("-o")
        .arg(&merged)
        .output()
        .expect("merge"));
    assert_same_results(&reference, &rows(&merged), "merged shards");
    assert!(merged.join("report.html").exists());
    // A merge with a duplicated shard keeps each run once.
    let twice = tmp.path().join("twice");
    ok(strata()
        .args(["study", "merge"])
        .args(&shards)
        .arg(&shards[0])
        .arg("-o")
        .arg(&twice)
        .output()
        .expect("merge"));
    assert_same_results(&reference, &rows(&twice), "shard merged twice");

    // A folder of another study is refused by resume and by merge.
    let other = tmp.path().join("other.toml");
    let text = std::fs::read_to_string(ci_study())
        .expect("study")
        .replace("seeds = [0, 1]", "seeds = [0, 2]");
    let scenes = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes");
    std::fs::write(
        &other,
        text.replace("../scenes", &scenes.display().to_string()),
    )
    .expect("write");
    let out = strata()
        .arg("study")
        .arg(&other)
        .arg("-o")
        .arg(&straight)
        .arg("--resume")
        .output()
        .expect("run");
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("holds results of another study"));
}

#[test]
fn bad_study_files_and_folders_give_one_clear_error() {
    let tmp = tempfile::tempdir().expect("temp dir");
    let scenes = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes");
    let good = format!(
        "scenes = [\"{}\"]\nsamplers = [\"random\"]\nspp = [1]\nseeds = [0]\nwidth = 32\n[reference]\nspp = 16\n",
        scenes.join("01-billboard-motion.toml").display()
    );
    for (text, needle) in [
        (
            good.replace("samplers = [\"random\"]", "samplers = [\"randon\"]"),
            "unknown sampler 'randon'",
        ),
        (
            good.replace("seeds = [0]", "seeds = []"),
            "seeds: the list is empty",
        ),
        (
            good.replace("width = 32", "width = 32\ncolour = true"),
            "unknown field `colour`",
        ),
        (
            good.replace("01-billboard-motion", "no-such-scene"),
            "no-such-scene.toml",
        ),
        (
            good.replace("spp = [1]", "spp = [1, 32]"),
            "reference.spp: 16 is not above the largest run (32 spp)",
        ),
    ] {
        let file = tmp.path().join("s.toml");
        std::fs::write(&file, text).expect("write");
        let out = strata()
            .arg("study")
            .arg(&file)
            .arg("-o")
            .arg(tmp.path().join("out"))
            .output()
            .expect("run");
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert!(
            !out.status.success() && stderr.contains(needle),
            "{needle}: {stderr}"
        );
        assert!(
            stderr.contains("s.toml"),
            "the error names the file: {stderr}"
        );
        assert!(
            !tmp.path().join("out").exists(),
            "nothing written for a bad study"
        );
    }
    let file = tmp.path().join("s.toml");
    std::fs::write(&file, &good).expect("write");
    let busy = tmp.path().join("busy");
    std::fs::create_dir(&busy).expect("dir");
    std::fs::write(busy.join("thesis.tex"), "keep me").expect("write");
    let out = strata()
        .arg("study")
        .arg(&file)
        .arg("-o")
        .arg(&busy)
        .arg("--backend")
        .arg("cpu")
        .output()
        .expect("run");
    assert!(String::from_utf8_lossy(&out.stderr).contains("is not empty and holds no study"));
    let out = strata()
        .args(["study", "--shard", "4/3"])
        .arg(&file)
        .arg("-o")
        .arg(tmp.path().join("o"))
        .output()
        .expect("run");
    assert!(
        String::from_utf8_lossy(&out.stderr)
            .contains("--shard: '4/3' is not a shard: expected K/N")
    );
    let out = strata()
        .args(["study", "report"])
        .arg(&busy)
        .output()
        .expect("run");
    assert!(String::from_utf8_lossy(&out.stderr).contains("not a study folder"));

    // A folder another live process is running in is refused; a lock left by a dead one is
    // taken over.
    let locked = tmp.path().join("locked");
    let run = |dir: &Path, extra: &[&str]| {
        strata()
            .arg("study")
            .arg(&file)
            .arg("-o")
            .arg(dir)
            .args(["--backend", "cpu"])
            .args(extra)
            .output()
            .expect("run")
    };
    let out = run(&locked, &["--stop-after-runs", "0"]);
    assert_eq!(
        out.status.code(),
        Some(3),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    std::fs::write(locked.join(".lock"), std::process::id().to_string()).expect("lock");
    let out = run(&locked, &["--resume"]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        !out.status.success() && stderr.contains("a study is already running in this folder"),
        "{stderr}"
    );
    std::fs::write(locked.join(".lock"), "4294967295").expect("stale lock");
    let out = run(&locked, &["--resume"]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(
        !locked.join(".lock").exists(),
        "the lock goes with the process"
    );
}
