//! Assembling the head: cut, parts, vertex order, UV seams, skinning, joints, bases, landmarks.
//!
//! Vertex order: the skin's vertices (in base-mesh order), then each further part's vertices
//! (base-mesh order, or the generator's for generated parts), then the UV-seam duplicates.
//! Faces are grouped by part in the same order. All loops run over sorted data, so the same
//! input gives the same head, bit for bit.

use std::collections::BTreeMap;

use anyhow::{Context, Result, bail};
use glam::DVec3;
use ndarray::{Array2, Array3};
use voca::head::{Basis, HeadModel, Joints, Material, NUM_JOINTS, Part};

use crate::config::{Config, Generate, PartSpec, Skinning, joint};
use crate::cut::{Cut, cut_head};
use crate::landmarks;
use crate::source::Source;
use crate::target::Target;
use crate::topo::Topology;

/// A built head and what was measured on the way.
pub struct Built {
    /// The head.
    pub head: HeadModel,
    /// Facts about the build, for the log and the tests.
    pub report: Report,
}

/// Facts about a build.
#[derive(Clone, Debug, Default)]
pub struct Report {
    /// Vertices (before seam duplicates) and faces of each part.
    pub parts: Vec<(String, usize, usize)>,
    /// Number of UV-seam duplicates.
    pub seam_duplicates: usize,
    /// The neck ring the skin was cut along (base-mesh vertices), and its mean head weight.
    pub ring: Vec<u32>,
    /// Mean head/neck weight on the ring.
    pub ring_weight: f64,
    /// Closed rings considered for the cut.
    pub ring_candidates: usize,
    /// Heads of the rig bones the joints come from, metres.
    pub bone_heads: [[f64; 3]; NUM_JOINTS],
    /// Joint rest positions given by the regressor, metres.
    pub joints: [[f64; 3]; NUM_JOINTS],
    /// Largest constraint residual of the joint regressor fit.
    pub regressor_residual: f64,
    /// The base-mesh vertex of each head vertex before seam duplicates (`None` for generated
    /// vertices).
    pub base_vertex: Vec<Option<u32>>,
    /// Each head vertex before seam duplicates as a weighted sum of base-mesh vertices (a single
    /// vertex of weight one for vertices taken from the mesh; affine stencils over the helpers
    /// for generated ones).
    pub stencils: Vec<Vec<(u32, f64)>>,
    /// Largest expression displacement dropped by the one-owner rule, metres, and its shape.
    pub dropped_owner: (f64, String),
    /// Parts the jaw motion was transferred to, per shape.
    pub jaw_transfers: Vec<(String, String)>,
    /// Largest displacement of the neck ring removed from an identity component, metres.
    pub identity_anchor: f64,
    /// Largest gap between the data's motion of a lash card vertex under a face shape and the
    /// motion of the skin vertices it rides on, metres ([`crate::detail::lashes`]).
    pub detail_fit: f64,
    /// Skin texels darkened as the lips' seam (weight over 0.5).
    pub crease_texels: usize,
}

/// One output vertex before seam duplication: a weighted mean of base-mesh vertices.
#[derive(Clone, Debug)]
struct OutVertex {
    stencil: Vec<(u32, f64)>,
    part: usize,
    /// Share of the jaw's motion (1 but in the generated mouth interior).
    jaw_share: f64,
    /// Rest position minus the stencil's point, metres (zero but for the parts riding on the
    /// skin, [`crate::detail`]); fields move a vertex by its stencil alone.
    offset: DVec3,
}

/// A polygon corner: output vertex and texture coordinate (glTF convention: v down).
#[derive(Clone, Copy, Debug)]
struct Corner {
    v: u32,
    uv: Option<[f32; 2]>,
}

/// Builds the head.
pub fn build(src: &Source, cfg: &Config) -> Result<Built> {
    let obj = &src.obj;
    let n_obj = obj.positions.len();
    let mut report = Report::default();

    // expression fields on the base mesh, and which body vertices they move
    let mut expr_fields = Vec::new();
    for name in &cfg.expressions {
        let t = src.faceunits.get(name).with_context(|| format!("the face units have no `{name}`"))?;
        expr_fields.push(t.dense(n_obj).with_context(|| format!("face unit `{name}`"))?);
    }
    let moved: Vec<bool> = (0..n_obj).map(|v| expr_fields.iter().any(|f| f[v] != [0.0; 3])).collect();

    // the skin: cut along the neck ring
    let skin_group = obj.group(&cfg.skin_group).with_context(|| format!("the mesh has no group `{}`", cfg.skin_group))?;
    let skin_polys: Vec<usize> = (0..obj.polygons.len()).filter(|&i| obj.polygons[i].group == skin_group).collect();
    let topo = Topology::new(n_obj, skin_polys.iter().map(|&i| obj.polygons[i].verts.clone()).collect());
    let w_head = src.weights.sum_where(n_obj, |b| src.rig.descends_from(b, &cfg.bones.neck_base));
    let on_skin: Vec<bool> = (0..n_obj).map(|v| !topo.neighbours[v].is_empty()).collect();
    let inside: Vec<bool> = (0..n_obj).map(|v| moved[v] && on_skin[v]).collect();
    let cut: Cut = cut_head(&topo, &w_head, &inside)?;
    report.ring = cut.ring.clone();
    report.ring_weight = cut.ring_weight;
    report.ring_candidates = cut.candidates;

    // parts: base-mesh polygons and vertices of each
    let mut part_specs: Vec<PartSpec> = vec![PartSpec {
        name: "skin".into(),
        groups: vec![cfg.skin_group.clone()],
        skinning: Skinning::Fold { fallback: joint::NECK },
        moved_by: None,
        follows_jaw: false,
        generate: None,
        look: None,
        offset: None,
    }];
    let mut part_polys: Vec<Vec<usize>> = vec![cut.faces.iter().map(|&f| skin_polys[f as usize]).collect()];
    // base-mesh vertices of each group a generated part follows
    let mut helper_of: BTreeMap<String, Vec<u32>> = BTreeMap::new();
    for p in &cfg.parts {
        let groups: Vec<usize> = p
            .groups
            .iter()
            .map(|g| obj.group(g).with_context(|| format!("part `{}`: the mesh has no group `{g}`", p.name)))
            .collect::<Result<_>>()?;
        if p.generate.is_some() {
            for (g, &gi) in p.groups.iter().zip(&groups) {
                let mut vs: Vec<u32> = obj.polygons.iter().filter(|q| q.group == gi).flat_map(|q| q.verts.iter().copied()).collect();
                vs.sort_unstable();
                vs.dedup();
                helper_of.insert(g.clone(), vs);
            }
            part_polys.push(Vec::new());
        } else {
            part_polys.push((0..obj.polygons.len()).filter(|&i| groups.contains(&obj.polygons[i].group)).collect());
        }
        part_specs.push(p.clone());
    }
    // helper vertices may be moved by the data's shapes (the generated parts take that
    // motion), and so may the groups the head leaves out
    let helper_vertex: Vec<bool> = {
        let mut h = vec![false; n_obj];
        for vs in helper_of.values() {
            for &v in vs {
                h[v as usize] = true;
            }
        }
        for g in &cfg.left_out {
            let gi = obj.group(g).with_context(|| format!("left out: the mesh has no group `{g}`"))?;
            for q in obj.polygons.iter().filter(|q| q.group == gi) {
                for &v in &q.verts {
                    h[v as usize] = true;
                }
            }
        }
        h
    };
    // the skin as the parts riding on it see it
    let base_pos: Vec<DVec3> = obj.positions.iter().map(|p| DVec3::from_array(*p) * cfg.scale).collect();
    let surface = crate::detail::Surface {
        positions: &base_pos,
        triangles: part_polys[0]
            .iter()
            .flat_map(|&i| {
                let v = &obj.polygons[i].verts;
                (1..v.len() - 1).map(move |k| [v[0], v[k], v[k + 1]])
            })
            .collect(),
    };
    let mut skin_verts: Vec<u32> = surface.triangles.iter().flatten().copied().collect();
    skin_verts.sort_unstable();
    skin_verts.dedup();
    let detail = DetailInput { obj, scale: cfg.scale, surface: &surface, skin: &skin_verts, fields: &expr_fields };
    let mut out: Vec<OutVertex> = Vec::new();
    let mut obj_to_out: Vec<Option<u32>> = vec![None; n_obj];
    let mut pupils: Vec<(usize, u32)> = Vec::new();
    let mut centres: Vec<(usize, Vec<(u32, f64)>)> = Vec::new();
    let mut polys: Vec<Vec<Vec<Corner>>> = Vec::new();
    for (pi, list) in part_polys.iter().enumerate() {
        let mut verts: Vec<u32> = list.iter().flat_map(|&i| obj.polygons[i].verts.iter().copied()).collect();
        verts.sort_unstable();
        verts.dedup();
        let own: Vec<(u32, DVec3)> = verts.iter().map(|&v| (v, DVec3::from_array(obj.positions[v as usize]) * cfg.scale)).collect();
        for &(v, p) in &own {
            if obj_to_out[v as usize].is_some() {
                bail!("vertex {v} belongs to two parts");
            }
            obj_to_out[v as usize] = Some(out.len() as u32);
            let stencil = match part_specs[pi].offset {
                // moved, and following the part's own motion
                Some(d) => crate::generate::affine_stencil(&own, p + DVec3::from_array(d))
                    .with_context(|| format!("part `{}` is flat and cannot be moved", part_specs[pi].name))?,
                None => vec![(v, 1.0)],
            };
            out.push(OutVertex { stencil, part: pi, jaw_share: 1.0, offset: DVec3::ZERO });
        }
        let corner = |poly: usize, k: usize| -> Corner {
            let p = &obj.polygons[poly];
            let uv = p.uvs.as_ref().map(|u| {
                let t = obj.uvs[u[k] as usize];
                [t[0] as f32, (1.0 - t[1]) as f32]
            });
            Corner { v: obj_to_out[p.verts[k] as usize].expect("vertex of this part"), uv }
        };
        let mut part: Vec<Vec<Corner>> = list.iter().map(|&i| (0..obj.polygons[i].verts.len()).map(|k| corner(i, k)).collect()).collect();
        if let Some(g @ (Generate::Brows | Generate::Lashes)) = part_specs[pi].generate {
            let (poly, fit) = add_detail(&mut out, pi, g, &part_specs[pi], &helper_of, &detail)?;
            report.detail_fit = report.detail_fit.max(fit);
            part = poly;
        } else if let Some(g) = part_specs[pi].generate {
            let (poly, poles) = add_generated(&mut out, pi, g, &part_specs[pi], &helper_of, obj, cfg.scale)?;
            part = poly;
            if let Some(front) = poles.0 {
                pupils.push((pi, front));
            }
            if let Some(centre) = poles.1 {
                centres.push((pi, centre));
            }
        }
        polys.push(part);
    }
    let n_orig = out.len();
    report.base_vertex = out.iter().map(|o| (o.stencil.len() == 1).then(|| o.stencil[0].0)).collect();
    report.stencils = out.iter().map(|o| o.stencil.clone()).collect();
    let pos_obj = |v: u32| DVec3::from_array(obj.positions[v as usize]);
    let positions: Vec<DVec3> =
        out.iter().map(|o| o.stencil.iter().map(|&(v, w)| pos_obj(v) * w).sum::<DVec3>() * cfg.scale + o.offset).collect();

    // triangles, grouped by part
    let mut tris: Vec<[Corner; 3]> = Vec::new();
    let mut parts = Vec::new();
    for (pi, part) in polys.iter().enumerate() {
        let first = tris.len();
        for poly in part {
            triangulate(poly, &positions, &mut tris);
        }
        let verts = out.iter().filter(|o| o.part == pi).count();
        report.parts.push((part_specs[pi].name.clone(), verts, tris.len() - first));
        parts.push(Part { name: part_specs[pi].name.clone(), first_face: first, face_count: tris.len() - first });
    }

    // texture coordinates; a vertex with several becomes several vertices
    let has_uv = tris.iter().flatten().any(|c| c.uv.is_some());
    if has_uv && tris.iter().flatten().any(|c| c.uv.is_none()) {
        bail!("some faces of the head have texture coordinates and some do not");
    }
    let mut uv_of: Vec<Vec<[f32; 2]>> = vec![Vec::new(); n_orig];
    let mut dup_index: Vec<Vec<u32>> = (0..n_orig as u32).map(|v| vec![v]).collect();
    let mut faces: Vec<[u32; 3]> = Vec::with_capacity(tris.len());
    let mut seam_source: Vec<u32> = Vec::new();
    let same = |a: [f32; 2], b: [f32; 2]| a[0].to_bits() == b[0].to_bits() && a[1].to_bits() == b[1].to_bits();
    if has_uv {
        for c in tris.iter().flatten() {
            let list = &mut uv_of[c.v as usize];
            let uv = c.uv.expect("checked");
            if !list.iter().any(|&u| same(u, uv)) {
                list.push(uv);
            }
        }
        let mut next = n_orig as u32;
        for v in 0..n_orig {
            for _ in 1..uv_of[v].len() {
                dup_index[v].push(next);
                seam_source.push(v as u32);
                next += 1;
            }
        }
        for t in &tris {
            faces.push(t.map(|c| {
                let k = uv_of[c.v as usize].iter().position(|&u| same(u, c.uv.expect("checked"))).expect("collected");
                dup_index[c.v as usize][k]
            }));
        }
    } else {
        faces.extend(tris.iter().map(|t| t.map(|c| c.v)));
    }
    report.seam_duplicates = seam_source.len();
    let n = n_orig + seam_source.len();
    let src_of = |i: usize| if i < n_orig { i } else { seam_source[i - n_orig] as usize };
    let template = Array2::from_shape_fn((n, 3), |(i, c)| positions[src_of(i)][c] as f32);
    let uvs = has_uv.then(|| {
        let mut uv = Array2::<f32>::zeros((n, 2));
        for v in 0..n_orig {
            for (k, u) in uv_of[v].iter().enumerate() {
                let row = dup_index[v][k] as usize;
                uv[[row, 0]] = u[0];
                uv[[row, 1]] = u[1];
            }
        }
        uv
    });

    // skinning: the rig's bones folded onto the five joints
    let fold = fold_weights(src, cfg, n_obj)?;
    let mut w_orig = vec![[0.0f64; NUM_JOINTS]; n_orig];
    for (i, o) in out.iter().enumerate() {
        let row = match part_specs[o.part].skinning {
            Skinning::Rigid(j) => one_hot(j),
            Skinning::JawBlend => {
                let mut r = one_hot(joint::NECK);
                r[joint::NECK] = 1.0 - o.jaw_share;
                r[joint::JAW] = o.jaw_share;
                r
            }
            Skinning::Fold { fallback } => {
                let mut r = [0.0; NUM_JOINTS];
                for &(v, w) in &o.stencil {
                    for (k, x) in fold[v as usize].iter().enumerate() {
                        r[k] += w * x;
                    }
                }
                // the eyeball joints carry only the eyeballs: gaze does not pull the lids
                r[joint::NECK] += r[joint::EYE_L] + r[joint::EYE_R];
                r[joint::EYE_L] = 0.0;
                r[joint::EYE_R] = 0.0;
                // (an affine stencil of a moved part may weigh some vertices negatively)
                r.iter_mut().for_each(|x| *x = x.max(0.0));
                let s: f64 = r.iter().sum();
                if s > 1e-9 { r.map(|x| x / s) } else { one_hot(fallback) }
            }
        };
        w_orig[i] = row;
    }
    let weights = Array2::from_shape_fn((n, NUM_JOINTS), |(i, k)| w_orig[src_of(i)][k] as f32);

    // joints: the heads of the chosen bones (their rest positions, and the vertices they sit on)
    let b = &cfg.bones;
    let mut bone_heads = [[0.0; 3]; NUM_JOINTS];
    let mut bone_verts: Vec<Vec<u32>> = Vec::new();
    for (k, bone) in [&b.neck_base, &b.head, &b.jaw, &b.eye_left, &b.eye_right].into_iter().enumerate() {
        bone_heads[k] = src.rig.head_position(bone, obj)?.map(|x| x * cfg.scale);
        bone_verts.push(src.rig.head_vertices(bone, obj)?);
    }
    report.bone_heads = bone_heads;

    // expression basis
    let map_field = |field: &[[f64; 3]], what: &str| -> Result<Vec<DVec3>> {
        for (v, d) in field.iter().enumerate() {
            if obj_to_out[v].is_none() && !helper_vertex[v] && *d != [0.0; 3] {
                bail!("{what} moves vertex {v}, which is not part of the head");
            }
        }
        Ok(out
            .iter()
            .map(|o| o.stencil.iter().map(|&(v, w)| DVec3::from_array(field[v as usize]) * w).sum::<DVec3>() * cfg.scale)
            .collect())
    };
    let mut expr: Vec<Vec<DVec3>> = Vec::new();
    let jaw_rows: Vec<usize> = (0..n_orig).filter(|&i| out[i].part == 0 && w_orig[i][joint::JAW] >= 0.8).collect();
    for (name, field) in cfg.expressions.iter().zip(&expr_fields) {
        let mut d = map_field(field, &format!("face unit `{name}`"))?;
        for (pi, spec) in part_specs.iter().enumerate() {
            let rows: Vec<usize> = (0..n_orig).filter(|&i| out[i].part == pi).collect();
            if spec.follows_jaw && crate::config::JAW_SHAPES.contains(&name.as_str()) && rows.iter().all(|&i| d[i] == DVec3::ZERO) {
                // (a shape that does not move the jaw's skin leaves the teeth still as well)
                if let Some(motion) = fit_jaw_motion(name, &jaw_rows, &positions, &d, DVec3::from_array(bone_heads[joint::JAW])) {
                    for &i in &rows {
                        d[i] = (motion(positions[i]) - positions[i]) * out[i].jaw_share;
                    }
                    report.jaw_transfers.push((name.clone(), spec.name.clone()));
                }
            }
            if let Some(allowed) = &spec.moved_by
                && !allowed.contains(name)
            {
                for &i in &rows {
                    let m = d[i].length();
                    if m > report.dropped_owner.0 {
                        report.dropped_owner = (m, name.clone());
                    }
                    d[i] = DVec3::ZERO;
                }
            }
        }
        expr.push(d);
    }

    // identity basis, each component anchored at the neck ring
    let mut shape: Vec<Vec<DVec3>> = Vec::new();
    let mut cache: BTreeMap<String, Target> = BTreeMap::new();
    let mut joint_shift: Vec<Vec<DVec3>> = Vec::new();
    for spec in &cfg.identity {
        let mut field = vec![[0.0f64; 3]; n_obj];
        for (path, w) in &spec.terms {
            if !cache.contains_key(path) {
                cache.insert(path.clone(), src.modifier(path)?);
            }
            for (v, d) in cache[path].dense(n_obj).with_context(|| format!("target {path}"))?.into_iter().enumerate() {
                for c in 0..3 {
                    field[v][c] += w * d[c];
                }
            }
        }
        let anchor = cut.ring.iter().map(|&v| DVec3::from_array(field[v as usize])).sum::<DVec3>() / cut.ring.len() as f64 * cfg.scale;
        report.identity_anchor = report.identity_anchor.max(anchor.length());
        let d: Vec<DVec3> = out
            .iter()
            .map(|o| o.stencil.iter().map(|&(v, w)| DVec3::from_array(field[v as usize]) * w).sum::<DVec3>() * cfg.scale - anchor)
            .collect();
        shape.push(d);
        joint_shift.push(
            bone_verts
                .iter()
                .map(|vs| vs.iter().map(|&v| DVec3::from_array(field[v as usize])).sum::<DVec3>() / vs.len() as f64 * cfg.scale - anchor)
                .collect(),
        );
    }
    let basis = |names: Vec<String>, fields: &[Vec<DVec3>]| Basis {
        data: Array3::from_shape_fn((fields.len(), n, 3), |(k, i, c)| fields[k][src_of(i)][c] as f32),
        names,
    };
    let expression = basis(cfg.expressions.clone(), &expr);
    let shape_basis = basis(cfg.identity.iter().map(|s| s.name.clone()).collect(), &shape);

    // joint regressor: eyes at the mean of their eyeball; global, neck and jaw from the skin and
    // skull that no expression moves, fitted so that every identity component moves them as it
    // moves the rig's bones (fitted to the stored, f16-rounded basis)
    let still: Vec<bool> = (0..n_orig).map(|i| expr.iter().all(|d| d[i] == DVec3::ZERO)).collect();
    let mut regressor = Array2::<f32>::zeros((NUM_JOINTS, n));
    for k in 0..NUM_JOINTS {
        let eye_part = match k {
            joint::EYE_L => Some("eye_left"),
            joint::EYE_R => Some("eye_right"),
            _ => None,
        };
        if let Some(pn) = eye_part
            && let Some((_, centre)) = centres.iter().find(|(pi, _)| part_specs[*pi].name == pn)
        {
            // a generated eyeball: its centre weights, exact under any affine motion
            for &(v, w) in centre {
                regressor[[k, v as usize]] = w as f32;
            }
            continue;
        }
        if let Some(pn) = eye_part {
            bail!("the head needs a generated eyeball part named `{pn}`");
        }
        let support: Vec<usize> =
            (0..n_orig).filter(|&i| still[i] && matches!(part_specs[out[i].part].name.as_str(), "skin" | "teeth_upper")).collect();
        if support.len() < 4 + 3 * shape.len() {
            bail!("only {} still vertices to place joint {k} on", support.len());
        }
        let mut a: Vec<Vec<f64>> = vec![vec![1.0; support.len()]];
        let mut rhs = vec![1.0];
        for c in 0..3 {
            a.push(support.iter().map(|&i| template[[i, c]] as f64).collect());
            rhs.push(bone_heads[k][c]);
        }
        for (ci, shift) in joint_shift.iter().enumerate() {
            for (c, &target) in shift[k].to_array().iter().enumerate() {
                a.push(support.iter().map(|&i| half::f16::from_f32(shape_basis.data[[ci, i, c]]).to_f64()).collect());
                rhs.push(target);
            }
        }
        let (r, residual) = crate::regress::min_norm(&a, &rhs, 1e-12)?;
        report.regressor_residual = report.regressor_residual.max(residual);
        for (&i, &x) in support.iter().zip(&r) {
            regressor[[k, i]] = x as f32;
        }
    }
    let mut joints = [[0.0; 3]; NUM_JOINTS];
    for k in 0..NUM_JOINTS {
        for c in 0..3 {
            joints[k][c] = (0..n).map(|i| regressor[[k, i]] as f64 * template[[i, c]] as f64).sum();
        }
    }
    report.joints = joints;
    let shape = shape_basis;

    // landmarks on the skin
    let skin_topo = Topology::new(n_orig, polys[0].iter().map(|p| p.iter().map(|c| c.v).collect()).collect());
    let pos_arr: Vec<[f64; 3]> = positions.iter().map(|p| p.to_array()).collect();
    let is_skin: Vec<bool> = out.iter().map(|o| o.part == 0).collect();
    let jaw_weight: Vec<f64> = w_orig.iter().map(|r| r[joint::JAW]).collect();
    let pupil_of = |name: &str| {
        let pupil = format!("{name}_pupil");
        pupils.iter().find(|(pi, _)| part_specs[*pi].name == pupil).map(|&(_, v)| v)
    };
    let (Some(pl), Some(pr)) = (pupil_of("eye_left"), pupil_of("eye_right")) else {
        bail!("the head needs eyeball parts named `eye_left` and `eye_right`");
    };
    let landmarks = landmarks::find(&landmarks::Input {
        positions: &pos_arr,
        skin: &skin_topo,
        is_skin: &is_skin,
        jaw_weight: &jaw_weight,
        pupils: [pl, pr],
    })?;

    // materials: the skin textured from the region masks, the rest plain
    let mut textures = BTreeMap::new();
    if cfg.texture_size > 0 {
        let crease = lip_crease(&tris, &positions, &skin_topo, &landmarks, &out)?;
        report.crease_texels = crate::texture::rasterize(&crease, cfg.texture_size).iter().filter(|&&w| w > 0.5).count();
        let png = crate::texture::bake_skin(&src.root.join(crate::texture::MASK_DIR), cfg.texture_size, &crease)
            .context("baking the skin texture")?;
        textures.insert("skin".to_string(), png);
    }
    // the detail parts' own images
    let own_texture = |p: &PartSpec| -> Option<&'static str> {
        match p.generate {
            Some(Generate::Eye(crate::generate::EyeLayer::Iris)) => Some("iris"),
            Some(Generate::Brows) => Some("brows"),
            Some(Generate::Lashes) => Some("lashes"),
            _ => None,
        }
    };
    for p in &part_specs {
        let colour = p.look.map_or([0.1; 3], |l| l.0.map(f64::from));
        let png = match own_texture(p) {
            Some("iris") => crate::strands::iris_png(
                crate::config::IRIS_TEXTURE,
                p.look.map_or(crate::config::IRIS_SRGB, |l| l.0),
                crate::generate::PUPIL_SHARE,
            )?,
            Some("brows") => crate::strands::brows_png(256, 64, colour)?,
            Some("lashes") => crate::strands::lashes_png(256, 64, colour)?,
            _ => continue,
        };
        textures.entry(own_texture(p).expect("matched").to_string()).or_insert(png);
    }
    let materials = part_specs
        .iter()
        .map(|p| {
            if let Some(t) = own_texture(p) {
                let roughness = p.look.map_or(0.5, |l| l.1);
                let card = t != "iris";
                Material {
                    texture: Some(t.into()),
                    alpha_cutoff: card.then_some(0.5),
                    double_sided: card,
                    ..Material::srgb(&p.name, [1.0; 3], roughness)
                }
            } else if p.name == "skin" && textures.contains_key("skin") {
                Material { texture: Some("skin".into()), ..Material::srgb(&p.name, [1.0; 3], 0.5) }
            } else if let Some((c, roughness)) = p.look {
                Material::srgb(&p.name, c, roughness)
            } else {
                Material::for_part_name(&p.name)
            }
        })
        .collect();

    let head = HeadModel {
        name: cfg.name.clone(),
        template,
        faces,
        uvs,
        shape,
        expression,
        pose_correctives: None,
        joints: Joints::Regressor(regressor),
        weights,
        landmarks,
        parts,
        materials,
        textures,
        seam_source,
        source: cfg.source.clone(),
        license: cfg.license.clone(),
    };
    head.validate().map_err(|e| anyhow::anyhow!("the built head is inconsistent: {e}"))?;
    Ok(Built { head, report })
}

fn one_hot(j: usize) -> [f64; NUM_JOINTS] {
    let mut r = [0.0; NUM_JOINTS];
    r[j] = 1.0;
    r
}

/// The rig's skin weights of every base-mesh vertex summed onto the five joints: bones at or
/// below the jaw bone (jaw, lower lip, tongue) → `jaw`; the eye bones → `eye_L` / `eye_R`; the
/// rest of the head bone's tree (skull, face, upper lip, lids) → `neck`; everything else (neck
/// bones and the body below, which the head bone's pivot does not move) → `global`.
pub fn fold_weights(src: &Source, cfg: &Config, n_obj: usize) -> Result<Vec<[f64; NUM_JOINTS]>> {
    let b = &cfg.bones;
    for bone in [&b.neck_base, &b.head, &b.jaw, &b.eye_left, &b.eye_right] {
        if !src.rig.bones.contains_key(bone.as_str()) {
            bail!("the rig has no bone `{bone}`");
        }
    }
    let mut out = vec![[0.0; NUM_JOINTS]; n_obj];
    for (bone, list) in &src.weights.bones {
        let rig = &src.rig;
        let j = if rig.descends_from(bone, &b.jaw) {
            joint::JAW
        } else if rig.descends_from(bone, &b.eye_left) {
            joint::EYE_L
        } else if rig.descends_from(bone, &b.eye_right) {
            joint::EYE_R
        } else if rig.descends_from(bone, &b.head) {
            joint::NECK
        } else {
            joint::GLOBAL
        };
        for &(v, w) in list {
            if let Some(r) = out.get_mut(v as usize) {
                r[j] += w;
            }
        }
    }
    Ok(out)
}

/// A generated part's front pole (a vertex index) and its centre (weights over vertices).
type Poles = (Option<u32>, Option<Vec<(u32, f64)>>);

/// Adds the vertices of a generated part ([`crate::generate`]), each following the part's
/// helper groups through an affine stencil, and returns its polygons, its front pole (a
/// pupil's centre) and the weights of its centre (an eyeball's white). Generated vertices without
/// texture coordinates of their own (plain materials) get (0, 0).
fn add_generated(
    out: &mut Vec<OutVertex>,
    pi: usize,
    g: Generate,
    spec: &PartSpec,
    helper_of: &BTreeMap<String, Vec<u32>>,
    obj: &crate::obj::ObjMesh,
    scale: f64,
) -> Result<(Vec<Vec<Corner>>, Poles)> {
    use crate::generate::{self as generate, Bounds};
    let helper = |k: usize| -> Result<Vec<(u32, DVec3)>> {
        let name = spec.groups.get(k).with_context(|| format!("part `{}` needs {} helper groups", spec.name, k + 1))?;
        let vs = &helper_of[name];
        if vs.is_empty() {
            bail!("part `{}`: helper group `{name}` has no vertices", spec.name);
        }
        Ok(vs.iter().map(|&v| (v, DVec3::from_array(obj.positions[v as usize]) * scale)).collect())
    };
    let bounds = |h: &[(u32, DVec3)]| Bounds::of(&h.iter().map(|x| x.1).collect::<Vec<_>>()).expect("a non-empty helper");
    let stencil = |h: &[(u32, DVec3)], p: DVec3| -> Result<Vec<(u32, f64)>> {
        generate::affine_stencil(h, p).with_context(|| format!("part `{}`: its helper is flat", spec.name))
    };
    let (mesh, helpers) = match g {
        Generate::Eye(layer) => {
            let h = helper(0)?;
            let c = h.iter().map(|x| x.1).sum::<DVec3>() / h.len() as f64;
            let r = h.iter().map(|x| x.1.distance(c)).sum::<f64>() / h.len() as f64;
            (generate::eyeball(c, r, layer), vec![h])
        }
        Generate::Teeth { upper } | Generate::Gums { upper } => {
            // the row's helper, and the upper row's helper for the biting edges
            let h = helper(0)?;
            let (up_edge, lo_edge) = generate::biting_edges(bounds(&if upper { h.clone() } else { helper(1)? }));
            let edge = if upper { up_edge } else { lo_edge };
            let (teeth, gum) = generate::dental_arch(bounds(&h), edge, upper, if upper { 0.0 } else { 1.0 });
            (if matches!(g, Generate::Teeth { .. }) { teeth } else { gum }, vec![h])
        }
        Generate::MouthInterior => {
            let (up, lo, tongue) = (helper(0)?, helper(1)?, helper(2)?);
            (generate::mouth_interior(bounds(&up), bounds(&lo), bounds(&tongue)), vec![up, lo])
        }
        Generate::Brows | Generate::Lashes => bail!("part `{}` rides on the skin (add_detail)", spec.name),
    };
    let first = out.len() as u32;
    for (&p, &share) in mesh.positions.iter().zip(&mesh.jaw_share) {
        let stencil = if let [up, lo] = helpers.as_slice() {
            // the mouth interior: the skull's motion above, the jaw's below
            let mut s: Vec<(u32, f64)> = stencil(up, p)?.into_iter().map(|(v, w)| (v, w * (1.0 - share))).collect();
            s.extend(stencil(lo, p)?.into_iter().map(|(v, w)| (v, w * share)));
            s.retain(|x| x.1 != 0.0);
            s
        } else {
            stencil(&helpers[0], p)?
        };
        out.push(OutVertex { stencil, part: pi, jaw_share: share, offset: DVec3::ZERO });
    }
    let uv = |v: u32| mesh.uvs.get(v as usize).copied().unwrap_or([0.0, 0.0]);
    let polys = mesh.polys.iter().map(|poly| poly.iter().map(|&v| Corner { v: first + v, uv: Some(uv(v)) }).collect()).collect();
    let centre = mesh.centre.map(|c| c.into_iter().map(|(v, w)| (first + v, w)).collect());
    Ok((polys, (mesh.front_pole.map(|v| first + v), centre)))
}

/// What the parts riding on the skin are made from.
struct DetailInput<'a> {
    obj: &'a crate::obj::ObjMesh,
    /// Metres per unit of the data (the fields' units).
    scale: f64,
    surface: &'a crate::detail::Surface<'a>,
    /// The skin's base-mesh vertices.
    skin: &'a [u32],
    /// The face shapes over the base mesh (data units; only their ratios matter to the fit).
    fields: &'a [Vec<[f64; 3]>],
}

/// Adds the vertices of a part riding on the skin ([`crate::detail`]) and returns its polygons
/// and the largest fit error of its stencils, metres.
fn add_detail(
    out: &mut Vec<OutVertex>,
    pi: usize,
    g: Generate,
    spec: &PartSpec,
    helper_of: &BTreeMap<String, Vec<u32>>,
    inp: &DetailInput,
) -> Result<(Vec<Vec<Corner>>, f64)> {
    let pos = |v: u32| inp.surface.positions[v as usize];
    let eye = |group: &str| -> Result<(DVec3, f64)> {
        let vs = helper_of.get(group).with_context(|| format!("part `{}` needs the helper eye `{group}`", spec.name))?;
        let c = vs.iter().map(|&v| pos(v)).sum::<DVec3>() / vs.len() as f64;
        Ok((c, vs.iter().map(|&v| pos(v).distance(c)).sum::<f64>() / vs.len() as f64))
    };
    let mut pieces = Vec::new();
    match g {
        Generate::Brows => {
            let [l, r] = [&spec.groups[0], &spec.groups[1]];
            for (group, side) in [(l, 1.0), (r, -1.0)] {
                let (c, radius) = eye(group)?;
                pieces.push(crate::detail::brow(inp.surface, c, radius, side)?);
            }
        }
        Generate::Lashes => {
            let eyes: Vec<&String> = spec.groups.iter().filter(|g| !g.contains("lash")).collect();
            if eyes.len() != 2 {
                bail!("part `{}` needs the left and right helper eyes after its lash groups", spec.name);
            }
            for group in spec.groups.iter().filter(|g| g.contains("lash")) {
                let (c, _) = eye(if group.contains("-l-") { eyes[0] } else { eyes[1] })?;
                let card = inp.card(group)?;
                let lower = group.ends_with("-1");
                pieces.push(crate::detail::lashes(inp.surface, &card.0, &card.1, inp.skin, inp.fields, c, lower)?);
            }
        }
        _ => bail!("part `{}` is not a detail part", spec.name),
    }
    let mut polys = Vec::new();
    let mut fit: f64 = 0.0;
    for piece in pieces {
        let first = out.len() as u32;
        for a in &piece.attach {
            out.push(OutVertex { stencil: a.stencil.clone(), part: pi, jaw_share: 0.0, offset: a.offset });
        }
        let uv = &piece.mesh.uvs;
        polys.extend(piece.mesh.polys.iter().map(|p| p.iter().map(|&v| Corner { v: first + v, uv: Some(uv[v as usize]) }).collect()));
        fit = fit.max(piece.fit_error * inp.scale);
    }
    Ok((polys, fit))
}

impl DetailInput<'_> {
    /// One of the data's polygon groups as a card: its vertices with their positions and
    /// texture coordinates, and its polygons over indices into that list.
    fn card(&self, group: &str) -> Result<(Vec<(u32, DVec3, [f64; 2])>, Vec<Vec<u32>>)> {
        let gi = self.obj.group(group).with_context(|| format!("the mesh has no group `{group}`"))?;
        let mut index: BTreeMap<u32, u32> = BTreeMap::new();
        let mut card: Vec<(u32, DVec3, [f64; 2])> = Vec::new();
        let mut polys = Vec::new();
        for q in self.obj.polygons.iter().filter(|q| q.group == gi) {
            let uvs = q.uvs.as_ref().with_context(|| format!("group `{group}` has no texture coordinates"))?;
            let mut poly = Vec::new();
            for (k, &v) in q.verts.iter().enumerate() {
                let next = card.len() as u32;
                let i = *index.entry(v).or_insert(next);
                if i == next {
                    card.push((v, self.surface.positions[v as usize], self.obj.uvs[uvs[k] as usize]));
                }
                poly.push(i);
            }
            polys.push(poly);
        }
        Ok((card, polys))
    }
}

/// The lips' seam in texture space: the skin triangles round the mouth opening, weighted by
/// how close each corner lies to the edge ring round the opening (1 on it, falling off over
/// about two millimetres).
fn lip_crease(
    tris: &[[Corner; 3]],
    positions: &[DVec3],
    skin: &Topology,
    landmarks: &BTreeMap<String, u32>,
    out: &[OutVertex],
) -> Result<Vec<crate::texture::WeightedTriangle>> {
    let pos: Vec<[f64; 3]> = positions.iter().map(|p| p.to_array()).collect();
    let ring = landmarks::mouth_ring(skin, &pos, landmarks["lip_upper_inner"])?;
    let sigma = 0.0018;
    let weight = |v: u32| -> f32 {
        let d = ring.iter().map(|&r| positions[r as usize].distance(positions[v as usize])).fold(f64::MAX, f64::min);
        let w = (-(d / sigma).powi(2)).exp();
        if w < 1e-3 { 0.0 } else { w as f32 }
    };
    let mut list = Vec::new();
    for t in tris.iter().filter(|t| t.iter().all(|c| out[c.v as usize].part == 0)) {
        let w = t.map(|c| weight(c.v));
        if w.iter().any(|&x| x > 0.0) {
            list.push((t.map(|c| c.uv.unwrap_or([0.0, 0.0])), w));
        }
    }
    Ok(list)
}

/// Splits a polygon into triangles: a quad along its shorter diagonal, larger polygons as a fan.
fn triangulate(poly: &[Corner], pos: &[DVec3], out: &mut Vec<[Corner; 3]>) {
    let p = |k: usize| pos[poly[k].v as usize];
    match poly.len() {
        3 => out.push([poly[0], poly[1], poly[2]]),
        4 => {
            if p(0).distance(p(2)) <= p(1).distance(p(3)) {
                out.push([poly[0], poly[1], poly[2]]);
                out.push([poly[0], poly[2], poly[3]]);
            } else {
                out.push([poly[0], poly[1], poly[3]]);
                out.push([poly[1], poly[2], poly[3]]);
            }
        }
        _ => {
            for k in 1..poly.len() - 1 {
                out.push([poly[0], poly[k], poly[k + 1]]);
            }
        }
    }
}

/// The rigid jaw motion of a jaw shape, fitted to the displacement of the skin the jaw carries
/// (jaw weight ≥ 0.8: chin and lower lip): for `jawOpen` a rotation about the jaw joint's x axis,
/// for the others a translation. `None` when the shape does not move that skin.
fn fit_jaw_motion(name: &str, rows: &[usize], pos: &[DVec3], d: &[DVec3], pivot: DVec3) -> Option<Box<dyn Fn(DVec3) -> DVec3>> {
    let moving: Vec<usize> = rows.iter().copied().filter(|&i| d[i] != DVec3::ZERO).collect();
    if moving.is_empty() {
        return None;
    }
    if name == "jawOpen" {
        // least-squares angle in the y-z plane about the pivot
        let (mut sin, mut cos) = (0.0, 0.0);
        for &i in &moving {
            let a = pos[i] - pivot;
            let b = pos[i] + d[i] - pivot;
            sin += a.y * b.z - a.z * b.y;
            cos += a.y * b.y + a.z * b.z;
        }
        let rot = glam::DQuat::from_rotation_x(sin.atan2(cos));
        Some(Box::new(move |p| rot * (p - pivot) + pivot))
    } else {
        let t = moving.iter().map(|&i| d[i]).sum::<DVec3>() / moving.len() as f64;
        Some(Box::new(move |p| p + t))
    }
}
