//! The shapes of issue 19's mesh targets (the molecule and the city are scene files), shared
//! by the mesh benches: the name, the root node, and the solid's exact volume and genus.

/// (name, root node as JSON, exact volume, genus of each component).
pub const MESH_SHAPES: [(&str, &str, f64, i64); 5] = [
    (
        "sphere",
        r#"{"type": "sphere", "radius": 0.8}"#,
        4.0 / 3.0 * std::f64::consts::PI * 0.512,
        0,
    ),
    (
        "rotated box",
        r#"{"type": "transform", "rotate": [20, 35, 10], "child": {"type": "box", "half_extents": [0.5, 0.3, 0.2]}}"#,
        0.24,
        0,
    ),
    (
        "torus",
        r#"{"type": "torus", "major_radius": 0.6, "minor_radius": 0.25}"#,
        // 2 π² R r²
        2.0 * std::f64::consts::PI * std::f64::consts::PI * 0.6 * 0.0625,
        1,
    ),
    (
        "two cubes",
        r#"{"type": "union", "children": [{"type": "box", "half_extents": [0.4, 0.4, 0.4]}, {"type": "transform", "translate": [0.4, 0.3, 0.2], "child": {"type": "box", "half_extents": [0.4, 0.4, 0.4]}}]}"#,
        // Two cubes of 0.8 less their overlap, 0.4 x 0.5 x 0.6.
        2.0 * 0.512 - 0.12,
        0,
    ),
    (
        "shell 0.02",
        r#"{"type": "shell", "thickness": 0.01, "child": {"type": "sphere", "radius": 0.7}}"#,
        // Between the spheres of 0.71 and 0.69.
        4.0 / 3.0 * std::f64::consts::PI * (0.357911 - 0.328509),
        0,
    ),
];

/// A scene document around `root`.
pub fn scene_of(root: &str) -> String {
    format!(
        r#"{{"format": "zeno-scene", "version": 1, "camera": {{"eye": [0, 0, 5], "target": [0, 0, 0], "up": [0, 1, 0], "fov_y": 40}}, "root": {root}}}"#
    )
}
