//! `voca-head-build [--anny DIR] [--out FILE] [--carry-model OLD.onnx --old-head OLD.vhead --model-out NEW.onnx]`:
//! builds the default head from an unzipped `anny==0.6.2` wheel, and optionally carries a model
//! trained on an earlier build of the head over to the new one ([`voca_head_build::remap`]).
//!
//! ```text
//! pip download --no-deps anny==0.6.2 -d cache/anny
//! unzip -q -o cache/anny/anny-0.6.2-*.whl -d cache/anny/unzipped
//! cargo run -p voca-head-build -- --anny cache/anny/unzipped --out assets/heads/default.vhead
//! ```
//!
//! `DIR` defaults to `$VOCA_ANNY_DIR`; `FILE` to `assets/heads/default.vhead`. The same head is
//! written as glTF beside it (`FILE` with the extension `.glb`).
#![forbid(unsafe_code)]

use std::path::PathBuf;

use anyhow::{Context, Result, bail};
use voca_head_build::{Config, Source, build};

fn main() -> Result<()> {
    let mut anny: Option<PathBuf> = std::env::var_os("VOCA_ANNY_DIR").map(PathBuf::from);
    let mut out = PathBuf::from("assets/heads/default.vhead");
    let (mut carry, mut old_head, mut model_out): (Option<PathBuf>, Option<PathBuf>, Option<PathBuf>) = (None, None, None);
    let mut args = std::env::args().skip(1);
    while let Some(a) = args.next() {
        match a.as_str() {
            "--anny" => anny = Some(args.next().context("--anny needs a folder")?.into()),
            "--out" => out = args.next().context("--out needs a file")?.into(),
            "--carry-model" => carry = Some(args.next().context("--carry-model needs a model")?.into()),
            "--old-head" => old_head = Some(args.next().context("--old-head needs a head file")?.into()),
            "--model-out" => model_out = Some(args.next().context("--model-out needs a file")?.into()),
            "--character" => {
                let head: PathBuf = args.next().context("--character needs a head file and an output .glb")?.into();
                let out: PathBuf = args.next().context("--character needs an output .glb")?.into();
                return write_character(&head, &out);
            }
            "--viseme-rig" => return write_from_head(&mut args, "--viseme-rig", ".glb", voca_head_build::visemes::viseme_rig_glb),
            "--jaw-rig" => return write_from_head(&mut args, "--jaw-rig", ".glb", voca_head_build::jaw_rig::jaw_rig_glb),
            "--vrm" => return write_from_head(&mut args, "--vrm", ".vrm", voca_head_build::vrm::avatar_vrm),
            "-h" | "--help" => {
                println!(
                    "usage: voca-head-build [--anny DIR] [--out FILE]\n       voca-head-build --character HEAD OUT.glb   (the remeshed ARKit character and OUT.arkit.ron)\n       voca-head-build --viseme-rig HEAD OUT.glb  (the head with the 15 OVR visemes as its morph targets)\n       voca-head-build --jaw-rig HEAD OUT.glb     (the head opening its mouth by the jaw joint, its other ARKit shapes kept)\n       voca-head-build --vrm HEAD OUT.vrm         (the head as a VRM 1.0 avatar)\n  DIR: the unzipped anny 0.6.2 wheel (default $VOCA_ANNY_DIR)\n  FILE: default assets/heads/default.vhead"
                );
                return Ok(());
            }
            other => bail!("unknown argument `{other}` (try --help)"),
        }
    }
    let anny = anny.context("say where the unzipped anny wheel is: --anny DIR or VOCA_ANNY_DIR")?;
    let src = Source::load(&anny)?;
    let cfg = Config::anny(&src)?;
    let built = build(&src, &cfg)?;
    let r = &built.report;
    let h = &built.head;
    println!(
        "cut along a ring of {} vertices (mean head weight {:.3}, {} rings considered)",
        r.ring.len(),
        r.ring_weight,
        r.ring_candidates
    );
    for (name, v, f) in &r.parts {
        println!("  {name:<12} {v:>6} vertices {f:>6} triangles");
    }
    println!("  {} UV-seam duplicates, {} vertices in all, {} triangles", r.seam_duplicates, h.vertex_count(), h.faces.len());
    for ((name, p), b) in voca::head::JOINT_NAMES.iter().zip(r.joints).zip(r.bone_heads) {
        let d = ((p[0] - b[0]).powi(2) + (p[1] - b[1]).powi(2) + (p[2] - b[2]).powi(2)).sqrt();
        println!("  joint {name:<6} ({:+.4}, {:+.4}, {:+.4}) m, {:.4} mm from the bone head", p[0], p[1], p[2], d * 1e3);
    }
    println!("  joint regressor: largest constraint residual {:.2e}", r.regressor_residual);
    for (name, v) in &h.landmarks {
        println!("  landmark {name:<18} {v}");
    }
    println!("  {} expression shapes, {} identity components", h.expression.len(), h.shape.len());
    if r.dropped_owner.0 > 0.0 {
        println!("  largest displacement dropped from a rigid part: {:.3} mm ({})", r.dropped_owner.0 * 1e3, r.dropped_owner.1);
    }
    for (shape, part) in &r.jaw_transfers {
        println!("  {shape}: jaw motion transferred to {part}");
    }
    println!("  identity components: largest neck-ring shift removed {:.1} mm", r.identity_anchor * 1e3);
    println!("  lashes: largest gap between the data's card motion and the skin's under a face shape {:.3} mm", r.detail_fit * 1e3);
    println!("  lips' seam: {} skin texels darkened", r.crease_texels);
    if let Some(dir) = out.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    }
    h.save(&out)?;
    let size = std::fs::metadata(&out)?.len();
    println!("wrote {} ({:.2} MB)", out.display(), size as f64 / 1e6);
    let glb_path = out.with_extension("glb");
    let glb = voca::export::head_glb(h)?;
    std::fs::write(&glb_path, &glb).with_context(|| format!("writing {}", glb_path.display()))?;
    println!("wrote {} ({:.2} MB)", glb_path.display(), glb.len() as f64 / 1e6);
    if let Some(model) = carry {
        let old = voca::head::HeadModel::load(old_head.context("--carry-model needs --old-head")?)?;
        let model_out = model_out.context("--carry-model needs --model-out")?;
        let bytes = std::fs::read(&model)?;
        let w = voca::net::VocaWeights::from_onnx_bytes(&bytes).map_err(|e| anyhow::anyhow!("{}: {e}", model.display()))?;
        let base: Vec<[f64; 3]> = src.obj.positions.clone();
        let carried = voca_head_build::remap::carry_decoder(&w, &old, h, &r.stencils, &base, cfg.scale)?;
        // the carried model keeps the precision its weights were stored in: a file well under
        // the size of its weights in 32-bit floats holds 16-bit ones (rows carried over as they
        // are then round-trip exactly)
        use voca::net::onnx::Precision;
        let as_f32 = w.to_onnx(Precision::F32).map_err(|e| anyhow::anyhow!(e))?.len();
        let precision = if (bytes.len() as f64) < 0.75 * as_f32 as f64 { Precision::F16 } else { Precision::F32 };
        std::fs::write(&model_out, carried.to_onnx(precision).map_err(|e| anyhow::anyhow!(e))?)?;
        println!(
            "carried {} ({} vertices) over to {} ({} vertices, {precision:?})",
            model.display(),
            old.vertex_count(),
            model_out.display(),
            h.vertex_count()
        );
    }
    Ok(())
}

/// Writes the remeshed character ([`voca_head_build::character`]) of `head` to `out` and its
/// mapping file beside it (`NAME.arkit.ron`).
fn write_character(head: &std::path::Path, out: &std::path::Path) -> Result<()> {
    let h = voca::head::HeadModel::load(head)?;
    let (glb, ron) = voca_head_build::character::character_files(&h)?;
    if let Some(dir) = out.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    }
    std::fs::write(out, &glb).with_context(|| format!("writing {}", out.display()))?;
    let map = out.with_extension("arkit.ron");
    std::fs::write(&map, ron).with_context(|| format!("writing {}", map.display()))?;
    println!("wrote {} ({:.2} MB) and {}", out.display(), glb.len() as f64 / 1e6, map.display());
    Ok(())
}

/// `FLAG HEAD OUT`: writes `make(head)` to `OUT`.
fn write_from_head(
    args: &mut impl Iterator<Item = String>,
    flag: &str,
    ext: &str,
    make: fn(&voca::head::HeadModel) -> Result<Vec<u8>>,
) -> Result<()> {
    let head: PathBuf = args.next().with_context(|| format!("{flag} needs a head file and an output {ext}"))?.into();
    let out: PathBuf = args.next().with_context(|| format!("{flag} needs an output {ext}"))?.into();
    let bytes = make(&voca::head::HeadModel::load(&head)?)?;
    std::fs::write(&out, &bytes).with_context(|| format!("writing {}", out.display()))?;
    println!("wrote {} ({:.2} MB)", out.display(), bytes.len() as f64 / 1e6);
    Ok(())
}
