//! Principal components of the training displacements, for the decoder's initial weights.
//!
//! Displacements are linear in the teacher's weights, `d = Bᵀ w` with `B = [K, M·3]`
//! ([`crate::data::Targets::basis`]), so their covariance is `Bᵀ C B` with `C` the `K × K`
//! covariance of the weights. With `C = S Sᵀ` (from its eigendecomposition) the nonzero
//! principal directions are `Bᵀ S v / σ` for the eigenpairs `(v, σ²)` of `Sᵀ (B Bᵀ) S`: two
//! `K × K` eigenproblems instead of one of size `M·3`, exact, on every training frame.

use ndarray::{Array1, Array2, Axis};

/// The inverse of a symmetric positive semi-definite matrix (normal equations `AᵀA`), its
/// eigenvalues floored at 10⁻¹⁰ of the largest: a pseudo-inverse for rank-deficient systems.
pub fn floored_inverse(ata: &Array2<f64>) -> Array2<f64> {
    let (l, v) = symmetric_eigen(ata);
    let floor = l[0].max(f64::MIN_POSITIVE) * 1e-10;
    v.dot(&Array2::from_diag(&l.mapv(|x| 1.0 / x.max(floor)))).dot(&v.t())
}

/// Eigen decomposition of a symmetric matrix (cyclic Jacobi, f64): eigenvalues descending and
/// the eigenvectors as columns.
pub fn symmetric_eigen(a: &Array2<f64>) -> (Array1<f64>, Array2<f64>) {
    let n = a.nrows();
    assert_eq!(n, a.ncols(), "a square matrix");
    let mut a = a.clone();
    let mut v = Array2::<f64>::eye(n);
    for _sweep in 0..100 {
        let off: f64 = (0..n).flat_map(|i| (0..n).filter(move |&j| j != i).map(move |j| (i, j))).map(|(i, j)| a[[i, j]].powi(2)).sum();
        let scale: f64 = a.iter().map(|x| x * x).sum::<f64>().max(f64::MIN_POSITIVE);
        if off <= 1e-26 * scale {
            break;
        }
        for p in 0..n {
            for q in p + 1..n {
                let apq = a[[p, q]];
                if apq.abs() < 1e-300 {
                    continue;
                }
                let theta = (a[[q, q]] - a[[p, p]]) / (2.0 * apq);
                let t = theta.signum() / (theta.abs() + (theta * theta + 1.0).sqrt());
                let t = if theta == 0.0 { 1.0 } else { t };
                let c = 1.0 / (t * t + 1.0).sqrt();
                let s = t * c;
                for k in 0..n {
                    let (akp, akq) = (a[[k, p]], a[[k, q]]);
                    a[[k, p]] = c * akp - s * akq;
                    a[[k, q]] = s * akp + c * akq;
                }
                for k in 0..n {
                    let (apk, aqk) = (a[[p, k]], a[[q, k]]);
                    a[[p, k]] = c * apk - s * aqk;
                    a[[q, k]] = s * apk + c * aqk;
                }
                for k in 0..n {
                    let (vkp, vkq) = (v[[k, p]], v[[k, q]]);
                    v[[k, p]] = c * vkp - s * vkq;
                    v[[k, q]] = s * vkp + c * vkq;
                }
            }
        }
    }
    let mut order: Vec<usize> = (0..n).collect();
    order.sort_by(|&i, &j| a[[j, j]].total_cmp(&a[[i, i]]));
    let values = Array1::from_iter(order.iter().map(|&i| a[[i, i]]));
    let vectors = v.select(Axis(1), &order);
    (values, vectors)
}

/// Principal components of displacements `Bᵀ w` over weight rows `w`.
#[derive(Clone, Debug)]
pub struct Pca {
    /// Mean displacement `[M·3]`.
    pub mean: Array1<f32>,
    /// Components as columns `[M·3, C]`, orthonormal, by decreasing variance.
    pub components: Array2<f32>,
    /// Variance along each component.
    pub variances: Array1<f64>,
    /// Total variance of the displacements.
    pub total_variance: f64,
}

impl Pca {
    /// The first `count` components of the displacements of `weights` (`[rows, K]`) through
    /// `basis` (`[K, M·3]`). Fewer come back when the data has lower rank.
    pub fn fit(weights: &Array2<f32>, basis: &Array2<f32>, count: usize) -> Pca {
        let w = weights.mapv(f64::from);
        let b = basis.mapv(f64::from);
        let rows = w.nrows().max(1) as f64;
        let mu = w.mean_axis(Axis(0)).expect("at least one row");
        let centred = &w - &mu;
        let cov = centred.t().dot(&centred) / rows;
        let (lam, p) = symmetric_eigen(&cov);
        let s = &p * &lam.mapv(|l| l.max(0.0).sqrt());
        let gram = b.dot(&b.t());
        let inner = s.t().dot(&gram).dot(&s);
        let (sig2, v) = symmetric_eigen(&inner);
        let total: f64 = sig2.iter().map(|x| x.max(0.0)).sum();
        let keep: Vec<usize> = (0..sig2.len()).filter(|&i| sig2[i] > 1e-12 * total.max(f64::MIN_POSITIVE)).take(count).collect();
        let bs = b.t().dot(&s);
        let mut comps = Array2::<f64>::zeros((b.ncols(), keep.len()));
        for (j, &i) in keep.iter().enumerate() {
            let u = bs.dot(&v.column(i)) / sig2[i].sqrt();
            comps.column_mut(j).assign(&u);
        }
        Pca {
            mean: b.t().dot(&mu).mapv(|x| x as f32),
            components: comps.mapv(|x| x as f32),
            variances: Array1::from_iter(keep.iter().map(|&i| sig2[i])),
            total_variance: total,
        }
    }

    /// Principal components of displacement rows `[F, M]` given directly (the VOCASET path, where
    /// `M` is every vertex coordinate): randomised subspace iteration (Halko, Martinsson and
    /// Tropp, 2011) with `count + 10` directions and four power passes, then the exact
    /// eigenproblem in that subspace. Deterministic for a seed.
    pub fn fit_rows(rows: &Array2<f32>, count: usize, seed: u64) -> Pca {
        let (f, m) = rows.dim();
        assert!(f > 0 && m > 0, "rows to fit");
        let mean = rows.mean_axis(Axis(0)).expect("at least one row");
        let x = rows - &mean;
        let total: f64 = x.iter().map(|&v| (v as f64).powi(2)).sum::<f64>() / f as f64;
        let k = (count + 10).min(f).min(m);
        let mut rng = voca::net::SplitMix(seed ^ 0x9CA0_F175);
        let mut normal = || {
            // Box–Muller
            let u1 = ((rng.next_u64() >> 11) as f64 + 1.0) / (1u64 << 53) as f64;
            let u2 = (rng.next_u64() >> 11) as f64 / (1u64 << 53) as f64;
            ((-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()) as f32
        };
        let omega = Array2::from_shape_simple_fn((m, k), &mut normal);
        let mut q = orthonormal(&x.dot(&omega));
        for _ in 0..4 {
            let z = orthonormal(&x.t().dot(&q));
            q = orthonormal(&x.dot(&z));
        }
        let b = q.t().dot(&x).mapv(f64::from); // [k, M]
        let (lam, u) = symmetric_eigen(&b.dot(&b.t()));
        let keep: Vec<usize> = (0..lam.len()).filter(|&i| lam[i] > 1e-12 * (total * f as f64).max(f64::MIN_POSITIVE)).take(count).collect();
        let mut comps = Array2::<f64>::zeros((m, keep.len()));
        for (j, &i) in keep.iter().enumerate() {
            comps.column_mut(j).assign(&(b.t().dot(&u.column(i)) / lam[i].sqrt()));
        }
        Pca {
            mean,
            components: comps.mapv(|v| v as f32),
            variances: Array1::from_iter(keep.iter().map(|&i| lam[i] / f as f64)),
            total_variance: total,
        }
    }

    /// Coefficients `[rows, C]` of displacements `[rows, M·3]` on the first `c` components.
    pub fn project(&self, d: &Array2<f32>, c: usize) -> Array2<f32> {
        (d - &self.mean).dot(&self.components.slice(ndarray::s![.., ..c]))
    }

    /// Displacements rebuilt from the first `c` components.
    pub fn reconstruct(&self, d: &Array2<f32>, c: usize) -> Array2<f32> {
        self.project(d, c).dot(&self.components.slice(ndarray::s![.., ..c]).t()) + &self.mean
    }

    /// Relative reconstruction error `‖d − d̂‖ / ‖d‖` (Frobenius) with `c` components.
    pub fn relative_error(&self, d: &Array2<f32>, c: usize) -> f64 {
        let r = self.reconstruct(d, c);
        let num: f64 = (d - &r).iter().map(|&x| (x as f64).powi(2)).sum();
        let den: f64 = d.iter().map(|&x| (x as f64).powi(2)).sum();
        (num / den.max(f64::MIN_POSITIVE)).sqrt()
    }

    /// The decoder as the core stores it: weight `[N·3, C]` row-major (out × in) and bias
    /// `[N·3]` on the full head, zero on the vertices the basis does not move. `coords` are the
    /// moving coordinates' indices ([`crate::data::Targets::coordinate_indices`]); missing
    /// components (rank below `code_dim`) get zero columns. With `whiten`, component k is
    /// scaled by its standard deviation, so that codes of unit variance give displacements of
    /// the data's variance (the encoder's outputs start near that scale).
    pub fn decoder(&self, coords: &[usize], n3: usize, code_dim: usize, whiten: bool) -> (Vec<f32>, Vec<f32>) {
        let mut weight = vec![0.0; n3 * code_dim];
        let mut bias = vec![0.0; n3];
        let c = self.components.ncols().min(code_dim);
        for (j, &i) in coords.iter().enumerate() {
            bias[i] = self.mean[j];
            for k in 0..c {
                let scale = if whiten { self.variances[k].sqrt() as f32 } else { 1.0 };
                weight[i * code_dim + k] = scale * self.components[[j, k]];
            }
        }
        (weight, bias)
    }
}

/// Orthonormal columns spanning those of `a` (modified Gram–Schmidt in f64, twice for
/// stability); columns that vanish are left at zero.
fn orthonormal(a: &Array2<f32>) -> Array2<f32> {
    let mut q = a.mapv(f64::from);
    for _ in 0..2 {
        for j in 0..q.ncols() {
            for i in 0..j {
                let d = q.column(i).dot(&q.column(j));
                let qi = q.column(i).to_owned();
                q.column_mut(j).scaled_add(-d, &qi);
            }
            let norm = q.column(j).dot(&q.column(j)).sqrt();
            if norm > 1e-12 {
                q.column_mut(j).mapv_inplace(|v| v / norm);
            } else {
                q.column_mut(j).fill(0.0);
            }
        }
    }
    q.mapv(|v| v as f32)
}
