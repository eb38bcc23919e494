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

fn axis(a: Axis) -> Value {
    json!(a.name())
}

fn node(n: &Node) -> Value {
    stacker::maybe_grow(64 * 1024, 16 << 20, || node_inner(n))
}

fn node_inner(n: &Node) -> Value {
    use NodeKind::*;
    let mut m = Map::new();
    m.insert("type".into(), json!(n.type_name()));
    put(&mut m, "name", n.name.as_ref().map(|s| json!(s)));
    put(&mut m, "color", n.color.map(v3));
    let kids = |c: &[Node]| Value::Array(c.iter().map(node).collect());
    match &n.kind {
        Sphere { radius } => put(&mut m, "radius", Some(json!(radius))),
        Plane { normal, offset } => {
            m.insert("normal".into(), v3(*normal));
            m.insert("offset".into(), json!(offset));
        }
        Box {
            half_extents,
            rounding,
        } => {
            m.insert("half_extents".into(), v3(*half_extents));
            put(&mut m, "rounding", rounding.map(|x| json!(x)));
        }
        Cylinder {
            radius,
            half_height,
        } => {
            m.insert("radius".into(), json!(radius));
            put(&mut m, "half_height", half_height.map(|x| json!(x)));
        }
        Cone { angle, height } => {
            m.insert("angle".into(), json!(angle));
            put(&mut m, "height", height.map(|x| json!(x)));
        }
        Torus {
            major_radius,
            minor_radius,
        } => {
            m.insert("major_radius".into(), json!(major_radius));
            m.insert("minor_radius".into(), json!(minor_radius));
        }
        Capsule { a, b, radius } => {
            put(&mut m, "a", a.map(v3));
            put(&mut m, "b", b.map(v3));
            m.insert("radius".into(), json!(radius));
        }
        Ellipsoid { radii } => put(&mut m, "radii", Some(v3(*radii))),
        Superquadric { radii, p, q } => {
            m.insert("radii".into(), v3(*radii));
            m.insert("p".into(), json!(p));
            m.insert("q".into(), json!(q));
        }
        BezierTube { points, radius } => {
            m.insert(
                "points".into(),
                Value::Array(points.iter().map(|p| v3(*p)).collect()),
            );
            m.insert("radius".into(), json!(radius));
        }
        SoftObjects {
            threshold,
            keys,
            falloff,
        } => {
            m.insert("threshold".into(), json!(threshold));
            let keys = keys
                .iter()
                .map(|k| json!({"center": v3(k.center), "radius": k.radius, "weight": k.weight}))
                .collect();
            m.insert("keys".into(), Value::Array(keys));
            let f = falloff.map(|f| match f {
                Falloff::Cubic => json!("cubic"),
                Falloff::Wyvill => json!("wyvill"),
            });
            put(&mut m, "falloff", f);
        }
        Union { children } | Intersection { children } | Difference { children } => {
            m.insert("children".into(), kids(children));
        }
        Complement { child } => put(&mut m, "child", Some(node(child))),
        Blend {
            children,
            radius,
            mode,
            degree,
            op,
        } => {
            m.insert("radius".into(), json!(radius));
            let mode = mode.map(|x| match x {
                BlendMode::Polynomial => json!("polynomial"),
                BlendMode::Exponential => json!("exponential"),
                BlendMode::Pseudonorm => json!("pseudonorm"),
            });
            put(&mut m, "mode", mode);
            put(&mut m, "degree", degree.map(|x| json!(x)));
            let op = op.map(|x| match x {
                BlendOp::Union => json!("union"),
                BlendOp::Intersection => json!("intersection"),
                BlendOp::Difference => json!("difference"),
            });
            put(&mut m, "op", op);
            m.insert("children".into(), kids(children));
        }
        Offset { child, distance } => {
            m.insert("distance".into(), json!(distance));
            m.insert("child".into(), node(child));
        }
        Shell { child, thickness } => {
            m.insert("thickness".into(), json!(thickness));
            m.insert("child".into(), node(child));
        }
        Transform {
            child,
            translate,
            rotate,
            scale,
        } => {
            put(&mut m, "translate", translate.map(v3));
            put(&mut m, "rotate", rotate.map(v3));
            put(&mut m, "scale", scale.map(|x| json!(x)));
            m.insert("child".into(), node(child));
        }
        Linear { child, matrix } => {
            m.insert(
                "matrix".into(),
                Value::Array(matrix.iter().map(|r| v3(*r)).collect()),
            );
            m.insert("child".into(), node(child));
        }
        Taper {
            child,
            axis: ax,
            start_scale,
            end_scale,
            length,
        } => {
            m.insert("axis".into(), axis(*ax));
            m.insert("start_scale".into(), json!(start_scale));
            m.insert("end_scale".into(), json!(end_scale));
            m.insert("length".into(), json!(length));
            m.insert("child".into(), node(child));
        }
        Twist {
            child,
            rate,
            bound_radius,
        } => {
            m.insert("rate".into(), json!(rate));
            m.insert("bound_radius".into(), json!(bound_radius));
            m.insert("child".into(), node(child));
        }
        Bend { child, rate } => {
            m.insert("rate".into(), json!(rate));
            m.insert("child".into(), node(child));
        }
        Repeat {
            child,
            period,
            count,
        } => {
            m.insert("period".into(), v3(*period));
            let c = count.as_ref().map(|c| match c {
                RepeatCount::All(n) => json!(n),
                RepeatCount::PerAxis(a) => json!(a),
            });
            put(&mut m, "count", c);
            m.insert("child".into(), node(child));
        }
        Mirror { child, axes } => {
            m.insert(
                "axes".into(),
                Value::Array(axes.iter().map(|a| axis(*a)).collect()),
            );
            m.insert("child".into(), node(child));
        }
        Displace {
            child,
            amplitude,
            frequency,
            octaves,
            beta,
            seed,
        } => {
            m.insert("amplitude".into(), json!(amplitude));
            m.insert("frequency".into(), json!(frequency));
            put(&mut m, "octaves", octaves.map(|x| json!(x)));
            put(&mut m, "beta", beta.map(|x| json!(x)));
            put(&mut m, "seed", seed.map(|x| json!(x)));
            m.insert("child".into(), node(child));
        }
    }
    put(&mut m, "extra", n.extra.clone().map(Value::Object));
    Value::Object(m)
}
