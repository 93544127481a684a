//! Hostile and careless input, table-driven: every row is a command, the message fragment
//! its error must contain, and the files that must not exist afterwards. Each fails with
//! exit status 1 and one clear line — never a panic, an abort for memory, a hang or a
//! silently wrong result. (Output-path and checkpoint cases live in `cli.rs` and
//! `resume.rs`.)

use std::path::{Path, PathBuf};
use std::process::Command;

fn strata() -> Command {
    Command::new(env!("CARGO_BIN_EXE_strata"))
}

fn scene_file(dir: &Path, name: &str, object: &str) -> PathBuf {
    let path = dir.join(name);
    std::fs::write(
        &path,
        format!(
            "[camera]\nposition = [0.0, 0.0, 5.0]\nlook_at = [0.0, 0.0, 0.0]\nfov_y = 40.0\nresolution = [32, 24]\n{object}"
        ),
    )
    .expect("write scene");
    path
}

struct Case<'a> {
    args: Vec<String>,
    message: &'a str,
    absent: Vec<PathBuf>,
}

fn case<'a>(args: &[&str], message: &'a str, absent: &[&Path]) -> Case<'a> {
    Case {
        args: args.iter().map(|s| s.to_string()).collect(),
        message,
        absent: absent.iter().map(|p| p.to_path_buf()).collect(),
    }
}

#[test]
fn hostile_numbers_and_inputs_fail_clearly_with_nothing_written() {
    let tmp = tempfile::tempdir().expect("temp dir");
    let d = tmp.path();
    let p = |name: &str| d.join(name);
    let s = |path: &Path| path.display().to_string();
    let quad = "[[object]]\nshape = { type = \"quad\", size = [1.0, 1.0] }\n";
    let billboard = s(&scene_file(d, "ok.toml", quad));
    let bright = s(&scene_file(
        d,
        "bright.toml",
        &format!("{quad}material = {{ type = \"solid\", color = [1e39, 0.5, 0.5] }}\n"),
    ));
    let focal = p("focal.toml");
    std::fs::write(
        &focal,
        format!("[camera]\nposition = [0.0, 0.0, 5.0]\nlook_at = [0.0, 0.0, 0.0]\nfov_y = 40.0\nresolution = [32, 24]\nfocal_distance = 1e-300\naperture = 0.1\n{quad}"),
    )
    .expect("write");
    let huge = s(&scene_file(
        d,
        "huge.toml",
        "[[object]]\nshape = { type = \"quad\", size = [1e308, 1.0] }\n",
    ));
    let far = s(&scene_file(
        d,
        "far.toml",
        "[[object]]\nshape = { type = \"mesh\", positions = [[0.0, 0.0, 0.0], [1e39, 0.0, 0.0], [0.0, 1.0, 0.0]], indices = [[0, 1, 2]] }\n",
    ));
    let cells = s(&scene_file(
        d,
        "cells.toml",
        &format!(
            "{quad}material = {{ type = \"checker\", a = [0.0, 0.0, 0.0], b = [1.0, 1.0, 1.0], cells = 3000000000 }}\n"
        ),
    ));
    let three = p("three.toml");
    std::fs::write(
        &three,
        format!("[camera]\nposition = [0.0, 0.0, 5.0]\nlook_at = [0.0, 0.0, 0.0]\nfov_y = 40.0\nresolution = [32, 24, 3]\n{quad}"),
    )
    .expect("write");
    let nan_scores = p("scores.csv");
    std::fs::write(&nan_scores, "ref,test,score\na.exr,b.exr,NaN\n").expect("write");
    let out = p("out.exr");
    let csv = p("out.csv");
    let png = p("out.png");
    let cases = [
        case(
            &[
                "render",
                &billboard,
                "--backend",
                "cpu",
                "--spp",
                "1000000000",
                "-o",
                &s(&out),
            ],
            "at most 65536 samples per pixel",
            &[&out],
        ),
        case(
            &[
                "samples",
                "--sampler",
                "stratified",
                "--spp",
                "65536",
                "--pixels",
                "256x256",
                "-o",
                &s(&csv),
            ],
            "at most 16777216 in one export",
            &[&csv],
        ),
        case(
            &[
                "spectrum",
                "--sampler",
                "random",
                "--spp",
                "4",
                "--max-frequency",
                "100000",
                "-o",
                &s(&png),
            ],
            "frequency–point terms",
            &[&png],
        ),
        case(
            &[
                "discrepancy",
                "--sampler",
                "random",
                "--spp",
                "4",
                "--tile",
                "4294967295",
            ],
            "at most 64 pixels wide",
            &[],
        ),
        case(
            &[
                "discrepancy",
                "--sampler",
                "random",
                "--spp",
                "4",
                "--tiles",
                "4000000000",
            ],
            "1024 tiles",
            &[],
        ),
        case(
            &["discrepancy", "--sampler", "random", "--spp", "100000"],
            "400000 points per tile",
            &[],
        ),
        case(
            &["render", &bright, "--backend", "cpu", "-o", &s(&out)],
            "material.color = 1e39: must be a finite number (as an f32 too)",
            &[&out],
        ),
        case(
            &["render", &s(&focal), "--backend", "cpu", "-o", &s(&out)],
            "camera.focal_distance = 1e-300: is 0 as an f32",
            &[&out],
        ),
        case(
            &["render", &huge, "--backend", "cpu", "-o", &s(&out)],
            "shape.size = 1e308",
            &[&out],
        ),
        case(
            &["render", &far, "--backend", "cpu", "-o", &s(&out)],
            "positions[1] = 1e39",
            &[&out],
        ),
        case(
            &["render", &s(&three), "--backend", "cpu", "-o", &s(&out)],
            "camera.resolution has 3 elements; it needs exactly 2",
            &[&out],
        ),
        case(
            &["render", &cells, "--backend", "cpu", "-o", &s(&out)],
            "material.cells = 3000000000: must be in 1..=16777216",
            &[&out],
        ),
        case(
            &[
                "render",
                &billboard,
                "--backend",
                "cpu",
                "--stop-after-chunks",
                "1",
                "-o",
                &s(&out),
            ],
            "only GPU renders keep a checkpoint",
            &[&out],
        ),
        case(
            &[
                "render",
                &billboard,
                "--backend",
                "cpu",
                "-o",
                "/proc/strata-test.exr",
            ],
            "cannot create a file in /proc",
            &[],
        ),
        case(
            &["weights", "--fit", &s(&nan_scores)],
            "score NaN is not a finite number",
            &[],
        ),
        case(
            &["weights", "--fit", &s(&nan_scores), "--f0-step", "1e-300"],
            "at most 100000 steps",
            &[],
        ),
        case(
            &[
                "weights",
                "--fit",
                &s(&nan_scores),
                "--f0-range",
                "3",
                "inf",
            ],
            "both finite",
            &[],
        ),
        case(
            &["weights", "--csf", "--f0", "0"],
            "--f0 0: must be a positive number",
            &[],
        ),
        case(
            &["weights", "--csf", "--ppd", "nan"],
            "--ppd NaN: must be a positive number",
            &[],
        ),
        case(&["bench", "--repeat", "0"], "--repeat 0", &[]),
        case(
            &["bench", "--spp", "16", "70000"],
            "--spp: too many samples per pixel (70000)",
            &[],
        ),
        case(
            &["bench", "--metrics", "--samplers"],
            "separate benchmarks",
            &[],
        ),
        case(
            &["bench", "--device-costs", "--triangles", "10"],
            "separate benchmarks",
            &[],
        ),
        case(
            &["bench", "--cost-entries", "64"],
            "--cost-entries applies to --device-costs only",
            &[],
        ),
        case(
            &["bench", "--device-costs", "--cost-entries", "0"],
            "--cost-entries 0: must be 1 … 2048",
            &[],
        ),
        case(
            &["bench", "--device-costs", "--cost-entries", "4096"],
            "--cost-entries 4096: must be 1 … 2048",
            &[],
        ),
    ];
    for c in cases {
        let result = strata().args(&c.args).output().expect("run strata");
        let stderr = String::from_utf8_lossy(&result.stderr);
        assert_eq!(result.status.code(), Some(1), "{:?}: {stderr}", c.args);
        assert!(
            stderr.contains(c.message),
            "{:?}: {stderr:?} lacks {:?}",
            c.args,
            c.message
        );
        assert!(!stderr.contains("panicked"), "{:?}: {stderr}", c.args);
        for path in &c.absent {
            assert!(!path.exists(), "{:?} left {}", c.args, path.display());
        }
    }
}

fn write_exr(path: &Path, w: u32, h: u32, value: f32) {
    strata::image_io::write_exr(path, w, h, &vec![[value; 3]; (w * h) as usize]).expect("write");
}

#[test]
fn compare_reports_what_applies_and_writes_infinity_as_a_string() {
    let tmp = tempfile::tempdir().expect("temp dir");
    let (a, b) = (tmp.path().join("a.exr"), tmp.path().join("b.exr"));
    // Below 32×32 MS-SSIM does not apply: it is named, the others are measured.
    write_exr(&a, 16, 16, 0.25);
    write_exr(&b, 16, 16, 0.5);
    let out = strata()
        .args([
            "compare".as_ref(),
            a.as_os_str(),
            b.as_os_str(),
            "--json".as_ref(),
        ])
        .output()
        .expect("run");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let json: serde_json::Value = serde_json::from_slice(&out.stdout).expect("JSON");
    assert!(
        json["msssim"]["error"]
            .as_str()
            .is_some_and(|e| e.contains("at least")),
        "{json}"
    );
    assert!(json["bpmse"]["value"].is_number() && json["psnr"]["value"].is_number());
    // PSNR of identical images is infinite: "inf" in JSON, not null.
    let out = strata()
        .args([
            "compare".as_ref(),
            a.as_os_str(),
            a.as_os_str(),
            "--json".as_ref(),
        ])
        .output()
        .expect("run");
    let json: serde_json::Value = serde_json::from_slice(&out.stdout).expect("JSON");
    assert_eq!(json["psnr"]["value"], "inf");
    // A 100000×1 image: MSSIM is a number, not NaN.
    let (wide_a, wide_b) = (tmp.path().join("wa.exr"), tmp.path().join("wb.exr"));
    write_exr(&wide_a, 100_000, 1, 0.25);
    write_exr(&wide_b, 100_000, 1, 0.5);
    let out = strata()
        .args([
            "compare".as_ref(),
            wide_a.as_os_str(),
            wide_b.as_os_str(),
            "--metric".as_ref(),
            "mssim".as_ref(),
        ])
        .output()
        .expect("run");
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success() && !stdout.contains("NaN"), "{stdout}");
}

#[test]
fn a_luminance_only_exr_says_what_it_expected_and_found() {
    use exr::prelude::*;
    let tmp = tempfile::tempdir().expect("temp dir");
    let path = tmp.path().join("y.exr");
    let channel = AnyChannel::new("Y", FlatSamples::F32(vec![0.5; 16]));
    let image = Image::from_channels((4, 4), AnyChannels::sort(SmallVec::from_vec(vec![channel])));
    image.write().to_file(&path).expect("write");
    let out = strata()
        .args(["compare".as_ref(), path.as_os_str(), path.as_os_str()])
        .output()
        .expect("run");
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success());
    assert!(
        stderr.contains("expected a layer with R, G and B channels, found channels Y"),
        "{stderr}"
    );
}

#[test]
fn headless_commands_do_not_probe_a_display_and_bad_scene_folders_list_the_rest() {
    let out = strata()
        .arg("adapters")
        .env_remove("XDG_RUNTIME_DIR")
        .env_remove("NODEVICE_SELECT")
        .output()
        .expect("run");
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!stderr.contains("XDG_RUNTIME_DIR"), "{stderr}");
    let tmp = tempfile::tempdir().expect("temp dir");
    scene_file(tmp.path(), "a-good.toml", "");
    std::fs::write(tmp.path().join("b-bad.toml"), "[camera]\nfov_y = 40.0\n").expect("write");
    scene_file(tmp.path(), "c-good.toml", "");
    let out = strata()
        .args(["scenes".as_ref(), "--dir".as_ref(), tmp.path().as_os_str()])
        .output()
        .expect("run");
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert_eq!(out.status.code(), Some(1));
    assert!(
        stdout.contains("a-good") && stdout.contains("c-good"),
        "{stdout}"
    );
    assert!(
        stdout.contains("b-bad") && stdout.contains("INVALID"),
        "{stdout}"
    );
    assert!(String::from_utf8_lossy(&out.stderr).contains("1 of 3 scene files"));
}
