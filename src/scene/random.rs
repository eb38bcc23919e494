//! Random valid nodes and trees, for property tests, benchmarks and stress scenes: every node
//! kind with parameters drawn across their valid ranges.

use super::*;
use crate::util::SplitMix64;

fn v3(rng: &mut SplitMix64, lo: f64, hi: f64) -> DVec3 {
    DVec3::new(rng.range(lo, hi), rng.range(lo, hi), rng.range(lo, hi))
}

fn pick<T: Copy>(rng: &mut SplitMix64, items: &[T]) -> T {
    items[(rng.next_u64() % items.len() as u64) as usize]
}

/// Hands out ids in creation order.
pub struct Ids(pub u64);

impl Ids {
    fn next(&mut self) -> NodeId {
        self.0 += 1;
        NodeId(self.0 - 1)
    }
}

/// A random bounded primitive near the origin (radius about 0.3 to 1).
pub fn random_primitive(rng: &mut SplitMix64, ids: &mut Ids) -> Node {
    let ty = pick(
        rng,
        &[
            "sphere",
            "box",
            "cylinder",
            "capsule",
            "torus",
            "cone",
            "ellipsoid",
        ],
    );
    random_node(ty, rng, ids)
}

/// A node of type `ty` with random valid parameters; operations get random primitive children.
pub fn random_node(ty: &str, rng: &mut SplitMix64, ids: &mut Ids) -> Node {
    let id = ids.next();
    let kind = random_kind(ty, rng, ids, &mut |rng, ids| random_primitive(rng, ids));
    let mut n = Node::new(id, kind);
    if rng.unit() < 0.3 {
        n.color = Some(v3(rng, 0.0, 1.0));
    }
    n
}

/// A random tree of about `size` nodes mixing every kind (depth grows with the size).
pub fn random_tree(size: usize, rng: &mut SplitMix64, ids: &mut Ids) -> Node {
    if size <= 1 {
        return random_primitive(rng, ids);
    }
    let ty = pick(
        rng,
        &[
            "union",
            "intersection",
            "difference",
            "blend",
            "offset",
            "shell",
            "transform",
            "linear",
            "taper",
            "twist",
            "bend",
            "repeat",
            "mirror",
            "displace",
            "complement",
        ],
    );
    let id = ids.next();
    let budget = std::cell::Cell::new(size - 1);
    let kind = random_kind(ty, rng, ids, &mut |rng, ids| {
        let take = (budget.get() / 2).max(1);
        budget.set(budget.get().saturating_sub(take));
        random_tree(take, rng, ids)
    });
    Node::new(id, kind)
}

type ChildFn<'a> = dyn FnMut(&mut SplitMix64, &mut Ids) -> Node + 'a;

fn random_kind(ty: &str, rng: &mut SplitMix64, ids: &mut Ids, child: &mut ChildFn) -> NodeKind {
    use NodeKind as K;
    let mut one = |rng: &mut SplitMix64, ids: &mut Ids| Box::new(child(rng, ids));
    match ty {
        "sphere" => K::Sphere {
            radius: rng.range(0.2, 1.2),
        },
        "plane" => K::Plane {
            normal: v3(rng, -1.0, 1.0).normalize_or(DVec3::Y),
            offset: rng.range(-1.0, 1.0),
        },
        "box" => {
            let h = v3(rng, 0.2, 1.0);
            K::Box {
                half_extents: h,
                rounding: Some(rng.range(0.0, h.min_element())),
            }
        }
        "cylinder" => K::Cylinder {
            radius: rng.range(0.2, 1.0),
            half_height: (rng.unit() < 0.8).then(|| rng.range(0.2, 1.0)),
        },
        "cone" => K::Cone {
            angle: rng.range(5.0, 80.0),
            height: (rng.unit() < 0.8).then(|| rng.range(0.3, 1.5)),
        },
        "torus" => K::Torus {
            major_radius: rng.range(0.4, 1.0),
            minor_radius: rng.range(0.05, 0.35),
        },
        "capsule" => K::Capsule {
            a: Some(v3(rng, -0.7, 0.7)),
            b: Some(v3(rng, -0.7, 0.7)),
            radius: rng.range(0.1, 0.5),
        },
        "ellipsoid" => K::Ellipsoid {
            radii: v3(rng, 0.2, 1.2),
        },
        "superquadric" => K::Superquadric {
            radii: v3(rng, 0.3, 1.0),
            p: rng.range(1.0, 8.0),
            q: rng.range(1.0, 8.0),
        },
        "bezier_tube" => {
            let n = 1 + (rng.next_u64() % 3) as usize;
            K::BezierTube {
                points: (0..3 * n + 1).map(|_| v3(rng, -1.0, 1.0)).collect(),
                radius: rng.range(0.05, 0.3),
            }
        }
        "soft_objects" => {
            let n = 1 + (rng.next_u64() % 6) as usize;
            K::SoftObjects {
                threshold: rng.range(0.2, 0.8),
                keys: (0..n)
                    .map(|i| SoftKey {
                        center: v3(rng, -0.8, 0.8),
                        radius: rng.range(0.4, 1.2),
                        weight: if i > 0 && rng.unit() < 0.25 {
                            -rng.range(0.2, 1.0)
                        } else {
                            rng.range(0.5, 1.5)
                        },
                    })
                    .collect(),
                falloff: Some(pick(rng, &[Falloff::Cubic, Falloff::Wyvill])),
            }
        }
        "union" | "intersection" | "difference" => {
            let n = 1 + (rng.next_u64() % 3) as usize;
            let children = (0..n).map(|_| child(rng, ids)).collect();
            match ty {
                "union" => K::Union { children },
                "intersection" => K::Intersection { children },
                _ => K::Difference { children },
            }
        }
        "complement" => K::Complement {
            child: one(rng, ids),
        },
        "blend" => {
            let n = 2 + (rng.next_u64() % 2) as usize;
            K::Blend {
                children: (0..n).map(|_| child(rng, ids)).collect(),
                radius: rng.range(0.05, 0.6),
                mode: Some(pick(
                    rng,
                    &[
                        BlendMode::Polynomial,
                        BlendMode::Exponential,
                        BlendMode::Pseudonorm,
                    ],
                )),
                degree: Some(rng.range(1.0, 8.0)),
                op: Some(pick(
                    rng,
                    &[BlendOp::Union, BlendOp::Intersection, BlendOp::Difference],
                )),
            }
        }
        "offset" => K::Offset {
            child: one(rng, ids),
            distance: rng.range(-0.1, 0.3),
        },
        "shell" => K::Shell {
            child: one(rng, ids),
            thickness: rng.range(0.01, 0.2),
        },
        "transform" => K::Transform {
            child: one(rng, ids),
            translate: Some(v3(rng, -1.0, 1.0)),
            rotate: Some(v3(rng, -180.0, 180.0)),
            scale: Some(rng.range(0.3, 2.0)),
        },
        "linear" => {
            let matrix = loop {
                let m = [v3(rng, -1.5, 1.5), v3(rng, -1.5, 1.5), v3(rng, -1.5, 1.5)];
                let sv = crate::linalg::singular_values(crate::linalg::from_rows(&m));
                if sv[2] > 0.2 * sv[0] {
                    break m;
                }
            };
            K::Linear {
                child: one(rng, ids),
                matrix,
            }
        }
        "taper" => K::Taper {
            child: one(rng, ids),
            axis: pick(rng, &[Axis::X, Axis::Y, Axis::Z]),
            start_scale: rng.range(0.3, 1.5),
            end_scale: rng.range(0.3, 1.5),
            length: rng.range(0.5, 2.0),
        },
        "twist" => K::Twist {
            child: one(rng, ids),
            rate: rng.range(-90.0, 90.0),
            bound_radius: rng.range(1.0, 2.5),
        },
        "bend" => K::Bend {
            child: one(rng, ids),
            rate: rng.range(-40.0, 40.0),
        },
        "repeat" => K::Repeat {
            child: one(rng, ids),
            period: DVec3::new(
                pick(rng, &[0.0, 3.0, 4.0]),
                pick(rng, &[0.0, 3.0, 4.0]),
                pick(rng, &[0.0, 3.0, 4.0]),
            ),
            count: if rng.unit() < 0.5 {
                None
            } else {
                Some(RepeatCount::All(1 + (rng.next_u64() % 4) as u32))
            },
        },
        "mirror" => K::Mirror {
            child: one(rng, ids),
            axes: match rng.next_u64() % 3 {
                0 => vec![Axis::X],
                1 => vec![Axis::X, Axis::Z],
                _ => vec![Axis::Y, Axis::Z, Axis::X],
            },
        },
        "displace" => K::Displace {
            child: one(rng, ids),
            amplitude: rng.range(-0.3, 0.3),
            frequency: rng.range(0.5, 4.0),
            octaves: Some(1 + (rng.next_u64() % 6) as u32),
            beta: Some(pick(rng, &[1, 2])),
            seed: Some((rng.next_u64() % 1000) as i64),
        },
        _ => K::Sphere { radius: 1.0 },
    }
}
