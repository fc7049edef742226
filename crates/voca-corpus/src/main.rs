//! `voca-corpus`: writes the synthetic training corpus.
fn main() {}
