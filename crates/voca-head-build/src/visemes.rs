//! The viseme rig of the `gltf_character` example (`--visemes`): the default head with the 15
//! OVR visemes as its only morph targets (`viseme_sil` … `viseme_U`, as Ready Player Me and
//! Oculus avatars name them), each a fixed mix of the head's ARKit shapes. It stands for the
//! many game characters that have a handful of viseme shapes and nothing else, driven by the
//! plugin's `VisemeFace`.
//!
//! ```sh
//! cargo run -p voca-head-build -- --viseme-rig assets/heads/default.vhead assets/characters/visemes.glb
//! ```

use anyhow::{Context, Result};
use ndarray::{Array3, Axis};
use voca::head::{Basis, HeadModel};

/// Each OVR viseme as ARKit weights (left and right sides given once for both).
pub const RECIPES: [(&str, &[(&str, f32)]); 15] = [
    ("sil", &[]),
    // the closure is solved on the head (see `closure`): these are added to it
    ("PP", &[]),
    ("FF", &[("mouthRollLower", 0.45), ("mouthShrugLower", 0.35), ("mouthUpperUp", 0.25), ("jawOpen", 0.04)]),
    ("TH", &[("jawOpen", 0.14), ("tongueOut", 0.45), ("mouthLowerDown", 0.15)]),
    ("DD", &[("jawOpen", 0.16), ("mouthStretch", 0.15), ("mouthLowerDown", 0.15)]),
    ("kk", &[("jawOpen", 0.22), ("mouthStretch", 0.1), ("mouthLowerDown", 0.15)]),
    ("CH", &[("jawOpen", 0.1), ("mouthFunnel", 0.45), ("mouthPucker", 0.3), ("mouthUpperUp", 0.15)]),
    ("SS", &[("jawOpen", 0.05), ("mouthStretch", 0.35), ("mouthSmile", 0.12), ("mouthLowerDown", 0.15)]),
    ("nn", &[("jawOpen", 0.12), ("mouthStretch", 0.1), ("mouthLowerDown", 0.1)]),
    ("RR", &[("jawOpen", 0.1), ("mouthPucker", 0.35), ("mouthFunnel", 0.25)]),
    ("aa", &[("jawOpen", 0.5), ("mouthLowerDown", 0.3), ("mouthUpperUp", 0.15)]),
    ("E", &[("jawOpen", 0.3), ("mouthStretch", 0.35), ("mouthLowerDown", 0.25), ("mouthUpperUp", 0.1)]),
    ("I", &[("jawOpen", 0.14), ("mouthStretch", 0.5), ("mouthSmile", 0.2), ("mouthLowerDown", 0.1)]),
    ("O", &[("jawOpen", 0.32), ("mouthFunnel", 0.55), ("mouthPucker", 0.3)]),
    ("U", &[("jawOpen", 0.08), ("mouthPucker", 0.85), ("mouthFunnel", 0.2)]),
];

/// Shapes a closure may use (`mouthClose` only together with as much `jawOpen`, as ARKit means it).
const CLOSURE: [&str; 5] = ["mouthClose", "mouthRollUpper", "mouthShrugLower", "mouthShrugUpper", "mouthPressLeft"];

/// The ARKit weights that bring the inner lip landmarks of `head` together: a search over a grid
/// of the closure shapes (0…1 in steps of 0.1), least lip-gap squared plus a little of each weight
/// squared (the smallest change of the face that seals it).
pub fn closure(head: &HeadModel) -> Result<Vec<(String, f32)>> {
    let (u, l) = (head.landmark("lip_upper_inner")?, head.landmark("lip_lower_inner")?);
    let gap_of = |d: ndarray::ArrayView2<f32>| glam::Vec3::new(d[[u, 0]] - d[[l, 0]], d[[u, 1]] - d[[l, 1]], d[[u, 2]] - d[[l, 2]]);
    let rest = gap_of(head.template.view());
    let basis = |name: &str| -> Result<glam::Vec3> {
        let i = head.expression.index(name).with_context(|| format!("the head has no `{name}`"))?;
        Ok(gap_of(head.expression.data.index_axis(Axis(0), i)))
    };
    let jaw = basis("jawOpen")?;
    let mut d: Vec<glam::Vec3> = CLOSURE.iter().map(|n| basis(n)).collect::<Result<_>>()?;
    d[0] += jaw; // mouthClose comes with its jawOpen
    d[4] += basis("mouthPressRight")?;
    let mut best = (f32::MAX, [0usize; 5]);
    let steps = 11;
    let mut idx = [0usize; 5];
    loop {
        let mut g = rest;
        let mut reg = 0.0;
        for (i, dk) in idx.iter().zip(&d) {
            let w = *i as f32 / (steps - 1) as f32;
            g += *dk * w;
            reg += w * w;
        }
        let cost = g.length_squared() * 1e6 + 0.05 * reg;
        if cost < best.0 {
            best = (cost, idx);
        }
        let mut k = 0;
        while k < 5 {
            idx[k] += 1;
            if idx[k] < steps {
                break;
            }
            idx[k] = 0;
            k += 1;
        }
        if k == 5 {
            break;
        }
    }
    let w = |k: usize| best.1[k] as f32 / (steps - 1) as f32;
    let mut out = vec![("jawOpen".to_string(), w(0)), ("mouthClose".to_string(), w(0))];
    for (k, name) in CLOSURE.iter().enumerate().take(4).skip(1) {
        out.push((name.to_string(), w(k)));
    }
    out.push(("mouthPressLeft".to_string(), w(4)));
    out.push(("mouthPressRight".to_string(), w(4)));
    Ok(out)
}

/// The rig: `head` with the 15 viseme shapes as its expression basis and no identity basis.
pub fn viseme_rig(head: &HeadModel) -> Result<HeadModel> {
    let seal = closure(head)?;
    let n = head.vertex_count();
    let mut data = Array3::<f32>::zeros((RECIPES.len(), n, 3));
    for (k, (name, recipe)) in RECIPES.iter().enumerate() {
        let mut target = data.index_axis_mut(Axis(0), k);
        let solved: Vec<(&str, f32)> = if *name == "PP" { seal.iter().map(|(s, w)| (s.as_str(), *w)).collect() } else { Vec::new() };
        for (shape, w) in recipe.iter().copied().chain(solved) {
            // one name for both sides: mouthStretch → mouthStretchLeft and mouthStretchRight
            let sides: Vec<String> = match head.expression.index(shape) {
                Some(_) => vec![shape.to_string()],
                None => vec![format!("{shape}Left"), format!("{shape}Right")],
            };
            for s in sides {
                let i = head.expression.index(&s).with_context(|| format!("viseme {name}: the head has no `{s}`"))?;
                target.scaled_add(w, &head.expression.data.index_axis(Axis(0), i));
            }
        }
    }
    let mut rig = head.clone();
    rig.name = format!("{} viseme rig", head.name);
    rig.expression = Basis { names: RECIPES.iter().map(|(n, _)| format!("viseme_{n}")).collect(), data };
    rig.shape = Basis::empty(n);
    Ok(rig)
}

/// The rig as `.glb` bytes.
pub fn viseme_rig_glb(head: &HeadModel) -> Result<Vec<u8>> {
    Ok(voca::export::head_glb(&viseme_rig(head)?)?)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_rig_opens_on_aa_rounds_on_u_and_closes_on_pp() {
        let head = HeadModel::load(concat!(env!("CARGO_MANIFEST_DIR"), "/../../assets/heads/default.vhead")).unwrap();
        let rig = viseme_rig(&head).unwrap();
        assert_eq!(rig.expression.len(), 15);
        let gap = |name: &str| {
            let k = rig.expression.index(&format!("viseme_{name}")).unwrap();
            let v = &rig.template + &rig.expression.data.index_axis(Axis(0), k);
            (rig.lip_gap(&v).unwrap() * 1e3, rig.mouth_width(&v).unwrap() * 1e3)
        };
        let (rest, rest_w) = gap("sil");
        let (pp, _) = gap("PP");
        let (aa, _) = gap("aa");
        let (_, u_w) = gap("U");
        let (_, i_w) = gap("I");
        assert!(pp < 0.5, "PP seals: {pp:.2} mm vs rest {rest:.2} mm ({:?})", closure(&head).unwrap());
        assert!(aa > 8.0, "aa opens: {aa:.2} mm");
        assert!(u_w < rest_w - 3.0 && i_w > rest_w, "U narrows ({u_w:.1} mm), I widens ({i_w:.1} mm), rest {rest_w:.1} mm");
    }
}
