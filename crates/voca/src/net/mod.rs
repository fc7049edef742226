//! The VOCA network: window building, the ONNX graph of the paper's Table 1, inference
//! (computed directly from the weights, or in tract), and style mixing.

mod gate;
mod graph;
mod model;
mod native;
pub mod onnx;
pub mod pb;
mod seal;
mod style;
mod windows;

pub use gate::SpeechGate;
pub use graph::{BN_EPSILON, CONV_FILTERS, ConvLayer, FC1_UNITS, LinearLayer, ModelMeta, SplitMix, VOCA_WIDTHS, VocaWeights, Widths};
pub use model::{ModelError, VocaModel};
pub use seal::{HiddenLayer, SealLayer};
pub use style::{StyleError, StyleMix};
pub use windows::{CENTRED_AHEAD, FrameWindows, frame_count, resample_features, resample_position, window_start};
