//! Joint regressor rows: joint positions as fixed linear combinations of vertices, so joints
//! follow the identity shape the way MakeHuman moves them.
//!
//! A row `r` over some support vertices is the smallest (least-squares norm) vector with
//!
//! ```text
//! Σ r_i = 1,   Σ r_i · v_i = J,   Σ r_i · s_k,i = ΔJ_k   for every identity component k
//! ```
//!
//! where `v` are the template vertices, `s_k` the identity displacements and `ΔJ_k` how far
//! component `k` moves the joint. Solved through the normal equations `(A Aᵀ + λ I) y = b`,
//! `r = Aᵀ y`, with a tiny ridge `λ` for conditioning.

use anyhow::{Result, bail};

/// Solves the minimum-norm problem `A r = b` (rows of `A` are constraints over the support) with a
/// ridge of `ridge × mean diagonal`; returns `r` and the largest constraint residual.
pub fn min_norm(a: &[Vec<f64>], b: &[f64], ridge: f64) -> Result<(Vec<f64>, f64)> {
    let m = a.len();
    if m == 0 || b.len() != m {
        bail!("min_norm: {m} constraints, {} targets", b.len());
    }
    let s = a[0].len();
    let mut g = vec![0.0; m * m];
    for i in 0..m {
        for j in 0..=i {
            let d: f64 = a[i].iter().zip(&a[j]).map(|(x, y)| x * y).sum();
            g[i * m + j] = d;
            g[j * m + i] = d;
        }
    }
    let mean_diag = (0..m).map(|i| g[i * m + i]).sum::<f64>() / m as f64;
    for i in 0..m {
        g[i * m + i] += ridge * mean_diag;
    }
    let y = cholesky_solve(&mut g, m, b)?;
    let r: Vec<f64> = (0..s).map(|k| (0..m).map(|i| a[i][k] * y[i]).sum()).collect();
    let residual = (0..m).map(|i| (a[i].iter().zip(&r).map(|(x, y)| x * y).sum::<f64>() - b[i]).abs()).fold(0.0, f64::max);
    Ok((r, residual))
}

/// Solves `G y = b` for a symmetric positive definite `G` (row-major, overwritten).
fn cholesky_solve(g: &mut [f64], m: usize, b: &[f64]) -> Result<Vec<f64>> {
    for j in 0..m {
        let mut d = g[j * m + j];
        for k in 0..j {
            d -= g[j * m + k] * g[j * m + k];
        }
        if d <= 0.0 || !d.is_finite() {
            bail!("the joint regressor's system is not positive definite");
        }
        let d = d.sqrt();
        g[j * m + j] = d;
        for i in j + 1..m {
            let mut x = g[i * m + j];
            for k in 0..j {
                x -= g[i * m + k] * g[j * m + k];
            }
            g[i * m + j] = x / d;
        }
    }
    let mut y = b.to_vec();
    for i in 0..m {
        for k in 0..i {
            y[i] -= g[i * m + k] * y[k];
        }
        y[i] /= g[i * m + i];
    }
    for i in (0..m).rev() {
        for k in i + 1..m {
            y[i] -= g[k * m + i] * y[k];
        }
        y[i] /= g[i * m + i];
    }
    Ok(y)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn min_norm_meets_the_constraints() {
        // weights over 4 points on a line reproducing sum 1 and mean position 1.5
        let a = vec![vec![1.0; 4], vec![0.0, 1.0, 2.0, 3.0]];
        let (r, res) = min_norm(&a, &[1.0, 1.5], 1e-12).unwrap();
        assert!(res < 1e-9, "{res}");
        // the minimum-norm answer is the uniform mean
        assert!(r.iter().all(|x| (x - 0.25).abs() < 1e-9), "{r:?}");
        let (r, _) = min_norm(&a, &[1.0, 3.0], 1e-12).unwrap();
        let p: f64 = r.iter().enumerate().map(|(i, x)| i as f64 * x).sum();
        assert!((p - 3.0).abs() < 1e-9);
    }
}
