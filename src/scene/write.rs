//! Scene → JSON. Writes exactly the fields the document had, so load → save → load is identity.

use super::*;
use serde_json::json;

fn v3(v: DVec3) -> Value {
    json!([v.x, v.y, v.z])
}

/// Serialises a scene as pretty-printed JSON text (`pretty`).
pub fn to_json_string(scene: &Scene) -> String {
    stacker::grow(256 << 20, || {
        let v = to_json_value(scene);
        let s = pretty(&v);
        drop(v);
        s + "\n"
    })
}

/// Levels of nesting that pretty-printed JSON indents; deeper ones stay at this indent.
pub const INDENT_LEVELS: usize = 16;

/// `value` as serde_json's pretty-printed text, two spaces a level, but indented at most
/// [`INDENT_LEVELS`] deep: the molecule nests 1,000 blends, and its indentation alone made a
/// saved file (and each autosave, every 10 s of editing) 60 MB, 0.3-0.5 s on the window's
/// thread. Documents less deep come out byte for byte as `serde_json::to_string_pretty`'s.
pub fn pretty(value: &Value) -> String {
    use serde::Serialize;
    let mut out = Vec::new();
    let mut ser = serde_json::Serializer::with_formatter(&mut out, Capped::default());
    // Serialising recurses as deep as the document nests.
    let written = stacker::maybe_grow(32 << 20, 64 << 20, || value.serialize(&mut ser));
    match written {
        Ok(()) => String::from_utf8(out).unwrap_or_default(),
        Err(_) => String::new(),
    }
}

/// serde_json's pretty formatter, with the indent capped at [`INDENT_LEVELS`].
#[derive(Default)]
struct Capped {
    depth: usize,
    has_value: bool,
}

impl Capped {
    fn indent<W: ?Sized + std::io::Write>(&self, w: &mut W) -> std::io::Result<()> {
        (0..self.depth.min(INDENT_LEVELS)).try_for_each(|_| w.write_all(b"  "))
    }

    fn open<W: ?Sized + std::io::Write>(&mut self, w: &mut W, c: &[u8]) -> std::io::Result<()> {
        self.depth += 1;
        self.has_value = false;
        w.write_all(c)
    }

    fn close<W: ?Sized + std::io::Write>(&mut self, w: &mut W, c: &[u8]) -> std::io::Result<()> {
        self.depth -= 1;
        if self.has_value {
            w.write_all(b"\n")?;
            self.indent(w)?;
        }
        w.write_all(c)
    }

    fn item<W: ?Sized + std::io::Write>(&mut self, w: &mut W, first: bool) -> std::io::Result<()> {
        w.write_all(if first { b"\n" } else { b",\n" })?;
        self.indent(w)
    }
}

impl serde_json::ser::Formatter for Capped {
    fn begin_array<W: ?Sized + std::io::Write>(&mut self, w: &mut W) -> std::io::Result<()> {
        self.open(w, b"[")
    }
    fn end_array<W: ?Sized + std::io::Write>(&mut self, w: &mut W) -> std::io::Result<()> {
        self.close(w, b"]")
    }
    fn begin_array_value<W: ?Sized + std::io::Write>(
        &mut self,
        w: &mut W,
        first: bool,
    ) -> std::io::Result<()> {
        self.item(w, first)
    }
    fn end_array_value<W: ?Sized + std::io::Write>(&mut self, _: &mut W) -> std::io::Result<()> {
        self.has_value = true;
        Ok(())
    }
    fn begin_object<W: ?Sized + std::io::Write>(&mut self, w: &mut W) -> std::io::Result<()> {
        self.open(w, b"{")
    }
    fn end_object<W: ?Sized + std::io::Write>(&mut self, w: &mut W) -> std::io::Result<()> {
        self.close(w, b"}")
    }
    fn begin_object_key<W: ?Sized + std::io::Write>(
        &mut self,
        w: &mut W,
        first: bool,
    ) -> std::io::Result<()> {
        self.item(w, first)
    }
    fn begin_object_value<W: ?Sized + std::io::Write>(&mut self, w: &mut W) -> std::io::Result<()> {
        w.write_all(b": ")
    }
    fn end_object_value<W: ?Sized + std::io::Write>(&mut self, _: &mut W) -> std::io::Result<()> {
        self.has_value = true;
        Ok(())
    }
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
