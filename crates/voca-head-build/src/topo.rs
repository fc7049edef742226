//! Polygon-mesh topology: edges, neighbours, edge rings and regions bounded by a ring.

use std::collections::{BTreeMap, BTreeSet};

/// An undirected edge, smaller vertex first.
pub type Edge = (u32, u32);

/// The undirected edge between two vertices.
pub fn edge(a: u32, b: u32) -> Edge {
    if a < b { (a, b) } else { (b, a) }
}

/// Edges, faces around each edge and neighbours of each vertex of a polygon mesh.
#[derive(Clone, Debug)]
pub struct Topology {
    /// The polygons, as given.
    pub polys: Vec<Vec<u32>>,
    /// The polygons on each edge.
    pub edge_faces: BTreeMap<Edge, Vec<u32>>,
    /// Sorted neighbours of each vertex.
    pub neighbours: Vec<Vec<u32>>,
}

impl Topology {
    /// The topology of `polys` over `vertex_count` vertices.
    pub fn new(vertex_count: usize, polys: Vec<Vec<u32>>) -> Topology {
        let mut edge_faces: BTreeMap<Edge, Vec<u32>> = BTreeMap::new();
        let mut nb: Vec<BTreeSet<u32>> = vec![BTreeSet::new(); vertex_count];
        for (fi, p) in polys.iter().enumerate() {
            for k in 0..p.len() {
                let (a, b) = (p[k], p[(k + 1) % p.len()]);
                edge_faces.entry(edge(a, b)).or_default().push(fi as u32);
                nb[a as usize].insert(b);
                nb[b as usize].insert(a);
            }
        }
        Topology { polys, edge_faces, neighbours: nb.into_iter().map(|s| s.into_iter().collect()).collect() }
    }

    /// The faces on an edge (empty for a non-edge).
    pub fn faces_of(&self, a: u32, b: u32) -> &[u32] {
        self.edge_faces.get(&edge(a, b)).map(Vec::as_slice).unwrap_or(&[])
    }

    /// Continues the edge `a → b` straight through `b`: at a vertex with four edges, all on two
    /// faces, the one edge that shares no face with `a–b`. `None` anywhere else.
    pub fn continue_ring(&self, a: u32, b: u32) -> Option<u32> {
        let nb = &self.neighbours[b as usize];
        if nb.len() != 4 {
            return None;
        }
        let fab = self.faces_of(a, b);
        if fab.len() != 2 {
            return None;
        }
        let mut next = None;
        for &c in nb {
            if c == a {
                continue;
            }
            let fbc = self.faces_of(b, c);
            if fbc.len() != 2 {
                return None;
            }
            if !fbc.iter().any(|f| fab.contains(f)) {
                if next.is_some() {
                    return None;
                }
                next = Some(c);
            }
        }
        next
    }

    /// The closed edge ring that starts with the edge `a → b`, or `None` if it does not close
    /// within `max_len` vertices. The ring is returned in walking order, starting at `a`.
    pub fn ring(&self, a: u32, b: u32, max_len: usize) -> Option<Vec<u32>> {
        let mut ring = vec![a, b];
        loop {
            let n = ring.len();
            let c = self.continue_ring(ring[n - 2], ring[n - 1])?;
            if c == a {
                return Some(ring);
            }
            if ring.len() >= max_len || ring.contains(&c) {
                return None;
            }
            ring.push(c);
        }
    }

    /// The faces reachable from `seed` without crossing an edge of the closed vertex loop, sorted.
    pub fn region(&self, seed: u32, ring: &[u32]) -> Vec<u32> {
        let walls: BTreeSet<Edge> = (0..ring.len()).map(|k| edge(ring[k], ring[(k + 1) % ring.len()])).collect();
        let mut seen = vec![false; self.polys.len()];
        let mut stack = vec![seed];
        seen[seed as usize] = true;
        while let Some(f) = stack.pop() {
            let p = &self.polys[f as usize];
            for k in 0..p.len() {
                let e = edge(p[k], p[(k + 1) % p.len()]);
                if walls.contains(&e) {
                    continue;
                }
                for &g in &self.edge_faces[&e] {
                    if !seen[g as usize] {
                        seen[g as usize] = true;
                        stack.push(g);
                    }
                }
            }
        }
        (0..self.polys.len() as u32).filter(|&f| seen[f as usize]).collect()
    }

    /// Boundary loops of a set of faces (edges used by exactly one of them), each as a vertex
    /// cycle in the faces' winding order, sorted by their smallest vertex.
    pub fn boundary_loops(&self, faces: &[u32]) -> Vec<Vec<u32>> {
        boundary_loops(faces.iter().map(|&f| self.polys[f as usize].as_slice()))
    }
}

/// Boundary loops of some polygons (edges used by exactly one), each in the polygons' winding
/// order starting at its smallest vertex; loops sorted by that vertex. A vertex where several
/// boundary edges start ends a loop early (non-manifold), which callers detect by counting.
pub fn boundary_loops<'a>(polys: impl IntoIterator<Item = &'a [u32]>) -> Vec<Vec<u32>> {
    let mut count: BTreeMap<Edge, usize> = BTreeMap::new();
    let mut directed: Vec<(u32, u32)> = Vec::new();
    for p in polys {
        for k in 0..p.len() {
            let (a, b) = (p[k], p[(k + 1) % p.len()]);
            *count.entry(edge(a, b)).or_default() += 1;
            directed.push((a, b));
        }
    }
    let mut next: BTreeMap<u32, u32> = BTreeMap::new();
    for (a, b) in directed {
        if count[&edge(a, b)] == 1 {
            next.insert(a, b);
        }
    }
    let mut loops = Vec::new();
    let mut used = BTreeSet::new();
    for &start in next.keys() {
        if used.contains(&start) {
            continue;
        }
        let mut lp = vec![start];
        used.insert(start);
        let mut cur = next[&start];
        while cur != start {
            if !used.insert(cur) {
                break;
            }
            lp.push(cur);
            match next.get(&cur) {
                Some(&n) => cur = n,
                None => break,
            }
        }
        loops.push(lp);
    }
    loops
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A quad grid on a cylinder: `rings` rows of `seg` vertices, quads between rows.
    fn tube(rings: u32, seg: u32) -> Topology {
        let mut polys = Vec::new();
        for r in 0..rings - 1 {
            for s in 0..seg {
                let i = |r: u32, s: u32| r * seg + s % seg;
                polys.push(vec![i(r, s), i(r, s + 1), i(r + 1, s + 1), i(r + 1, s)]);
            }
        }
        Topology::new((rings * seg) as usize, polys)
    }

    #[test]
    fn rings_around_a_tube_and_the_region_they_bound() {
        let t = tube(6, 8);
        // around the tube: ring 2 closes with 8 vertices
        let r = t.ring(16, 17, 100).unwrap();
        assert_eq!(r, (16..24).collect::<Vec<_>>());
        // along the tube: hits the open end
        assert_eq!(t.ring(16, 24, 100), None);
        // the first row (vertices 0..8) touches the open end: no ring there
        assert_eq!(t.ring(0, 1, 100), None);
        let region = t.region(0, &r);
        assert_eq!(region, (0..16).collect::<Vec<_>>());
        let loops = t.boundary_loops(&region);
        assert_eq!(loops.len(), 2);
        assert_eq!(loops.iter().map(Vec::len).collect::<Vec<_>>(), [8, 8]);
    }
}
