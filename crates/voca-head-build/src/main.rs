//! `voca-head-build [--anny DIR] [--out FILE]`: builds the default head from an unzipped
//! `anny==0.6.2` wheel.
//!
//! ```text
//! pip download --no-deps anny==0.6.2 -d cache/anny
//! unzip -q -o cache/anny/anny-0.6.2-*.whl -d cache/anny/unzipped
//! cargo run -p voca-head-build -- --anny cache/anny/unzipped --out assets/heads/default.vhead
//! ```
//!
//! `DIR` defaults to `$VOCA_ANNY_DIR`; `FILE` to `assets/heads/default.vhead`.

use std::path::PathBuf;

use anyhow::{Context, Result, bail};
use voca_head_build::{Config, Source, build};

fn main() -> Result<()> {
    let mut anny: Option<PathBuf> = std::env::var_os("VOCA_ANNY_DIR").map(PathBuf::from);
    let mut out = PathBuf::from("assets/heads/default.vhead");
    let mut args = std::env::args().skip(1);
    while let Some(a) = args.next() {
        match a.as_str() {
            "--anny" => anny = Some(args.next().context("--anny needs a folder")?.into()),
            "--out" => out = args.next().context("--out needs a file")?.into(),
            "-h" | "--help" => {
                println!(
                    "usage: voca-head-build [--anny DIR] [--out FILE]\n  DIR: the unzipped anny 0.6.2 wheel (default $VOCA_ANNY_DIR)\n  FILE: default assets/heads/default.vhead"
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
    if let Some(dir) = out.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    }
    h.save(&out)?;
    let size = std::fs::metadata(&out)?.len();
    println!("wrote {} ({:.2} MB)", out.display(), size as f64 / 1e6);
    Ok(())
}
