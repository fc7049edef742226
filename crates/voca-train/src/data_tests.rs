//! The dataset and the PCA initialisation on a tiny written corpus.

use voca::features::{LogMel, LogMelConfig, SpeechEncoder};
use voca::head::synthetic::toy_head;
use voca_corpus::corpus::Split;

use crate::data::{Dataset, Targets, cache_name};
use crate::fixture::write_corpus;
use crate::pca::{Pca, symmetric_eigen};

#[test]
fn dataset_reads_splits_styles_windows_and_caches_features() {
    let dir = tempfile::tempdir().unwrap();
    let manifest = write_corpus(dir.path(), [3, 2, 1]);
    let enc = LogMel::new(LogMelConfig::default());
    let ds = Dataset::load(dir.path(), &enc, &[Split::Train, Split::Val], None).unwrap();
    assert_eq!(ds.clips.len(), 5);
    assert_eq!(ds.split(Split::Train).count(), 3);
    assert_eq!(ds.split(Split::Val).count(), 2);
    assert_eq!(ds.feature_dim, enc.dim());
    for (c, e) in ds.clips.iter().zip(&manifest.utterances) {
        assert_eq!(c.id, e.id);
        assert_eq!(c.frames(), e.frames);
        assert_eq!(c.windows.dim(), enc.dim());
        for (r, m) in c.renderings.iter().zip(&e.styles) {
            assert_eq!(r.style, m.index, "style index = position of the name in the styles");
            assert_eq!(r.weights.nrows(), e.frames);
        }
    }
    // the features were cached and are read back identically
    let cache = dir.path().join("features").join(cache_name(enc.name()));
    assert_eq!(std::fs::read_dir(&cache).unwrap().count(), 5);
    let again = Dataset::load(dir.path(), &enc, &[Split::Train, Split::Val], None).unwrap();
    for (a, b) in ds.clips.iter().zip(&again.clips) {
        assert_eq!(a.windows, b.windows);
    }
    // sequences of 2 consecutive frames: frames − 1 per rendering
    let seqs = ds.sequences(Split::Train, 2);
    let expected: usize = ds.split(Split::Train).map(|(_, c)| (c.frames() - 1) * c.renderings.len()).sum();
    assert_eq!(seqs.len(), expected);
    assert_eq!(cache_name("whisper:/a/b.onnx"), "whisper__a_b.onnx");
}

#[test]
fn targets_are_the_expression_basis_on_the_moving_vertices() {
    let head = toy_head();
    let names: Vec<String> = head.expression.names.clone();
    let t = Targets::new(&head, &names, 0.0).unwrap();
    assert!(!t.moving.is_empty() && t.moving.len() < head.vertex_count());
    let w = ndarray::Array2::from_shape_fn((3, names.len()), |(r, k)| 0.1 * (r + k) as f32);
    let d = t.render(&w);
    for r in 0..3 {
        let full = head.shaped(&[], w.row(r).as_slice().unwrap()).unwrap() - &head.template;
        let got = t.scatter(d.row(r).as_slice().unwrap());
        let worst = full.iter().zip(&got).map(|(a, b)| (a - b).abs()).fold(0.0, f32::max);
        assert!(worst < 1e-6, "rendered displacement differs from the head's by {worst}");
    }
    assert!(Targets::new(&head, &["noSuchShape".to_string()], 0.0).is_err());
}

#[test]
fn jacobi_eigen_decomposes_a_symmetric_matrix() {
    let n = 7;
    let a = ndarray::Array2::from_shape_fn((n, n), |(i, j)| ((i * 3 + j * 5) % 7) as f64 + ((j * 3 + i * 5) % 7) as f64);
    let (l, v) = symmetric_eigen(&a);
    let back = v.dot(&ndarray::Array2::from_diag(&l)).dot(&v.t());
    let err = (&back - &a).iter().map(|x| x.abs()).fold(0.0, f64::max);
    assert!(err < 1e-9, "V Λ Vᵀ differs from A by {err}");
    assert!(l.windows(2).into_iter().all(|w| w[0] >= w[1]));
}

#[test]
fn pca_error_falls_with_components_and_the_decoder_reproduces_the_mean() {
    let dir = tempfile::tempdir().unwrap();
    let manifest = write_corpus(dir.path(), [4, 1, 0]);
    let ds = Dataset::load(dir.path(), &LogMel::new(LogMelConfig::default()), &[Split::Train], None).unwrap();
    let head = toy_head();
    let t = Targets::new(&head, &manifest.arkit_names, 0.0).unwrap();
    let w = ds.weight_rows(Split::Train);
    let d = t.render(&w);
    let pca = Pca::fit(&w, &t.basis, 50);
    assert!(pca.components.ncols() <= w.ncols());
    let errs: Vec<f64> = (0..=pca.components.ncols()).map(|c| pca.relative_error(&d, c)).collect();
    println!("toy corpus PCA relative error by components: {errs:?}");
    assert!(errs.windows(2).all(|p| p[1] <= p[0] + 1e-6), "error must not rise with more components: {errs:?}");
    assert!(*errs.last().unwrap() < 1e-4, "all components reconstruct exactly: {errs:?}");
    // the components are orthonormal
    let g = pca.components.t().dot(&pca.components);
    let off = (&g - &ndarray::Array2::<f32>::eye(g.nrows())).iter().map(|x| x.abs()).fold(0.0, f32::max);
    assert!(off < 1e-4, "components are not orthonormal: {off}");
    // the decoder at code 0 gives the mean displacement, zero off the moving vertices
    let (weight, bias) = pca.decoder(&t.coordinate_indices(), head.vertex_count() * 3, voca::CODE_DIM, true);
    assert_eq!(weight.len(), head.vertex_count() * 3 * voca::CODE_DIM);
    assert_eq!(t.scatter(pca.mean.as_slice().unwrap()), bias);
}
