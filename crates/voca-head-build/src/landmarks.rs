//! Named vertices found by the geometry of the skin (metres, y up, facing +z, the head's
//! midline at `x = 0`).
//!
//! The midline of a symmetric mesh is a chain of edges (every midline vertex has two midline
//! neighbours); the rules walk along it:
//!
//! - `nose_tip`: the most forward (largest z) midline vertex.
//! - `lip_upper_inner`: walking down the midline from the nose tip, the lowest point of the upper
//!   lip (the walk turns upwards into the mouth behind it).
//! - `lip_upper_outer`: walking back up from there, the most forward point of the upper lip.
//! - `chin`: of the midline vertices skinned mostly to the jaw, the one furthest forward and down
//!   (largest `z − y`), the gnathion.
//! - `lip_lower_inner`: walking up the midline from the chin, the highest point of the lower lip.
//! - `lip_lower_outer`: walking back down from there, the most forward point of the lower lip.
//! - `mouth_corner_left` / `_right`: the edge ring that runs sideways through `lip_upper_inner`
//!   goes round the mouth opening; its vertices furthest to the character's left (+x) and right.
//! - `eye_left` / `eye_right`: the pupil centres, given by the caller.
//!
//! A walk (or climb) stops once it has gone 1 mm back past its extreme, so small wiggles do not
//! end it.

use std::collections::BTreeMap;

use anyhow::{Context, Result, bail};

use crate::topo::Topology;

/// Half-width of the midline, metres.
pub const MIDLINE_TOLERANCE: f64 = 1e-6;
/// How far a walk goes back past its extreme before it stops, metres.
const TURN: f64 = 1e-3;

/// What landmark search needs.
pub struct Input<'a> {
    /// Vertex positions, metres.
    pub positions: &'a [[f64; 3]],
    /// The skin's polygons (untriangulated), over the same vertex indices.
    pub skin: &'a Topology,
    /// Whether a vertex belongs to the skin.
    pub is_skin: &'a [bool],
    /// Skinning weight of each vertex on the jaw joint.
    pub jaw_weight: &'a [f64],
    /// The pupil vertices of the left and right eye.
    pub pupils: [u32; 2],
}

/// Finds all landmarks; see the module documentation for the rules.
pub fn find(inp: &Input) -> Result<BTreeMap<String, u32>> {
    let p = inp.positions;
    let mid = |v: u32| inp.is_skin[v as usize] && p[v as usize][0].abs() <= MIDLINE_TOLERANCE;
    let midline: Vec<u32> = (0..p.len() as u32).filter(|&v| mid(v)).collect();
    if midline.is_empty() {
        bail!("the skin has no vertices on the midline x = 0");
    }
    let y = |v: u32| p[v as usize][1];
    let z = |v: u32| p[v as usize][2];
    let argmax = |vs: &mut dyn Iterator<Item = u32>, f: &dyn Fn(u32) -> f64| -> Option<u32> {
        vs.fold(None, |best: Option<u32>, v| match best {
            Some(b) if f(b) >= f(v) => Some(b),
            _ => Some(v),
        })
    };

    let nose = argmax(&mut midline.iter().copied(), &|v| z(v)).expect("non-empty");
    // walk down from the nose tip: the midline neighbour below it
    let down = argmax(&mut inp.skin.neighbours[nose as usize].iter().copied().filter(|&v| mid(v)), &|v| -y(v))
        .context("the nose tip has no midline neighbour")?;
    let walk = midline_walk(inp.skin, &mid, nose, down, &|v| -y(v));
    let upper_inner = *walk.last().expect("walk starts at the nose");
    let back: Vec<u32> = walk.iter().rev().copied().collect();
    let upper_outer = back[climb(&back, &|v| z(v))];

    let chin = argmax(&mut midline.iter().copied().filter(|&v| inp.jaw_weight[v as usize] >= 0.5), &|v| z(v) - y(v))
        .context("no midline vertex is skinned to the jaw")?;
    let up = argmax(&mut inp.skin.neighbours[chin as usize].iter().copied().filter(|&v| mid(v)), &|v| y(v))
        .context("the chin has no midline neighbour")?;
    let walk = midline_walk(inp.skin, &mid, chin, up, &|v| y(v));
    let lower_inner = *walk.last().expect("walk starts at the chin");
    let back: Vec<u32> = walk.iter().rev().copied().collect();
    let lower_outer = back[climb(&back, &|v| z(v))];

    // the ring round the mouth opening through the upper inner lip
    let ring = mouth_ring(inp.skin, p, upper_inner)?;
    if !ring.iter().any(|&v| inp.jaw_weight[v as usize] >= 0.5) {
        bail!("the ring through the upper inner lip does not reach the lower lip");
    }
    let left = argmax(&mut ring.iter().copied(), &|v| p[v as usize][0]).expect("non-empty");
    let right = argmax(&mut ring.iter().copied(), &|v| -p[v as usize][0]).expect("non-empty");

    let mut lm = BTreeMap::new();
    for (name, v) in [
        ("nose_tip", nose),
        ("lip_upper_inner", upper_inner),
        ("lip_upper_outer", upper_outer),
        ("lip_lower_inner", lower_inner),
        ("lip_lower_outer", lower_outer),
        ("chin", chin),
        ("mouth_corner_left", left),
        ("mouth_corner_right", right),
        ("eye_left", inp.pupils[0]),
        ("eye_right", inp.pupils[1]),
    ] {
        lm.insert(name.to_string(), v);
    }
    check(&lm, p)?;
    Ok(lm)
}

/// The closed edge ring of the skin that runs sideways through the upper inner lip round the
/// mouth opening.
pub fn mouth_ring(skin: &Topology, p: &[[f64; 3]], upper_inner: u32) -> Result<Vec<u32>> {
    let side = skin.neighbours[upper_inner as usize]
        .iter()
        .copied()
        .filter(|&v| p[v as usize][0] > MIDLINE_TOLERANCE)
        .min()
        .context("the upper inner lip has no neighbour on the left")?;
    skin.ring(upper_inner, side, p.len()).context("no closed edge ring runs round the mouth through the upper inner lip")
}

/// Walks the midline from `start` through `next`, keeping the vertex where `f` is largest, and
/// stops once `f` has dropped [`TURN`] below it (or the midline ends). Returns the walk up to
/// and including the best vertex.
fn midline_walk(t: &Topology, mid: &dyn Fn(u32) -> bool, start: u32, next: u32, f: &dyn Fn(u32) -> f64) -> Vec<u32> {
    let mut walk = vec![start];
    let mut best = 0usize;
    let (mut prev, mut cur) = (start, next);
    loop {
        walk.push(cur);
        let k = walk.len() - 1;
        if f(cur) > f(walk[best]) {
            best = k;
        } else if f(cur) < f(walk[best]) - TURN {
            break;
        }
        let nexts: Vec<u32> = t.neighbours[cur as usize].iter().copied().filter(|&v| v != prev && mid(v)).collect();
        if nexts.len() != 1 || walk.contains(&nexts[0]) {
            break;
        }
        prev = cur;
        cur = nexts[0];
    }
    walk.truncate(best + 1);
    walk
}

/// Index in `seq` of the largest `f`, scanning from the start and stopping once `f` has dropped
/// [`TURN`] below the best so far.
fn climb(seq: &[u32], f: &dyn Fn(u32) -> f64) -> usize {
    let mut best = 0;
    for (k, &v) in seq.iter().enumerate() {
        if f(v) > f(seq[best]) {
            best = k;
        } else if f(v) < f(seq[best]) - TURN {
            break;
        }
    }
    best
}

/// Plausibility of the found landmarks on a human-sized head.
fn check(lm: &BTreeMap<String, u32>, p: &[[f64; 3]]) -> Result<()> {
    let at = |n: &str| p[lm[n] as usize];
    let dist = |a: &str, b: &str| {
        let (a, b) = (at(a), at(b));
        ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
    };
    let gap = dist("lip_upper_inner", "lip_lower_inner");
    let width = dist("mouth_corner_left", "mouth_corner_right");
    let mut bad = Vec::new();
    if gap.is_nan() || gap >= 0.01 {
        bad.push(format!("lip gap at rest is {:.1} mm", gap * 1e3));
    }
    if at("lip_upper_inner")[1] <= at("lip_lower_inner")[1] - 1e-4 {
        bad.push("the upper inner lip is below the lower one".into());
    }
    if !(at("nose_tip")[1] > at("lip_upper_outer")[1]
        && at("lip_upper_outer")[1] > at("lip_lower_outer")[1]
        && at("lip_lower_outer")[1] > at("chin")[1])
    {
        bad.push("nose, lips and chin are not in order from top to bottom".into());
    }
    if !(at("mouth_corner_left")[0] > 0.0 && at("mouth_corner_right")[0] < 0.0 && at("eye_left")[0] > 0.0 && at("eye_right")[0] < 0.0) {
        bad.push("left landmarks must have x > 0, right ones x < 0".into());
    }
    if !(width > 0.02 && width < 0.1) {
        bad.push(format!("mouth width is {:.1} mm", width * 1e3));
    }
    if !bad.is_empty() {
        bail!("implausible landmarks: {}", bad.join("; "));
    }
    Ok(())
}
