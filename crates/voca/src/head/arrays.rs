//! Typed views of a head archive's arrays, shared by the head-file and FLAME readers: each
//! checks the shape it needs and names the array and the file in its error.

use ndarray::{Array2, Array3};

use super::HeadError;
use crate::npy::{Npz, RawArray};

pub(super) fn fmt_err(path: &str, reason: impl Into<String>) -> HeadError {
    HeadError::Format { path: path.to_string(), reason: reason.into() }
}

pub(super) fn array2(npz: &Npz, name: &str, path: &str, cols: Option<usize>) -> Result<Array2<f32>, HeadError> {
    let raw = npz.get(name).map_err(|e| fmt_err(path, e.to_string()))?;
    to2(raw, name, path, cols)
}

pub(super) fn to2(raw: &RawArray, name: &str, path: &str, cols: Option<usize>) -> Result<Array2<f32>, HeadError> {
    if raw.shape.len() != 2 || cols.is_some_and(|c| raw.shape[1] != c) {
        return Err(fmt_err(
            path,
            format!("`{name}` must be 2-D{}, is {:?}", cols.map(|c| format!(" with {c} columns")).unwrap_or_default(), raw.shape),
        ));
    }
    Ok(raw.to_f32().into_dimensionality().expect("rank checked"))
}

pub(super) fn to3(raw: &RawArray, name: &str, path: &str) -> Result<Array3<f32>, HeadError> {
    if raw.shape.len() != 3 {
        return Err(fmt_err(path, format!("`{name}` must be 3-D, is {:?}", raw.shape)));
    }
    Ok(raw.to_f32().into_dimensionality().expect("rank checked"))
}

pub(super) fn faces_from(raw: &RawArray, path: &str) -> Result<Vec<[u32; 3]>, HeadError> {
    if raw.shape.len() != 2 || raw.shape[1] != 3 {
        return Err(fmt_err(path, format!("faces must be [F, 3], are {:?}", raw.shape)));
    }
    let f = raw.to_i64();
    f.as_slice()
        .expect("standard layout")
        .chunks_exact(3)
        .map(|c| {
            let ok = |x: i64| u32::try_from(x).map_err(|_| fmt_err(path, format!("face index {x} out of range")));
            Ok([ok(c[0])?, ok(c[1])?, ok(c[2])?])
        })
        .collect()
}
