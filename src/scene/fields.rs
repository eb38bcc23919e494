//! Field types of node kinds: how each Rust type of a `kinds::node_kinds!` field is read from
//! JSON (with its rule and error paths), written back, and offered to the editor. The generated
//! parser, writer and templates (`scene::kind_table!`) call only these.

use super::parse::{Cx, JsonPath, MAX_LIST, Obj};
use super::*;
use serde_json::json;

/// A node's kind group, as the format's tables group them.
#[derive(Copy, Clone, Debug, PartialEq, Eq)]
pub enum Group {
    Primitive,
    Operation,
    Deformation,
    Noise,
}

impl Group {
    pub const ALL: [Group; 4] = [
        Group::Primitive,
        Group::Operation,
        Group::Deformation,
        Group::Noise,
    ];

    /// The group's heading in menus.
    pub fn title(self) -> &'static str {
        match self {
            Group::Primitive => "Primitives",
            Group::Operation => "Operations",
            Group::Deformation => "Transforms and deformations",
            Group::Noise => "Noise",
        }
    }
}

/// How many children a kind has.
#[derive(Copy, Clone, Debug, PartialEq, Eq)]
pub enum Arity {
    Leaf,
    One,
    Many,
}

/// The rule a field's value must satisfy on load (beyond its type).
#[derive(Copy, Clone, Debug)]
pub enum Rule {
    Any,
    /// A number for which the test holds; the message names the rule.
    Num(fn(f64) -> bool, &'static str),
    /// Each component of a vector for which the test holds.
    Each(fn(f64) -> bool, &'static str),
    /// A non-zero vector.
    NonZero(&'static str),
    /// An integer in [min, max].
    Int(i64, i64),
    /// One of the listed integers.
    OneOf(&'static [i64], &'static str),
    /// 3n+1 control points of a piecewise cubic Bezier curve.
    ControlPoints,
}

pub const ANY: Rule = Rule::Any;
pub const POSITIVE: Rule = Rule::Num(|x| x > 0.0, "must be > 0");
pub const NON_NEGATIVE: Rule = Rule::Num(|x| x >= 0.0, "must be >= 0");
pub const EACH_POSITIVE: Rule = Rule::Each(|x| x > 0.0, "each component must be > 0");

/// What the registry knows of one field.
#[derive(Debug)]
pub struct FieldInfo {
    pub name: &'static str,
    pub optional: bool,
    /// `child` or `children`.
    pub children: bool,
    /// The names of an enumeration's values (empty for other types).
    pub choices: &'static [&'static str],
    /// Its value in a new node from the editor (`None`: a new node lacks it).
    pub template: Option<fn() -> Value>,
    /// What the inspector adds for a missing optional field.
    pub default: Option<fn() -> Value>,
}

/// What the registry knows of one node kind.
#[derive(Debug)]
pub struct KindInfo {
    pub name: &'static str,
    pub group: Group,
    pub arity: Arity,
    pub fields: &'static [FieldInfo],
    /// Functions of the same name in `src/eval` and in `shaders/` that the kind relies on.
    pub twins: &'static [&'static str],
}

impl KindInfo {
    /// The field list of the "unknown field" message: children first, in declaration order.
    pub fn field_names(&self) -> String {
        let names: Vec<&str> = self.fields.iter().map(|f| f.name).collect();
        names.join(", ")
    }

    pub fn field(&self, name: &str) -> Option<&'static FieldInfo> {
        self.fields.iter().find(|f| f.name == name)
    }
}

/// An enumeration written as one of a list of strings.
pub trait Choice: Copy + PartialEq + 'static {
    const NAMES: &'static [&'static str];
    const ALL: &'static [Self];

    fn name(self) -> &'static str {
        let i = Self::ALL.iter().position(|c| *c == self).unwrap_or(0);
        Self::NAMES[i]
    }
}

/// Declares an enumeration of the format with its names (the order is the discriminants').
macro_rules! choice_enum {
    ($(#[$m:meta])* $E:ident { $($(#[$vm:meta])* $V:ident = $n:literal),* $(,)? }) => {
        $(#[$m])*
        #[derive(Copy, Clone, Debug, PartialEq, Eq)]
        pub enum $E { $($(#[$vm])* $V),* }
        impl $crate::scene::fields::Choice for $E {
            const NAMES: &'static [&'static str] = &[$($n),*];
            const ALL: &'static [Self] = &[$(Self::$V),*];
        }
    };
}
pub(crate) use choice_enum;

/// A value of a field's type: read with its rule, written back exactly.
pub(crate) trait FieldValue: Sized {
    const CHOICES: &'static [&'static str] = &[];
    fn parse(cx: &mut Cx, v: &Value, path: &JsonPath, rule: &Rule) -> Option<Self>;
    fn write(&self) -> Value;
}

/// A field of a node: required (`T`), optional (`Option<T>`) or the node's children. `None`
/// from `read` means the rule was broken (and reported).
pub(crate) trait Slot: Sized {
    const OPTIONAL: bool = false;
    const CHILDREN: bool = false;
    const CHOICES: &'static [&'static str] = &[];
    fn read(cx: &mut Cx, o: &mut Obj, key: &'static str, rule: &Rule, depth: usize)
    -> Option<Self>;
    fn write(&self) -> Option<Value>;
    fn kids(&self) -> &[Node] {
        &[]
    }
    fn take_kids(&mut self, _out: &mut Vec<Node>) {}
}

macro_rules! slots {
    ($($t:ty),*) => {$(
        impl Slot for $t {
            const CHOICES: &'static [&'static str] = <$t as FieldValue>::CHOICES;
            fn read(cx: &mut Cx, o: &mut Obj, key: &'static str, rule: &Rule, _: usize) -> Option<Self> {
                let v = cx.req(o, key)?;
                <$t as FieldValue>::parse(cx, v, &o.path.key(key), rule)
            }
            fn write(&self) -> Option<Value> {
                Some(FieldValue::write(self))
            }
        }
        impl Slot for Option<$t> {
            const OPTIONAL: bool = true;
            const CHOICES: &'static [&'static str] = <$t as FieldValue>::CHOICES;
            fn read(cx: &mut Cx, o: &mut Obj, key: &'static str, rule: &Rule, _: usize) -> Option<Self> {
                match cx.get(o, key) {
                    None => Some(None),
                    Some(v) => <$t as FieldValue>::parse(cx, v, &o.path.key(key), rule).map(Some),
                }
            }
            fn write(&self) -> Option<Value> {
                self.as_ref().map(FieldValue::write)
            }
        }
    )*};
}

slots!(
    f64,
    DVec3,
    u32,
    i64,
    Axis,
    Falloff,
    BlendMode,
    BlendOp,
    Vec<DVec3>,
    Vec<SoftKey>,
    [DVec3; 3],
    RepeatCount,
    Vec<Axis>
);

impl Slot for Vec<Node> {
    const CHILDREN: bool = true;
    fn read(cx: &mut Cx, o: &mut Obj, _: &'static str, _: &Rule, depth: usize) -> Option<Self> {
        cx.children(o, depth)
    }
    fn write(&self) -> Option<Value> {
        Some(Value::Array(self.iter().map(super::write::node).collect()))
    }
    fn kids(&self) -> &[Node] {
        self
    }
    fn take_kids(&mut self, out: &mut Vec<Node>) {
        out.append(self);
    }
}

impl Slot for std::boxed::Box<Node> {
    const CHILDREN: bool = true;
    fn read(cx: &mut Cx, o: &mut Obj, _: &'static str, _: &Rule, depth: usize) -> Option<Self> {
        cx.child(o, depth)
    }
    fn write(&self) -> Option<Value> {
        Some(super::write::node(self))
    }
    fn kids(&self) -> &[Node] {
        std::slice::from_ref(&**self)
    }
    /// Moves a child that has children of its own out (leaving a leaf), so that dropping a
    /// deep tree never recurses.
    fn take_kids(&mut self, out: &mut Vec<Node>) {
        if !self.children().is_empty() {
            let leaf = Node::new(self.id, NodeKind::Sphere { radius: 1.0 });
            out.push(std::mem::replace(&mut **self, leaf));
        }
    }
}

fn v3(v: DVec3) -> Value {
    json!([v.x, v.y, v.z])
}

impl FieldValue for f64 {
    fn parse(cx: &mut Cx, v: &Value, path: &JsonPath, rule: &Rule) -> Option<f64> {
        let x = cx.num(v, path)?;
        if let Rule::Num(ok, msg) = rule
            && !ok(x)
        {
            cx.err(path, format!("{msg} (got {x})"));
            return None;
        }
        Some(x)
    }
    fn write(&self) -> Value {
        json!(self)
    }
}

impl FieldValue for DVec3 {
    fn parse(cx: &mut Cx, v: &Value, path: &JsonPath, rule: &Rule) -> Option<DVec3> {
        let x = cx.vec3_value(v, path)?;
        match rule {
            Rule::NonZero(msg) if !(x.length() > 0.0 && x.length().is_finite()) => {
                cx.err(path, *msg);
                None
            }
            Rule::Each(ok, msg) => {
                let mut good = true;
                for i in 0..3 {
                    if !ok(x[i]) {
                        cx.err(path.index(i), format!("{msg} (got {})", x[i]));
                        good = false;
                    }
                }
                good.then_some(x)
            }
            _ => Some(x),
        }
    }
    fn write(&self) -> Value {
        v3(*self)
    }
}

/// An integer field: a range, or a short list of allowed values.
fn integer(cx: &mut Cx, v: &Value, path: &JsonPath, rule: &Rule) -> Option<i64> {
    match rule {
        Rule::OneOf(list, msg) => match v.as_f64() {
            Some(b) if list.iter().any(|&n| n as f64 == b) => Some(b as i64),
            _ => {
                cx.err(path, *msg);
                None
            }
        },
        Rule::Int(min, max) => cx.int_value(v, path, *min, *max),
        _ => cx.int_value(v, path, i64::MIN + 1, i64::MAX),
    }
}

impl FieldValue for u32 {
    fn parse(cx: &mut Cx, v: &Value, path: &JsonPath, rule: &Rule) -> Option<u32> {
        let n = integer(cx, v, path, rule)?;
        match u32::try_from(n) {
            Ok(n) => Some(n),
            Err(_) => {
                cx.err(path, "must be a non-negative integer");
                None
            }
        }
    }
    fn write(&self) -> Value {
        json!(self)
    }
}

impl FieldValue for i64 {
    fn parse(cx: &mut Cx, v: &Value, path: &JsonPath, rule: &Rule) -> Option<i64> {
        integer(cx, v, path, rule)
    }
    fn write(&self) -> Value {
        json!(self)
    }
}

fn choice<T: Choice>(cx: &mut Cx, v: &Value, path: &JsonPath) -> Option<T> {
    let Some(s) = v.as_str() else {
        cx.err(path, "must be a string");
        return None;
    };
    match T::NAMES.iter().position(|n| *n == s) {
        Some(i) => Some(T::ALL[i]),
        None => {
            let names: Vec<String> = T::NAMES.iter().map(|n| format!("\"{n}\"")).collect();
            cx.err(
                path,
                format!("must be one of {} (got \"{s}\")", names.join(", ")),
            );
            None
        }
    }
}

macro_rules! choice_fields {
    ($($t:ty),*) => {$(
        impl FieldValue for $t {
            const CHOICES: &'static [&'static str] = <$t as Choice>::NAMES;
            fn parse(cx: &mut Cx, v: &Value, path: &JsonPath, _: &Rule) -> Option<Self> {
                choice(cx, v, path)
            }
            fn write(&self) -> Value {
                json!(self.name())
            }
        }
    )*};
}

choice_fields!(Axis, Falloff, BlendMode, BlendOp);

impl FieldValue for Vec<DVec3> {
    fn parse(cx: &mut Cx, v: &Value, path: &JsonPath, _: &Rule) -> Option<Self> {
        match v.as_array() {
            Some(a) if a.len() >= 4 && (a.len() - 1) % 3 == 0 && a.len() <= MAX_LIST => {
                let pts: Vec<_> = a
                    .iter()
                    .enumerate()
                    .filter_map(|(i, p)| cx.vec3_value(p, &path.index(i)))
                    .collect();
                (pts.len() == a.len()).then_some(pts)
            }
            _ => {
                cx.err(
                    path,
                    format!(
                        "must be a list of 3n+1 control points (n >= 1, at most {MAX_LIST} points)"
                    ),
                );
                None
            }
        }
    }
    fn write(&self) -> Value {
        Value::Array(self.iter().map(|p| v3(*p)).collect())
    }
}

impl FieldValue for Vec<SoftKey> {
    fn parse(cx: &mut Cx, v: &Value, path: &JsonPath, _: &Rule) -> Option<Self> {
        let Some(arr) = v
            .as_array()
            .filter(|a| !a.is_empty() && a.len() <= MAX_LIST)
        else {
            cx.err(
                path,
                format!("must be a non-empty list of keys (at most {MAX_LIST})"),
            );
            return None;
        };
        let mut out = Vec::with_capacity(arr.len());
        for (i, k) in arr.iter().enumerate() {
            let p = path.index(i);
            let Some(mut o) = cx.obj(k, &p, "a soft-object key") else {
                continue;
            };
            let center = DVec3::read(cx, &mut o, "center", &ANY, 0);
            let radius = f64::read(cx, &mut o, "radius", &POSITIVE, 0);
            let nonzero = Rule::Num(|w| w != 0.0, "must be non-zero (negative = negative key)");
            let weight = f64::read(cx, &mut o, "weight", &nonzero, 0);
            cx.finish(&o, "center, radius, weight");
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
    fn write(&self) -> Value {
        let keys = self
            .iter()
            .map(|k| json!({"center": v3(k.center), "radius": k.radius, "weight": k.weight}));
        Value::Array(keys.collect())
    }
}

impl FieldValue for [DVec3; 3] {
    fn parse(cx: &mut Cx, v: &Value, path: &JsonPath, _: &Rule) -> Option<Self> {
        let Some(rows) = v.as_array().filter(|a| a.len() == 3) else {
            cx.err(path, "must be 3 rows of 3 numbers (row-major)");
            return None;
        };
        let r: Vec<Option<DVec3>> = rows
            .iter()
            .enumerate()
            .map(|(i, row)| cx.vec3_value(row, &path.index(i)))
            .collect();
        let m = [r[0]?, r[1]?, r[2]?];
        let sv = crate::linalg::singular_values(crate::linalg::from_rows(&m));
        if sv[2].is_nan() || sv[2] <= 1e-9 * sv[0] {
            cx.err(
                path,
                "matrix must be invertible (well conditioned: smallest singular value > 1e-9 x largest)",
            );
            return None;
        }
        Some(m)
    }
    fn write(&self) -> Value {
        Value::Array(self.iter().map(|r| v3(*r)).collect())
    }
}

impl FieldValue for RepeatCount {
    fn parse(cx: &mut Cx, v: &Value, path: &JsonPath, _: &Rule) -> Option<Self> {
        if v.is_array() {
            let Some(a) = v.as_array().filter(|a| a.len() == 3) else {
                cx.err(path, "must be an integer or 3 integers, each >= 1");
                return None;
            };
            let mut out = [0u32; 3];
            for i in 0..3 {
                out[i] = cx.int_value(&a[i], &path.index(i), 1, 1_000_000)? as u32;
            }
            Some(RepeatCount::PerAxis(out))
        } else {
            cx.int_value(v, path, 1, 1_000_000)
                .map(|n| RepeatCount::All(n as u32))
        }
    }
    fn write(&self) -> Value {
        match self {
            RepeatCount::All(n) => json!(n),
            RepeatCount::PerAxis(a) => json!(a),
        }
    }
}

impl FieldValue for Vec<Axis> {
    fn parse(cx: &mut Cx, v: &Value, path: &JsonPath, _: &Rule) -> Option<Self> {
        let Some(arr) = v.as_array() else {
            cx.err(
                path,
                "must be a list of distinct axes among \"x\", \"y\", \"z\"",
            );
            return None;
        };
        let mut out: Vec<Axis> = Vec::new();
        for (i, a) in arr.iter().enumerate() {
            let p = path.index(i);
            let ax: Axis = choice(cx, a, &p)?;
            if out.contains(&ax) {
                cx.err(p, "each axis may appear once");
                return None;
            }
            out.push(ax);
        }
        Some(out)
    }
    fn write(&self) -> Value {
        Value::Array(self.iter().map(|a| json!(a.name())).collect())
    }
}

/// A field's JSON in the registry: `None`, or a function making it.
macro_rules! field_json {
    () => {
        None
    };
    ($e:expr) => {
        Some(|| serde_json::to_value($e).unwrap_or(Value::Null))
    };
}
pub(crate) use field_json;
