//! What a mesh is, checked from its triangles alone: closed, manifold, consistently oriented,
//! free of degenerate triangles, its volume and genus.

use glam::DVec3;
use std::collections::HashMap;

/// The checks of one mesh.
#[derive(Clone, Debug, PartialEq)]
pub struct Checks {
    /// Every edge is shared by exactly two triangles.
    pub closed: bool,
    /// Closed, and the triangles around every vertex form one fan.
    pub manifold: bool,
    /// Every edge is used once in each direction (neighbours agree on the orientation).
    pub oriented: bool,
    /// The least triangle area over the mean area.
    pub least_area_ratio: f64,
    /// Enclosed volume (divergence theorem): positive when the normals point out.
    pub volume: f64,
    /// Connected components and the genus summed over them (from V - E + F).
    pub components: usize,
    pub genus: i64,
}

/// Checks the mesh `(vertices, triangles)`.
pub fn check(vertices: &[DVec3], triangles: &[[u32; 3]]) -> Checks {
    let mut directed: HashMap<(u32, u32), u32> = HashMap::with_capacity(3 * triangles.len());
    for t in triangles {
        for j in 0..3 {
            *directed.entry((t[j], t[(j + 1) % 3])).or_default() += 1;
        }
    }
    let oriented = directed
        .iter()
        .all(|(&(a, b), &n)| n == 1 && directed.get(&(b, a)) == Some(&1));
    let mut undirected: HashMap<(u32, u32), u32> = HashMap::with_capacity(directed.len());
    for (&(a, b), &n) in &directed {
        *undirected.entry((a.min(b), a.max(b))).or_default() += n;
    }
    let closed = undirected.values().all(|&n| n == 2);
    // Around each vertex, the edges opposite it (b -> c for a triangle a, b, c) must make one
    // cycle through all its triangles.
    let mut fans: HashMap<u32, Vec<(u32, u32)>> = HashMap::new();
    for t in triangles {
        for j in 0..3 {
            fans.entry(t[j])
                .or_default()
                .push((t[(j + 1) % 3], t[(j + 2) % 3]));
        }
    }
    let one_fan = |fan: &Vec<(u32, u32)>| {
        let next: HashMap<u32, u32> = fan.iter().copied().collect();
        if next.len() != fan.len() {
            return false;
        }
        let (start, mut at, mut steps) = (fan[0].0, fan[0].1, 1);
        while at != start {
            match next.get(&at) {
                Some(&n) if steps < fan.len() => {
                    at = n;
                    steps += 1;
                }
                _ => return false,
            }
        }
        steps == fan.len()
    };
    let manifold = closed && oriented && fans.values().all(one_fan);
    let area = |t: &[u32; 3]| {
        let [a, b, c] = t.map(|i| vertices[i as usize]);
        0.5 * (b - a).cross(c - a).length()
    };
    let areas: Vec<f64> = triangles.iter().map(area).collect();
    let mean = areas.iter().sum::<f64>() / areas.len().max(1) as f64;
    let least = areas.iter().copied().fold(f64::INFINITY, f64::min);
    let volume = triangles
        .iter()
        .map(|t| {
            let [a, b, c] = t.map(|i| vertices[i as usize]);
            a.dot(b.cross(c)) / 6.0
        })
        .sum();
    let (components, genus) = topology(vertices.len(), triangles, undirected.len());
    Checks {
        closed,
        manifold,
        oriented,
        least_area_ratio: if mean > 0.0 { least / mean } else { 0.0 },
        volume,
        components,
        genus,
    }
}

/// Connected components (through shared vertices) and the total genus, from the Euler
/// characteristic V - E + F = 2 - 2g of each closed component.
fn topology(n: usize, triangles: &[[u32; 3]], edges: usize) -> (usize, i64) {
    let mut parent: Vec<u32> = (0..n as u32).collect();
    fn root(p: &mut [u32], mut i: u32) -> u32 {
        while p[i as usize] != i {
            p[i as usize] = p[p[i as usize] as usize];
            i = p[i as usize];
        }
        i
    }
    for t in triangles {
        for j in 1..3 {
            let (a, b) = (root(&mut parent, t[0]), root(&mut parent, t[j]));
            if a != b {
                parent[a as usize] = b;
            }
        }
    }
    let used: std::collections::HashSet<u32> = triangles.iter().flatten().copied().collect();
    let components = used
        .iter()
        .map(|&v| root(&mut parent, v))
        .collect::<std::collections::HashSet<_>>()
        .len();
    let chi = used.len() as i64 - edges as i64 + triangles.len() as i64;
    (components, (2 * components as i64 - chi) / 2)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A tetrahedron's four faces, outward; and with one face removed or flipped.
    #[test]
    fn a_tetrahedron_is_closed_and_one_face_short_is_not() {
        let v = [DVec3::ZERO, DVec3::X, DVec3::Y, DVec3::Z];
        let faces = [[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]];
        let c = check(&v, &faces);
        assert!(c.closed && c.manifold && c.oriented, "{c:?}");
        assert!((c.volume - 1.0 / 6.0).abs() < 1e-15);
        assert_eq!((c.components, c.genus), (1, 0));
        let open = check(&v, &faces[..3]);
        assert!(!open.closed && !open.manifold);
        let flipped = check(&v, &[[0, 1, 2], faces[1], faces[2], faces[3]]);
        assert!(flipped.closed && !flipped.oriented && !flipped.manifold);
    }
}
