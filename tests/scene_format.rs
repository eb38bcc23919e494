//! SCENE_FORMAT.md as a contract: every validation rule names the JSON path it broke, documents
//! round-trip exactly, and documents nested as deep as the format allows load without overflow.

use serde_json::{Value, json};
use zeno::scene::random::{Ids, random_tree};
use zeno::scene::{self, MAX_DEPTH, Scene, from_json_str, to_json_string};
use zeno::util::SplitMix64;

fn base() -> Value {
    json!({
        "format": "zeno-scene",
        "version": 1,
        "camera": { "eye": [0, 1.5, 6], "target": [0, 0, 0], "up": [0, 1, 0], "fov_y": 40 },
        "background": [0.05, 0.06, 0.08],
        "lights": [ { "type": "directional", "direction": [-0.4, -1, -0.3], "color": [1, 1, 1], "intensity": 1.0 } ],
        "render": { "width": 64, "height": 48, "max_steps": 512, "max_distance": 100, "epsilon": 1e-3 },
        "root": { "type": "union", "children": [ { "type": "sphere", "radius": 1 }, { "type": "sphere", "radius": 0.5 } ] }
    })
}

/// Loads `doc` and returns the first error's "path: rule" text.
fn errors_of(doc: &Value) -> Vec<String> {
    match from_json_str(&doc.to_string(), "test.json") {
        Ok(_) => vec![],
        Err(e) => e
            .errors
            .iter()
            .map(|e| format!("{}: {}", e.path, e.rule))
            .collect(),
    }
}

fn set(doc: &mut Value, pointer: &str, v: Value) {
    let (parent, key) = pointer.rsplit_once('/').unwrap();
    let target = doc
        .pointer_mut(parent)
        .unwrap_or_else(|| panic!("no {parent}"));
    match target {
        Value::Object(m) => {
            m.insert(key.to_string(), v);
        }
        Value::Array(a) => a[key.parse::<usize>().unwrap()] = v,
        _ => panic!("{parent} is not a container"),
    }
}

fn remove(doc: &mut Value, pointer: &str) {
    let (parent, key) = pointer.rsplit_once('/').unwrap();
    doc.pointer_mut(parent)
        .unwrap()
        .as_object_mut()
        .unwrap()
        .remove(key);
}

/// A node placed as the root's second child.
fn with_node(node: Value) -> Value {
    let mut d = base();
    set(&mut d, "/root/children/1", node);
    d
}

#[track_caller]
fn expect(doc: Value, path: &str, rule_words: &str) {
    let errs = errors_of(&doc);
    assert!(
        errs.iter()
            .any(|e| e.starts_with(&format!("{path}: ")) && e.contains(rule_words)),
        "expected an error at `{path}` mentioning `{rule_words}`, got {errs:?}"
    );
}

#[test]
fn the_base_document_is_valid() {
    assert_eq!(errors_of(&base()), Vec::<String>::new());
}

#[test]
fn document_rules_name_their_paths() {
    let cases: Vec<(&str, Option<Value>, &str, &str)> = vec![
        ("/format", Some(json!("zeno")), "format", "zeno-scene"),
        ("/version", Some(json!(2)), "version", "version 1"),
        ("/camera", None, "camera", "required"),
        (
            "/camera/eye",
            Some(json!([0, 0])),
            "camera.eye",
            "3 numbers",
        ),
        ("/camera/eye/1", Some(json!("a")), "camera.eye[1]", "number"),
        (
            "/camera/target",
            Some(json!([0, 1.5, 6])),
            "camera.target",
            "differ",
        ),
        (
            "/camera/up",
            Some(json!([0, -1.5, -6])),
            "camera.up",
            "parallel",
        ),
        (
            "/camera/up",
            Some(json!([0, 0, 0])),
            "camera.up",
            "non-zero",
        ),
        (
            "/camera/fov_y",
            Some(json!(180)),
            "camera.fov_y",
            "(0, 180)",
        ),
        ("/camera/fov_y", Some(json!(0)), "camera.fov_y", "(0, 180)"),
        (
            "/camera/zoom",
            Some(json!(1)),
            "camera.zoom",
            "unknown field",
        ),
        (
            "/background",
            Some(json!([2, 0, 0])),
            "background[0]",
            "[0, 1]",
        ),
        (
            "/background",
            Some(json!([0, 0])),
            "background",
            "3 numbers",
        ),
        ("/lights", Some(json!({})), "lights", "list"),
        (
            "/lights/0/type",
            Some(json!("spot")),
            "lights[0].type",
            "directional",
        ),
        (
            "/lights/0/direction",
            Some(json!([0, 0, 0])),
            "lights[0].direction",
            "non-zero",
        ),
        (
            "/lights/0/direction",
            None,
            "lights[0].direction",
            "required",
        ),
        (
            "/lights/0/intensity",
            Some(json!(-1)),
            "lights[0].intensity",
            ">= 0",
        ),
        (
            "/lights/0/shadow_softness",
            Some(json!(-0.5)),
            "lights[0].shadow_softness",
            ">= 0",
        ),
        (
            "/lights/0/color",
            Some(json!([1, 1, 1.5])),
            "lights[0].color[2]",
            "[0, 1]",
        ),
        (
            "/lights/0/position",
            Some(json!([0, 1, 0])),
            "lights[0].position",
            "unknown field",
        ),
        ("/render/width", Some(json!(0)), "render.width", "integer"),
        (
            "/render/width",
            Some(json!(100000)),
            "render.width",
            "integer",
        ),
        (
            "/render/height",
            Some(json!(1.5)),
            "render.height",
            "integer",
        ),
        (
            "/render/max_steps",
            Some(json!(0)),
            "render.max_steps",
            "integer",
        ),
        (
            "/render/max_distance",
            Some(json!(0)),
            "render.max_distance",
            "> 0",
        ),
        (
            "/render/epsilon",
            Some(json!(0)),
            "render.epsilon",
            "(0, 1]",
        ),
        (
            "/render/samples",
            Some(json!(4)),
            "render.samples",
            "unknown field",
        ),
        ("/camra", Some(json!({})), "camra", "unknown field"),
        ("/root", None, "root", "required"),
        ("/root", Some(json!([])), "root", "object"),
        (
            "/root/type",
            Some(json!("blob")),
            "root.type",
            "unknown node type",
        ),
        ("/root/type", None, "root.type", "required"),
        (
            "/root/children",
            Some(json!([])),
            "root.children",
            "non-empty",
        ),
        ("/root/children", Some(json!({})), "root.children", "list"),
        (
            "/root/children/0/radius",
            Some(json!(0)),
            "root.children[0].radius",
            "> 0",
        ),
        (
            "/root/children/1/radius",
            Some(json!("1")),
            "root.children[1].radius",
            "number",
        ),
        (
            "/root/children/1/radiu",
            Some(json!(1)),
            "root.children[1].radiu",
            "unknown field",
        ),
        (
            "/root/children/1/name",
            Some(json!(5)),
            "root.children[1].name",
            "string",
        ),
        (
            "/root/children/1/color",
            Some(json!([1, 2, 3])),
            "root.children[1].color[1]",
            "[0, 1]",
        ),
        (
            "/root/children/1/extra",
            Some(json!(5)),
            "root.children[1].extra",
            "object",
        ),
    ];
    for (pointer, value, path, words) in cases {
        let mut d = base();
        match value {
            Some(v) => set(&mut d, pointer, v),
            None => remove(&mut d, pointer),
        }
        expect(d, path, words);
    }
}

#[test]
fn node_rules_name_their_paths() {
    let p = "root.children[1]";
    let cases: Vec<(Value, String, &str)> = vec![
        (
            json!({"type": "sphere", "radius": -1}),
            format!("{p}.radius"),
            "> 0",
        ),
        (json!({"type": "sphere"}), format!("{p}.radius"), "required"),
        (
            json!({"type": "plane", "normal": [0, 0, 0], "offset": 0}),
            format!("{p}.normal"),
            "non-zero",
        ),
        (
            json!({"type": "plane", "normal": [0, 1, 0]}),
            format!("{p}.offset"),
            "required",
        ),
        (
            json!({"type": "box", "half_extents": [1, 0, 1]}),
            format!("{p}.half_extents[1]"),
            "> 0",
        ),
        (
            json!({"type": "box", "half_extents": [1, 0.2, 1], "rounding": 0.3}),
            format!("{p}.rounding"),
            "smallest half extent",
        ),
        (
            json!({"type": "box", "half_extents": [1, 1, 1], "rounding": -0.1}),
            format!("{p}.rounding"),
            ">= 0",
        ),
        (
            json!({"type": "cylinder", "radius": 1, "half_height": 0}),
            format!("{p}.half_height"),
            "> 0",
        ),
        (
            json!({"type": "cone", "angle": 90}),
            format!("{p}.angle"),
            "(0, 90)",
        ),
        (
            json!({"type": "cone", "angle": 30, "height": -1}),
            format!("{p}.height"),
            "> 0",
        ),
        (
            json!({"type": "torus", "major_radius": 1, "minor_radius": 0}),
            format!("{p}.minor_radius"),
            "> 0",
        ),
        (
            json!({"type": "capsule", "a": [0, 0], "b": [0, 1, 0], "radius": 1}),
            format!("{p}.a"),
            "3 numbers",
        ),
        (
            json!({"type": "capsule", "radius": 0}),
            format!("{p}.radius"),
            "> 0",
        ),
        (
            json!({"type": "ellipsoid", "radii": [1, 1, -1]}),
            format!("{p}.radii[2]"),
            "> 0",
        ),
        (
            json!({"type": "superquadric", "radii": [1, 1, 1], "p": 0, "q": 2}),
            format!("{p}.p"),
            "> 0",
        ),
        (
            json!({"type": "superquadric", "radii": [1, 1, 1], "p": 2}),
            format!("{p}.q"),
            "required",
        ),
        (
            json!({"type": "bezier_tube", "points": [[0,0,0],[1,0,0],[1,1,0],[0,1,0],[0,2,0]], "radius": 0.1}),
            format!("{p}.points"),
            "3n+1",
        ),
        (
            json!({"type": "bezier_tube", "points": [[0,0,0],[1,0,0],[1,"x",0],[0,1,0]], "radius": 0.1}),
            format!("{p}.points[2][1]"),
            "number",
        ),
        (
            json!({"type": "bezier_tube", "points": [[0,0,0],[1,0,0],[1,1,0],[0,1,0]], "radius": 0}),
            format!("{p}.radius"),
            "> 0",
        ),
        (
            json!({"type": "soft_objects", "threshold": 0, "keys": [{"center": [0,0,0], "radius": 1, "weight": 1}]}),
            format!("{p}.threshold"),
            "> 0",
        ),
        (
            json!({"type": "soft_objects", "threshold": 0.5, "keys": []}),
            format!("{p}.keys"),
            "non-empty",
        ),
        (
            json!({"type": "soft_objects", "threshold": 0.5, "keys": [{"center": [0,0,0], "radius": 0, "weight": 1}]}),
            format!("{p}.keys[0].radius"),
            "> 0",
        ),
        (
            json!({"type": "soft_objects", "threshold": 0.5, "keys": [{"center": [0,0,0], "radius": 1, "weight": 0}]}),
            format!("{p}.keys[0].weight"),
            "non-zero",
        ),
        (
            json!({"type": "soft_objects", "threshold": 0.5, "keys": [{"center": [0,0,0], "radius": 1, "weight": 1, "w": 2}]}),
            format!("{p}.keys[0].w"),
            "unknown field",
        ),
        (
            json!({"type": "soft_objects", "threshold": 0.5, "falloff": "gauss", "keys": [{"center": [0,0,0], "radius": 1, "weight": 1}]}),
            format!("{p}.falloff"),
            "\"cubic\"",
        ),
        (
            json!({"type": "intersection", "children": []}),
            format!("{p}.children"),
            "non-empty",
        ),
        (
            json!({"type": "difference"}),
            format!("{p}.children"),
            "required",
        ),
        (
            json!({"type": "complement", "child": [{"type": "sphere", "radius": 1}]}),
            format!("{p}.child"),
            "one node",
        ),
        (
            json!({"type": "complement", "child": {"type": "sphere", "radius": 0}}),
            format!("{p}.child.radius"),
            "> 0",
        ),
        (
            json!({"type": "blend", "radius": 0, "children": [{"type": "sphere", "radius": 1}]}),
            format!("{p}.radius"),
            "> 0",
        ),
        (
            json!({"type": "blend", "radius": 1, "mode": "cubic", "children": [{"type": "sphere", "radius": 1}]}),
            format!("{p}.mode"),
            "\"polynomial\"",
        ),
        (
            json!({"type": "blend", "radius": 1, "degree": 0.5, "children": [{"type": "sphere", "radius": 1}]}),
            format!("{p}.degree"),
            ">= 1",
        ),
        (
            json!({"type": "blend", "radius": 1, "op": "xor", "children": [{"type": "sphere", "radius": 1}]}),
            format!("{p}.op"),
            "\"union\"",
        ),
        (
            json!({"type": "offset", "child": {"type": "sphere", "radius": 1}}),
            format!("{p}.distance"),
            "required",
        ),
        (
            json!({"type": "shell", "thickness": 0, "child": {"type": "sphere", "radius": 1}}),
            format!("{p}.thickness"),
            "> 0",
        ),
        (
            json!({"type": "transform", "scale": 0, "child": {"type": "sphere", "radius": 1}}),
            format!("{p}.scale"),
            "> 0",
        ),
        (
            json!({"type": "transform", "rotate": [1], "child": {"type": "sphere", "radius": 1}}),
            format!("{p}.rotate"),
            "3 numbers",
        ),
        (
            json!({"type": "transform", "translate": [0, 0, 0]}),
            format!("{p}.child"),
            "required",
        ),
        (
            json!({"type": "linear", "matrix": [[1,0,0],[0,1,0],[1,1,0]], "child": {"type": "sphere", "radius": 1}}),
            format!("{p}.matrix"),
            "invertible",
        ),
        (
            json!({"type": "linear", "matrix": [[1,0,0],[0,1,0]], "child": {"type": "sphere", "radius": 1}}),
            format!("{p}.matrix"),
            "3 rows",
        ),
        (
            json!({"type": "taper", "axis": "w", "start_scale": 1, "end_scale": 1, "length": 1, "child": {"type": "sphere", "radius": 1}}),
            format!("{p}.axis"),
            "\"x\"",
        ),
        (
            json!({"type": "taper", "axis": "y", "start_scale": 0, "end_scale": 1, "length": 1, "child": {"type": "sphere", "radius": 1}}),
            format!("{p}.start_scale"),
            "> 0",
        ),
        (
            json!({"type": "taper", "axis": "y", "start_scale": 1, "end_scale": 1, "length": 0, "child": {"type": "sphere", "radius": 1}}),
            format!("{p}.length"),
            "> 0",
        ),
        (
            json!({"type": "twist", "rate": 10, "bound_radius": 0, "child": {"type": "sphere", "radius": 1}}),
            format!("{p}.bound_radius"),
            "> 0",
        ),
        (
            json!({"type": "bend", "child": {"type": "sphere", "radius": 1}}),
            format!("{p}.rate"),
            "required",
        ),
        (
            json!({"type": "repeat", "period": [-1, 0, 0], "child": {"type": "sphere", "radius": 1}}),
            format!("{p}.period[0]"),
            ">= 0",
        ),
        (
            json!({"type": "repeat", "period": [2, 0, 0], "count": 0, "child": {"type": "sphere", "radius": 1}}),
            format!("{p}.count"),
            "integer",
        ),
        (
            json!({"type": "repeat", "period": [2, 0, 0], "count": [1, 2], "child": {"type": "sphere", "radius": 1}}),
            format!("{p}.count"),
            "3 integers",
        ),
        (
            json!({"type": "mirror", "axes": ["x", "x"], "child": {"type": "sphere", "radius": 1}}),
            format!("{p}.axes[1]"),
            "once",
        ),
        (
            json!({"type": "mirror", "axes": ["w"], "child": {"type": "sphere", "radius": 1}}),
            format!("{p}.axes[0]"),
            "\"x\"",
        ),
        (
            json!({"type": "displace", "amplitude": 0.1, "frequency": 0, "child": {"type": "sphere", "radius": 1}}),
            format!("{p}.frequency"),
            "> 0",
        ),
        (
            json!({"type": "displace", "amplitude": 0.1, "frequency": 1, "octaves": 0, "child": {"type": "sphere", "radius": 1}}),
            format!("{p}.octaves"),
            "integer",
        ),
        (
            json!({"type": "displace", "amplitude": 0.1, "frequency": 1, "octaves": 1000, "child": {"type": "sphere", "radius": 1}}),
            format!("{p}.octaves"),
            "integer",
        ),
        (
            json!({"type": "displace", "amplitude": 0.1, "frequency": 1, "beta": 3, "child": {"type": "sphere", "radius": 1}}),
            format!("{p}.beta"),
            "1 or 2",
        ),
        (
            json!({"type": "displace", "amplitude": 0.1, "frequency": 1, "seed": 1.5, "child": {"type": "sphere", "radius": 1}}),
            format!("{p}.seed"),
            "integer",
        ),
        (
            json!({"type": "displace", "amplitude": 0.1, "frequency": 1, "child": {"type": "twist", "rate": 1, "bound_radius": 1, "child": {"type": "cube"}}}),
            format!("{p}.child.child.type"),
            "unknown node type",
        ),
    ];
    for (node, path, words) in cases {
        expect(with_node(node), &path, words);
    }
}

#[test]
fn every_error_is_reported_with_the_file_name() {
    let mut d = base();
    set(&mut d, "/camera/fov_y", json!(200));
    set(&mut d, "/root/children/0/radius", json!(-2));
    let err = from_json_str(&d.to_string(), "scenes/broken.json").unwrap_err();
    let text = err.to_string();
    assert_eq!(err.errors.len(), 2, "{text}");
    for line in text.lines() {
        assert!(line.starts_with("scenes/broken.json: "), "{line}");
    }
    assert!(text.contains("camera.fov_y") && text.contains("root.children[0].radius"));
}

#[test]
fn malformed_json_is_refused_cleanly() {
    for text in [
        "",
        "{",
        "[1, 2",
        "{\"format\": }",
        "null",
        "42",
        "{\"a\": 1e999}",
    ] {
        // Whole-document errors name the file and the rule: there is no JSON path to name.
        let err = from_json_str(text, "bad.json").unwrap_err();
        let m = err.to_string();
        assert!(
            m.starts_with("bad.json: ") && !m.contains('$'),
            "{text:?}: {err}"
        );
    }
}

fn assert_round_trip(scene: &Scene, what: &str) {
    let text = to_json_string(scene);
    let again = from_json_str(&text, what).unwrap_or_else(|e| panic!("{what}: {e}"));
    assert_eq!(&again, scene, "{what}: load(save(s)) != s");
    assert_eq!(to_json_string(&again), text, "{what}: save is not stable");
}

#[test]
fn asset_scenes_round_trip_exactly() {
    let dir = concat!(env!("CARGO_MANIFEST_DIR"), "/assets/scenes");
    let mut n = 0;
    for entry in std::fs::read_dir(dir).unwrap() {
        let path = entry.unwrap().path();
        let scene = scene::load_file(&path).unwrap_or_else(|e| panic!("{e}"));
        assert_round_trip(&scene, &path.display().to_string());
        n += 1;
    }
    assert!(n >= 10, "only {n} asset scenes");
}

#[test]
fn random_trees_round_trip_exactly() {
    let mut rng = SplitMix64::new(99);
    for i in 0..200 {
        let mut s = scene::default_scene();
        s.root = random_tree(1 + i % 60, &mut rng, &mut Ids(0));
        // Ids are assigned in preorder on load: renumber by loading once.
        let s = from_json_str(&to_json_string(&s), "random").unwrap_or_else(|e| panic!("{e}"));
        assert_round_trip(&s, &format!("random tree {i}"));
    }
}

#[test]
fn the_builtin_default_scene_is_the_asset() {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/assets/scenes/default.json");
    let asset = scene::load_file(std::path::Path::new(path)).unwrap();
    assert_eq!(asset, scene::default_scene());
}

fn nested(depth: usize) -> String {
    let mut s = String::from("{\"type\": \"sphere\", \"radius\": 0.5}");
    for i in 1..depth {
        s = format!(
            "{{\"type\": \"blend\", \"radius\": 0.03, \"children\": [{s}, {{\"type\": \"transform\", \"translate\": [{}, 0, 0], \"child\": {{\"type\": \"sphere\", \"radius\": 0.5}}}}]}}",
            i as f64 * 0.01
        );
    }
    format!(
        "{{\"format\": \"zeno-scene\", \"version\": 1, \"camera\": {{\"eye\": [0, 0, 9], \"target\": [0, 0, 0], \"up\": [0, 1, 0]}}, \"root\": {s}}}"
    )
}

#[test]
fn deep_documents_load_compile_and_drop_without_overflow() {
    // Run on a small stack, as a GUI or test thread would have.
    std::thread::Builder::new()
        .stack_size(512 * 1024)
        .spawn(|| {
            // nested(n) nests n + 1 deep: exactly the limit.
            let n = MAX_DEPTH - 1;
            let scene = from_json_str(&nested(n), "deep.json")
                .map_err(|e| e.errors[0].rule.clone())
                .unwrap();
            assert_eq!(scene.root.count(), 3 * n - 2);
            let prog = zeno::compile::compile(&scene.root, 100.0);
            assert_eq!(prog.nodes.len(), 3 * n - 2);
            let v = zeno::eval::Evaluator::new(&prog).eval(glam::DVec3::new(0.0, 0.0, 5.0));
            assert!(v.is_finite());
            let text = to_json_string(&scene);
            let again = from_json_str(&text, "deep.json")
                .map_err(|e| e.errors[0].rule.clone())
                .unwrap();
            assert!(again == scene, "deep document does not round-trip");
        })
        .unwrap()
        .join()
        .unwrap();
}

#[test]
fn documents_deeper_than_the_limit_are_refused_with_a_path() {
    let err = from_json_str(&nested(MAX_DEPTH), "deeper.json").unwrap_err();
    let e = &err.errors[0];
    assert!(e.rule.contains("nest at most"), "{}", e.rule);
    assert!(e.path.starts_with("root.children[0]"), "{}", &e.path[..40]);
    assert!(
        e.path.ends_with("children[1].child"),
        "{}",
        &e.path[e.path.len() - 40..]
    );
}

#[test]
fn peer_benchmark_scenes_load() {
    // The peer scenes live beside the repository (../shared/bench); CI has them too.
    let dir = concat!(env!("CARGO_MANIFEST_DIR"), "/../shared/bench");
    let Ok(entries) = std::fs::read_dir(dir) else {
        assert!(
            std::env::var_os("CI").is_none(),
            "CI must provide ../shared/bench"
        );
        return;
    };
    for entry in entries {
        let path = entry.unwrap().path();
        if path.extension().is_some_and(|e| e == "json") {
            let s = std::thread::Builder::new()
                .stack_size(512 * 1024)
                .spawn(move || scene::load_file(&path).map(|s| s.root.count()))
                .unwrap()
                .join()
                .unwrap();
            assert!(s.unwrap() >= 1);
        }
    }
}

/// Pretty-printed documents (saves, autosaves, the clipboard) indent at most
/// `INDENT_LEVELS` deep: a scene of shallow nesting comes out as serde_json's pretty text
/// byte for byte, and one nested 1,000 blends deep like the molecule stays within 8 times its
/// compact size (the molecule: 1.2 MB, where its full indentation made 60 MB) and reads back
/// the same.
#[test]
fn pretty_documents_indent_a_bounded_depth() {
    let shallow = base();
    assert_eq!(
        scene::pretty(&shallow),
        serde_json::to_string_pretty(&shallow).expect("serialises")
    );
    // The molecule's shape: blends nested 1,000 deep.
    let mut node = json!({"type": "sphere", "radius": 0.1});
    for i in 0..1000 {
        let sphere = json!({"type": "sphere", "radius": 0.1 + i as f64 * 1e-3});
        node = json!({"type": "blend", "radius": 0.02, "children": [node, sphere]});
    }
    let mut deep = base();
    deep["root"] = node;
    let (pretty, compact) = (scene::pretty(&deep), serde_json::to_string(&deep).unwrap());
    let widest = pretty.lines().map(|l| l.len() - l.trim_start().len()).max();
    assert_eq!(widest, Some(2 * scene::INDENT_LEVELS));
    assert!(
        pretty.len() < 8 * compact.len(),
        "{} vs {}",
        pretty.len(),
        compact.len()
    );
    assert_eq!(zeno::scene::json_value(&pretty).expect("reads back"), deep);
}
