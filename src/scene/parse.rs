//! Strict parsing of a scene document: every rule of `SCENE_FORMAT.md` is checked and every
//! violation is reported with its JSON path, so that a typo never silently changes a scene.

use super::*;
use std::fmt;
use std::path::Path;

/// Deepest node nesting accepted (the peer molecule scene nests 1000 blends).
pub const MAX_DEPTH: usize = 4096;
/// Most nodes accepted in one document.
pub const MAX_NODES: usize = 1_000_000;
/// Most control points of a Bezier tube and keys of a soft object.
pub(super) const MAX_LIST: usize = 100_000;

/// One broken rule, at one JSON path.
#[derive(Clone, Debug, PartialEq)]
pub struct SceneError {
    /// JSON path of the offending value, e.g. `root.children[2].radius` (`$` for the document).
    pub path: String,
    /// The rule that was broken, in words.
    pub rule: String,
}

/// Why a document could not be loaded: the file and every rule it breaks.
#[derive(Clone, Debug)]
pub struct LoadError {
    pub file: String,
    pub errors: Vec<SceneError>,
}

impl fmt::Display for LoadError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        for (i, e) in self.errors.iter().enumerate() {
            if i > 0 {
                writeln!(f)?;
            }
            // "$" is the whole document: there is no path to name.
            if e.path == "$" {
                write!(f, "{}: {}", self.file, e.rule)?;
            } else {
                write!(f, "{}: {}: {}", self.file, e.path, e.rule)?;
            }
        }
        Ok(())
    }
}

impl std::error::Error for LoadError {}

/// Reads and validates a scene file (JSON; `export::png::load_scene` also opens zeno's PNGs).
pub fn load_file(path: &Path) -> Result<Scene, LoadError> {
    let file = path.display().to_string();
    let text = std::fs::read(path).map_err(|e| LoadError {
        file: file.clone(),
        errors: vec![SceneError {
            path: "$".into(),
            rule: format!("cannot read file: {e}"),
        }],
    })?;
    let text = String::from_utf8(text).map_err(|_| LoadError {
        file: file.clone(),
        errors: vec![SceneError {
            path: "$".into(),
            rule: "a scene is UTF-8 text".into(),
        }],
    })?;
    from_json_str(&text, &file)
}

/// Parses and validates a scene document; `file` names it in error messages.
pub fn from_json_str(text: &str, file: &str) -> Result<Scene, LoadError> {
    // A large separate stack: the JSON reader, the converter and the drop of the JSON value all
    // recurse once per nesting level, and documents may nest MAX_DEPTH nodes.
    stacker::grow(256 << 20, || parse_document(text, file))
}

fn parse_document(text: &str, file: &str) -> Result<Scene, LoadError> {
    let fail = |path: &str, rule: String| LoadError {
        file: file.to_string(),
        errors: vec![SceneError {
            path: path.into(),
            rule,
        }],
    };
    let value = match json_value(text) {
        Ok(v) => v,
        Err(e) => return Err(fail("$", format!("invalid JSON: {e}"))),
    };
    let scene = from_value(&value, file);
    drop(value);
    scene
}

/// JSON text as a value, however deep it nests (no recursion limit, on a growing stack).
pub fn json_value(text: &str) -> Result<Value, serde_json::Error> {
    let mut de = serde_json::Deserializer::from_str(text);
    de.disable_recursion_limit();
    let de = serde_stacker::Deserializer::new(&mut de);
    serde::Deserialize::deserialize(de)
}

/// Validates a scene document already read as JSON (the editor's document is one); `file`
/// names it in error messages. Call on a large stack for deep documents (as
/// [`from_json_str`] does).
pub fn from_json_value(value: &Value, file: &str) -> Result<Scene, LoadError> {
    stacker::grow(256 << 20, || from_value(value, file))
}

fn from_value(value: &Value, file: &str) -> Result<Scene, LoadError> {
    let mut cx = Cx {
        errors: Vec::new(),
        next_id: 0,
    };
    match cx.document(value) {
        Some(s) if cx.errors.is_empty() => Ok(s),
        _ => {
            if cx.errors.is_empty() {
                cx.errors.push(SceneError {
                    path: "$".into(),
                    rule: "invalid document".into(),
                });
            }
            Err(LoadError {
                file: file.to_string(),
                errors: cx.errors,
            })
        }
    }
}

pub(crate) struct Cx {
    errors: Vec<SceneError>,
    next_id: u64,
}

/// A JSON object being read: remembers which keys were consumed so unknown ones are reported.
pub(crate) struct Obj<'a> {
    map: &'a Map<String, Value>,
    pub(super) path: JsonPath,
    used: Vec<&'static str>,
}

/// A finite number, or `None` (then `Cx::num` says why, at its path).
fn finite(v: &Value) -> Option<f64> {
    v.as_f64().filter(|x| x.is_finite())
}

/// Three finite numbers, or `None` (then `Cx::vec3_value` says why).
fn finite_vec3(v: &Value) -> Option<DVec3> {
    match v.as_array()?.as_slice() {
        [x, y, z] => Some(DVec3::new(finite(x)?, finite(y)?, finite(z)?)),
        _ => None,
    }
}

/// A JSON path kept as a chain of steps, and written out only for a message: in a chain of
/// nodes nested a thousand deep (the molecule), writing out every node's and field's path
/// made each parse quadratic, 11-15 ms of every edit. The empty path is the document (`$`).
#[derive(Clone, Default)]
pub(crate) struct JsonPath(Option<std::rc::Rc<PathStep>>);

struct PathStep {
    up: JsonPath,
    part: PathPart,
}

enum PathPart {
    Key(std::borrow::Cow<'static, str>),
    Index(usize),
}

impl JsonPath {
    fn push(&self, part: PathPart) -> JsonPath {
        JsonPath(Some(std::rc::Rc::new(PathStep {
            up: self.clone(),
            part,
        })))
    }

    /// The path of field `key` of the object here.
    pub(crate) fn key(&self, key: impl Into<std::borrow::Cow<'static, str>>) -> JsonPath {
        self.push(PathPart::Key(key.into()))
    }

    /// The path of item `i` of the array here.
    pub(crate) fn index(&self, i: usize) -> JsonPath {
        self.push(PathPart::Index(i))
    }
}

impl fmt::Display for JsonPath {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let mut parts = Vec::new();
        let mut at = &self.0;
        while let Some(step) = at {
            parts.push(&step.part);
            at = &step.up.0;
        }
        if parts.is_empty() {
            return f.write_str("$");
        }
        for (i, part) in parts.iter().rev().enumerate() {
            match part {
                PathPart::Key(k) if i == 0 => f.write_str(k)?,
                PathPart::Key(k) => write!(f, ".{k}")?,
                PathPart::Index(n) => write!(f, "[{n}]")?,
            }
        }
        Ok(())
    }
}

impl Cx {
    pub(super) fn err(&mut self, path: impl ToString, rule: impl Into<String>) {
        if self.errors.len() < 100 {
            self.errors.push(SceneError {
                path: path.to_string(),
                rule: rule.into(),
            });
        }
    }

    pub(super) fn obj<'a>(&mut self, v: &'a Value, path: &JsonPath, what: &str) -> Option<Obj<'a>> {
        match v.as_object() {
            Some(map) => Some(Obj {
                map,
                path: path.clone(),
                used: Vec::new(),
            }),
            None => {
                self.err(path, format!("{what} must be a JSON object"));
                None
            }
        }
    }

    /// Reports the keys of `o` that no reader consumed.
    pub(super) fn finish(&mut self, o: &Obj, allowed: &str) {
        for k in o.map.keys() {
            if !o.used.contains(&k.as_str()) {
                self.err(
                    o.path.key(k.clone()),
                    format!("unknown field \"{k}\" (allowed here: {allowed})"),
                );
            }
        }
    }

    pub(super) fn get<'a>(&mut self, o: &mut Obj<'a>, key: &'static str) -> Option<&'a Value> {
        o.used.push(key);
        o.map.get(key)
    }

    pub(super) fn req<'a>(&mut self, o: &mut Obj<'a>, key: &'static str) -> Option<&'a Value> {
        let v = self.get(o, key);
        if v.is_none() {
            self.err(o.path.key(key), "required field is missing");
        }
        v
    }

    pub(super) fn num(&mut self, v: &Value, path: &JsonPath) -> Option<f64> {
        match v.as_f64() {
            Some(x) if x.is_finite() => Some(x),
            Some(_) => {
                self.err(path, "every number must be finite");
                None
            }
            None => {
                self.err(path, "must be a number");
                None
            }
        }
    }

    fn f64_field(&mut self, o: &mut Obj, key: &'static str, required: bool) -> Option<f64> {
        let v = if required {
            self.req(o, key)?
        } else {
            self.get(o, key)?
        };
        // The path is written out only for a message.
        match finite(v) {
            Some(x) => Some(x),
            None => self.num(v, &o.path.key(key)),
        }
    }

    /// A number that must satisfy `ok`, described by `rule` (e.g. "must be > 0").
    fn f64_rule(
        &mut self,
        o: &mut Obj,
        key: &'static str,
        required: bool,
        ok: impl Fn(f64) -> bool,
        rule: &str,
    ) -> Option<f64> {
        let x = self.f64_field(o, key, required)?;
        if ok(x) {
            Some(x)
        } else {
            self.err(o.path.key(key), format!("{rule} (got {x})"));
            None
        }
    }

    fn positive(&mut self, o: &mut Obj, key: &'static str, required: bool) -> Option<f64> {
        self.f64_rule(o, key, required, |x| x > 0.0, "must be > 0")
    }

    pub(super) fn int_value(
        &mut self,
        v: &Value,
        path: &JsonPath,
        min: i64,
        max: i64,
    ) -> Option<i64> {
        let n = match v {
            Value::Number(n) => n.as_i64().or_else(|| {
                n.as_f64()
                    .filter(|f| f.fract() == 0.0 && f.abs() < 9e15)
                    .map(|f| f as i64)
            }),
            _ => None,
        };
        match n {
            Some(n) if n >= min && n <= max => Some(n),
            Some(n) => {
                self.err(
                    path,
                    format!("must be an integer in [{min}, {max}] (got {n})"),
                );
                None
            }
            None => {
                self.err(path, format!("must be an integer in [{min}, {max}]"));
                None
            }
        }
    }

    fn int_field(
        &mut self,
        o: &mut Obj,
        key: &'static str,
        required: bool,
        min: i64,
        max: i64,
    ) -> Option<i64> {
        let v = if required {
            self.req(o, key)?
        } else {
            self.get(o, key)?
        };
        self.int_value(v, &o.path.key(key), min, max)
    }

    pub(super) fn vec3_value(&mut self, v: &Value, path: &JsonPath) -> Option<DVec3> {
        if let Some(p) = finite_vec3(v) {
            return Some(p);
        }
        let Some(a) = v.as_array().filter(|a| a.len() == 3) else {
            self.err(path, "must be an array of 3 numbers");
            return None;
        };
        let x = self.num(&a[0], &path.index(0));
        let y = self.num(&a[1], &path.index(1));
        let z = self.num(&a[2], &path.index(2));
        Some(DVec3::new(x?, y?, z?))
    }

    fn vec3(&mut self, o: &mut Obj, key: &'static str, required: bool) -> Option<DVec3> {
        let v = if required {
            self.req(o, key)?
        } else {
            self.get(o, key)?
        };
        match finite_vec3(v) {
            Some(p) => Some(p),
            None => self.vec3_value(v, &o.path.key(key)),
        }
    }

    fn color_value(&mut self, v: &Value, path: &JsonPath) -> Option<DVec3> {
        let c = self.vec3_value(v, path)?;
        let mut ok = true;
        for i in 0..3 {
            if !(0.0..=1.0).contains(&c[i]) {
                self.err(
                    path.index(i),
                    format!("colour components are linear RGB in [0, 1] (got {})", c[i]),
                );
                ok = false;
            }
        }
        ok.then_some(c)
    }

    fn color(&mut self, o: &mut Obj, key: &'static str) -> Option<DVec3> {
        let v = self.get(o, key)?;
        match finite_vec3(v) {
            Some(c) if (0..3).all(|i| (0.0..=1.0).contains(&c[i])) => Some(c),
            _ => self.color_value(v, &o.path.key(key)),
        }
    }

    fn string<'a>(
        &mut self,
        o: &mut Obj<'a>,
        key: &'static str,
        required: bool,
    ) -> Option<&'a str> {
        let v = if required {
            self.req(o, key)?
        } else {
            self.get(o, key)?
        };
        match v.as_str() {
            Some(s) => Some(s),
            None => {
                self.err(o.path.key(key), "must be a string");
                None
            }
        }
    }

    fn extra(&mut self, o: &mut Obj, key: &'static str) -> Option<Map<String, Value>> {
        let v = self.get(o, key)?;
        match v.as_object() {
            Some(m) => Some(m.clone()),
            None => {
                self.err(o.path.key(key), "\"extra\" must be a JSON object");
                None
            }
        }
    }

    fn document(&mut self, v: &Value) -> Option<Scene> {
        let mut o = self.obj(v, &JsonPath::default(), "a scene document")?;
        match self.req(&mut o, "format") {
            Some(Value::String(s)) if s == "zeno-scene" => {}
            Some(_) => self.err("format", "must be \"zeno-scene\""),
            None => {}
        }
        match self.req(&mut o, "version") {
            Some(v) if v.as_i64() == Some(1) => {}
            Some(v) => self.err(
                "version",
                format!("this program reads version 1 documents (got {v})"),
            ),
            None => {}
        }
        let camera = self.req(&mut o, "camera").and_then(|v| self.camera(v));
        let background = self.color(&mut o, "background");
        let lights = self.get(&mut o, "lights").and_then(|v| self.lights(v));
        let render = match self.get(&mut o, "render") {
            Some(v) => self.render(v),
            None => Some(RenderSettings::default()),
        };
        let extra = self.extra(&mut o, "extra");
        let root = self
            .req(&mut o, "root")
            .and_then(|v| self.node(v, o.path.key("root"), 1));
        self.finish(
            &o,
            "format, version, camera, background, lights, render, root, extra",
        );
        Some(Scene {
            camera: camera?,
            background,
            lights,
            render: render?,
            root: root?,
            extra,
        })
    }

    fn camera(&mut self, v: &Value) -> Option<Camera> {
        let mut o = self.obj(v, &JsonPath::default().key("camera"), "the camera")?;
        let eye = self.vec3(&mut o, "eye", true);
        let target = self.vec3(&mut o, "target", true);
        let up = self.vec3(&mut o, "up", true);
        let fov_y = self.f64_rule(
            &mut o,
            "fov_y",
            false,
            |x| x > 0.0 && x < 180.0,
            "the field of view is in degrees, in (0, 180)",
        );
        self.finish(&o, "eye, target, up, fov_y");
        let (eye, target, up) = (eye?, target?, up?);
        let forward = target - eye;
        if forward.length() <= 1e-12 * (eye.length() + target.length()).max(1e-300) {
            self.err("camera.target", "eye and target must differ");
            return None;
        }
        let f = forward.normalize();
        if up.length() == 0.0 || f.cross(up.normalize()).length() < 1e-9 {
            self.err(
                "camera.up",
                "up must be non-zero and not parallel to the view direction",
            );
            return None;
        }
        Some(Camera {
            eye,
            target,
            up,
            fov_y,
        })
    }

    fn lights(&mut self, v: &Value) -> Option<Vec<Light>> {
        let Some(arr) = v.as_array() else {
            self.err("lights", "must be a list of lights");
            return None;
        };
        let mut out = Vec::new();
        for (i, l) in arr.iter().enumerate() {
            if let Some(l) = self.light(l, &JsonPath::default().key("lights").index(i)) {
                out.push(l);
            }
        }
        (out.len() == arr.len()).then_some(out)
    }

    fn light(&mut self, v: &Value, path: &JsonPath) -> Option<Light> {
        let mut o = self.obj(v, path, "a light")?;
        let ty = self.string(&mut o, "type", true);
        let kind = match ty {
            Some("directional") => {
                let d = self.vec3(&mut o, "direction", true);
                match d {
                    Some(d) if d.length() > 0.0 && d.length().is_finite() => {
                        Some(LightKind::Directional { direction: d })
                    }
                    Some(_) => {
                        self.err(path.key("direction"), "direction must be non-zero");
                        None
                    }
                    None => None,
                }
            }
            Some("point") => self
                .vec3(&mut o, "position", true)
                .map(|position| LightKind::Point { position }),
            Some(other) => {
                self.err(
                    path.key("type"),
                    format!("must be \"directional\" or \"point\" (got \"{other}\")"),
                );
                None
            }
            None => None,
        };
        let color = self.color(&mut o, "color");
        let intensity = self.f64_rule(&mut o, "intensity", false, |x| x >= 0.0, "must be >= 0");
        let shadow_softness = self.f64_rule(
            &mut o,
            "shadow_softness",
            false,
            |x| x >= 0.0,
            "must be >= 0",
        );
        let allowed = match kind {
            Some(LightKind::Point { .. }) => "type, position, color, intensity, shadow_softness",
            _ => "type, direction, color, intensity, shadow_softness",
        };
        self.finish(&o, allowed);
        Some(Light {
            kind: kind?,
            color,
            intensity,
            shadow_softness,
        })
    }

    fn render(&mut self, v: &Value) -> Option<RenderSettings> {
        let mut o = self.obj(v, &JsonPath::default().key("render"), "the render settings")?;
        let side = MAX_IMAGE_SIDE as i64;
        let width = self
            .int_field(&mut o, "width", false, 1, side)
            .map(|x| x as u32);
        let height = self
            .int_field(&mut o, "height", false, 1, side)
            .map(|x| x as u32);
        let max_steps = self
            .int_field(&mut o, "max_steps", false, 1, 10_000_000)
            .map(|x| x as u32);
        let max_distance = self.positive(&mut o, "max_distance", false);
        let epsilon = self.f64_rule(
            &mut o,
            "epsilon",
            false,
            |x| x > 0.0 && x <= 1.0,
            "must be in (0, 1]",
        );
        self.finish(&o, "width, height, max_steps, max_distance, epsilon");
        let r = RenderSettings {
            present: true,
            width,
            height,
            max_steps,
            max_distance,
            epsilon,
        };
        if r.width() as u64 * r.height() as u64 > MAX_IMAGE_PIXELS {
            self.err(
                "render",
                format!("width x height must be at most {MAX_IMAGE_PIXELS} pixels"),
            );
            return None;
        }
        Some(r)
    }

    pub(super) fn child(&mut self, o: &mut Obj, depth: usize) -> Option<std::boxed::Box<Node>> {
        let v = self.req(o, "child")?;
        if v.is_array() {
            self.err(o.path.key("child"), "\"child\" is one node, not a list");
            return None;
        }
        self.node(v, o.path.key("child"), depth + 1)
            .map(std::boxed::Box::new)
    }

    pub(super) fn children(&mut self, o: &mut Obj, depth: usize) -> Option<Vec<Node>> {
        let v = self.req(o, "children")?;
        let path = o.path.key("children");
        let Some(arr) = v.as_array() else {
            self.err(path, "\"children\" must be a list of nodes");
            return None;
        };
        if arr.is_empty() {
            self.err(path, "\"children\" must be a non-empty list");
            return None;
        }
        let mut out = Vec::with_capacity(arr.len());
        for (i, c) in arr.iter().enumerate() {
            if let Some(n) = self.node(c, path.index(i), depth + 1) {
                out.push(n);
            }
        }
        (out.len() == arr.len()).then_some(out)
    }

    fn node(&mut self, v: &Value, path: JsonPath, depth: usize) -> Option<Node> {
        if depth > MAX_DEPTH {
            self.err(path, format!("nodes may nest at most {MAX_DEPTH} deep"));
            return None;
        }
        if self.next_id as usize >= MAX_NODES {
            self.err(
                path,
                format!("a document may hold at most {MAX_NODES} nodes"),
            );
            return None;
        }
        stacker::maybe_grow(64 * 1024, 16 << 20, || self.node_inner(v, path, depth))
    }

    fn node_inner(&mut self, v: &Value, path: JsonPath, depth: usize) -> Option<Node> {
        let mut o = self.obj(v, &path, "a node")?;
        let id = NodeId(self.next_id);
        self.next_id += 1;
        let ty = self.string(&mut o, "type", true)?;
        let name = self.string(&mut o, "name", false).map(str::to_string);
        let color = self.color(&mut o, "color");
        let extra = self.extra(&mut o, "extra");
        let Some(kind) = NodeKind::parse_fields(self, ty, &mut o, depth) else {
            let known: Vec<&str> = all_types().collect();
            self.err(
                path.key("type"),
                format!(
                    "unknown node type \"{other}\" (known: {})",
                    known.join(", "),
                    other = ty
                ),
            );
            return None;
        };
        let kind = kind.filter(|k| self.cross_field_rules(k, &path));
        // Only a document with an unknown field needs the list of the allowed ones.
        if o.map.keys().any(|k| !o.used.contains(&k.as_str())) {
            let fields = kind_info(ty).map(KindInfo::field_names).unwrap_or_default();
            self.finish(&o, &format!("type, name, color, extra, {fields}"));
        }
        Some(Node {
            id,
            name,
            color,
            extra,
            kind: kind?,
        })
    }

    /// Rules between fields of one node (each field's own rule is the registry's).
    fn cross_field_rules(&mut self, kind: &NodeKind, path: &JsonPath) -> bool {
        if let NodeKind::Box {
            half_extents: h,
            rounding: Some(r),
        } = kind
            && *r > h.min_element()
        {
            self.err(
                path.key("rounding"),
                format!(
                    "rounding must not exceed the smallest half extent {} (got {r})",
                    h.min_element()
                ),
            );
            return false;
        }
        true
    }
}
