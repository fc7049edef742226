//! Writes an UNTRAINED network of the paper's exact shape for a head, to try the pipeline
//! end to end before a trained model is at hand (its motion is noise, not speech):
//!
//! ```sh
//! cargo run -p voca --example untrained_model -- assets/heads/default.vhead /tmp/untrained.onnx
//! voca bake line.wav -o line.npy --model /tmp/untrained.onnx
//! ```

use voca::features::LogMel;
use voca::head::{ARKIT_52, HeadModel};
use voca::net::onnx::Precision;
use voca::net::{ModelMeta, VocaWeights};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().collect();
    let [_, head, out] = args.as_slice() else {
        return Err("usage: untrained_model HEAD OUT.onnx".into());
    };
    let head = HeadModel::load(head)?;
    let meta = ModelMeta {
        encoder: LogMel::NAME.into(),
        feature_dim: 80,
        feature_fps: 50.0,
        vertex_count: head.vertex_count(),
        styles: (0..voca::NUM_STYLES).map(|i| format!("style{i}")).collect(),
        arkit_names: ARKIT_52.iter().map(|s| s.to_string()).collect(),
        has_jaw: true,
        head: head.name.clone(),
        description: "UNTRAINED random network for trying the pipeline; not a lip-sync model".into(),
    };
    std::fs::write(out, VocaWeights::random(meta, 1).to_onnx(Precision::F16)?)?;
    println!("wrote {out}: untrained, for {} vertices of `{}`", head.vertex_count(), head.name);
    Ok(())
}
