//! The scene document of `SCENE_FORMAT.md` as Rust values: a camera, lights, render settings and
//! a node tree whose nodes carry stable [`NodeId`]s.
//!
//! Optional fields stay `Option`s so that saving writes back exactly what was loaded; the
//! defaults of the format are applied by accessor methods, never by rewriting the document.

mod parse;
pub mod random;
mod write;

pub use parse::{LoadError, MAX_DEPTH, MAX_NODES, SceneError, from_json_str, load_file};
pub use write::{to_json_string, to_json_value};

use glam::DVec3;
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

#[derive(Copy, Clone, Debug, PartialEq, Eq)]
pub enum Axis {
    X,
    Y,
    Z,
}

impl Axis {
    pub fn index(self) -> usize {
        self as usize
    }
    pub fn name(self) -> &'static str {
        ["x", "y", "z"][self as usize]
    }
}

#[derive(Copy, Clone, Debug, PartialEq, Eq)]
pub enum Falloff {
    /// Hart Eq. 31: 2r³/R³ − 3r²/R² + 1.
    Cubic,
    /// Wyvill et al.: (1 − r²/R²)³.
    Wyvill,
}

#[derive(Copy, Clone, Debug, PartialEq, Eq)]
pub enum BlendMode {
    Polynomial,
    Exponential,
    Pseudonorm,
}

#[derive(Copy, Clone, Debug, PartialEq, Eq)]
pub enum BlendOp {
    Union,
    Intersection,
    Difference,
}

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

#[derive(Clone, Debug, PartialEq)]
pub enum NodeKind {
    Sphere {
        radius: f64,
    },
    Plane {
        normal: DVec3,
        offset: f64,
    },
    Box {
        half_extents: DVec3,
        rounding: Option<f64>,
    },
    Cylinder {
        radius: f64,
        half_height: Option<f64>,
    },
    Cone {
        angle: f64,
        height: Option<f64>,
    },
    Torus {
        major_radius: f64,
        minor_radius: f64,
    },
    Capsule {
        a: Option<DVec3>,
        b: Option<DVec3>,
        radius: f64,
    },
    Ellipsoid {
        radii: DVec3,
    },
    Superquadric {
        radii: DVec3,
        p: f64,
        q: f64,
    },
    BezierTube {
        points: Vec<DVec3>,
        radius: f64,
    },
    SoftObjects {
        threshold: f64,
        keys: Vec<SoftKey>,
        falloff: Option<Falloff>,
    },
    Union {
        children: Vec<Node>,
    },
    Intersection {
        children: Vec<Node>,
    },
    Difference {
        children: Vec<Node>,
    },
    Complement {
        child: Box<Node>,
    },
    Blend {
        children: Vec<Node>,
        radius: f64,
        mode: Option<BlendMode>,
        degree: Option<f64>,
        op: Option<BlendOp>,
    },
    Offset {
        child: Box<Node>,
        distance: f64,
    },
    Shell {
        child: Box<Node>,
        thickness: f64,
    },
    Transform {
        child: Box<Node>,
        translate: Option<DVec3>,
        rotate: Option<DVec3>,
        scale: Option<f64>,
    },
    Linear {
        child: Box<Node>,
        /// Row-major rows.
        matrix: [DVec3; 3],
    },
    Taper {
        child: Box<Node>,
        axis: Axis,
        start_scale: f64,
        end_scale: f64,
        length: f64,
    },
    Twist {
        child: Box<Node>,
        rate: f64,
        bound_radius: f64,
    },
    Bend {
        child: Box<Node>,
        rate: f64,
    },
    Repeat {
        child: Box<Node>,
        period: DVec3,
        count: Option<RepeatCount>,
    },
    Mirror {
        child: Box<Node>,
        axes: Vec<Axis>,
    },
    Displace {
        child: Box<Node>,
        amplitude: f64,
        frequency: f64,
        octaves: Option<u32>,
        beta: Option<u32>,
        seed: Option<i64>,
    },
}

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
        use NodeKind::*;
        match &self.kind {
            Union { children }
            | Intersection { children }
            | Difference { children }
            | Blend { children, .. } => children,
            Complement { child }
            | Offset { child, .. }
            | Shell { child, .. }
            | Transform { child, .. }
            | Linear { child, .. }
            | Taper { child, .. }
            | Twist { child, .. }
            | Bend { child, .. }
            | Repeat { child, .. }
            | Mirror { child, .. }
            | Displace { child, .. } => std::slice::from_ref(&**child),
            _ => &[],
        }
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
        use NodeKind::*;
        match &mut self.kind {
            Union { children }
            | Intersection { children }
            | Difference { children }
            | Blend { children, .. } => out.append(children),
            Complement { child }
            | Offset { child, .. }
            | Shell { child, .. }
            | Transform { child, .. }
            | Linear { child, .. }
            | Taper { child, .. }
            | Twist { child, .. }
            | Bend { child, .. }
            | Repeat { child, .. }
            | Mirror { child, .. }
            | Displace { child, .. }
                if !child.children().is_empty() =>
            {
                let leaf = Node::new(child.id, Sphere { radius: 1.0 });
                out.push(std::mem::replace(&mut **child, leaf));
            }
            _ => {}
        }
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

impl NodeKind {
    pub fn type_name(&self) -> &'static str {
        use NodeKind::*;
        match self {
            Sphere { .. } => "sphere",
            Plane { .. } => "plane",
            Box { .. } => "box",
            Cylinder { .. } => "cylinder",
            Cone { .. } => "cone",
            Torus { .. } => "torus",
            Capsule { .. } => "capsule",
            Ellipsoid { .. } => "ellipsoid",
            Superquadric { .. } => "superquadric",
            BezierTube { .. } => "bezier_tube",
            SoftObjects { .. } => "soft_objects",
            Union { .. } => "union",
            Intersection { .. } => "intersection",
            Difference { .. } => "difference",
            Complement { .. } => "complement",
            Blend { .. } => "blend",
            Offset { .. } => "offset",
            Shell { .. } => "shell",
            Transform { .. } => "transform",
            Linear { .. } => "linear",
            Taper { .. } => "taper",
            Twist { .. } => "twist",
            Bend { .. } => "bend",
            Repeat { .. } => "repeat",
            Mirror { .. } => "mirror",
            Displace { .. } => "displace",
        }
    }
}

/// Every `"type"` of the format, grouped as the format's tables group them.
pub const PRIMITIVE_TYPES: &[&str] = &[
    "sphere",
    "plane",
    "box",
    "cylinder",
    "cone",
    "torus",
    "capsule",
    "ellipsoid",
    "superquadric",
    "bezier_tube",
    "soft_objects",
];
pub const OPERATION_TYPES: &[&str] = &[
    "union",
    "intersection",
    "difference",
    "complement",
    "blend",
    "offset",
    "shell",
];
pub const DEFORMATION_TYPES: &[&str] = &[
    "transform",
    "linear",
    "taper",
    "twist",
    "bend",
    "repeat",
    "mirror",
];
pub const NOISE_TYPES: &[&str] = &["displace"];

/// All node types of the format.
pub fn all_types() -> impl Iterator<Item = &'static str> {
    PRIMITIVE_TYPES
        .iter()
        .chain(OPERATION_TYPES)
        .chain(DEFORMATION_TYPES)
        .chain(NOISE_TYPES)
        .copied()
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
  "camera": { "eye": [4.2, 2.6, 6.0], "target": [0, 0.55, 0], "up": [0, 1, 0], "fov_y": 38 },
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
