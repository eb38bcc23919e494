//! What a mesh is, checked from its triangles alone: closed, manifold, consistently oriented,
//! free of degenerate triangles, its volume and genus.

use glam::DVec3;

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

/// Checks the mesh `(vertices, triangles)`. Sorted arrays, not hash maps: a mesh of 8 M
/// triangles took 2.7 GB to check in maps.
pub fn check(vertices: &[DVec3], triangles: &[[u32; 3]]) -> Checks {
    use rayon::prelude::*;
    let pack = |a: u32, b: u32| (a as u64) << 32 | b as u64;
    // Every directed edge, sorted: oriented when each is there once and so is its reverse.
    let mut directed: Vec<u64> = (triangles.par_iter())
        .flat_map_iter(|t| (0..3).map(move |j| pack(t[j], t[(j + 1) % 3])))
        .collect();
    directed.par_sort_unstable();
    let unique = directed.windows(2).all(|w| w[0] != w[1]);
    let twinned =
        (directed.par_iter()).all(|&e| directed.binary_search(&e.rotate_right(32)).is_ok());
    let oriented = unique && twinned;
    // Every undirected edge used exactly twice.
    let mut undirected: Vec<u64> = (directed.par_iter())
        .map(|&e| {
            let (a, b) = ((e >> 32) as u32, e as u32);
            pack(a.min(b), a.max(b))
        })
        .collect();
    drop(directed);
    undirected.par_sort_unstable();
    let mut closed = true;
    let mut edges = 0usize;
    for run in undirected.chunk_by(|a, b| a == b) {
        closed &= run.len() == 2;
        edges += 1;
    }
    drop(undirected);
    // Around each vertex, the edges opposite it (b -> c for a triangle a, b, c) must make one
    // cycle through all its triangles.
    let mut fans: Vec<(u32, u32, u32)> = (triangles.par_iter())
        .flat_map_iter(|t| (0..3).map(move |j| (t[j], t[(j + 1) % 3], t[(j + 2) % 3])))
        .collect();
    fans.par_sort_unstable();
    let one_fan = |fan: &[(u32, u32, u32)]| {
        // Sorted by the edge's start: follow next -> its start by binary search.
        let (start, mut at, mut steps) = (fan[0].1, fan[0].2, 1);
        if fan.windows(2).any(|w| w[0].1 == w[1].1) {
            return false;
        }
        while at != start {
            match fan.binary_search_by_key(&at, |f| f.1) {
                Ok(i) if steps < fan.len() => {
                    at = fan[i].2;
                    steps += 1;
                }
                _ => return false,
            }
        }
        steps == fan.len()
    };
    let groups: Vec<&[(u32, u32, u32)]> = fans.chunk_by(|a, b| a.0 == b.0).collect();
    let manifold = closed && oriented && groups.par_iter().all(|g| one_fan(g));
    drop(groups);
    drop(fans);
    let area = |t: &[u32; 3]| {
        let [a, b, c] = t.map(|i| vertices[i as usize]);
        0.5 * (b - a).cross(c - a).length()
    };
    let (sum, least) = (triangles.par_iter())
        .map(|t| {
            let a = area(t);
            (a, a)
        })
        .reduce(|| (0.0, f64::INFINITY), |x, y| (x.0 + y.0, x.1.min(y.1)));
    let mean = sum / triangles.len().max(1) as f64;
    let volume = (triangles.par_iter())
        .map(|t| {
            let [a, b, c] = t.map(|i| vertices[i as usize]);
            a.dot(b.cross(c)) / 6.0
        })
        .sum();
    let (components, genus) = topology(vertices.len(), triangles, edges);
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
    let mut used = vec![false; n];
    for &v in triangles.iter().flatten() {
        used[v as usize] = true;
    }
    let (mut components, mut count) = (0, 0);
    for v in 0..n as u32 {
        if used[v as usize] {
            count += 1;
            components += (root(&mut parent, v) == v) as usize;
        }
    }
    let chi = count as i64 - edges as i64 + triangles.len() as i64;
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
