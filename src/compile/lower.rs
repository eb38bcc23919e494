//! Tree → flat program, with the Lipschitz rules of Hart's appendices for every node kind.

use super::*;
use crate::basis::{
    CUBIC_LIP_TIMES_R, Lattice, WYVILL_LIP_TIMES_R, fractal_lipschitz, fractal_max,
};
use crate::linalg;
use crate::scene::{Node, NodeKind};

/// Lowers `root` into a program. `fallback_radius` is the radius of the region of interest
/// (the yonder sphere) used as the domain of deformations whose child is unbounded.
pub fn compile(root: &Node, fallback_radius: f64) -> Program {
    let mut cx = Lower {
        prog: Program {
            nodes: Vec::new(),
            code: Vec::new(),
            children: Vec::new(),
            n_points: 1,
            domain: Vec::new(),
        },
        fallback_radius: fallback_radius.max(1e-9),
    };
    cx.lower(root, 0, super::DEFAULT_COLOR, 0);
    cx.prog
}

struct Lower {
    prog: Program,
    fallback_radius: f64,
}

/// The bound of the points where `c`'s value is below `by` (an offset's or a shell's
/// surface). Outside `c`'s surface an exact value is the distance, so they lie within `by`
/// of its bound; an inexact one may underestimate the distance by any factor (a twist's
/// divides it by its Lipschitz constant), so they may lie anywhere: no bound. Shrinking
/// (`by` <= 0) keeps the child's.
fn grown(c: &NodeInfo, by: f64) -> Option<Bound> {
    if by > 0.0 && !c.exact {
        return None;
    }
    c.bound.map(|b| b.grow(by))
}

fn info(lipschitz: f64, exact: bool, convex: bool, bound: Option<Bound>) -> NodeInfo {
    NodeInfo {
        lipschitz,
        exact,
        convex,
        bound,
        core: bound,
        gap: 0.0,
        warning: None,
    }
}

/// The gap of N = smin_k(A, B) (polynomial, reach k) over the merged core sphere, from its
/// operands' gaps: with δ the distance to that sphere, A ≥ δ − g_a and B ≥ δ − g_b. Where
/// |A − B| ≥ k, N = min(A, B); elsewhere N ≥ min(A, B) − k/4. So N ≥ δ − max(g_a, g_b) − k/4,
/// and also: if A < δ − g_b − k then A < B − k and N = A ≥ δ − g_a, else
/// N ≥ min(A, B) − k/4 ≥ δ − g_b − 5k/4; hence N ≥ δ − max(g_a, g_b + 5k/4), and the same
/// with A and B exchanged. A chain of blends with plain operands (g = 0) thus stops growing
/// at 5k/4, where the naive rule grows by k/4 per level (the 1,000-sphere molecule: 6.5).
fn poly_union_gap(g_a: f64, g_b: f64, k: f64) -> f64 {
    let naive = g_a.max(g_b) + 0.25 * k;
    let a_low = g_a.max(g_b + 1.25 * k);
    let b_low = g_b.max(g_a + 1.25 * k);
    naive.min(a_low).min(b_low)
}

/// Spectral norm of [[a, k], [0, 1]]: the Lipschitz constant of a scale `a` combined with a
/// shear `k` into the axial direction (inverse taper and inverse twist on a cylinder).
fn shear_norm(a: f64, k: f64) -> f64 {
    let s = a * a + k * k + 1.0;
    ((s + (s * s - 4.0 * a * a).max(0.0).sqrt()) * 0.5).sqrt()
}

fn is_domain_kind(k: &NodeKind) -> bool {
    matches!(
        k,
        NodeKind::Transform { .. }
            | NodeKind::Linear { .. }
            | NodeKind::Taper { .. }
            | NodeKind::Twist { .. }
            | NodeKind::Bend { .. }
            | NodeKind::Repeat { .. }
            | NodeKind::Mirror { .. }
    )
}

impl Lower {
    fn lower(&mut self, node: &Node, pt_in: u32, color: DVec3, depth: u32) -> usize {
        stacker::maybe_grow(64 * 1024, 16 << 20, || {
            self.lower_inner(node, pt_in, color, depth)
        })
    }

    fn lower_inner(&mut self, node: &Node, pt_in: u32, inherited: DVec3, depth: u32) -> usize {
        let idx = self.prog.nodes.len();
        let color = node.color.unwrap_or(inherited);
        let pt_out = if is_domain_kind(&node.kind) {
            self.prog.n_points += 1;
            (self.prog.n_points - 1) as u32
        } else {
            pt_in
        };
        if pt_out != pt_in {
            self.prog.domain.push(idx as u32);
        }
        self.prog.code.push(Instr {
            op: Arc::new(Op::Union),
            color: color.as_vec3(),
            warned: false,
            pt_in,
            pt_out,
            kids: (0, 0),
        });
        self.prog.nodes.push(PNode {
            id: node.id,
            type_name: node.type_name(),
            color,
            depth,
            info: info(1.0, false, false, None),
        });
        let kids: Vec<u32> = node
            .children()
            .iter()
            .map(|c| self.lower(c, pt_out, color, depth + 1) as u32)
            .collect();
        let start = self.prog.children.len() as u32;
        self.prog.children.extend_from_slice(&kids);
        self.prog.code[idx].kids = (start, self.prog.children.len() as u32);
        let child_infos: Vec<NodeInfo> = kids
            .iter()
            .map(|&k| self.prog.nodes[k as usize].info.clone())
            .collect();
        let (op, info) = self.node_op(&node.kind, &child_infos);
        self.prog.code[idx].op = Arc::new(op);
        self.prog.code[idx].warned = info.warning.is_some();
        self.prog.nodes[idx].info = info;
        idx
    }

    fn node_op(&self, kind: &NodeKind, kids: &[NodeInfo]) -> (Op, NodeInfo) {
        use NodeKind as K;
        let all_exact = kids.iter().all(|k| k.exact);
        let child = kids.first();
        let sphere_at = |c: DVec3, r: f64| {
            Some(Bound {
                center: c,
                radius: r,
            })
        };
        match kind {
            K::Sphere { radius } => (
                Op::Prim(Prim::Sphere { r: *radius }),
                info(1.0, true, true, sphere_at(DVec3::ZERO, *radius)),
            ),
            K::Plane { normal, offset } => (
                // The format normalises the normal on load; the document keeps it as written.
                Op::Prim(Prim::Plane {
                    n: normal.normalize(),
                    offset: *offset,
                }),
                info(1.0, true, true, None),
            ),
            K::Box {
                half_extents,
                rounding,
            } => (
                Op::Prim(Prim::Box {
                    h: *half_extents,
                    r: rounding.unwrap_or(0.0),
                }),
                info(
                    1.0,
                    true,
                    true,
                    sphere_at(DVec3::ZERO, half_extents.length()),
                ),
            ),
            K::Cylinder {
                radius,
                half_height,
            } => match half_height {
                Some(hh) => (
                    Op::Prim(Prim::Cylinder {
                        r: *radius,
                        hh: *hh,
                    }),
                    info(1.0, true, true, sphere_at(DVec3::ZERO, radius.hypot(*hh))),
                ),
                None => (
                    Op::Prim(Prim::CylinderInf { r: *radius }),
                    info(1.0, true, true, None),
                ),
            },
            K::Cone { angle, height } => {
                let a = angle.to_radians();
                match height {
                    Some(h) => {
                        let base = h * a.tan();
                        let c = DVec3::new(0.0, -h * 0.5, 0.0);
                        (
                            Op::Prim(Prim::Cone {
                                tan_a: a.tan(),
                                height: *h,
                            }),
                            info(1.0, true, true, sphere_at(c, (h * 0.5).hypot(base))),
                        )
                    }
                    None => (
                        Op::Prim(Prim::ConeInf {
                            sin_a: a.sin(),
                            cos_a: a.cos(),
                        }),
                        info(1.0, true, false, None),
                    ),
                }
            }
            K::HexPrism {
                apothem,
                half_height,
            } => {
                // Exact and convex (see `sd_hex_prism`); the corners lie at 2/√3 apothems.
                let corner = apothem * 2.0 / 3f64.sqrt();
                (
                    Op::Prim(Prim::HexPrism {
                        apothem: *apothem,
                        hh: *half_height,
                    }),
                    info(
                        1.0,
                        true,
                        true,
                        sphere_at(DVec3::ZERO, corner.hypot(*half_height)),
                    ),
                )
            }
            K::Torus {
                major_radius,
                minor_radius,
            } => (
                Op::Prim(Prim::Torus {
                    major: *major_radius,
                    minor: *minor_radius,
                }),
                info(
                    1.0,
                    true,
                    false,
                    sphere_at(DVec3::ZERO, major_radius + minor_radius),
                ),
            ),
            K::Capsule { a, b, radius } => {
                let a = a.unwrap_or(DVec3::new(0.0, -0.5, 0.0));
                let b = b.unwrap_or(DVec3::new(0.0, 0.5, 0.0));
                (
                    Op::Prim(Prim::Capsule { a, b, r: *radius }),
                    info(
                        1.0,
                        true,
                        true,
                        sphere_at((a + b) * 0.5, (b - a).length() * 0.5 + radius),
                    ),
                )
            }
            K::Ellipsoid { radii } => {
                let min_r = radii.min_element();
                (
                    Op::Prim(Prim::Ellipsoid {
                        inv_radii: radii.recip(),
                        scale: min_r,
                    }),
                    // Appendix E: |p / radii| has Lipschitz constant 1 / min(radii).
                    info(
                        1.0 / min_r,
                        false,
                        true,
                        sphere_at(DVec3::ZERO, radii.max_element()),
                    ),
                )
            }
            K::Superquadric { radii, p, q } => {
                let l = pq_norm_lipschitz(*p, *q);
                let min_r = radii.min_element();
                let lip = l / min_r;
                let mut i = info(
                    lip,
                    false,
                    *p >= 1.0 && *q >= 1.0,
                    // The pq unit ball lies inside the unit cube; the cube's corner bounds it.
                    sphere_at(DVec3::ZERO, radii.length()),
                );
                if *p < 1.0 || *q < 1.0 {
                    i.warning = Some(format!(
                        "exponents below 1 (p = {p}, q = {q}) make the pq-norm non-Lipschitz near the \
                         coordinate planes; its bound is that of exponent 1 and may overshoot there"
                    ));
                }
                (
                    Op::Prim(Prim::Superquadric {
                        inv_radii: radii.recip(),
                        p: *p,
                        q: *q,
                        scale: 1.0 / lip,
                    }),
                    i,
                )
            }
            K::BezierTube { points, radius } => {
                let segments: Vec<BezierSegment> = points
                    .windows(4)
                    .step_by(3)
                    .map(|w| {
                        let p = [w[0], w[1], w[2], w[3]];
                        let m = (p[2] - 2.0 * p[1] + p[0])
                            .length()
                            .max((p[3] - 2.0 * p[2] + p[1]).length());
                        let n = BEZIER_PIECES as f64;
                        let samples: [DVec3; BEZIER_PIECES + 1] =
                            std::array::from_fn(|i| crate::basis::bezier(&p, i as f64 / n));
                        let chords: [DVec3; BEZIER_PIECES] =
                            std::array::from_fn(|i| samples[i + 1] - samples[i]);
                        BezierSegment {
                            p,
                            coef: [
                                p[0],
                                3.0 * (p[1] - p[0]),
                                3.0 * (p[2] - 2.0 * p[1] + p[0]),
                                p[3] - 3.0 * p[2] + 3.0 * p[1] - p[0],
                            ],
                            samples,
                            inv_chord_len2: chords.map(|c| {
                                let l2 = c.length_squared();
                                if l2 > 0.0 { 1.0 / l2 } else { 0.0 }
                            }),
                            starts_soa: std::array::from_fn(|k| {
                                std::array::from_fn(|i| samples[i][k])
                            }),
                            chords_soa: std::array::from_fn(|k| {
                                std::array::from_fn(|i| chords[i][k])
                            }),
                            hull: points_bound(&p),
                            chord_error: 0.75 * m / (n * n),
                        }
                    })
                    .collect();
                let b = points_bound(points).grow(*radius);
                (
                    Op::BezierTube {
                        segments: segments.into(),
                        r: *radius,
                    },
                    info(1.0, true, false, Some(b)),
                )
            }
            K::SoftObjects {
                threshold,
                keys,
                falloff,
            } => {
                let falloff = falloff.unwrap_or(Falloff::Cubic);
                let k = match falloff {
                    Falloff::Cubic => CUBIC_LIP_TIMES_R,
                    Falloff::Wyvill => WYVILL_LIP_TIMES_R,
                };
                // Hart Theorem 5 generalised to weights: Lip = Σ |w_i| Lip C_{R_i}.
                let lip: f64 = keys
                    .iter()
                    .map(|key| key.weight.abs() * k / key.radius)
                    .sum();
                let positive: Vec<Bound> = keys
                    .iter()
                    .filter(|key| key.weight > 0.0)
                    .map(|key| Bound {
                        center: key.center,
                        radius: key.radius,
                    })
                    .collect();
                let bound = positive
                    .iter()
                    .copied()
                    .reduce(Bound::merge)
                    .unwrap_or(Bound {
                        center: DVec3::ZERO,
                        radius: 0.0,
                    });
                let data: Vec<SoftKeyData> = keys
                    .iter()
                    .map(|key| SoftKeyData {
                        center: key.center,
                        radius: key.radius,
                        radius2: key.radius * key.radius,
                        weight: key.weight,
                    })
                    .collect();
                (
                    Op::SoftObjects {
                        keys: data.into(),
                        threshold: *threshold,
                        falloff,
                        inv_lip: 1.0 / lip,
                        bound,
                    },
                    info(lip, false, false, Some(bound)),
                )
            }
            K::Union { children } => {
                // Outside the union, the distance is the least of the children's distances.
                let exact = all_exact;
                let bound = merge_all(kids);
                (
                    Op::Union,
                    info(1.0, exact, children.len() == 1 && kids[0].convex, bound),
                )
            }
            K::Intersection { .. } => {
                let bound = kids
                    .iter()
                    .filter_map(|k| k.bound)
                    .min_by(|a, b| a.radius.total_cmp(&b.radius));
                let convex = kids.iter().all(|k| k.convex);
                (
                    Op::Intersection,
                    info(1.0, kids.len() == 1 && all_exact, convex, bound),
                )
            }
            K::Difference { .. } => {
                let c = &kids[0];
                (
                    Op::Difference,
                    info(
                        1.0,
                        kids.len() == 1 && c.exact,
                        kids.len() == 1 && c.convex,
                        c.bound,
                    ),
                )
            }
            // Outside the complement is inside the child, where `exact` promises nothing.
            K::Complement { .. } => (Op::Complement, info(1.0, false, false, None)),
            K::Blend {
                children,
                radius,
                mode,
                degree,
                op,
            } => {
                let mode = mode.unwrap_or(BlendMode::Polynomial);
                let degree = degree.unwrap_or(2.0);
                let op = op.unwrap_or(BlendOp::Union);
                let n = children.len() as f64;
                // Polynomial and exponential smooth minima have gradients that are convex
                // combinations of the children's: Lipschitz 1. The pseudonorm blend's gradient
                // weights have unit dual norm, so folding n bounds gives ||(1, …, 1)||_p.
                let lip = match mode {
                    BlendMode::Pseudonorm => n.powf(1.0 / degree),
                    _ => 1.0,
                };
                // Each fold lowers the value by at most r/4 (polynomial), r ln 2 (exponential);
                // the pseudonorm blend is the plain minimum beyond distance r.
                let grow = match mode {
                    BlendMode::Polynomial => (n - 1.0) * radius * 0.25,
                    BlendMode::Exponential => (n - 1.0) * radius * std::f64::consts::LN_2,
                    BlendMode::Pseudonorm => *radius,
                };
                let bound = match op {
                    BlendOp::Union => merge_all(kids).map(|b| b.grow(grow)),
                    _ => kids[0].bound.map(|b| b.grow(grow)),
                };
                let mut node = info(lip, false, false, bound);
                if mode == BlendMode::Polynomial && op == BlendOp::Union {
                    // The core: every operand's core merged, and the gaps folded left to right
                    // as the blend folds its operands.
                    let cores: Option<Vec<Bound>> = kids.iter().map(|k| k.core).collect();
                    if let Some(core) = cores.and_then(|c| c.into_iter().reduce(Bound::merge)) {
                        let gap = kids[1..]
                            .iter()
                            .fold(kids[0].gap, |g, k| poly_union_gap(g, k.gap, *radius));
                        // Both spheres contain the surface: keep the smaller, and the core and
                        // gap for the blends above.
                        let chained = core.grow(gap);
                        if bound.is_none_or(|b| chained.radius < b.radius) {
                            node.bound = Some(chained);
                        }
                        (node.core, node.gap) = (Some(core), gap);
                    }
                }
                (
                    Op::Blend {
                        r: *radius,
                        mode,
                        degree,
                        op,
                        inv_lip: 1.0 / lip,
                    },
                    node,
                )
            }
            K::Offset { distance, .. } => {
                let c = child.unwrap();
                // Offsetting an exact distance outwards is a Minkowski sum with a ball: still
                // exact outside, and convex when the child is.
                let exact = c.exact && *distance >= 0.0;
                (
                    Op::Offset { d: *distance },
                    info(1.0, exact, exact && c.convex, grown(c, *distance)),
                )
            }
            K::Shell { thickness, .. } => {
                let c = child.unwrap();
                (
                    Op::Shell { t: *thickness },
                    info(1.0, false, false, grown(c, *thickness)),
                )
            }
            K::Transform {
                translate,
                rotate,
                scale,
                ..
            } => {
                let c = child.unwrap();
                let t = translate.unwrap_or(DVec3::ZERO);
                let rot = linalg::euler_xyz_deg(rotate.unwrap_or(DVec3::ZERO));
                let s = scale.unwrap_or(1.0);
                let bound = c.bound.map(|b| Bound {
                    center: t + rot * (b.center * s),
                    radius: b.radius * s,
                });
                let op = if rotate.unwrap_or(DVec3::ZERO) == DVec3::ZERO && s == 1.0 {
                    Op::Translate { t }
                } else {
                    Op::Transform {
                        rot_inv: rot.transpose(),
                        t,
                        s,
                        inv_s: 1.0 / s,
                    }
                };
                (op, info(1.0, c.exact, c.convex, bound))
            }
            K::Linear { matrix, .. } => {
                let c = child.unwrap();
                let m = linalg::from_rows(matrix);
                let sv = linalg::singular_values(m);
                // Appendix E: Lip of the inverse map = its largest singular value = 1 / σ_min.
                let lip = 1.0 / sv[2];
                let bound = c.bound.map(|b| Bound {
                    center: m * b.center,
                    radius: b.radius * sv[0],
                });
                (
                    Op::Linear {
                        inv: m.inverse(),
                        inv_lip: 1.0 / lip,
                    },
                    info(lip, false, c.convex, bound),
                )
            }
            K::Taper {
                axis,
                start_scale,
                end_scale,
                length,
                ..
            } => {
                let c = child.unwrap();
                let a = axis.index();
                let s_max = start_scale.max(*end_scale);
                let s_min = start_scale.min(*end_scale);
                let (rho, warning) = match c.bound {
                    Some(b) => (s_max * (radial(b.center, a) + b.radius), None),
                    None => (
                        s_max * self.fallback_radius,
                        Some(format!(
                            "the child is unbounded: the bound holds within {:.4} of the axis",
                            s_max * self.fallback_radius
                        )),
                    ),
                };
                // Inverse taper (x/r(h), h): Jacobian [[1/r, -x r'/r²], [0, 1]] on |x| <= ρ.
                let slope = (end_scale - start_scale).abs() / length;
                let lip = shear_norm(1.0 / s_min, slope * rho / (s_min * s_min));
                let bound = c.bound.map(|b| {
                    let mut center = DVec3::ZERO;
                    center[a] = b.center[a];
                    Bound {
                        center,
                        radius: rho.hypot(b.radius),
                    }
                });
                let mut i = info(lip, false, false, bound);
                i.warning = warning;
                (
                    Op::Taper {
                        axis: a,
                        start: *start_scale,
                        end: *end_scale,
                        length: *length,
                        rho,
                        inv_lip: 1.0 / lip,
                    },
                    i,
                )
            }
            K::Twist {
                rate, bound_radius, ..
            } => {
                let c = child.unwrap();
                let rate = rate.to_radians();
                // Inverse twist on the cylinder of radius ρ: a rotation plus a shear of rate·ρ
                // into the axis, Lipschitz (k + √(k² + 4)) / 2 (Hart Eq. 44 made exact).
                let k = rate.abs() * bound_radius;
                let lip = (k + (k * k + 4.0).sqrt()) * 0.5;
                let extent = c.bound.map(|b| radial(b.center, 1) + b.radius);
                let warning = match extent {
                    Some(e) if e <= *bound_radius => None,
                    Some(e) => Some(format!(
                        "the child reaches {e:.4} from the twist axis, beyond bound_radius {bound_radius}: \
                         the distance bound does not hold there"
                    )),
                    None => Some(
                        "the child is unbounded: the distance bound holds only inside bound_radius"
                            .into(),
                    ),
                };
                let bound = c.bound.map(|b| Bound {
                    center: DVec3::new(0.0, b.center.y, 0.0),
                    radius: (radial(b.center, 1) + b.radius).hypot(b.radius),
                });
                let mut i = info(lip, false, false, bound);
                i.warning = warning;
                (
                    Op::Twist {
                        rate,
                        rho: *bound_radius,
                        inv_lip: 1.0 / lip,
                    },
                    i,
                )
            }
            K::Bend { rate, .. } => {
                let c = child.unwrap();
                let k = rate.to_radians();
                if k == 0.0 {
                    return (
                        Op::Bend {
                            k: 0.0,
                            r_in: 0.0,
                            r_out: 0.0,
                            inv_lip: 1.0,
                        },
                        info(1.0, c.exact, c.convex, c.bound),
                    );
                }
                let rc = 1.0 / k.abs();
                let (h, xext) = match c.bound {
                    Some(b) => (b.center.y.abs() + b.radius, b.center.x.abs() + b.radius),
                    None => (self.fallback_radius, self.fallback_radius),
                };
                let mut warning = None;
                let r_in = if h < rc {
                    rc - h
                } else {
                    warning = Some(format!(
                        "the child reaches {h:.4} from the bent axis, beyond the bend radius {rc:.4}: \
                         the bound is not Lipschitz near the centre of curvature"
                    ));
                    0.5 * rc
                };
                if xext * k.abs() > std::f64::consts::PI && warning.is_none() {
                    warning = Some(format!(
                        "the child spans more than a full turn of the bend ({xext:.4} > π / rate)"
                    ));
                }
                // Polar inverse map: tangential stretch 1 / (|k| ρ) on the annulus ρ >= r_in.
                let lip = (1.0 / (k.abs() * r_in)).max(1.0);
                let bound = c.bound.map(|b| {
                    // The forward map stretches tangentially by at most |k| (rc + h) / 1.
                    let stretch = (k.abs() * (rc + h)).max(1.0);
                    Bound {
                        center: bend_forward(b.center, k),
                        radius: b.radius * stretch,
                    }
                });
                let mut i = info(lip, false, false, bound);
                i.warning = warning;
                (
                    Op::Bend {
                        k,
                        r_in,
                        r_out: rc + h,
                        inv_lip: 1.0 / lip,
                    },
                    i,
                )
            }
            K::Repeat { period, count, .. } => {
                let c = child.unwrap();
                let count = count.as_ref().map(|c| c.per_axis()).unwrap_or([0; 3]);
                let repeated: Vec<usize> = (0..3).filter(|&a| period[a] > 0.0).collect();
                let mut warning = None;
                let gap = match c.bound {
                    Some(b) => {
                        let g = repeated
                            .iter()
                            .map(|&a| period[a] * 0.5 - b.center[a].abs() - b.radius)
                            .fold(f64::INFINITY, f64::min);
                        if g < 0.0 {
                            warning = Some(
                                "the child does not fit in one repetition cell: neighbouring copies \
                                 overlap and the bound may overshoot"
                                    .into(),
                            );
                        }
                        Some(g.max(0.0))
                    }
                    None => {
                        warning = Some(
                            "the child is unbounded: neighbouring copies may overlap and the bound \
                             may overshoot"
                                .into(),
                        );
                        None
                    }
                };
                let finite = repeated.iter().all(|&a| count[a] > 0);
                let bound = match (c.bound, finite) {
                    (Some(b), true) => {
                        let mut span = DVec3::ZERO;
                        for &a in &repeated {
                            span[a] = (count[a] as f64 - 1.0) * 0.5 * period[a];
                        }
                        let mut center = b.center;
                        for &a in &repeated {
                            center[a] = 0.0;
                        }
                        let off = (b.center - center).abs() + span;
                        Some(Bound {
                            center,
                            radius: b.radius + off.length(),
                        })
                    }
                    _ => None,
                };
                let mut i = info(1.0, false, false, bound);
                i.warning = warning;
                (
                    Op::Repeat {
                        period: *period,
                        count,
                        gap,
                    },
                    i,
                )
            }
            K::Mirror { axes, .. } => {
                let c = child.unwrap();
                let mut mask = [false; 3];
                for a in axes {
                    mask[a.index()] = true;
                }
                let bound = c.bound.map(|b| {
                    let mut center = b.center;
                    for (a, &m) in mask.iter().enumerate() {
                        if m {
                            center[a] = 0.0;
                        }
                    }
                    Bound {
                        center,
                        radius: b.radius + (b.center - center).length(),
                    }
                });
                (
                    Op::Mirror { mask },
                    info(1.0, axes.is_empty() && c.exact, false, bound),
                )
            }
            K::Displace {
                amplitude,
                frequency,
                octaves,
                beta,
                seed,
                ..
            } => {
                let c = child.unwrap();
                let octaves = octaves.unwrap_or(1);
                let beta = beta.unwrap_or(2);
                let ln = fractal_lipschitz(octaves, beta);
                let lip = 1.0 + amplitude.abs() * frequency * ln;
                let grow = amplitude.abs() * fractal_max(octaves, beta);
                (
                    Op::Displace {
                        amp: *amplitude,
                        freq: *frequency,
                        octaves,
                        beta,
                        lattice: Arc::new(Lattice::new(seed.unwrap_or(0))),
                        inv_lip: 1.0 / lip,
                    },
                    info(lip, false, false, c.bound.map(|b| b.grow(grow))),
                )
            }
        }
    }
}

fn merge_all(kids: &[NodeInfo]) -> Option<Bound> {
    let mut out: Option<Bound> = None;
    for k in kids {
        let b = k.bound?;
        out = Some(match out {
            Some(o) => Bound::merge(o, b),
            None => b,
        });
    }
    out
}

fn points_bound(points: &[DVec3]) -> Bound {
    let n = points.len().max(1) as f64;
    let center = points.iter().copied().sum::<DVec3>() / n;
    let radius = points
        .iter()
        .map(|p| (*p - center).length())
        .fold(0.0, f64::max);
    Bound { center, radius }
}

/// Distance of `p` from the coordinate axis `a`.
fn radial(p: DVec3, a: usize) -> f64 {
    let mut q = p;
    q[a] = 0.0;
    q.length()
}

/// The bend's forward map (child space → bent space), for bounding spheres.
pub(crate) fn bend_forward(p: DVec3, k: f64) -> DVec3 {
    let s = k.signum();
    let rc = 1.0 / k.abs();
    let theta = p.x * k.abs();
    let rho = rc - s * p.y;
    DVec3::new(rho * theta.sin(), s * (rc - rho * theta.cos()), p.z)
}

/// Lipschitz constant of the pq-norm of Hart Eq. 27 with respect to the Euclidean norm: its
/// maximum on the unit sphere (Hart Eq. 28 generalised to mixed exponents). Exponents below 1
/// are not norms and are treated as 1 (see the node's warning).
pub fn pq_norm_lipschitz(p: f64, q: f64) -> f64 {
    let p = p.max(1.0);
    let q = q.max(1.0);
    // Max of ||(x, z)||_p on the unit circle.
    let m = if p >= 2.0 {
        1.0
    } else {
        2f64.powf(1.0 / p - 0.5)
    };
    // Max of ||(m c, s)||_q over c² + s² = 1.
    if q >= 2.0 {
        m.max(1.0)
    } else {
        // Hölder with α = q / 2 < 1: max of m^q x^α + y^α over x + y = 1 is
        // (m^(q / (1 − α)) + 1)^(1 − α).
        let alpha = q * 0.5;
        let s = (m.powf(q / (1.0 - alpha)) + 1.0).powf(1.0 - alpha);
        s.powf(1.0 / q)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pq_lipschitz_is_the_maximum_on_the_unit_sphere() {
        let mut rng = crate::util::SplitMix64::new(7);
        for &(p, q) in &[
            (1.0, 1.0),
            (1.5, 3.0),
            (3.0, 1.2),
            (2.0, 2.0),
            (8.0, 8.0),
            (1.0, 4.0),
        ] {
            let l = pq_norm_lipschitz(p, q);
            let mut best: f64 = 0.0;
            for _ in 0..200_000 {
                let v = DVec3::new(rng.signed(), rng.signed(), rng.signed());
                if v.length() < 1e-6 {
                    continue;
                }
                best = best.max(crate::eval::prims::pq_norm(v.normalize(), p, q));
            }
            assert!(best <= l * (1.0 + 1e-12), "p={p} q={q}: {best} > {l}");
            assert!(best >= l * 0.99, "p={p} q={q}: bound {l} loose vs {best}");
        }
    }

    #[test]
    fn shear_norm_matches_singular_values() {
        for &(a, k) in &[(1.0, 0.0), (2.0, 0.5), (0.5, 3.0)] {
            let m = linalg::from_rows(&[DVec3::new(a, k, 0.0), DVec3::Y, DVec3::Z]);
            let sv = linalg::singular_values(m);
            assert!((sv[0].max(a) - shear_norm(a, k)).abs() < 1e-12);
        }
    }
}
