//! Cutting the head and neck out of the body surface.
//!
//! The cut follows one closed edge ring of the mesh around the neck, so the boundary is clean
//! (one loop of edges, no zig-zag) and the cut is one connected piece. Which ring is decided by
//! the rig: `w` is the skin weight a vertex carries on the head and neck bones (the bones at and
//! below the neck base). Candidate rings are the closed edge rings through vertices where `w` is
//! strictly between 0 and 1 (the neck's transition zone). A ring qualifies when the part it
//! bounds (the side holding the head)
//!
//! - is not the whole surface (the ring separates),
//! - holds every vertex that must be inside (everything an expression target moves),
//! - holds no vertex with `w = 0` (it does not spill into the body),
//!
//! and no vertex of the ring itself must move (the boundary stays still under every expression).
//! Of the qualifying rings the one whose mean `w` is closest to one half wins: the middle of the
//! neck's blend from body to head.

use anyhow::{Result, bail};

use crate::topo::Topology;

/// The result of a cut.
#[derive(Clone, Debug)]
pub struct Cut {
    /// The boundary ring, in walking order.
    pub ring: Vec<u32>,
    /// The faces on the head side, sorted.
    pub faces: Vec<u32>,
    /// The vertices of those faces, sorted.
    pub vertices: Vec<u32>,
    /// Mean head/neck weight on the ring.
    pub ring_weight: f64,
    /// Number of closed rings that were considered.
    pub candidates: usize,
}

/// Cuts the surface `topo` along the neck ring chosen by the weights `w` (per vertex).
/// `inside[v]` marks vertices that must end up in the cut and must not lie on its boundary.
pub fn cut_head(topo: &Topology, w: &[f64], inside: &[bool]) -> Result<Cut> {
    let nv = topo.neighbours.len();
    let transition = |v: u32| {
        let x = w[v as usize];
        x > 1e-9 && x < 1.0 - 1e-9
    };
    // the seed: the first face on the vertex with the largest weight (first such vertex)
    let top = (0..nv as u32).filter(|&v| !topo.neighbours[v as usize].is_empty()).fold(None, |best: Option<u32>, v| match best {
        Some(b) if w[b as usize] >= w[v as usize] => Some(b),
        _ => Some(v),
    });
    let Some(top) = top else { bail!("the surface has no faces") };
    let seed = (0..topo.polys.len() as u32).find(|&f| topo.polys[f as usize].contains(&top)).expect("vertex has faces");

    let mut rings = std::collections::BTreeSet::new();
    for &(a, b) in topo.edge_faces.keys() {
        if transition(a)
            && transition(b)
            && let Some(r) = topo.ring(a, b, nv)
        {
            rings.insert(canonical(r));
        }
    }
    let candidates = rings.len();
    let mut best: Option<(f64, usize, Cut)> = None;
    for ring in rings {
        if ring.iter().any(|&v| inside[v as usize]) {
            continue;
        }
        let faces = topo.region(seed, &ring);
        if faces.len() == topo.polys.len() {
            continue;
        }
        let mut vertices: Vec<u32> = faces.iter().flat_map(|&f| topo.polys[f as usize].iter().copied()).collect();
        vertices.sort_unstable();
        vertices.dedup();
        if vertices.iter().any(|&v| w[v as usize] <= 0.0) {
            continue;
        }
        let mut held = vec![false; nv];
        for &v in &vertices {
            held[v as usize] = true;
        }
        if (0..nv).any(|v| inside[v] && !held[v]) {
            continue;
        }
        let ring_weight = ring.iter().map(|&v| w[v as usize]).sum::<f64>() / ring.len() as f64;
        let score = (ring_weight - 0.5).abs();
        let better = match &best {
            None => true,
            Some((s, n, _)) => score < *s || (score == *s && faces.len() < *n),
        };
        if better {
            let n = faces.len();
            best = Some((score, n, Cut { ring, faces, vertices, ring_weight, candidates }));
        }
    }
    let Some((_, _, cut)) = best else {
        bail!("no closed edge ring around the neck separates the head ({candidates} rings tried)");
    };
    let loops = topo.boundary_loops(&cut.faces);
    if loops.len() != 1 || loops[0].len() != cut.ring.len() {
        bail!("the cut's boundary is not the single ring it was cut along ({} loops)", loops.len());
    }
    Ok(cut)
}

/// A ring rotated to start at its smallest vertex, walking towards the smaller neighbour.
fn canonical(mut r: Vec<u32>) -> Vec<u32> {
    let k = r.iter().enumerate().min_by_key(|(_, v)| **v).map(|(k, _)| k).unwrap_or(0);
    r.rotate_left(k);
    if r.len() > 2 && r[r.len() - 1] < r[1] {
        r[1..].reverse();
    }
    r
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn canonical_ring_is_rotation_and_direction_free() {
        assert_eq!(canonical(vec![5, 3, 9, 1]), vec![1, 5, 3, 9]);
        assert_eq!(canonical(vec![9, 3, 5, 1]), vec![1, 5, 3, 9]);
    }
}
