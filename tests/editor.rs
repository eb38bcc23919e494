//! The editor driven through egui_kittest: the real `App` state, rendered through wgpu (on
//! lavapipe in CI). Without an adapter these tests fail when `CI` is set and are skipped
//! otherwise, like the other GPU tests.

use eframe::egui;
use egui_kittest::Harness;
use serde_json::json;
use zeno::scene::default_scene;
use zeno::ui::App;
use zeno::ui::document::{Document, Step};

/// The editor on `scene` in a `size` window, with `setup` applied to the new app; `None`
/// (after failing under CI) without an adapter.
fn harness_on(
    scene: zeno::scene::Scene,
    size: egui::Vec2,
    setup: impl FnOnce(&mut App),
) -> Option<Harness<'static, App>> {
    if zeno::gpu::GpuContext::headless().is_err() {
        assert!(
            std::env::var_os("CI").is_none(),
            "CI is set but no GPU adapter was found"
        );
        eprintln!("no GPU adapter: editor tests skipped");
        return None;
    }
    let h = Harness::builder()
        .with_size(size)
        .wgpu()
        .build_eframe(|cc| {
            let mut app = App::new(cc, Document::new(scene));
            setup(&mut app);
            app
        });
    Some(h)
}

/// The editor on the built-in default scene.
fn harness() -> Option<Harness<'static, App>> {
    harness_on(default_scene(), egui::vec2(1100.0, 700.0), |_| {})
}

fn sphere_scene() -> zeno::scene::Scene {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/assets/scenes/sphere.json");
    zeno::scene::load_file(std::path::Path::new(path)).unwrap()
}

#[test]
fn the_viewport_renders_and_edits_rebuild_only_on_structure() {
    let Some(mut h) = harness() else { return };
    // Paint callbacks run when the harness renders through wgpu.
    let frame = |h: &mut Harness<'static, App>, n: usize| {
        for _ in 0..n {
            h.run_steps(1);
            h.render().expect("wgpu render");
        }
    };
    frame(&mut h, 4);
    let s = h.state().preview_status();
    assert!(s.error.is_none(), "{:?}", s.error);
    assert_eq!(s.builds, 1, "the default scene's pipeline");
    assert!(
        s.progress.level > 0 || s.progress.next_tile > 0,
        "the preview made progress"
    );

    // A value edit: new parameters, same pipeline.
    let app = h.state_mut();
    app.selected = vec![];
    let root = app.doc.root().clone();
    let first = match root.get("children") {
        Some(_) => vec![Step::Children(0)],
        None => vec![],
    };
    let field = app
        .doc
        .node(&first)
        .and_then(|n| n.as_object())
        .and_then(|m| {
            m.iter()
                .find(|(_, v)| v.is_number())
                .map(|(k, _)| k.clone())
        });
    if let Some(f) = field {
        let v = app.doc.node(&first).unwrap()[&f].as_f64().unwrap();
        app.doc.set_field(&first, &f, Some(json!(v * 1.01)), None);
    }
    frame(&mut h, 3);
    assert_eq!(
        h.state().preview_status().builds,
        1,
        "value edits keep the pipeline"
    );

    // A structural edit: a new node kind means a new shader.
    let p = h.state_mut().doc.add(&[], "torus").expect("added");
    frame(&mut h, 3);
    let s = h.state().preview_status();
    assert_eq!(s.builds, 2, "structural edits rebuild");
    assert!(s.error.is_none());
    assert_eq!(h.state().doc.node(&p).unwrap()["type"], "torus");

    // Undo and redo (Ctrl+Z, Ctrl+Shift+Z).
    h.key_press_modifiers(egui::Modifiers::COMMAND, egui::Key::Z);
    h.run_steps(2);
    assert!(h.state().doc.node(&p).is_none_or(|n| n["type"] != "torus"));
    h.key_press_modifiers(
        egui::Modifiers::COMMAND | egui::Modifiers::SHIFT,
        egui::Key::Z,
    );
    h.run_steps(2);
    assert_eq!(h.state().doc.node(&p).unwrap()["type"], "torus");
}

#[test]
fn wrap_unwrap_and_save_reopen() {
    let Some(mut h) = harness() else { return };
    h.run_steps(2);
    let app = h.state_mut();
    assert!(app.doc.wrap(&[], "transform"));
    assert_eq!(app.doc.root()["type"], "transform");
    app.doc.unwrap(&[]).unwrap();
    assert_ne!(app.doc.root()["type"], "transform");
    let dir = std::env::temp_dir().join(format!("zeno-editor-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("saved.json");
    app.doc.save(&path).unwrap();
    let again = Document::open(&path).unwrap();
    assert_eq!(again.value(), app.doc.value());
    assert_eq!(again.scene(), app.doc.scene());
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn clicking_the_viewport_selects_the_node_under_the_cursor() {
    let Some(mut h) = harness() else { return };
    h.run_steps(2);
    let (rect, size) = h.state().viewport_rect.expect("the viewport was laid out");
    // The default scene's sculpture stands in the middle of the view.
    let centre = rect.center();
    let local = (centre - rect.min) * (size[0] as f32 / rect.width());
    let expected = h
        .state()
        .pick(local.x as u32, local.y as u32, size[0], size[1])
        .expect("the view's centre hits the scene");
    let node = h.state().doc.node(&expected).unwrap().clone();
    assert!(
        node.get("child").is_none() && node.get("children").is_none(),
        "a leaf is picked"
    );
    h.state_mut().selected = vec![];
    h.hover_at(centre);
    h.run_steps(1);
    for pressed in [true, false] {
        h.event(egui::Event::PointerButton {
            pos: centre,
            button: egui::PointerButton::Primary,
            pressed,
            modifiers: egui::Modifiers::NONE,
        });
    }
    h.run_steps(2);
    assert_eq!(
        h.state().selected,
        expected,
        "the click selected the picked node"
    );
    assert_eq!(h.state().doc.node(&expected).unwrap()["type"], node["type"]);
}

/// The whole window on the sphere scene once the progressive preview has converged (64
/// jittered samples: the image no longer depends on frame timing), against
/// `tests/snapshots/editor-sphere.png` (`UPDATE_SNAPSHOTS=1` rewrites it).
#[test]
fn the_converged_editor_matches_its_snapshot() {
    let Some(mut h) = harness_on(sphere_scene(), egui::vec2(900.0, 520.0), |app| {
        app.prefs.timings = false;
    }) else {
        return;
    };
    for _ in 0..4000 {
        h.run_steps(1);
        h.render().expect("wgpu render");
        if h.state().preview_status().progress.finished() {
            break;
        }
    }
    assert!(
        h.state().preview_status().progress.finished(),
        "the preview converges"
    );
    h.run_steps(1);
    // Lavapipe's f32 shading may differ in the last bit between CPUs (FMA or not): the
    // per-pixel colour tolerance absorbs that, and at most a handful of silhouette pixels,
    // where one of 64 samples may flip between hit and miss, may fail it.
    let options = egui_kittest::SnapshotOptions::new().max_failed_pixels(8);
    h.snapshot_options("editor-sphere", &options);
}

/// Editing a value through the inspector's real widget: click the radius, type, press Enter.
#[test]
fn typing_into_the_inspector_edits_the_document_in_one_undo_step() {
    use egui_kittest::kittest::Queryable;
    let Some(mut h) = harness_on(sphere_scene(), egui::vec2(900.0, 520.0), |_| {}) else {
        return;
    };
    h.run_steps(2);
    h.get_by_role_and_label(egui::accesskit::Role::SpinButton, "radius")
        .click();
    h.run_steps(2);
    h.key_press_modifiers(egui::Modifiers::COMMAND, egui::Key::A);
    h.event(egui::Event::Text("0.75".into()));
    h.key_press(egui::Key::Enter);
    h.run_steps(3);
    assert_eq!(h.state().doc.root()["radius"], 0.75);
    assert!(h.state().doc.problem.is_none());
    // The typed edit is one undo step.
    h.state_mut().doc.undo();
    h.run_steps(1);
    assert_eq!(h.state().doc.root()["radius"], 1.0);
}
