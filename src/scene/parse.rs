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
const MAX_LIST: usize = 100_000;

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
    let mut de = serde_json::Deserializer::from_str(text);
    de.disable_recursion_limit();
    let de = serde_stacker::Deserializer::new(&mut de);
    let value: Value = match serde::Deserialize::deserialize(de) {
        Ok(v) => v,
        Err(e) => return Err(fail("$", format!("invalid JSON: {e}"))),
    };
    let mut cx = Cx {
        errors: Vec::new(),
        next_id: 0,
    };
    let scene = cx.document(&value);
    drop(value);
    match scene {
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

struct Cx {
    errors: Vec<SceneError>,
    next_id: u64,
}

/// A JSON object being read: remembers which keys were consumed so unknown ones are reported.
struct Obj<'a> {
    map: &'a Map<String, Value>,
    path: String,
    used: Vec<&'static str>,
}

fn join(path: &str, key: &str) -> String {
    if path.is_empty() || path == "$" {
        key.to_string()
    } else {
        format!("{path}.{key}")
    }
}

impl Cx {
    fn err(&mut self, path: impl Into<String>, rule: impl Into<String>) {
        if self.errors.len() < 100 {
            self.errors.push(SceneError {
                path: path.into(),
                rule: rule.into(),
            });
        }
    }

    fn obj<'a>(&mut self, v: &'a Value, path: &str, what: &str) -> Option<Obj<'a>> {
        match v.as_object() {
            Some(map) => Some(Obj {
                map,
                path: path.to_string(),
                used: Vec::new(),
            }),
            None => {
                self.err(path, format!("{what} must be a JSON object"));
                None
            }
        }
    }

    /// Reports the keys of `o` that no reader consumed.
    fn finish(&mut self, o: &Obj, allowed: &str) {
        for k in o.map.keys() {
            if !o.used.contains(&k.as_str()) {
                self.err(
                    join(&o.path, k),
                    format!("unknown field \"{k}\" (allowed here: {allowed})"),
                );
            }
        }
    }

    fn get<'a>(&mut self, o: &mut Obj<'a>, key: &'static str) -> Option<&'a Value> {
        o.used.push(key);
        o.map.get(key)
    }

    fn req<'a>(&mut self, o: &mut Obj<'a>, key: &'static str) -> Option<&'a Value> {
        let v = self.get(o, key);
        if v.is_none() {
            self.err(join(&o.path, key), "required field is missing");
        }
        v
    }

    fn num(&mut self, v: &Value, path: &str) -> Option<f64> {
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
        self.num(v, &join(&o.path, key))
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
            self.err(join(&o.path, key), format!("{rule} (got {x})"));
            None
        }
    }

    fn positive(&mut self, o: &mut Obj, key: &'static str, required: bool) -> Option<f64> {
        self.f64_rule(o, key, required, |x| x > 0.0, "must be > 0")
    }

    fn int_value(&mut self, v: &Value, path: &str, min: i64, max: i64) -> Option<i64> {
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
        self.int_value(v, &join(&o.path, key), min, max)
    }

    fn vec3_value(&mut self, v: &Value, path: &str) -> Option<DVec3> {
        let Some(a) = v.as_array().filter(|a| a.len() == 3) else {
            self.err(path, "must be an array of 3 numbers");
            return None;
        };
        let x = self.num(&a[0], &format!("{path}[0]"));
        let y = self.num(&a[1], &format!("{path}[1]"));
        let z = self.num(&a[2], &format!("{path}[2]"));
        Some(DVec3::new(x?, y?, z?))
    }

    fn vec3(&mut self, o: &mut Obj, key: &'static str, required: bool) -> Option<DVec3> {
        let v = if required {
            self.req(o, key)?
        } else {
            self.get(o, key)?
        };
        self.vec3_value(v, &join(&o.path, key))
    }

    fn positive_vec3(&mut self, o: &mut Obj, key: &'static str) -> Option<DVec3> {
        let v = self.vec3(o, key, true)?;
        let mut ok = true;
        for i in 0..3 {
            if v[i] <= 0.0 {
                self.err(
                    format!("{}[{i}]", join(&o.path, key)),
                    format!("each component must be > 0 (got {})", v[i]),
                );
                ok = false;
            }
        }
        ok.then_some(v)
    }

    fn color_value(&mut self, v: &Value, path: &str) -> Option<DVec3> {
        let c = self.vec3_value(v, path)?;
        let mut ok = true;
        for i in 0..3 {
            if !(0.0..=1.0).contains(&c[i]) {
                self.err(
                    format!("{path}[{i}]"),
                    format!("colour components are linear RGB in [0, 1] (got {})", c[i]),
                );
                ok = false;
            }
        }
        ok.then_some(c)
    }

    fn color(&mut self, o: &mut Obj, key: &'static str) -> Option<DVec3> {
        let v = self.get(o, key)?;
        self.color_value(v, &join(&o.path, key))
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
                self.err(join(&o.path, key), "must be a string");
                None
            }
        }
    }

    fn choice<T: Copy>(
        &mut self,
        o: &mut Obj,
        key: &'static str,
        options: &[(&str, T)],
    ) -> Option<T> {
        let s = self.string(o, key, false)?;
        match options.iter().find(|(name, _)| *name == s) {
            Some((_, t)) => Some(*t),
            None => {
                let names: Vec<String> = options.iter().map(|(n, _)| format!("\"{n}\"")).collect();
                self.err(
                    join(&o.path, key),
                    format!("must be one of {} (got \"{s}\")", names.join(", ")),
                );
                None
            }
        }
    }

    fn extra(&mut self, o: &mut Obj, key: &'static str) -> Option<Map<String, Value>> {
        let v = self.get(o, key)?;
        match v.as_object() {
            Some(m) => Some(m.clone()),
            None => {
                self.err(join(&o.path, key), "\"extra\" must be a JSON object");
                None
            }
        }
    }

    fn document(&mut self, v: &Value) -> Option<Scene> {
        let mut o = self.obj(v, "$", "a scene document")?;
        o.path.clear();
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
            .and_then(|v| self.node(v, "root".into(), 1));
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
        let mut o = self.obj(v, "camera", "the camera")?;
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
            if let Some(l) = self.light(l, &format!("lights[{i}]")) {
                out.push(l);
            }
        }
        (out.len() == arr.len()).then_some(out)
    }

    fn light(&mut self, v: &Value, path: &str) -> Option<Light> {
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
                        self.err(join(path, "direction"), "direction must be non-zero");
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
                    join(path, "type"),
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
        let mut o = self.obj(v, "render", "the render settings")?;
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

    fn child(&mut self, o: &mut Obj, depth: usize) -> Option<std::boxed::Box<Node>> {
        let v = self.req(o, "child")?;
        if v.is_array() {
            self.err(join(&o.path, "child"), "\"child\" is one node, not a list");
            return None;
        }
        let path = join(&o.path, "child");
        self.node(v, path, depth + 1).map(std::boxed::Box::new)
    }

    fn children(&mut self, o: &mut Obj, depth: usize) -> Option<Vec<Node>> {
        let v = self.req(o, "children")?;
        let path = join(&o.path, "children");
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
            if let Some(n) = self.node(c, format!("{path}[{i}]"), depth + 1) {
                out.push(n);
            }
        }
        (out.len() == arr.len()).then_some(out)
    }

    fn node(&mut self, v: &Value, path: String, depth: usize) -> Option<Node> {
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

    fn node_inner(&mut self, v: &Value, path: String, depth: usize) -> Option<Node> {
        let mut o = self.obj(v, &path, "a node")?;
        let id = NodeId(self.next_id);
        self.next_id += 1;
        let ty = self.string(&mut o, "type", true)?;
        let name = self.string(&mut o, "name", false).map(str::to_string);
        let color = self.color(&mut o, "color");
        let extra = self.extra(&mut o, "extra");
        let (kind, fields) = match ty {
            "sphere" => (
                self.positive(&mut o, "radius", true)
                    .map(|radius| NodeKind::Sphere { radius }),
                "radius",
            ),
            "plane" => {
                let n = self.vec3(&mut o, "normal", true);
                let offset = self.f64_field(&mut o, "offset", true);
                let normal = match n {
                    Some(n) if n.length() > 0.0 && n.length().is_finite() => Some(n),
                    Some(_) => {
                        self.err(join(&path, "normal"), "normal must be non-zero");
                        None
                    }
                    None => None,
                };
                (
                    normal
                        .zip(offset)
                        .map(|(normal, offset)| NodeKind::Plane { normal, offset }),
                    "normal, offset",
                )
            }
            "box" => {
                let h = self.positive_vec3(&mut o, "half_extents");
                let r = self.f64_rule(&mut o, "rounding", false, |x| x >= 0.0, "must be >= 0");
                let mut kind = h.map(|half_extents| NodeKind::Box {
                    half_extents,
                    rounding: r,
                });
                if let (Some(h), Some(r)) = (h, r)
                    && r > h.min_element()
                {
                    self.err(
                        join(&path, "rounding"),
                        format!(
                            "rounding must not exceed the smallest half extent {} (got {r})",
                            h.min_element()
                        ),
                    );
                    kind = None;
                }
                (kind, "half_extents, rounding")
            }
            "cylinder" => {
                let radius = self.positive(&mut o, "radius", true);
                let half_height = self.positive(&mut o, "half_height", false);
                (
                    radius.map(|radius| NodeKind::Cylinder {
                        radius,
                        half_height,
                    }),
                    "radius, half_height",
                )
            }
            "cone" => {
                let angle = self.f64_rule(
                    &mut o,
                    "angle",
                    true,
                    |x| x > 0.0 && x < 90.0,
                    "angle is in degrees from the axis, in (0, 90)",
                );
                let height = self.positive(&mut o, "height", false);
                (
                    angle.map(|angle| NodeKind::Cone { angle, height }),
                    "angle, height",
                )
            }
            "torus" => {
                let major = self.positive(&mut o, "major_radius", true);
                let minor = self.positive(&mut o, "minor_radius", true);
                (
                    major
                        .zip(minor)
                        .map(|(major_radius, minor_radius)| NodeKind::Torus {
                            major_radius,
                            minor_radius,
                        }),
                    "major_radius, minor_radius",
                )
            }
            "capsule" => {
                let a = self.vec3(&mut o, "a", false);
                let b = self.vec3(&mut o, "b", false);
                let radius = self.positive(&mut o, "radius", true);
                (
                    radius.map(|radius| NodeKind::Capsule { a, b, radius }),
                    "a, b, radius",
                )
            }
            "ellipsoid" => (
                self.positive_vec3(&mut o, "radii")
                    .map(|radii| NodeKind::Ellipsoid { radii }),
                "radii",
            ),
            "superquadric" => {
                let radii = self.positive_vec3(&mut o, "radii");
                let p = self.positive(&mut o, "p", true);
                let q = self.positive(&mut o, "q", true);
                let kind = match (radii, p, q) {
                    (Some(radii), Some(p), Some(q)) => Some(NodeKind::Superquadric { radii, p, q }),
                    _ => None,
                };
                (kind, "radii, p, q")
            }
            "bezier_tube" => {
                let points = self.req(&mut o, "points").and_then(|v| {
                    let pp = join(&path, "points");
                    let arr = v.as_array();
                    match arr {
                        Some(a) if a.len() >= 4 && (a.len() - 1) % 3 == 0 && a.len() <= MAX_LIST => {
                            let pts: Vec<_> = a
                                .iter()
                                .enumerate()
                                .filter_map(|(i, p)| self.vec3_value(p, &format!("{pp}[{i}]")))
                                .collect();
                            (pts.len() == a.len()).then_some(pts)
                        }
                        _ => {
                            self.err(
                                pp,
                                format!(
                                    "must be a list of 3n+1 control points (n >= 1, at most {MAX_LIST} points)"
                                ),
                            );
                            None
                        }
                    }
                });
                let radius = self.positive(&mut o, "radius", true);
                (
                    points
                        .zip(radius)
                        .map(|(points, radius)| NodeKind::BezierTube { points, radius }),
                    "points, radius",
                )
            }
            "soft_objects" => {
                let threshold = self.positive(&mut o, "threshold", true);
                let keys = self
                    .req(&mut o, "keys")
                    .and_then(|v| self.soft_keys(v, &path));
                let falloff = self.choice(
                    &mut o,
                    "falloff",
                    &[("cubic", Falloff::Cubic), ("wyvill", Falloff::Wyvill)],
                );
                let kind = match (threshold, keys) {
                    (Some(threshold), Some(keys)) => Some(NodeKind::SoftObjects {
                        threshold,
                        keys,
                        falloff,
                    }),
                    _ => None,
                };
                (kind, "threshold, keys, falloff")
            }
            "union" | "intersection" | "difference" => {
                let children = self.children(&mut o, depth);
                let kind = children.map(|children| match ty {
                    "union" => NodeKind::Union { children },
                    "intersection" => NodeKind::Intersection { children },
                    _ => NodeKind::Difference { children },
                });
                (kind, "children")
            }
            "complement" => (
                self.child(&mut o, depth)
                    .map(|child| NodeKind::Complement { child }),
                "child",
            ),
            "blend" => {
                let radius = self.positive(&mut o, "radius", true);
                let mode = self.choice(
                    &mut o,
                    "mode",
                    &[
                        ("polynomial", BlendMode::Polynomial),
                        ("exponential", BlendMode::Exponential),
                        ("pseudonorm", BlendMode::Pseudonorm),
                    ],
                );
                let degree = self.f64_rule(&mut o, "degree", false, |x| x >= 1.0, "must be >= 1");
                let op = self.choice(
                    &mut o,
                    "op",
                    &[
                        ("union", BlendOp::Union),
                        ("intersection", BlendOp::Intersection),
                        ("difference", BlendOp::Difference),
                    ],
                );
                let children = self.children(&mut o, depth);
                let kind = match (children, radius) {
                    (Some(children), Some(radius)) => Some(NodeKind::Blend {
                        children,
                        radius,
                        mode,
                        degree,
                        op,
                    }),
                    _ => None,
                };
                (kind, "children, radius, mode, degree, op")
            }
            "offset" => {
                let distance = self.f64_field(&mut o, "distance", true);
                let child = self.child(&mut o, depth);
                (
                    child
                        .zip(distance)
                        .map(|(child, distance)| NodeKind::Offset { child, distance }),
                    "child, distance",
                )
            }
            "shell" => {
                let thickness = self.positive(&mut o, "thickness", true);
                let child = self.child(&mut o, depth);
                (
                    child
                        .zip(thickness)
                        .map(|(child, thickness)| NodeKind::Shell { child, thickness }),
                    "child, thickness",
                )
            }
            "transform" => {
                let translate = self.vec3(&mut o, "translate", false);
                let rotate = self.vec3(&mut o, "rotate", false);
                let scale = self.positive(&mut o, "scale", false);
                let child = self.child(&mut o, depth);
                (
                    child.map(|child| NodeKind::Transform {
                        child,
                        translate,
                        rotate,
                        scale,
                    }),
                    "child, translate, rotate, scale",
                )
            }
            "linear" => {
                let matrix = self
                    .req(&mut o, "matrix")
                    .and_then(|v| self.matrix(v, &path));
                let child = self.child(&mut o, depth);
                (
                    child
                        .zip(matrix)
                        .map(|(child, matrix)| NodeKind::Linear { child, matrix }),
                    "child, matrix",
                )
            }
            "taper" => {
                let axis = self.axis_field(&mut o, "axis");
                let start = self.positive(&mut o, "start_scale", true);
                let end = self.positive(&mut o, "end_scale", true);
                let length = self.positive(&mut o, "length", true);
                let child = self.child(&mut o, depth);
                let kind = match (child, axis, start, end, length) {
                    (Some(child), Some(axis), Some(start_scale), Some(end_scale), Some(length)) => {
                        Some(NodeKind::Taper {
                            child,
                            axis,
                            start_scale,
                            end_scale,
                            length,
                        })
                    }
                    _ => None,
                };
                (kind, "child, axis, start_scale, end_scale, length")
            }
            "twist" => {
                let rate = self.f64_field(&mut o, "rate", true);
                let bound_radius = self.positive(&mut o, "bound_radius", true);
                let child = self.child(&mut o, depth);
                let kind = match (child, rate, bound_radius) {
                    (Some(child), Some(rate), Some(bound_radius)) => Some(NodeKind::Twist {
                        child,
                        rate,
                        bound_radius,
                    }),
                    _ => None,
                };
                (kind, "child, rate, bound_radius")
            }
            "bend" => {
                let rate = self.f64_field(&mut o, "rate", true);
                let child = self.child(&mut o, depth);
                (
                    child
                        .zip(rate)
                        .map(|(child, rate)| NodeKind::Bend { child, rate }),
                    "child, rate",
                )
            }
            "repeat" => {
                let period = self.vec3(&mut o, "period", true).and_then(|p| {
                    let mut ok = true;
                    for i in 0..3 {
                        if p[i] < 0.0 {
                            self.err(
                                format!("{}[{i}]", join(&path, "period")),
                                format!("each period must be >= 0 (got {})", p[i]),
                            );
                            ok = false;
                        }
                    }
                    ok.then_some(p)
                });
                let count = self
                    .get(&mut o, "count")
                    .map(|v| self.repeat_count(v, &path));
                let child = self.child(&mut o, depth);
                let kind = match (child, period, count) {
                    (Some(child), Some(period), None) => Some(NodeKind::Repeat {
                        child,
                        period,
                        count: None,
                    }),
                    (Some(child), Some(period), Some(Some(c))) => Some(NodeKind::Repeat {
                        child,
                        period,
                        count: Some(c),
                    }),
                    _ => None,
                };
                (kind, "child, period, count")
            }
            "mirror" => {
                let axes = self.req(&mut o, "axes").and_then(|v| self.axes(v, &path));
                let child = self.child(&mut o, depth);
                (
                    child
                        .zip(axes)
                        .map(|(child, axes)| NodeKind::Mirror { child, axes }),
                    "child, axes",
                )
            }
            "displace" => {
                let amplitude = self.f64_field(&mut o, "amplitude", true);
                let frequency = self.positive(&mut o, "frequency", true);
                let octaves = self
                    .int_field(&mut o, "octaves", false, 1, MAX_OCTAVES as i64)
                    .map(|x| x as u32);
                let beta = match self.get(&mut o, "beta") {
                    Some(v) => match v.as_f64() {
                        Some(b) if b == 1.0 || b == 2.0 => Some(b as u32),
                        _ => {
                            self.err(join(&path, "beta"), "must be 1 or 2");
                            None
                        }
                    },
                    None => None,
                };
                let seed = self.int_field(&mut o, "seed", false, i64::MIN + 1, i64::MAX);
                let child = self.child(&mut o, depth);
                let kind = match (child, amplitude, frequency) {
                    (Some(child), Some(amplitude), Some(frequency)) => Some(NodeKind::Displace {
                        child,
                        amplitude,
                        frequency,
                        octaves,
                        beta,
                        seed,
                    }),
                    _ => None,
                };
                (kind, "child, amplitude, frequency, octaves, beta, seed")
            }
            other => {
                let known: Vec<&str> = all_types().collect();
                self.err(
                    join(&path, "type"),
                    format!(
                        "unknown node type \"{other}\" (known: {})",
                        known.join(", ")
                    ),
                );
                return None;
            }
        };
        self.finish(&o, &format!("type, name, color, extra, {fields}"));
        Some(Node {
            id,
            name,
            color,
            extra,
            kind: kind?,
        })
    }

    fn soft_keys(&mut self, v: &Value, path: &str) -> Option<Vec<SoftKey>> {
        let kp = join(path, "keys");
        let Some(arr) = v
            .as_array()
            .filter(|a| !a.is_empty() && a.len() <= MAX_LIST)
        else {
            self.err(
                kp,
                format!("must be a non-empty list of keys (at most {MAX_LIST})"),
            );
            return None;
        };
        let mut out = Vec::with_capacity(arr.len());
        for (i, k) in arr.iter().enumerate() {
            let p = format!("{kp}[{i}]");
            let Some(mut o) = self.obj(k, &p, "a soft-object key") else {
                continue;
            };
            let center = self.vec3(&mut o, "center", true);
            let radius = self.positive(&mut o, "radius", true);
            let weight = self.f64_rule(
                &mut o,
                "weight",
                true,
                |w| w != 0.0,
                "must be non-zero (negative = negative key)",
            );
            self.finish(&o, "center, radius, weight");
            if let (Some(center), Some(radius), Some(weight)) = (center, radius, weight) {
                out.push(SoftKey {
                    center,
                    radius,
                    weight,
                });
            }
        }
        (out.len() == arr.len()).then_some(out)
    }

    fn matrix(&mut self, v: &Value, path: &str) -> Option<[DVec3; 3]> {
        let mp = join(path, "matrix");
        let Some(rows) = v.as_array().filter(|a| a.len() == 3) else {
            self.err(mp, "must be 3 rows of 3 numbers (row-major)");
            return None;
        };
        let r: Vec<Option<DVec3>> = rows
            .iter()
            .enumerate()
            .map(|(i, row)| self.vec3_value(row, &format!("{mp}[{i}]")))
            .collect();
        let m = [r[0]?, r[1]?, r[2]?];
        let mat = glam::DMat3::from_cols(m[0], m[1], m[2]).transpose();
        let sv = crate::linalg::singular_values(mat);
        if sv[2].is_nan() || sv[2] <= 1e-9 * sv[0] {
            self.err(mp, "matrix must be invertible (well conditioned: smallest singular value > 1e-9 x largest)");
            return None;
        }
        Some(m)
    }

    fn axis_value(&mut self, v: &Value, path: &str) -> Option<Axis> {
        match v.as_str() {
            Some("x") => Some(Axis::X),
            Some("y") => Some(Axis::Y),
            Some("z") => Some(Axis::Z),
            _ => {
                self.err(path, "must be \"x\", \"y\" or \"z\"");
                None
            }
        }
    }

    fn axis_field(&mut self, o: &mut Obj, key: &'static str) -> Option<Axis> {
        let v = self.req(o, key)?;
        self.axis_value(v, &join(&o.path, key))
    }

    fn axes(&mut self, v: &Value, path: &str) -> Option<Vec<Axis>> {
        let ap = join(path, "axes");
        let Some(arr) = v.as_array() else {
            self.err(
                ap,
                "must be a list of distinct axes among \"x\", \"y\", \"z\"",
            );
            return None;
        };
        let mut out: Vec<Axis> = Vec::new();
        for (i, a) in arr.iter().enumerate() {
            let p = format!("{ap}[{i}]");
            let ax = self.axis_value(a, &p)?;
            if out.contains(&ax) {
                self.err(p, "each axis may appear once");
                return None;
            }
            out.push(ax);
        }
        Some(out)
    }

    fn repeat_count(&mut self, v: &Value, path: &str) -> Option<RepeatCount> {
        let cp = join(path, "count");
        if v.is_array() {
            let Some(a) = v.as_array().filter(|a| a.len() == 3) else {
                self.err(cp, "must be an integer or 3 integers, each >= 1");
                return None;
            };
            let mut out = [0u32; 3];
            for i in 0..3 {
                out[i] = self.int_value(&a[i], &format!("{cp}[{i}]"), 1, 1_000_000)? as u32;
            }
            Some(RepeatCount::PerAxis(out))
        } else {
            self.int_value(v, &cp, 1, 1_000_000)
                .map(|n| RepeatCount::All(n as u32))
        }
    }
}
