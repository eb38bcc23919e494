//! The scene document of `SCENE_FORMAT.md` as Rust values: a camera, lights, render settings and
//! a node tree whose nodes carry stable [`NodeId`]s.
//!
//! Optional fields stay `Option`s so that saving writes back exactly what was loaded; the
//! defaults of the format are applied by accessor methods, never by rewriting the document.

mod fields;
mod parse;
pub mod random;
mod write;

pub use parse::{
    LoadError, MAX_DEPTH, MAX_NODES, SceneError, from_json_str, from_json_value, json_value,
    load_file,
};
pub use write::{INDENT_LEVELS, pretty, to_json_compact, to_json_string, to_json_value};

pub use fields::{
    ANY, Arity, Choice, EACH_POSITIVE, FieldInfo, Group, KindInfo, NON_NEGATIVE, POSITIVE, Rule,
};

use fields::{Slot, choice_enum, field_json};
use glam::DVec3;
use random::{Always, Maybe, With};
use random::{AnyChoice, Draw, Kids};
use random::{bezier_points, mirror_axes, repeat_count, repeat_period, soft_keys};
use random::{unit_vector, well_conditioned_matrix};
use serde_json::{Map, Value};

/// Largest image side in pixels the tools accept (documented in the README).
pub const MAX_IMAGE_SIDE: u32 = 16384;
/// Largest image area in pixels (64 megapixels: the full-resolution buffers stay under ~2 GB).
pub const MAX_IMAGE_PIXELS: u64 = 64 * 1024 * 1024;
/// Largest number of noise octaves (beyond ~24 octaves the frequencies exceed f64 resolution).
pub const MAX_OCTAVES: u32 = 24;

/// Identifies a node for the lifetime of a loaded document (assigned in preorder on load).
#[derive(Copy, Clone, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct NodeId(pub u64);

#[derive(Clone, Debug, PartialEq)]
pub struct Scene {
    pub camera: Camera,
    pub background: Option<DVec3>,
    pub lights: Option<Vec<Light>>,
    pub render: RenderSettings,
    pub root: Node,
    pub extra: Option<Map<String, Value>>,
}

#[derive(Clone, Debug, PartialEq)]
pub struct Camera {
    pub eye: DVec3,
    pub target: DVec3,
    pub up: DVec3,
    pub fov_y: Option<f64>,
}

impl Camera {
    pub fn fov_y_deg(&self) -> f64 {
        self.fov_y.unwrap_or(40.0)
    }

    /// The view's unit forward, right and up vectors and tan(fov_y / 2), as SCENE_FORMAT.md
    /// defines them.
    pub fn basis(&self) -> (DVec3, DVec3, DVec3, f64) {
        let forward = (self.target - self.eye).normalize();
        let right = forward.cross(self.up).normalize();
        let up = right.cross(forward);
        (
            forward,
            right,
            up,
            (self.fov_y_deg().to_radians() * 0.5).tan(),
        )
    }
}

#[derive(Clone, Debug, PartialEq, Default)]
pub struct RenderSettings {
    /// Whether the document had a `render` object at all (so saving reproduces it).
    pub present: bool,
    pub width: Option<u32>,
    pub height: Option<u32>,
    pub max_steps: Option<u32>,
    pub max_distance: Option<f64>,
    pub epsilon: Option<f64>,
}

impl RenderSettings {
    pub fn width(&self) -> u32 {
        self.width.unwrap_or(640)
    }
    pub fn height(&self) -> u32 {
        self.height.unwrap_or(480)
    }
    pub fn max_steps(&self) -> u32 {
        self.max_steps.unwrap_or(512)
    }
    pub fn max_distance(&self) -> f64 {
        self.max_distance.unwrap_or(100.0)
    }
    pub fn epsilon(&self) -> f64 {
        self.epsilon.unwrap_or(1e-3)
    }
}

#[derive(Clone, Debug, PartialEq)]
pub enum LightKind {
    /// `direction` is the direction the light travels (as written; normalised where used).
    Directional {
        direction: DVec3,
    },
    Point {
        position: DVec3,
    },
}

#[derive(Clone, Debug, PartialEq)]
pub struct Light {
    pub kind: LightKind,
    pub color: Option<DVec3>,
    pub intensity: Option<f64>,
    pub shadow_softness: Option<f64>,
}

impl Light {
    pub fn color(&self) -> DVec3 {
        self.color.unwrap_or(DVec3::ONE)
    }
    pub fn intensity(&self) -> f64 {
        self.intensity.unwrap_or(1.0)
    }
    pub fn softness(&self) -> f64 {
        self.shadow_softness.unwrap_or(0.0)
    }
}

impl Scene {
    pub fn background(&self) -> DVec3 {
        self.background.unwrap_or(DVec3::ZERO)
    }

    /// The lights in effect: the document's list, or the format's default single light.
    pub fn lights(&self) -> Vec<Light> {
        match &self.lights {
            Some(l) => l.clone(),
            None => vec![Light {
                kind: LightKind::Directional {
                    direction: DVec3::new(-0.4, -1.0, -0.3),
                },
                color: None,
                intensity: None,
                shadow_softness: None,
            }],
        }
    }
}

choice_enum!(Axis {
    X = "x",
    Y = "y",
    Z = "z",
});

impl Axis {
    pub fn index(self) -> usize {
        self as usize
    }
}

choice_enum!(Falloff {
    /// Hart Eq. 31: 2r³/R³ − 3r²/R² + 1.
    Cubic = "cubic",
    /// Wyvill et al.: (1 − r²/R²)³.
    Wyvill = "wyvill",
});

choice_enum!(BlendMode {
    Polynomial = "polynomial",
    Exponential = "exponential",
    Pseudonorm = "pseudonorm",
});

choice_enum!(BlendOp {
    Union = "union",
    Intersection = "intersection",
    Difference = "difference",
});

#[derive(Clone, Debug, PartialEq)]
pub struct SoftKey {
    pub center: DVec3,
    pub radius: f64,
    pub weight: f64,
}

/// `repeat.count`: one limit for every axis, or one per axis.
#[derive(Clone, Debug, PartialEq)]
pub enum RepeatCount {
    All(u32),
    PerAxis([u32; 3]),
}

impl RepeatCount {
    pub fn per_axis(&self) -> [u32; 3] {
        match self {
            RepeatCount::All(n) => [*n; 3],
            RepeatCount::PerAxis(a) => *a,
        }
    }
}

/// Expands `kinds::node_kinds!` into the scene's side of the registry: `NodeKind`, the
/// `KINDS` table (names, groups, arity, fields, templates, twins), children access, and the
/// per-kind parse, write and random functions that `parse.rs`, `write.rs` and `random.rs` call.
macro_rules! kind_table {
    ($( $V:ident = $name:literal, $group:ident, $arity:ident {
        $( $f:ident : $t:ty { rule: $rule:expr $(, template: $tm:expr)? $(, default: $df:expr)?, random: $r:expr } ),* $(,)?
    } twins [ $($twin:literal),* ]; )*) => {
        /// A node's kind and its fields, as `SCENE_FORMAT.md` names them.
        #[derive(Clone, Debug, PartialEq)]
        pub enum NodeKind { $( $V { $( $f: $t ),* } ),* }

        /// Registry indices of the kinds.
        #[allow(dead_code)]
        enum Index { $($V),* }

        /// Every node kind of the format, in the format's order.
        pub static KINDS: &[KindInfo] = &[ $( KindInfo {
            name: $name,
            group: Group::$group,
            arity: Arity::$arity,
            fields: &[ $( FieldInfo {
                name: stringify!($f),
                optional: <$t as Slot>::OPTIONAL,
                children: <$t as Slot>::CHILDREN,
                choices: <$t as Slot>::CHOICES,
                template: field_json!($($tm)?),
                default: field_json!($($df)?),
            } ),* ],
            twins: &[$($twin),*],
        } ),* ];

        impl NodeKind {
            /// The `"type"` string of this kind.
            pub fn type_name(&self) -> &'static str {
                match self { $( NodeKind::$V { .. } => $name ),* }
            }

            /// The registry entry of this kind.
            pub fn info(&self) -> &'static KindInfo {
                let i = match self { $( NodeKind::$V { .. } => Index::$V ),* };
                &KINDS[i as usize]
            }

            fn kids(&self) -> &[Node] {
                match self { $( NodeKind::$V { $($f),* } => {
                    let mut k: &[Node] = &[];
                    $( if <$t as Slot>::CHILDREN { k = Slot::kids($f); } )*
                    k
                } ),* }
            }

            fn take_kids(&mut self, out: &mut Vec<Node>) {
                match self { $( NodeKind::$V { $($f),* } => {
                    $( Slot::take_kids($f, out); )*
                } ),* }
            }

            /// Writes the fields (children last) into a node's JSON object.
            fn write_fields(&self, m: &mut Map<String, Value>) {
                match self { $( NodeKind::$V { $($f),* } => {
                    $( if !<$t as Slot>::CHILDREN && let Some(v) = Slot::write($f) {
                        m.insert(stringify!($f).into(), v);
                    } )*
                    $( if <$t as Slot>::CHILDREN && let Some(v) = Slot::write($f) {
                        m.insert(stringify!($f).into(), v);
                    } )*
                } ),* }
            }

            /// Reads the fields of a node of type `ty` (fields first, then children); `None`
            /// for an unknown type, `Some(None)` when a rule was broken (and reported).
            fn parse_fields(cx: &mut parse::Cx, ty: &str, o: &mut parse::Obj, depth: usize) -> Option<Option<NodeKind>> {
                match ty {
                    $( $name => {
                        $( let mut $f: Option<$t> = None; )*
                        $( if !<$t as Slot>::CHILDREN { $f = <$t as Slot>::read(cx, o, stringify!($f), &$rule, depth); } )*
                        $( if <$t as Slot>::CHILDREN { $f = <$t as Slot>::read(cx, o, stringify!($f), &$rule, depth); } )*
                        Some(match ($($f,)*) {
                            ($(Some($f),)*) => Some(NodeKind::$V { $($f),* }),
                            _ => None,
                        })
                    } )*
                    _ => None,
                }
            }

            /// A kind of type `ty` with random valid fields; `None` for an unknown type.
            fn random_fields(ty: &str, g: &mut random::Gen) -> Option<NodeKind> {
                match ty {
                    $( $name => Some(NodeKind::$V { $( $f: Draw::<$t>::draw(&$r, g) ),* }), )*
                    _ => None,
                }
            }
        }
    };
}

crate::kinds::node_kinds!(kind_table);

/// A node of the tree. Dropping is iterative, so trees of any depth free without recursion.
#[derive(Clone, Debug, PartialEq)]
pub struct Node {
    pub id: NodeId,
    pub name: Option<String>,
    pub color: Option<DVec3>,
    pub extra: Option<Map<String, Value>>,
    pub kind: NodeKind,
}

impl Node {
    pub fn new(id: NodeId, kind: NodeKind) -> Node {
        Node {
            id,
            name: None,
            color: None,
            extra: None,
            kind,
        }
    }

    /// The `"type"` string of this node.
    pub fn type_name(&self) -> &'static str {
        self.kind.type_name()
    }

    pub fn children(&self) -> &[Node] {
        self.kind.kids()
    }

    /// Number of nodes in this subtree (iterative).
    pub fn count(&self) -> usize {
        let mut n = 0;
        let mut stack = vec![self];
        while let Some(node) = stack.pop() {
            n += 1;
            stack.extend(node.children());
        }
        n
    }

    fn take_children_into(&mut self, out: &mut Vec<Node>) {
        self.kind.take_kids(out);
    }
}

impl Drop for Node {
    fn drop(&mut self) {
        let mut stack = Vec::new();
        self.take_children_into(&mut stack);
        while let Some(mut n) = stack.pop() {
            n.take_children_into(&mut stack);
        }
    }
}

/// The registry entry of a `"type"`.
pub fn kind_info(ty: &str) -> Option<&'static KindInfo> {
    KINDS.iter().find(|k| k.name == ty)
}

/// All node types of the format, in the format's order.
pub fn all_types() -> impl Iterator<Item = &'static str> {
    KINDS.iter().map(|k| k.name)
}

/// The node types of one group.
pub fn types_in(group: Group) -> impl Iterator<Item = &'static str> {
    KINDS
        .iter()
        .filter(move |k| k.group == group)
        .map(|k| k.name)
}

/// The built-in default scene (also `assets/scenes/default.json`).
pub const DEFAULT_SCENE_JSON: &str = include_str!("../../assets/scenes/default.json");

/// Every asset scene, built in (what `zeno bench` measures without arguments), by file stem.
pub const ASSET_SCENES: [(&str, &str); 11] = [
    ("city", include_str!("../../assets/scenes/city.json")),
    (
        "creases-cube",
        include_str!("../../assets/scenes/creases-cube.json"),
    ),
    (
        "creases-cylinders",
        include_str!("../../assets/scenes/creases-cylinders.json"),
    ),
    ("default", DEFAULT_SCENE_JSON),
    ("lava", include_str!("../../assets/scenes/lava.json")),
    ("logo", include_str!("../../assets/scenes/logo.json")),
    ("muscle", include_str!("../../assets/scenes/muscle.json")),
    (
        "nine-spheres",
        include_str!("../../assets/scenes/nine-spheres.json"),
    ),
    ("rock", include_str!("../../assets/scenes/rock.json")),
    ("sphere", include_str!("../../assets/scenes/sphere.json")),
    (
        "tori-blend",
        include_str!("../../assets/scenes/tori-blend.json"),
    ),
];

/// A built-in asset scene by file stem.
pub fn asset_scene(name: &str) -> Option<Scene> {
    let (_, json) = ASSET_SCENES.iter().find(|(n, _)| *n == name)?;
    from_json_str(json, &format!("<built-in {name}.json>")).ok()
}

/// The built-in default scene, parsed. The asset is checked by a test, so this cannot fail.
pub fn default_scene() -> Scene {
    from_json_str(DEFAULT_SCENE_JSON, "<built-in default scene>")
        .expect("built-in default scene is valid")
}

/// What File > New starts from: a ground plane under one key light, seen by the default
/// camera (the default scene's), so that the first added primitive stands on something.
pub const EMPTY_SCENE_JSON: &str = r#"{
  "format": "zeno-scene",
  "version": 1,
  "camera": { "eye": [4.2, 2.6, 6.0], "target": [0, 0.55, 0], "up": [0, 1, 0], "fov_y": 42 },
  "background": [0.05, 0.06, 0.08],
  "lights": [
    { "type": "directional", "direction": [-0.5, -1, -0.35], "color": [1, 0.95, 0.88],
      "intensity": 1.0, "shadow_softness": 0.08 }
  ],
  "render": { "width": 640, "height": 480 },
  "root": {
    "type": "union",
    "name": "scene",
    "children": [
      { "type": "plane", "name": "ground", "normal": [0, 1, 0], "offset": 0,
        "color": [0.55, 0.55, 0.58] }
    ]
  }
}"#;

/// The empty scene of File > New, parsed (checked by a test, so this cannot fail).
pub fn empty_scene() -> Scene {
    from_json_str(EMPTY_SCENE_JSON, "<built-in empty scene>")
        .expect("built-in empty scene is valid")
}
