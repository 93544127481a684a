//! The command line on bad input: one clear error naming what and where, a non-zero exit,
//! and no output file left behind. Plus one good render through the CLI.

use std::path::Path;
use std::process::Command;

fn strata() -> Command {
    Command::new(env!("CARGO_BIN_EXE_strata"))
}

const CAMERA: &str =
    "[camera]\nposition = [0.0, 0.0, 5.0]\nlook_at = [0.0, 0.0, 0.0]\nfov_y = 40.0\n";

/// Runs `strata render` and expects failure with every `needles` in stderr, no output file.
fn expect_render_error(dir: &Path, scene_text: Option<&str>, extra: &[&str], needles: &[&str]) {
    let scene = dir.join("scene.toml");
    if let Some(text) = scene_text {
        std::fs::write(&scene, text).expect("write scene");
    }
    let out = dir.join("out.exr");
    let png = dir.join("out.png");
    let result = strata()
        .arg("render")
        .arg(&scene)
        .args(if extra.contains(&"--backend") {
            &[][..]
        } else {
            &["--backend", "cpu"][..]
        })
        .args(extra)
        .arg("-o")
        .arg(&out)
        .arg("--png")
        .arg(&png)
        .output()
        .expect("run strata");
    let stderr = String::from_utf8_lossy(&result.stderr);
    assert!(
        !result.status.success(),
        "expected failure for {scene_text:?} {extra:?}"
    );
    for needle in needles {
        assert!(
            stderr.contains(needle),
            "stderr lacks {needle:?}:\n{stderr}"
        );
    }
    assert_eq!(
        stderr
            .trim()
            .lines()
            .filter(|l| l.starts_with("error"))
            .count(),
        1,
        "one error line:\n{stderr}"
    );
    assert!(
        !out.exists() && !png.exists(),
        "output left behind for {scene_text:?}"
    );
    let leftovers: Vec<_> = std::fs::read_dir(dir)
        .expect("dir")
        .filter_map(|e| e.ok())
        .map(|e| e.file_name())
        .filter(|n| n != "scene.toml")
        .collect();
    assert!(
        leftovers.is_empty(),
        "temporary files left behind: {leftovers:?}"
    );
    let _ = std::fs::remove_file(&scene);
}

#[test]
fn malformed_scenes_fail_with_a_clear_message_and_no_output() {
    let dir = tempfile::tempdir().expect("tempdir");
    let d = dir.path();
    let good = format!("{CAMERA}resolution = [32, 24]\n");
    expect_render_error(
        d,
        Some(&format!("{good}aperture = -0.5\n")),
        &[],
        &["scene.toml", "camera.aperture = -0.5", "≥ 0"],
    );
    expect_render_error(
        d,
        Some(&format!("{CAMERA}resolution = [0, 24]\n")),
        &[],
        &["camera.resolution", "[0, 24]"],
    );
    expect_render_error(
        d,
        Some(&format!("{good}focus = 3.0\n")),
        &[],
        &["scene.toml", "unknown field `focus`"],
    );
    expect_render_error(
        d,
        Some(
            &CAMERA
                .replace("[0.0, 0.0, 5.0]", "[0.0, nan, 5.0]")
                .replace("fov_y", "resolution = [8, 8]\nfov_y"),
        ),
        &[],
        &["camera.position = NaN", "finite"],
    );
    let nan_mesh = format!(
        "{good}[[object]]\nshape = {{ type = \"mesh\", positions = [[0.0, 0.0, 0.0], [1.0, 0.0, nan], [0.0, 1.0, 0.0]], indices = [[0, 1, 2]] }}\n"
    );
    expect_render_error(
        d,
        Some(&nan_mesh),
        &[],
        &["object[0].shape.positions[1] = NaN"],
    );
    let bad_index = format!(
        "{good}[[object]]\nshape = {{ type = \"mesh\", positions = [[0.0, 0.0, 0.0]], indices = [[0, 1, 2]] }}\n"
    );
    expect_render_error(
        d,
        Some(&bad_index),
        &[],
        &["object[0].shape.indices[0] = 1"],
    );
    expect_render_error(
        d,
        Some("[camera\n"),
        &[],
        &["scene.toml", "TOML parse error"],
    );
    expect_render_error(d, None, &[], &["scene.toml", "No such file"]);
}

#[test]
fn bad_flags_fail_with_a_clear_message_and_no_output() {
    let dir = tempfile::tempdir().expect("tempdir");
    let d = dir.path();
    let good = format!("{CAMERA}resolution = [32, 24]\n");
    expect_render_error(
        d,
        Some(&good),
        &["--sampler", "sobol-ish"],
        &["unknown sampler 'sobol-ish'", "stratified"],
    );
    expect_render_error(d, Some(&good), &["--spp", "0"], &["--spp 0"]);
    expect_render_error(
        d,
        Some(&good),
        &["--backend", "tpu"],
        &["unknown backend 'tpu'"],
    );
    expect_render_error(
        d,
        Some(&good),
        &["--width", "0", "--height", "5"],
        &["image size 0×5"],
    );
}

#[test]
fn missing_vulkan_adapter_says_how_to_get_one() {
    let dir = tempfile::tempdir().expect("tempdir");
    let scene = dir.path().join("scene.toml");
    std::fs::write(&scene, format!("{CAMERA}resolution = [8, 8]\n")).expect("write");
    let out = dir.path().join("out.exr");
    let result = strata()
        .arg("render")
        .arg(&scene)
        .args(["--backend", "gpu", "-o"])
        .arg(&out)
        .env("VK_ICD_FILENAMES", dir.path().join("no-such-icd.json"))
        .env("VK_DRIVER_FILES", dir.path().join("no-such-icd.json"))
        .output()
        .expect("run strata");
    let stderr = String::from_utf8_lossy(&result.stderr);
    assert!(!result.status.success());
    assert!(
        stderr.contains("mesa-vulkan-drivers") && stderr.contains("--backend cpu"),
        "{stderr}"
    );
    assert!(!out.exists());
}

#[test]
fn render_writes_exr_png_and_stats() {
    let dir = tempfile::tempdir().expect("tempdir");
    let out = dir.path().join("ramp.exr");
    let png = dir.path().join("ramp.png");
    let stats = dir.path().join("stats.json");
    let scene = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/scenes/01-billboard-motion.toml"
    );
    let result = strata()
        .args([
            "render",
            scene,
            "--spp",
            "4",
            "--width",
            "64",
            "--height",
            "48",
            "--backend",
            "cpu",
            "-o",
        ])
        .arg(&out)
        .arg("--png")
        .arg(&png)
        .arg("--stats")
        .arg(&stats)
        .output()
        .expect("run strata");
    assert!(
        result.status.success(),
        "{}",
        String::from_utf8_lossy(&result.stderr)
    );
    let (w, h, pixels) = strata::image_io::read_exr(&out).expect("EXR reads back");
    assert_eq!((w, h), (64, 48));
    // The ramp: dark on the left, bright on the right.
    assert!(pixels[24 * 64 + 2][0] < 0.15 && pixels[24 * 64 + 61][0] > 0.85);
    let png = image::open(&png).expect("PNG reads back");
    assert_eq!((png.width(), png.height()), (64, 48));
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&stats).expect("stats")).expect("JSON");
    assert_eq!(json["samples"], 64 * 48 * 4);
    assert_eq!(json["effects"]["motion"], true);
    assert!(json["timings"]["total_ms"].as_f64().expect("number") > 0.0);
}
