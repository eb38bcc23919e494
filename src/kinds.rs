//! The node-kind registry: one declaration per kind of `SCENE_FORMAT.md`, and one per leaf
//! evaluation (a primitive as the compiler lowers it), as table macros in the spirit of
//! Fidget's opcode table. Each table hands itself to a callback macro, so every layer expands
//! it into what it needs without importing the layers above:
//!
//! - `scene` generates `NodeKind`, type names, groups, arity, field parsing and writing, the
//!   editor's templates, optional fields and choice lists, random generation and the table of
//!   CPU/WGSL twins (`scene::KINDS`).
//! - `compile` generates `Prim` (the leaf evaluations with their named parameter layouts and
//!   the upload), `eval` their CPU dispatch, `compile::wgsl` their WGSL calls.
//!
//! The maths stays hand-written in exhaustive matches (`compile::lower` for the Lipschitz
//! rules, `eval::prims` and `shaders/prims.wgsl` for the distances), so a kind declared here
//! but not given its maths is a compile error, not a silent fallback.
//!
//! A field is `name: Type { rule: R, [template: JSON,] [default: JSON,] random: D }`:
//! `rule` is checked on load (`scene::Rule`), `template` is its value in a new node from the
//! editor (omitted: the new node lacks the optional field), `default` is what the inspector
//! adds for a missing optional field, `random` draws valid values (`scene::random::Draw`).
//! An `Option<T>` field is optional; `child` / `children` fields hold the node's children.

/// Every node kind of the format: variant, `"type"`, group, arity, fields, twins (the
/// functions of the same name in `src/eval` and `shaders/` it relies on).
macro_rules! node_kinds {
    ($then:ident) => {
        $then! {
            Sphere = "sphere", Primitive, Leaf {
                radius: f64 { rule: POSITIVE, template: 0.5, random: (0.2, 1.2) },
            } twins ["sd_sphere"];
            Plane = "plane", Primitive, Leaf {
                normal: DVec3 { rule: Rule::NonZero("normal must be non-zero"), template: [0.0, 1.0, 0.0], random: With(unit_vector) },
                offset: f64 { rule: ANY, template: -1.0, random: (-1.0, 1.0) },
            } twins ["sd_plane"];
            Box = "box", Primitive, Leaf {
                half_extents: DVec3 { rule: EACH_POSITIVE, template: [0.4, 0.4, 0.4], random: (0.2, 1.0) },
                rounding: Option<f64> { rule: NON_NEGATIVE, default: 0.0, random: Always((0.0, 0.2)) },
            } twins ["sd_box"];
            Cylinder = "cylinder", Primitive, Leaf {
                radius: f64 { rule: POSITIVE, template: 0.3, random: (0.2, 1.0) },
                half_height: Option<f64> { rule: POSITIVE, template: 0.5, default: 0.5, random: Maybe(0.8, (0.2, 1.0)) },
            } twins ["sd_cylinder", "sd_cylinder_inf"];
            Cone = "cone", Primitive, Leaf {
                angle: f64 { rule: Rule::Num(|x| x > 0.0 && x < 90.0, "angle is in degrees from the axis, in (0, 90)"), template: 30.0, random: (5.0, 80.0) },
                height: Option<f64> { rule: POSITIVE, template: 1.0, default: 1.0, random: Maybe(0.8, (0.3, 1.5)) },
            } twins ["sd_cone", "sd_cone_inf"];
            Torus = "torus", Primitive, Leaf {
                major_radius: f64 { rule: POSITIVE, template: 0.5, random: (0.4, 1.0) },
                minor_radius: f64 { rule: POSITIVE, template: 0.15, random: (0.05, 0.35) },
            } twins ["sd_torus"];
            Capsule = "capsule", Primitive, Leaf {
                a: Option<DVec3> { rule: ANY, template: [0.0, -0.4, 0.0], default: [0.0, -0.5, 0.0], random: Always((-0.7, 0.7)) },
                b: Option<DVec3> { rule: ANY, template: [0.0, 0.4, 0.0], default: [0.0, 0.5, 0.0], random: Always((-0.7, 0.7)) },
                radius: f64 { rule: POSITIVE, template: 0.2, random: (0.1, 0.5) },
            } twins ["sd_capsule"];
            Ellipsoid = "ellipsoid", Primitive, Leaf {
                radii: DVec3 { rule: EACH_POSITIVE, template: [0.6, 0.4, 0.3], random: (0.2, 1.2) },
            } twins ["sd_ellipsoid"];
            Superquadric = "superquadric", Primitive, Leaf {
                radii: DVec3 { rule: EACH_POSITIVE, template: [0.5, 0.5, 0.5], random: (0.3, 1.0) },
                p: f64 { rule: POSITIVE, template: 4.0, random: (1.0, 8.0) },
                q: f64 { rule: POSITIVE, template: 4.0, random: (1.0, 8.0) },
            } twins ["sd_superquadric", "pq_norm"];
            BezierTube = "bezier_tube", Primitive, Leaf {
                points: Vec<DVec3> { rule: Rule::ControlPoints, template: [[-0.6, 0.0, 0.0], [-0.2, 0.5, 0.0], [0.2, -0.5, 0.0], [0.6, 0.0, 0.0]], random: With(bezier_points) },
                radius: f64 { rule: POSITIVE, template: 0.1, random: (0.05, 0.3) },
            } twins ["sd_bezier_tube", "bezier"];
            SoftObjects = "soft_objects", Primitive, Leaf {
                threshold: f64 { rule: POSITIVE, template: 0.5, random: (0.2, 0.8) },
                keys: Vec<SoftKey> { rule: ANY, template: serde_json::json!([
                    {"center": [-0.3, 0.0, 0.0], "radius": 0.6, "weight": 1},
                    {"center": [0.3, 0.0, 0.0], "radius": 0.6, "weight": 1}]), random: With(soft_keys) },
                falloff: Option<Falloff> { rule: ANY, default: "cubic", random: Always(AnyChoice) },
            } twins ["sd_soft_objects_raw", "falloff_cubic", "falloff_wyvill"];
            HexPrism = "hex_prism", Primitive, Leaf {
                apothem: f64 { rule: POSITIVE, template: 0.4, random: (0.2, 1.0) },
                half_height: f64 { rule: POSITIVE, template: 0.5, random: (0.2, 1.0) },
            } twins ["sd_hex_prism"];
            Union = "union", Operation, Many {
                children: Vec<Node> { rule: ANY, random: Kids },
            } twins ["op_union"];
            Intersection = "intersection", Operation, Many {
                children: Vec<Node> { rule: ANY, random: Kids },
            } twins ["op_intersection"];
            Difference = "difference", Operation, Many {
                children: Vec<Node> { rule: ANY, random: Kids },
            } twins ["op_difference"];
            Complement = "complement", Operation, One {
                child: Box<Node> { rule: ANY, random: Kids },
            } twins ["op_complement"];
            Blend = "blend", Operation, Many {
                children: Vec<Node> { rule: ANY, random: Kids },
                radius: f64 { rule: POSITIVE, template: 0.2, random: (0.05, 0.6) },
                mode: Option<BlendMode> { rule: ANY, default: "polynomial", random: Always(AnyChoice) },
                degree: Option<f64> { rule: Rule::Num(|x| x >= 1.0, "must be >= 1"), default: 2.0, random: Always((1.0, 8.0)) },
                op: Option<BlendOp> { rule: ANY, default: "union", random: Always(AnyChoice) },
            } twins ["smin_polynomial", "smin_exponential", "smin_pseudonorm", "union_weight"];
            Offset = "offset", Operation, One {
                child: Box<Node> { rule: ANY, random: Kids },
                distance: f64 { rule: ANY, template: 0.05, random: (-0.1, 0.3) },
            } twins ["op_offset"];
            Shell = "shell", Operation, One {
                child: Box<Node> { rule: ANY, random: Kids },
                thickness: f64 { rule: POSITIVE, template: 0.02, random: (0.01, 0.2) },
            } twins ["op_shell"];
            Transform = "transform", Deformation, One {
                child: Box<Node> { rule: ANY, random: Kids },
                translate: Option<DVec3> { rule: ANY, template: [0.0, 0.0, 0.0], default: [0.0, 0.0, 0.0], random: Always((-1.0, 1.0)) },
                rotate: Option<DVec3> { rule: ANY, default: [0.0, 0.0, 0.0], random: Always((-180.0, 180.0)) },
                scale: Option<f64> { rule: POSITIVE, default: 1.0, random: Always((0.3, 2.0)) },
            } twins ["map_transform"];
            Linear = "linear", Deformation, One {
                child: Box<Node> { rule: ANY, random: Kids },
                matrix: [DVec3; 3] { rule: ANY, template: [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]], random: With(well_conditioned_matrix) },
            } twins ["map_linear"];
            Taper = "taper", Deformation, One {
                child: Box<Node> { rule: ANY, random: Kids },
                axis: Axis { rule: ANY, template: "y", random: AnyChoice },
                start_scale: f64 { rule: POSITIVE, template: 1.0, random: (0.3, 1.5) },
                end_scale: f64 { rule: POSITIVE, template: 0.5, random: (0.3, 1.5) },
                length: f64 { rule: POSITIVE, template: 1.0, random: (0.5, 2.0) },
            } twins ["map_taper", "value_taper"];
            Twist = "twist", Deformation, One {
                child: Box<Node> { rule: ANY, random: Kids },
                rate: f64 { rule: ANY, template: 45.0, random: (-90.0, 90.0) },
                bound_radius: f64 { rule: POSITIVE, template: 1.0, random: (1.0, 2.5) },
            } twins ["map_twist", "value_twist"];
            Bend = "bend", Deformation, One {
                child: Box<Node> { rule: ANY, random: Kids },
                rate: f64 { rule: ANY, template: 20.0, random: (-40.0, 40.0) },
            } twins ["map_bend", "value_bend"];
            Repeat = "repeat", Deformation, One {
                child: Box<Node> { rule: ANY, random: Kids },
                period: DVec3 { rule: Rule::Each(|x| x >= 0.0, "each period must be >= 0"), template: [2.0, 0.0, 2.0], random: With(repeat_period) },
                count: Option<RepeatCount> { rule: ANY, template: 3, default: 3, random: Maybe(0.5, With(repeat_count)) },
            } twins ["map_repeat", "value_repeat"];
            Mirror = "mirror", Deformation, One {
                child: Box<Node> { rule: ANY, random: Kids },
                axes: Vec<Axis> { rule: ANY, template: ["x"], random: With(mirror_axes) },
            } twins ["map_mirror"];
            Displace = "displace", Noise, One {
                child: Box<Node> { rule: ANY, random: Kids },
                amplitude: f64 { rule: ANY, template: 0.05, random: (-0.3, 0.3) },
                frequency: f64 { rule: POSITIVE, template: 4.0, random: (0.5, 4.0) },
                octaves: Option<u32> { rule: Rule::Int(1, MAX_OCTAVES as i64), template: 3, default: 1, random: Always((1, 6)) },
                beta: Option<u32> { rule: Rule::OneOf(&[1, 2], "must be 1 or 2"), default: 2, random: Always((1, 2)) },
                seed: Option<i64> { rule: Rule::Int(i64::MIN + 1, i64::MAX), default: 0, random: Always((0, 999)) },
            } twins ["value_displace", "fractal_noise", "noise"];
        }
    };
}
pub(crate) use node_kinds;

/// Every leaf evaluation: the `Prim` variant with its parameters in upload order (their named
/// layout: `f64` one float, `DVec3` three), and the distance function of that name in
/// `src/eval/prims.rs` and `shaders/prims.wgsl`, called as `f(p, params...)`. Lowering
/// (`compile::lower`) maps a scene kind to one of these with its Lipschitz rules.
macro_rules! leaf_ops {
    ($then:ident) => {
        $then! {
            Sphere { r: f64 } => sd_sphere;
            Plane { n: DVec3, offset: f64 } => sd_plane;
            Box { h: DVec3, r: f64 } => sd_box;
            CylinderInf { r: f64 } => sd_cylinder_inf;
            Cylinder { r: f64, hh: f64 } => sd_cylinder;
            ConeInf { sin_a: f64, cos_a: f64 } => sd_cone_inf;
            Cone { tan_a: f64, height: f64 } => sd_cone;
            Torus { major: f64, minor: f64 } => sd_torus;
            Capsule { a: DVec3, b: DVec3, r: f64 } => sd_capsule;
            // (|p / radii| − 1) · min(radii): `scale` is min(radii) over the gradient bound.
            Ellipsoid { inv_radii: DVec3, scale: f64 } => sd_ellipsoid;
            Superquadric { inv_radii: DVec3, p: f64, q: f64, scale: f64 } => sd_superquadric;
            HexPrism { apothem: f64, hh: f64 } => sd_hex_prism;
        }
    };
}
pub(crate) use leaf_ops;
