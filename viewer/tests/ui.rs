//! The viewer driven headless with egui_kittest, its worker rendering on the CPU oracle at
//! a small size: a render refines and finishes, switching spp renders again, the pixel
//! inspector shows the pixel under the cursor, equal images give an all-zero heatmap, and a
//! missing scene shows its error in the window.

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use egui_kittest::Harness;
use egui_kittest::kittest::Queryable;

use strata::image_io::Image;
use strata::metrics::bpmse::ColourMode;
use strata::metrics::weights;
use strata_viewer::app::Activity;
use strata_viewer::{Settings, ViewerApp, worker};

fn scenes() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenes")
}

fn settings(scene: &str) -> Settings {
    Settings {
        scene: scenes().join(scene),
        spp: 4,
        width: 32,
        gpu: false,
        reference_spp: 16,
        ..Settings::default()
    }
}

fn harness(settings: Settings, cache: &Path) -> Harness<'static, ViewerApp> {
    let app = ViewerApp::new(settings, None, &scenes(), Some(cache.to_path_buf()));
    let mut harness = Harness::new_ui_state(|ui, app: &mut ViewerApp| app.show(ui), app);
    harness.set_size(eframe::egui::vec2(1400.0, 800.0));
    harness
}

/// Steps the UI until `done` holds for the app (the worker runs on its own thread).
fn step_until(harness: &mut Harness<'_, ViewerApp>, what: &str, done: impl Fn(&ViewerApp) -> bool) {
    let start = Instant::now();
    while !done(harness.state()) {
        assert!(
            start.elapsed() < Duration::from_secs(120),
            "timed out waiting for {what}"
        );
        harness.step();
        std::thread::sleep(Duration::from_millis(10));
    }
    harness.step();
}

#[test]
fn a_render_refines_re_renders_on_change_and_the_inspector_shows_the_pixel() {
    let cache = tempfile::tempdir().expect("temp dir");
    let mut harness = harness(settings("01-billboard-motion.toml"), cache.path());
    step_until(&mut harness, "the first render", |a| {
        a.activity == Activity::Done
    });
    let app = harness.state();
    assert_eq!(app.spp_done, 4);
    let render = app.render.as_ref().expect("a render");
    assert_eq!((render.width, render.height), (32, 24));
    assert!(app.reference.is_some() && app.heatmap.is_some());
    assert!(
        app.curve
            .last()
            .is_some_and(|p| p.errors.bpmse > 0.0 && p.errors.flip.is_some())
    );
    harness.get_by_label_contains("done: 4 spp");
    assert!(
        std::fs::read_dir(cache.path()).expect("cache").count() >= 2,
        "the reference and its sidecar are cached"
    );

    // Hovering over the centre of the render panel shows that pixel's values.
    let panel = harness.state().views.panels[0];
    harness.hover_at(panel.center());
    harness.step();
    harness.step();
    let app = harness.state();
    let [x, y] = app.views.hovered.expect("a hovered pixel");
    assert_eq!([x, y], [16, 12], "the centre pixel of 32×24");
    let p = app.render.as_ref().expect("render").pixels[(y * 32 + x) as usize];
    let text = format!(
        "pixel (16, 12): render ({:.4}, {:.4}, {:.4})",
        p[0], p[1], p[2]
    );
    harness.get_by_label_contains(&text);

    // Another spp renders again, from the cached reference.
    harness.state_mut().settings.spp = 8;
    harness.step();
    assert_eq!(
        harness.state().activity,
        Activity::Rendering,
        "a change starts a render"
    );
    step_until(&mut harness, "the second render", |a| {
        a.activity == Activity::Done
    });
    assert_eq!(harness.state().spp_done, 8);
    assert!(
        harness.state().reference_cached,
        "the reference came from the cache"
    );
    harness.get_by_label_contains("reference: from the cache");
}

#[test]
fn a_missing_scene_shows_its_error_in_the_window() {
    let cache = tempfile::tempdir().expect("temp dir");
    let mut harness = harness(settings("no-such-scene.toml"), cache.path());
    step_until(&mut harness, "the error", |a| a.error.is_some());
    harness.get_by_label_contains("no-such-scene.toml");
    assert!(harness.state().render.is_none());
    // Settings that cannot render say why without asking the worker.
    harness.state_mut().settings.scene = scenes().join("01-billboard-motion.toml");
    harness.state_mut().settings.spp = 16;
    harness.step();
    harness.get_by_label_contains("spp 16 must be at least 1 and below the reference's 16");
}

#[test]
fn equal_images_give_an_all_zero_heatmap() {
    let image = Image::new(
        8,
        6,
        (0..48).map(|i| [i as f32 / 48.0, 0.5, 0.25]).collect(),
    );
    let w = weights::csf_weights(weights::DEFAULT_PPD, weights::DEFAULT_F0);
    let (heatmap, errors, flip) =
        worker::measure(&image, &image, &w, ColourMode::Rgb, true).expect("measure");
    assert!(heatmap.data.iter().all(|&v| v == 0.0), "{:?}", heatmap.data);
    assert_eq!(errors.bpmse, 0.0);
    assert!(flip.expect("flip map").iter().all(|&v| v == 0.0));
    let mut other = image.clone();
    other.pixels[20] = [1.0, 0.0, 0.0];
    let (heatmap, errors, _) =
        worker::measure(&image, &other, &w, ColourMode::Rgb, false).expect("measure");
    assert!(
        errors.bpmse > 0.0 && heatmap.data[20] > 0.0,
        "a changed pixel shows"
    );
}

/// The main layout, drawn by lavapipe and compared with `tests/snapshots/layout-error.png`
/// (egui_kittest's tolerance). After an intended change of the layout, update it with
/// `UPDATE_SNAPSHOTS=1 cargo test -p strata-viewer --test ui` and look at the new image.
#[test]
fn the_layout_matches_its_snapshot() {
    let cache = tempfile::tempdir().expect("temp dir");
    let mut s = settings("01-billboard-motion.toml");
    // A relative path, so the error text is the same on every machine.
    s.scene = PathBuf::from("no-such-scene.toml");
    let mut harness = harness(s, cache.path());
    step_until(&mut harness, "the error", |a| a.error.is_some());
    harness.run_steps(2);
    harness.snapshot("layout-error");
}
