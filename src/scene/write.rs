//! Scene → JSON. Writes exactly the fields the document had, so load → save → load is identity.

use super::*;
use serde_json::json;

fn v3(v: DVec3) -> Value {
    json!([v.x, v.y, v.z])
}

/// Serialises a scene as pretty-printed JSON text.
pub fn to_json_string(scene: &Scene) -> String {
    stacker::grow(256 << 20, || {
        let v = to_json_value(scene);
        let s = serde_json::to_string_pretty(&v).unwrap_or_default();
        drop(v);
        s + "\n"
    })
}

/// Serialises a scene as minified JSON (the copy a PNG carries: pretty-printed, a 1,000-deep
/// scene's indentation alone made 60 MB).
pub fn to_json_compact(scene: &Scene) -> String {
    stacker::grow(256 << 20, || {
        let v = to_json_value(scene);
        let s = serde_json::to_string(&v).unwrap_or_default();
        drop(v);
        s
    })
}

/// Serialises a scene as a JSON value (recursion depth = node depth: call on a large stack).
pub fn to_json_value(scene: &Scene) -> Value {
    let mut m = Map::new();
    m.insert("format".into(), json!("zeno-scene"));
    m.insert("version".into(), json!(1));
    let c = &scene.camera;
    let mut cam = Map::new();
    cam.insert("eye".into(), v3(c.eye));
    cam.insert("target".into(), v3(c.target));
    cam.insert("up".into(), v3(c.up));
    if let Some(f) = c.fov_y {
        cam.insert("fov_y".into(), json!(f));
    }
    m.insert("camera".into(), Value::Object(cam));
    if let Some(b) = scene.background {
        m.insert("background".into(), v3(b));
    }
    if let Some(lights) = &scene.lights {
        m.insert(
            "lights".into(),
            Value::Array(lights.iter().map(light).collect()),
        );
    }
    let r = &scene.render;
    if r.present {
        let mut rm = Map::new();
        put(&mut rm, "width", r.width.map(|x| json!(x)));
        put(&mut rm, "height", r.height.map(|x| json!(x)));
        put(&mut rm, "max_steps", r.max_steps.map(|x| json!(x)));
        put(&mut rm, "max_distance", r.max_distance.map(|x| json!(x)));
        put(&mut rm, "epsilon", r.epsilon.map(|x| json!(x)));
        m.insert("render".into(), Value::Object(rm));
    }
    m.insert("root".into(), node(&scene.root));
    if let Some(e) = &scene.extra {
        m.insert("extra".into(), Value::Object(e.clone()));
    }
    Value::Object(m)
}

fn put(m: &mut Map<String, Value>, key: &str, v: Option<Value>) {
    if let Some(v) = v {
        m.insert(key.into(), v);
    }
}

fn light(l: &Light) -> Value {
    let mut m = Map::new();
    match l.kind {
        LightKind::Directional { direction } => {
            m.insert("type".into(), json!("directional"));
            m.insert("direction".into(), v3(direction));
        }
        LightKind::Point { position } => {
            m.insert("type".into(), json!("point"));
            m.insert("position".into(), v3(position));
        }
    }
    put(&mut m, "color", l.color.map(v3));
    put(&mut m, "intensity", l.intensity.map(|x| json!(x)));
    put(
        &mut m,
        "shadow_softness",
        l.shadow_softness.map(|x| json!(x)),
    );
    Value::Object(m)
}

/// A node as JSON (recursion depth = node depth).
pub(super) fn node(n: &Node) -> Value {
    stacker::maybe_grow(64 * 1024, 16 << 20, || node_inner(n))
}

fn node_inner(n: &Node) -> Value {
    let mut m = Map::new();
    m.insert("type".into(), json!(n.type_name()));
    put(&mut m, "name", n.name.as_ref().map(|s| json!(s)));
    put(&mut m, "color", n.color.map(v3));
    n.kind.write_fields(&mut m);
    put(&mut m, "extra", n.extra.clone().map(Value::Object));
    Value::Object(m)
}
