//! The command line on bad input: one clear error naming what and where, a non-zero exit,
//! and no output file left behind; and every command end to end on small inputs.

use std::path::Path;
use std::process::Command;

fn strata() -> Command {
    Command::new(env!("CARGO_BIN_EXE_strata"))
}

/// Runs a command that must succeed; its stderr is the failure message otherwise.
fn run_ok(command: &mut Command) -> std::process::Output {
    let out = command.output().expect("run strata");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    out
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
    expect_render_error(
        d,
        Some(&good),
        &["--spp", "0"],
        &["--spp: 0 samples per pixel"],
    );
    expect_render_error(
        d,
        Some(&good),
        &["--spp", "70000"],
        &["--spp: too many samples per pixel (70000): at most 65536"],
    );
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
    run_ok(
        strata()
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
            .arg(&stats),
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

/// `--sample-bounds` changes which exact tests the GPU raster makes, never the image, and the
/// stats say which setting ran.
#[test]
fn the_sample_bounds_flag_changes_the_tests_and_not_the_image() {
    let dir = tempfile::tempdir().expect("tempdir");
    let scene = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/scenes/02-billboard-motion-defocus.toml"
    );
    let render = |bounds: &str| {
        let out = dir.path().join(format!("bounds-{bounds}.exr"));
        let stats = dir.path().join(format!("bounds-{bounds}.json"));
        run_ok(
            strata()
                .args([
                    "render", scene, "--spp", "8", "--width", "48", "--height", "36",
                ])
                .args(["--backend", "gpu", "--sample-bounds", bounds, "-o"])
                .arg(&out)
                .arg("--stats")
                .arg(&stats),
        );
        let json: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(&stats).expect("stats")).expect("JSON");
        (strata::image_io::read_exr(&out).expect("EXR").2, json)
    };
    let (on, on_stats) = render("on");
    let (off, off_stats) = render("off");
    assert_eq!(on, off, "the bounds only skip tests that cannot hit");
    assert_eq!(on_stats["sample_bounds"], true);
    assert_eq!(off_stats["sample_bounds"], false);
    assert_eq!(on_stats["hits"], off_stats["hits"]);
    let tests = |s: &serde_json::Value| s["sample_tests"].as_u64().expect("count");
    assert!(
        tests(&on_stats) < tests(&off_stats),
        "bounds on: {} tests, off: {}",
        tests(&on_stats),
        tests(&off_stats)
    );
    // Spelled on or off only, as `--help` lists them.
    let bad = dir.path().join("bounds-yes.exr");
    run_fails(
        &[
            "render".as_ref(),
            scene.as_ref(),
            "--sample-bounds".as_ref(),
            "yes".as_ref(),
            "-o".as_ref(),
            bad.as_os_str(),
        ],
        &["'yes'", "--sample-bounds", "on, off"],
    );
    assert!(!bad.exists());
}

fn write_exr(path: &Path, w: u32, h: u32, f: impl Fn(u32, u32) -> [f32; 3]) {
    let pixels = (0..w * h).map(|i| f(i % w, i / w)).collect::<Vec<_>>();
    strata::image_io::write_exr(path, w, h, &pixels).expect("write EXR");
}

fn run_fails(args: &[&std::ffi::OsStr], needles: &[&str]) {
    let result = strata().args(args).output().expect("run strata");
    let stderr = String::from_utf8_lossy(&result.stderr);
    assert!(!result.status.success(), "expected failure: {args:?}");
    for needle in needles {
        assert!(
            stderr.contains(needle),
            "stderr lacks {needle:?}:\n{stderr}"
        );
    }
}

#[test]
fn compare_reports_metrics_and_rejects_bad_images() {
    let dir = tempfile::tempdir().expect("tempdir");
    let d = dir.path();
    let (a, b, small, nan) = (
        d.join("a.exr"),
        d.join("b.exr"),
        d.join("small.exr"),
        d.join("nan.exr"),
    );
    write_exr(&a, 64, 48, |x, _| [x as f32 / 64.0; 3]);
    write_exr(&b, 64, 48, |x, y| [((x + y) % 3) as f32 / 3.0; 3]);
    write_exr(&small, 32, 48, |_, _| [0.5; 3]);
    write_exr(&nan, 64, 48, |x, y| {
        if (x, y) == (5, 7) {
            [f32::NAN; 3]
        } else {
            [0.5; 3]
        }
    });
    let heat = d.join("heat.png");
    let out = run_ok(strata().args([
        "compare".as_ref(),
        a.as_os_str(),
        b.as_os_str(),
        "--json".as_ref(),
        "--heatmap".as_ref(),
        heat.as_os_str(),
    ]));
    let json: serde_json::Value = serde_json::from_slice(&out.stdout).expect("JSON");
    for metric in [
        "bpmse",
        "mono-bpmse",
        "mse",
        "rmse",
        "psnr",
        "psqnr",
        "ssim",
        "mssim",
        "msssim",
        "flip",
    ] {
        assert!(
            json[metric]["value"].is_number(),
            "{metric} missing: {json}"
        );
        assert!(json[metric]["ms"].is_number(), "{metric} has no time");
    }
    assert!(json["bpmse"]["value"].as_f64().expect("number") > 0.0);
    assert!(image::open(&heat).is_ok(), "heatmap PNG");
    run_fails(
        &["compare".as_ref(), a.as_os_str(), small.as_os_str()],
        &["image sizes differ", "64×48", "32×48"],
    );
    run_fails(
        &["compare".as_ref(), a.as_os_str(), nan.as_os_str()],
        &["nan.exr", "pixel (5, 7)", "finite"],
    );
    let missing = d.join("missing.exr");
    run_fails(
        &["compare".as_ref(), a.as_os_str(), missing.as_os_str()],
        &["missing.exr"],
    );
    run_fails(
        &[
            "compare".as_ref(),
            a.as_os_str(),
            b.as_os_str(),
            "--metric".as_ref(),
            "vdp".as_ref(),
        ],
        &["unknown metric 'vdp'"],
    );
    run_fails(
        &[
            "compare".as_ref(),
            a.as_os_str(),
            b.as_os_str(),
            "--weights".as_ref(),
            "1,2".as_ref(),
        ],
        &["--weights: '1,2' are not band weights"],
    );
}

#[test]
fn weights_prints_the_csf_table_and_fits_scores() {
    let out = strata().args(["weights", "--csf"]).output().expect("run");
    let text = String::from_utf8_lossy(&out.stdout);
    for w in ["0.001", "0.044", "0.203", "0.308", "0.268", "0.177"] {
        assert!(text.contains(w), "CSF table lacks {w}:\n{text}");
    }
    // Scores that fall as high-frequency noise grows: any sensible weights rank them exactly.
    let dir = tempfile::tempdir().expect("tempdir");
    let d = dir.path();
    write_exr(&d.join("ref.exr"), 48, 48, |_, _| [0.5; 3]);
    let mut csv = String::from("ref,test,score,score2\n");
    for level in 1..=6 {
        let amp = level as f32 * 0.02;
        write_exr(&d.join(format!("t{level}.exr")), 48, 48, |x, y| {
            [0.5 + amp * (((x * 7 + y * 13) % 5) as f32 - 2.0) / 2.0; 3]
        });
        csv += &format!("ref.exr,t{level}.exr,{},{}\n", 10 - level, 100 - 3 * level);
    }
    std::fs::write(d.join("scores.csv"), csv).expect("csv");
    let out = run_ok(
        strata()
            .args(["weights", "--fit"])
            .arg(d.join("scores.csv"))
            .args(["--iterations", "50"]),
    );
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        text.contains("evolved") && text.contains("|ρ_s| 1.0000"),
        "{text}"
    );
}

#[test]
fn dither_writes_the_requested_levels() {
    let dir = tempfile::tempdir().expect("tempdir");
    let input = dir.path().join("ramp.exr");
    write_exr(&input, 64, 32, |x, _| [x as f32 / 63.0; 3]);
    let output = dir.path().join("dithered.exr");
    run_ok(
        strata()
            .arg("dither")
            .arg(&input)
            .args(["--levels", "5", "--transpose", "-o"])
            .arg(&output),
    );
    let (w, h, pixels) = strata::image_io::read_exr(&output).expect("read");
    assert_eq!((w, h), (64, 32));
    assert!(
        pixels
            .iter()
            .all(|p| [0.0, 0.25, 0.5, 0.75, 1.0].contains(&p[0]))
    );
    run_fails(
        &[
            "dither".as_ref(),
            input.as_os_str(),
            "--levels".as_ref(),
            "1".as_ref(),
            "-o".as_ref(),
            output.as_os_str(),
        ],
        &["--levels 1"],
    );
}

#[test]
fn sampling_lab_commands_write_csv_figures_and_discrepancy() {
    let dir = tempfile::tempdir().expect("tempdir");
    let d = dir.path();
    let csv = d.join("samples.csv");
    let plot = d.join("projections.png");
    run_ok(
        strata()
            .args([
                "samples",
                "--sampler",
                "latin",
                "--spp",
                "4",
                "--pixels",
                "3x2",
                "--square",
                "-o",
            ])
            .arg(&csv)
            .arg("--plot")
            .arg(&plot),
    );
    let text = std::fs::read_to_string(&csv).expect("csv");
    let mut lines = text.lines();
    assert_eq!(lines.next(), Some("px,py,i,x,y,t,u,v"));
    let rows: Vec<Vec<f64>> = lines
        .map(|l| l.split(',').map(|v| v.parse().expect("number")).collect())
        .collect();
    assert_eq!(rows.len(), 3 * 2 * 4);
    for r in &rows {
        // x, y are absolute pixel coordinates inside their pixel; u, v in the unit square.
        assert!(r[3] >= r[0] && r[3] < r[0] + 1.0 && r[4] >= r[1] && r[4] < r[1] + 1.0);
        assert!((0.0..1.0).contains(&r[6]) && (0.0..1.0).contains(&r[7]));
    }
    assert!(image::open(&plot).is_ok());

    let out = run_ok(strata().args([
        "discrepancy",
        "--sampler",
        "stratified",
        "--spp",
        "4",
        "--tile",
        "2",
        "--tiles",
        "2",
    ]));
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(text.contains("exact star discrepancy"), "{text}");

    let psd = d.join("psd.png");
    run_ok(
        strata()
            .args([
                "spectrum",
                "--sampler",
                "random",
                "--spp",
                "2",
                "--pixels",
                "8",
                "--max-frequency",
                "8",
                "-o",
            ])
            .arg(&psd),
    );
    assert!(image::open(&psd).is_ok());
    let rings = std::fs::read_to_string(d.join("psd.csv")).expect("csv");
    assert_eq!(rings.lines().count(), 1 + 8, "one row per ring:\n{rings}");

    run_fails(
        &[
            "samples".as_ref(),
            "--sampler".as_ref(),
            "poisson".as_ref(),
            "--spp".as_ref(),
            "4".as_ref(),
            "-o".as_ref(),
            csv.as_os_str(),
        ],
        &["unknown sampler 'poisson'"],
    );
    run_fails(
        &[
            "spectrum".as_ref(),
            "--sampler".as_ref(),
            "random".as_ref(),
            "--spp".as_ref(),
            "4".as_ref(),
            "--dims".as_ref(),
            "x,w".as_ref(),
            "-o".as_ref(),
            psd.as_os_str(),
        ],
        &["--dims x,w"],
    );
}

#[test]
fn reference_stops_and_resumes_through_the_cli() {
    let dir = tempfile::tempdir().expect("tempdir");
    let out = dir.path().join("ref.exr");
    let partial = dir.path().join("ref.exr.partial");
    let scene = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/scenes/03-billboard-defocus.toml"
    );
    let reference = || {
        let mut c = strata();
        c.args([
            "reference",
            scene,
            "--spp",
            "768",
            "--width",
            "16",
            "--height",
            "12",
            "-o",
        ])
        .arg(&out);
        c
    };
    let stopped = reference()
        .args(["--stop-after-chunks", "1"])
        .output()
        .expect("run");
    assert_eq!(
        stopped.status.code(),
        Some(3),
        "{}",
        String::from_utf8_lossy(&stopped.stderr)
    );
    let stderr = String::from_utf8_lossy(&stopped.stderr);
    assert!(
        stderr.contains("stopped after 1 of 3 sample chunks") && stderr.contains("resume"),
        "{stderr}"
    );
    assert!(partial.exists() && !out.exists());
    let resumed = run_ok(&mut reference());
    let stderr = String::from_utf8_lossy(&resumed.stderr);
    assert!(
        stderr.contains("1 of 3 sample chunks were already done"),
        "{stderr}"
    );
    assert!(out.exists() && !partial.exists());
}

/// Issue 9's output cases: nothing but a regular file is ever replaced, a symlink is written
/// through, an output never lands on an input or another output, every output is checked
/// before the render (so a bad one leaves nothing written), and a killed run's temporary
/// file is cleaned up by the next.
#[test]
fn outputs_never_replace_inputs_devices_or_each_other() {
    let dir = tempfile::tempdir().expect("tempdir");
    let d = dir.path();
    let scene = d.join("s.toml");
    std::fs::write(&scene, format!("{CAMERA}resolution = [8, 6]\n")).expect("write");
    let render = |args: &[&std::ffi::OsStr]| {
        strata()
            .arg("render")
            .arg(&scene)
            .args(["--backend", "cpu", "--spp", "1"])
            .args(args)
            .output()
            .expect("run strata")
    };
    let os = |p: &Path| p.as_os_str().to_owned();
    let fails_with = |args: &[&std::ffi::OsStr], needle: &str| {
        let out = render(args);
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success(), "{args:?} must fail");
        assert!(
            stderr.contains(needle),
            "{args:?}: stderr lacks {needle:?}:\n{stderr}"
        );
    };

    // A folder (like a device node) at the output path is refused and left alone.
    let folder = d.join("folder.exr");
    std::fs::create_dir(&folder).expect("mkdir");
    fails_with(&["-o".as_ref(), &os(&folder)], "not a regular file");
    assert!(folder.is_dir());

    // Outputs equal to the input or to each other, and wrong extensions.
    let out = d.join("out.exr");
    fails_with(&["-o".as_ref(), &os(&scene)], "must end in .exr");
    fails_with(
        &["-o".as_ref(), &os(&out), "--stats".as_ref(), &os(&scene)],
        "same file as the input",
    );
    fails_with(
        &["-o".as_ref(), &os(&out), "--stats".as_ref(), &os(&out)],
        "two outputs",
    );
    fails_with(
        &["-o".as_ref(), &os(&out), "--png".as_ref(), &os(&out)],
        "must end in .png",
    );
    let missing = d.join("missing").join("p.png");
    fails_with(
        &["-o".as_ref(), &os(&out), "--png".as_ref(), &os(&missing)],
        "does not exist",
    );
    assert!(!out.exists(), "a refused render writes nothing");
    assert!(
        std::fs::read_to_string(&scene)
            .expect("scene")
            .contains("resolution")
    );

    // A symlink is written through: the link stays, its target gets the image.
    let real = d.join("real.exr");
    std::fs::write(&real, b"old").expect("write");
    let link = d.join("link.exr");
    std::os::unix::fs::symlink(&real, &link).expect("symlink");
    // A temporary file of a run killed while writing (no such process) is removed.
    let stale = d.join(".real.exr.tmp-4294967");
    std::fs::write(&stale, b"partial").expect("write");
    let ok = render(&["-o".as_ref(), &os(&link)]);
    assert!(
        ok.status.success(),
        "{}",
        String::from_utf8_lossy(&ok.stderr)
    );
    assert!(
        std::fs::symlink_metadata(&link)
            .expect("link")
            .file_type()
            .is_symlink()
    );
    assert!(
        std::fs::metadata(&real).expect("real").len() > 3,
        "the target got the image"
    );
    assert!(!stale.exists(), "the stale temporary file is cleaned up");

    // compare: the heatmap may not overwrite the reference.
    let out = strata()
        .arg("compare")
        .arg(&real)
        .arg(&real)
        .arg("--heatmap")
        .arg(&real)
        .output()
        .expect("run strata");
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("same file as the input"));

    // spectrum writes a figure and a CSV beside it: -o x.csv would put both in one file.
    let out = strata()
        .args([
            "spectrum",
            "--sampler",
            "random",
            "--spp",
            "4",
            "--pixels",
            "4",
            "-o",
        ])
        .arg(d.join("psd.csv"))
        .output()
        .expect("run strata");
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("two outputs"));
}

/// Replaces the data and display windows of an EXR header (box2i: x min, y min, x max,
/// y max) so the file claims `w` × `h` pixels while staying a few hundred bytes.
fn claim_size(bytes: &mut [u8], w: i32, h: i32) {
    for name in [&b"dataWindow\0box2i\0"[..], &b"displayWindow\0box2i\0"[..]] {
        let at = bytes
            .windows(name.len())
            .position(|win| win == name)
            .expect("window attribute")
            + name.len()
            + 4;
        for (i, v) in [0, 0, w - 1, h - 1].into_iter().enumerate() {
            bytes[at + 4 * i..at + 4 * i + 4].copy_from_slice(&v.to_le_bytes());
        }
    }
}

#[test]
fn an_exr_header_claiming_a_huge_image_is_refused_before_allocating() {
    let dir = tempfile::tempdir().expect("temp dir");
    let small = dir.path().join("small.exr");
    write_exr(&small, 2, 2, |_, _| [0.5; 3]);
    let mut bytes = std::fs::read(&small).expect("read");
    claim_size(&mut bytes, 100_000, 100_000);
    let huge = dir.path().join("huge.exr");
    std::fs::write(&huge, &bytes).expect("write");
    for args in [
        vec!["compare".as_ref(), huge.as_os_str(), small.as_os_str()],
        vec![
            "dither".as_ref(),
            huge.as_os_str(),
            "--levels".as_ref(),
            "2".as_ref(),
            "-o".as_ref(),
            dir.path().join("d.png").as_os_str(),
        ],
    ] {
        run_fails(
            &args,
            &["huge.exr", "claims 100000×100000 pixels, too many"],
        );
    }
    // As a texture it meets the texel cap first, before any decoding.
    let scene = dir.path().join("textured.toml");
    std::fs::write(
        &scene,
        "[camera]\nposition = [0.0, 0.0, 5.0]\nlook_at = [0.0, 0.0, 0.0]\nfov_y = 40.0\nresolution = [8, 6]\n\n[[object]]\nshape = { type = \"quad\", size = [1.0, 1.0] }\nmaterial = { type = \"texture\", image = \"huge.exr\" }\n",
    )
    .expect("scene");
    run_fails(
        &[
            "render".as_ref(),
            scene.as_os_str(),
            "-o".as_ref(),
            dir.path().join("t.exr").as_os_str(),
        ],
        &[
            "huge.exr",
            "100000×100000 texels: a texture may have at most",
        ],
    );
    assert!(!dir.path().join("t.exr").exists());
    // Under a 2 GB address-space limit: refused by the check, not killed by the allocator.
    let limited = Command::new("sh")
        .arg("-c")
        .arg("ulimit -v 2000000 && exec \"$0\" compare \"$1\" \"$2\"")
        .arg(env!("CARGO_BIN_EXE_strata"))
        .arg(&huge)
        .arg(&small)
        .output()
        .expect("run under ulimit");
    let stderr = String::from_utf8_lossy(&limited.stderr);
    assert_eq!(limited.status.code(), Some(1), "{stderr}");
    assert!(stderr.contains("too many"), "{stderr}");
}

#[test]
fn an_empty_cache_dir_turns_the_sample_cache_off() {
    let dir = tempfile::tempdir().expect("temp dir");
    run_ok(
        strata()
            .current_dir(dir.path())
            .env("STRATA_CACHE_DIR", "")
            .args([
                "render",
                "--backend",
                "cpu",
                "--sampler",
                "best-candidate",
                "--spp",
                "2",
            ])
            .args(["--width", "16", "--height", "12", "-o", "out.exr"])
            .arg(Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes/01-billboard-motion.toml")),
    );
    let mut names: Vec<_> = std::fs::read_dir(dir.path())
        .expect("list")
        .map(|e| e.expect("entry").file_name())
        .collect();
    names.sort();
    assert_eq!(names, ["out.exr"], "no cache files in the working folder");
}

#[test]
fn bench_device_costs_checks_every_kernel_and_prints_its_row() {
    // Every kernel's folds (or stored words) are compared with the host's before a time is
    // printed, so this fails when any way of sharing an entry gives a lane other words, or a
    // way of storing leaves other words than the host's.
    let out = run_ok(strata().args([
        "bench",
        "--device-costs",
        "--cost-entries",
        "48",
        "--repeat",
        "1",
    ]));
    let stdout = String::from_utf8_lossy(&out.stdout);
    let subgroups = !stdout.contains("no subgroup operations");
    let mut kernels = vec![
        "baseline",
        "lane_loads",
        "workgroup_memory",
        "texel_fetch",
        "scalar_stores",
        "vector_stores",
        "texel_stores",
    ];
    if subgroups {
        kernels.extend([
            "shuffles",
            "texel_shuffles",
            "branch_taken",
            "branch_skipped",
        ]);
        kernels.extend(["loop_taken", "loop_skipped"]);
        assert!(stdout.contains("an if no lane enters costs"), "{stdout}");
        assert!(stdout.contains("a loop no lane enters costs"), "{stdout}");
    }
    for kernel in kernels {
        let row = stdout
            .lines()
            .find(|l| l.starts_with(&format!("{kernel} ")));
        let row = row.unwrap_or_else(|| panic!("no row for {kernel}: {stdout}"));
        let ms: f64 = row
            .split_whitespace()
            .rev()
            .nth(1)
            .and_then(|v| v.parse().ok())
            .unwrap_or_else(|| panic!("no time in {row:?}"));
        assert!(ms.is_finite() && ms > 0.0, "{row}");
    }
}

#[test]
fn bench_interleaves_its_rounds_and_fits_time_against_spp() {
    // The CPU oracle on a tiny image: every configuration renders once a round, each row is
    // its fastest, and three sample counts or more get a fitted line whose numbers parse.
    let scene = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes/03-billboard-defocus.toml");
    let out = run_ok(
        strata()
            .args(["bench", "--scenes"])
            .arg(&scene)
            .args([
                "--sizes",
                "16x12",
                "--spp",
                "1",
                "2",
                "4",
                "--backends",
                "cpu",
            ])
            .args(["--repeat", "2"]),
    );
    let stdout = String::from_utf8_lossy(&out.stdout);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(stdout.contains("fastest of 2 rounds"), "{stdout}");
    for round in ["round 1 of 2, 3 renders", "round 2 of 2, 3 renders"] {
        assert!(stderr.contains(round), "{stderr}");
    }
    for spp in ["1", "2", "4"] {
        assert!(
            stdout.lines().any(|l| l.starts_with("03-billboard-defocus")
                && l.split_whitespace().nth(2) == Some(spp)),
            "no row at {spp} spp: {stdout}"
        );
    }
    let line = stdout
        .lines()
        .find(|l| l.trim_start().starts_with("time ≈"))
        .unwrap_or_else(|| panic!("no fitted line: {stdout}"));
    let numbers: Vec<f64> = line
        .split_whitespace()
        .filter_map(|w| w.parse().ok())
        .collect();
    assert_eq!(
        numbers.len(),
        4,
        "fixed, per spp, error, fixed part: {line}"
    );
    assert!(numbers.iter().all(|v| v.is_finite() && *v >= 0.0), "{line}");
}
