//! Where a node sits: the `transform` that places it (its own, or one inserted above it),
//! and the affine map of the transforms above that (what the viewport's gizmo edits and
//! draws in).

use super::{Document, Ids, NodePath, Step, fresh_id, kind_of, template};
use crate::linalg::euler_xyz_deg;
use glam::{DAffine3, DMat3, DVec3};
use serde_json::{Value, json};

/// A transform's three fields (SCENE_FORMAT.md defaults where absent).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Placement {
    pub translate: DVec3,
    /// Euler XYZ degrees: `R = Rz Ry Rx`.
    pub rotate: DVec3,
    pub scale: f64,
}

impl Default for Placement {
    fn default() -> Placement {
        Placement {
            translate: DVec3::ZERO,
            rotate: DVec3::ZERO,
            scale: 1.0,
        }
    }
}

impl Placement {
    /// The map from the placed node's space to its parent's: `translate + R (scale p)`.
    pub fn affine(&self) -> DAffine3 {
        DAffine3::from_mat3_translation(euler_xyz_deg(self.rotate) * self.scale, self.translate)
    }

    fn read(v: &Value) -> Placement {
        let d = Placement::default();
        let vec = |key, or: DVec3| {
            v.get(key)
                .and_then(Value::as_array)
                .filter(|a| a.len() == 3)
                .and_then(|a| {
                    let c: Option<Vec<f64>> = a.iter().map(Value::as_f64).collect();
                    c.map(|c| DVec3::new(c[0], c[1], c[2]))
                })
                .unwrap_or(or)
        };
        Placement {
            translate: vec("translate", d.translate),
            rotate: vec("rotate", d.rotate),
            scale: v.get("scale").and_then(Value::as_f64).unwrap_or(d.scale),
        }
    }

    /// Writes the fields, leaving out those at their defaults (files stay short).
    fn write(&self, m: &mut serde_json::Map<String, Value>) {
        let tidy = |x: f64| {
            // Six decimals are far below any visible change and keep files readable.
            let r = (x * 1e6).round() / 1e6;
            if r == 0.0 { 0.0 } else { r }
        };
        let v = |d: DVec3| json!([tidy(d.x), tidy(d.y), tidy(d.z)]);
        m.insert("translate".into(), v(self.translate));
        if self.rotate == DVec3::ZERO {
            m.remove("rotate");
        } else {
            m.insert("rotate".into(), v(self.rotate));
        }
        if self.scale == 1.0 {
            m.remove("scale");
        } else {
            m.insert("scale".into(), json!(tidy(self.scale)));
        }
    }
}

/// Euler XYZ degrees of a rotation matrix `R = Rz Ry Rx` (the inverse of `euler_xyz_deg`);
/// at gimbal lock (ry = +-90 degrees) rx is taken as 0.
pub fn euler_of(m: DMat3) -> DVec3 {
    // Row r, column c of R is m.col(c)[r].
    let r20 = m.x_axis.z.clamp(-1.0, 1.0);
    let ry = (-r20).asin();
    let (rx, rz) = if r20.abs() < 1.0 - 1e-12 {
        (m.y_axis.z.atan2(m.z_axis.z), m.x_axis.y.atan2(m.x_axis.x))
    } else {
        (0.0, (-m.y_axis.x).atan2(m.y_axis.y))
    };
    DVec3::new(rx, ry, rz) * (180.0 / std::f64::consts::PI)
}

impl Document {
    /// The path of the transform that places the node at `path`: the node itself when it is
    /// a transform, else its parent when that is a transform with it as its child.
    pub fn placing_transform(&self, path: &[Step]) -> Option<NodePath> {
        let v = self.node(path)?;
        if kind_of(v) == "transform" {
            return Some(path.to_vec());
        }
        let (last, parent) = path.split_last()?;
        (*last == Step::Child && kind_of(self.node(parent)?) == "transform")
            .then(|| parent.to_vec())
    }

    /// The node's placement (identity when no transform places it yet) and the map from
    /// its transform's parent space to the world (the transforms above it; other
    /// deformations above are not affine and are left out).
    pub fn placement(&self, path: &[Step]) -> (Placement, DAffine3) {
        let at = self.placing_transform(path);
        let own = at
            .as_ref()
            .and_then(|p| self.node(p))
            .map(Placement::read)
            .unwrap_or_default();
        let above = at.as_deref().unwrap_or(path);
        (own, self.world_of(above))
    }

    /// The map from the space of the node at `path` to the world: the transforms above it,
    /// in one walk down the path (other deformations above are not affine and are left out).
    pub fn world_of(&self, path: &[Step]) -> DAffine3 {
        let mut world = DAffine3::IDENTITY;
        let Some(mut v) = self.node(&[]) else {
            return world;
        };
        for st in path {
            if kind_of(v) == "transform" {
                world *= Placement::read(v).affine();
            }
            let Some(next) = super::child_at(v, st) else {
                break;
            };
            v = next;
        }
        world
    }

    /// Sets the placement of the node at `path`, inserting a transform above it when none
    /// places it; `key` merges a drag's edits into one undo step (the insertion included).
    pub fn set_placement(&mut self, path: &[Step], p: Placement, key: Option<&str>) -> bool {
        let at = self.placing_transform(path);
        if let Some(t) = &at {
            // Only the transform's own fields change (every step of a drag but the first).
            return self.edit_fields(Some(t), key, |m| {
                p.write(m);
                true
            });
        }
        let path = path.to_vec();
        self.edit_tree(key, |doc, all| {
            let target = match &at {
                Some(t) => t.clone(),
                None => {
                    let (Some(v), Some(i)) = (Self::node_mut(doc, &path), all.at_mut(&path)) else {
                        return false;
                    };
                    let node = std::mem::take(v);
                    *v = template("transform", vec![node]);
                    let old = std::mem::replace(
                        i,
                        Ids {
                            id: 0,
                            kids: vec![],
                        },
                    );
                    *i = Ids {
                        id: fresh_id(),
                        kids: vec![old],
                    };
                    path.clone()
                }
            };
            match Self::node_mut(doc, &target) {
                Some(Value::Object(m)) => {
                    p.write(m);
                    true
                }
                _ => false,
            }
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene;
    use Step::{Child, Children};

    #[test]
    fn euler_angles_round_trip_through_the_matrix() {
        for r in [
            DVec3::new(10.0, 20.0, 30.0),
            DVec3::new(-170.0, 45.0, 100.0),
            DVec3::new(0.0, 0.0, -90.0),
            DVec3::new(33.0, -80.0, 12.0),
        ] {
            let back = euler_of(euler_xyz_deg(r));
            assert!((back - r).abs().max_element() < 1e-9, "{r} -> {back}");
        }
        // Gimbal lock: a different triple, the same rotation.
        let r = DVec3::new(25.0, 90.0, 40.0);
        let back = euler_of(euler_xyz_deg(r));
        let d = euler_xyz_deg(back) - euler_xyz_deg(r);
        assert!(d.to_cols_array().iter().all(|x| x.abs() < 1e-9));
    }

    #[test]
    fn placing_a_bare_node_inserts_one_transform_in_one_undo_step() {
        let mut d = Document::new(scene::default_scene());
        let root = json!({"type": "union", "children": [
            {"type": "sphere", "radius": 0.5, "name": "ball"},
            {"type": "transform", "translate": [0, 2, 0], "scale": 2,
             "child": {"type": "union", "children": [{"type": "box", "half_extents": [0.3, 0.3, 0.3]}]}}
        ]});
        assert!(d.replace(&[], root));
        let ball = d.uid(&[Children(0)]).unwrap();
        let undo = d.undo.len();
        let mut p = d.placement(&[Children(0)]).0;
        assert_eq!(p, Placement::default());
        for x in [0.3, 0.6, 1.0] {
            p.translate.x = x;
            assert!(d.set_placement(&[Children(0)], p, Some("drag 1")));
        }
        assert_eq!(d.undo.len(), undo + 1, "one step");
        let t = d.node(&[Children(0)]).unwrap();
        assert_eq!(t["type"], "transform");
        assert_eq!(t["translate"], json!([1.0, 0.0, 0.0]));
        assert_eq!(t["child"]["name"], "ball");
        assert_eq!(d.path_of_uid(ball), Some(vec![Children(0), Child]));
        // Esc during a drag: back to before it, the inserted transform gone, no redo.
        p.translate.x = 2.0;
        assert!(d.set_placement(&[Children(0), Child], p, Some("drag 2")));
        assert!(d.revert_continuous());
        assert_eq!(
            d.node(&[Children(0)]).unwrap()["translate"],
            json!([1.0, 0.0, 0.0])
        );
        assert!(!d.can_redo());
        d.undo();
        assert_eq!(d.node(&[Children(0)]).unwrap()["type"], "sphere");
        // The box's frame: under the scaled transform, through the union.
        let boxp = vec![Children(1), Child, Children(0)];
        let (own, world) = d.placement(&boxp);
        assert_eq!(own, Placement::default());
        let w = world.transform_point3(DVec3::new(1.0, 0.0, 0.0));
        assert!((w - DVec3::new(2.0, 2.0, 0.0)).length() < 1e-12, "{w}");
    }
}
