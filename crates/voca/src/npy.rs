//! Reading and writing NumPy `.npy` arrays and `.npz` archives.
//!
//! The head file and FLAME models are `.npz` archives; baked vertex clips are `.npy`.
//! Only little-endian, C-order arrays of the element types below are written; reading
//! also accepts Fortran order and big-endian headers by converting them.

use std::collections::BTreeMap;
use std::io::{Read, Seek, Write};

use half::f16;
use ndarray::{ArrayD, IxDyn};
use thiserror::Error;

/// Errors while reading or writing `.npy` / `.npz` data.
#[derive(Debug, Error)]
pub enum NpyError {
    /// The underlying file or archive failed.
    #[error("i/o error: {0}")]
    Io(#[from] std::io::Error),
    /// The archive is not a valid zip file.
    #[error("not a valid .npz archive: {0}")]
    Zip(String),
    /// The `.npy` header is malformed.
    #[error("malformed .npy header: {0}")]
    Header(String),
    /// The element type is not one this crate reads.
    #[error("unsupported .npy element type `{0}`")]
    Dtype(String),
    /// The data is shorter than the header says.
    #[error(".npy data truncated: expected {expected} bytes, found {found}")]
    Truncated {
        /// Bytes the header promises.
        expected: usize,
        /// Bytes present.
        found: usize,
    },
    /// An array the caller asked for is not in the archive.
    #[error("array `{0}` is missing from the archive")]
    Missing(String),
}

/// Element types understood by the reader.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Dtype {
    /// 16-bit float.
    F16,
    /// 32-bit float.
    F32,
    /// 64-bit float.
    F64,
    /// Unsigned 8-bit integer.
    U8,
    /// Signed 32-bit integer.
    I32,
    /// Unsigned 32-bit integer.
    U32,
    /// Signed 64-bit integer.
    I64,
    /// Unsigned 64-bit integer.
    U64,
}

impl Dtype {
    fn size(self) -> usize {
        match self {
            Dtype::U8 => 1,
            Dtype::F16 => 2,
            Dtype::F32 | Dtype::I32 | Dtype::U32 => 4,
            Dtype::F64 | Dtype::I64 | Dtype::U64 => 8,
        }
    }
    fn descr(self) -> &'static str {
        match self {
            Dtype::F16 => "<f2",
            Dtype::F32 => "<f4",
            Dtype::F64 => "<f8",
            Dtype::U8 => "|u1",
            Dtype::I32 => "<i4",
            Dtype::U32 => "<u4",
            Dtype::I64 => "<i8",
            Dtype::U64 => "<u8",
        }
    }
    fn parse(descr: &str) -> Result<(Dtype, bool), NpyError> {
        let (endian, code) = descr.split_at(1.min(descr.len()));
        let big = match endian {
            "<" | "|" | "=" => false,
            ">" => true,
            _ => return Err(NpyError::Dtype(descr.to_string())),
        };
        let dt = match code {
            "f2" => Dtype::F16,
            "f4" => Dtype::F32,
            "f8" => Dtype::F64,
            "u1" | "b1" => Dtype::U8,
            "i4" => Dtype::I32,
            "u4" => Dtype::U32,
            "i8" => Dtype::I64,
            "u8" => Dtype::U64,
            _ => return Err(NpyError::Dtype(descr.to_string())),
        };
        Ok((dt, big))
    }
}

/// An array read from `.npy`, kept in its stored element type until converted.
#[derive(Clone, Debug)]
pub struct RawArray {
    /// Element type as stored.
    pub dtype: Dtype,
    /// Shape, C order.
    pub shape: Vec<usize>,
    /// Little-endian bytes in C order.
    pub data: Vec<u8>,
}

impl RawArray {
    /// Number of elements.
    pub fn len(&self) -> usize {
        self.shape.iter().product()
    }
    /// Whether the array has no elements.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Converts to `f32` whatever the stored float or integer type.
    pub fn to_f32(&self) -> ArrayD<f32> {
        let v: Vec<f32> = match self.dtype {
            Dtype::F16 => self.data.chunks_exact(2).map(|c| f16::from_le_bytes([c[0], c[1]]).to_f32()).collect(),
            Dtype::F32 => self.data.chunks_exact(4).map(|c| f32::from_le_bytes(c.try_into().unwrap())).collect(),
            Dtype::F64 => self.data.chunks_exact(8).map(|c| f64::from_le_bytes(c.try_into().unwrap()) as f32).collect(),
            Dtype::U8 => self.data.iter().map(|&b| b as f32).collect(),
            Dtype::I32 => self.data.chunks_exact(4).map(|c| i32::from_le_bytes(c.try_into().unwrap()) as f32).collect(),
            Dtype::U32 => self.data.chunks_exact(4).map(|c| u32::from_le_bytes(c.try_into().unwrap()) as f32).collect(),
            Dtype::I64 => self.data.chunks_exact(8).map(|c| i64::from_le_bytes(c.try_into().unwrap()) as f32).collect(),
            Dtype::U64 => self.data.chunks_exact(8).map(|c| u64::from_le_bytes(c.try_into().unwrap()) as f32).collect(),
        };
        ArrayD::from_shape_vec(IxDyn(&self.shape), v).expect("shape checked when read")
    }

    /// Converts to `i64`; floats are rounded.
    pub fn to_i64(&self) -> ArrayD<i64> {
        let v: Vec<i64> = match self.dtype {
            Dtype::U8 => self.data.iter().map(|&b| b as i64).collect(),
            Dtype::I32 => self.data.chunks_exact(4).map(|c| i32::from_le_bytes(c.try_into().unwrap()) as i64).collect(),
            Dtype::U32 => self.data.chunks_exact(4).map(|c| u32::from_le_bytes(c.try_into().unwrap()) as i64).collect(),
            Dtype::I64 => self.data.chunks_exact(8).map(|c| i64::from_le_bytes(c.try_into().unwrap())).collect(),
            Dtype::U64 => self.data.chunks_exact(8).map(|c| u64::from_le_bytes(c.try_into().unwrap()) as i64).collect(),
            _ => return self.to_f32().mapv(|x| x.round() as i64),
        };
        ArrayD::from_shape_vec(IxDyn(&self.shape), v).expect("shape checked when read")
    }
}

fn header_bytes(dtype: Dtype, shape: &[usize]) -> Vec<u8> {
    let shape_str = match shape.len() {
        1 => format!("({},)", shape[0]),
        _ => format!("({})", shape.iter().map(|d| d.to_string()).collect::<Vec<_>>().join(", ")),
    };
    let mut dict = format!("{{'descr': '{}', 'fortran_order': False, 'shape': {}, }}", dtype.descr(), shape_str);
    // magic(6) + version(2) + len(2) + dict + '\n' padded to a multiple of 64
    let unpadded = 10 + dict.len() + 1;
    let pad = (64 - unpadded % 64) % 64;
    dict.push_str(&" ".repeat(pad));
    dict.push('\n');
    let mut out = Vec::with_capacity(10 + dict.len());
    out.extend_from_slice(b"\x93NUMPY\x01\x00");
    out.extend_from_slice(&(dict.len() as u16).to_le_bytes());
    out.extend_from_slice(dict.as_bytes());
    out
}

/// Element types that can be written.
pub trait NpyElement: Copy {
    /// The stored type.
    const DTYPE: Dtype;
    /// Appends the little-endian bytes of `self`.
    fn put(self, out: &mut Vec<u8>);
}
macro_rules! npy_el {
    ($t:ty, $d:expr) => {
        impl NpyElement for $t {
            const DTYPE: Dtype = $d;
            fn put(self, out: &mut Vec<u8>) {
                out.extend_from_slice(&self.to_le_bytes());
            }
        }
    };
}
npy_el!(f32, Dtype::F32);
npy_el!(f64, Dtype::F64);
npy_el!(u8, Dtype::U8);
npy_el!(i32, Dtype::I32);
npy_el!(u32, Dtype::U32);
npy_el!(i64, Dtype::I64);
npy_el!(u64, Dtype::U64);
npy_el!(f16, Dtype::F16);

/// Encodes `data` (C order) with `shape` as a complete `.npy` file.
pub fn encode<T: NpyElement>(shape: &[usize], data: &[T]) -> Vec<u8> {
    assert_eq!(shape.iter().product::<usize>(), data.len(), "npy: shape does not match data length");
    let mut out = header_bytes(T::DTYPE, shape);
    out.reserve(data.len() * T::DTYPE.size());
    for &x in data {
        x.put(&mut out);
    }
    out
}

/// Decodes a complete `.npy` file.
pub fn decode(bytes: &[u8]) -> Result<RawArray, NpyError> {
    if bytes.len() < 10 || &bytes[..6] != b"\x93NUMPY" {
        return Err(NpyError::Header("missing \\x93NUMPY magic".into()));
    }
    let major = bytes[6];
    let (hlen, start): (usize, usize) = match major {
        1 => (u16::from_le_bytes([bytes[8], bytes[9]]) as usize, 10),
        2 | 3 => {
            if bytes.len() < 12 {
                return Err(NpyError::Header("short header".into()));
            }
            (u32::from_le_bytes([bytes[8], bytes[9], bytes[10], bytes[11]]) as usize, 12)
        }
        v => return Err(NpyError::Header(format!("unknown version {v}"))),
    };
    let end = start.checked_add(hlen).filter(|&e| e <= bytes.len()).ok_or_else(|| NpyError::Header("header longer than file".into()))?;
    let header = std::str::from_utf8(&bytes[start..end]).map_err(|_| NpyError::Header("header is not text".into()))?;
    let descr = dict_value(header, "descr").ok_or_else(|| NpyError::Header("no descr".into()))?;
    let descr = descr.trim_matches(|c| c == '\'' || c == '"');
    let fortran = dict_value(header, "fortran_order").map(|s| s.starts_with("True")).unwrap_or(false);
    let shape_txt = dict_value(header, "shape").ok_or_else(|| NpyError::Header("no shape".into()))?;
    let shape: Vec<usize> = shape_txt
        .trim_matches(|c| c == '(' || c == ')')
        .split(',')
        .map(str::trim)
        .filter(|s| !s.is_empty())
        .map(|s| s.parse::<usize>().map_err(|_| NpyError::Header(format!("bad shape {shape_txt}"))))
        .collect::<Result<_, _>>()?;
    let (dtype, big) = Dtype::parse(descr)?;
    let n = shape.iter().try_fold(1usize, |a, &d| a.checked_mul(d)).ok_or_else(|| NpyError::Header("shape overflows".into()))?;
    let nbytes = n.checked_mul(dtype.size()).ok_or_else(|| NpyError::Header("shape overflows".into()))?;
    let body = &bytes[end..];
    if body.len() < nbytes {
        return Err(NpyError::Truncated { expected: nbytes, found: body.len() });
    }
    let mut data = body[..nbytes].to_vec();
    if big && dtype.size() > 1 {
        for c in data.chunks_exact_mut(dtype.size()) {
            c.reverse();
        }
    }
    if fortran && shape.len() > 1 {
        data = fortran_to_c(&data, &shape, dtype.size());
    }
    Ok(RawArray { dtype, shape, data })
}

fn fortran_to_c(data: &[u8], shape: &[usize], el: usize) -> Vec<u8> {
    let n: usize = shape.iter().product();
    let mut out = vec![0u8; data.len()];
    let rank = shape.len();
    let mut idx = vec![0usize; rank];
    for c_lin in 0..n {
        // Fortran linear index of the same multi-index
        let mut f_lin = 0;
        let mut stride = 1;
        for d in 0..rank {
            f_lin += idx[d] * stride;
            stride *= shape[d];
        }
        out[c_lin * el..(c_lin + 1) * el].copy_from_slice(&data[f_lin * el..(f_lin + 1) * el]);
        for d in (0..rank).rev() {
            idx[d] += 1;
            if idx[d] < shape[d] {
                break;
            }
            idx[d] = 0;
        }
    }
    out
}

fn dict_value<'a>(header: &'a str, key: &str) -> Option<&'a str> {
    let pat_a = format!("'{key}':");
    let pat_b = format!("\"{key}\":");
    let pos = header.find(&pat_a).map(|p| p + pat_a.len()).or_else(|| header.find(&pat_b).map(|p| p + pat_b.len()))?;
    let rest = header[pos..].trim_start();
    if rest.starts_with('(') {
        let close = rest.find(')')?;
        Some(&rest[..=close])
    } else {
        let end = rest.find(',').unwrap_or(rest.len());
        Some(rest[..end].trim())
    }
}

/// Reads every array of an `.npz` archive (and any other member as raw bytes).
#[derive(Debug, Default)]
pub struct Npz {
    /// Arrays by name, without the `.npy` suffix.
    pub arrays: BTreeMap<String, RawArray>,
    /// Members that are not `.npy` files, by full name (for example `meta.json`).
    pub files: BTreeMap<String, Vec<u8>>,
}

impl Npz {
    /// Reads an archive from any seekable reader.
    pub fn read<R: Read + Seek>(reader: R) -> Result<Npz, NpyError> {
        let mut zip = zip::ZipArchive::new(reader).map_err(|e| NpyError::Zip(e.to_string()))?;
        let mut out = Npz::default();
        for i in 0..zip.len() {
            let mut f = zip.by_index(i).map_err(|e| NpyError::Zip(e.to_string()))?;
            let name = f.name().to_string();
            let mut buf = Vec::with_capacity(f.size().min(1 << 30) as usize);
            f.read_to_end(&mut buf).map_err(|e| NpyError::Zip(format!("{name}: {e}")))?;
            if let Some(stem) = name.strip_suffix(".npy") {
                out.arrays.insert(stem.to_string(), decode(&buf)?);
            } else {
                out.files.insert(name, buf);
            }
        }
        Ok(out)
    }

    /// Reads an archive from bytes.
    pub fn from_bytes(bytes: &[u8]) -> Result<Npz, NpyError> {
        Npz::read(std::io::Cursor::new(bytes))
    }

    /// An array by name, or [`NpyError::Missing`].
    pub fn get(&self, name: &str) -> Result<&RawArray, NpyError> {
        self.arrays.get(name).ok_or_else(|| NpyError::Missing(name.to_string()))
    }
}

/// Writes an `.npz` archive member by member, deflate-compressed, with fixed timestamps so
/// the same content gives byte-identical files.
pub struct NpzWriter<W: Write + Seek> {
    zip: zip::ZipWriter<W>,
    level: Option<i64>,
}

impl<W: Write + Seek> NpzWriter<W> {
    /// Starts an archive (deflate's default level, 6).
    pub fn new(w: W) -> Self {
        NpzWriter { zip: zip::ZipWriter::new(w), level: None }
    }

    /// Starts an archive compressed at deflate's fastest level (1): for arrays of little
    /// redundancy, such as float16 curves, where level 6 spends several times as long for a
    /// file a fraction of a percent smaller.
    pub fn fast(w: W) -> Self {
        NpzWriter { zip: zip::ZipWriter::new(w), level: Some(1) }
    }

    fn options(&self) -> zip::write::SimpleFileOptions {
        zip::write::SimpleFileOptions::default()
            .compression_method(zip::CompressionMethod::Deflated)
            .compression_level(self.level)
            .last_modified_time(zip::DateTime::default())
            .unix_permissions(0o644)
    }

    /// Adds an array as `name.npy`.
    pub fn add<T: NpyElement>(&mut self, name: &str, shape: &[usize], data: &[T]) -> Result<(), NpyError> {
        self.add_file(&format!("{name}.npy"), &encode(shape, data))
    }

    /// Adds any other member, such as `meta.json`.
    pub fn add_file(&mut self, name: &str, bytes: &[u8]) -> Result<(), NpyError> {
        self.zip.start_file(name, self.options()).map_err(|e| NpyError::Zip(e.to_string()))?;
        self.zip.write_all(bytes)?;
        Ok(())
    }

    /// Finishes the archive and returns the writer.
    pub fn finish(self) -> Result<W, NpyError> {
        self.zip.finish().map_err(|e| NpyError::Zip(e.to_string()))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn roundtrip_f32_and_header_alignment() {
        let data: Vec<f32> = (0..24).map(|i| i as f32 * 0.5).collect();
        let bytes = encode(&[2, 3, 4], &data);
        let hlen = u16::from_le_bytes([bytes[8], bytes[9]]) as usize;
        assert_eq!((10 + hlen) % 64, 0, "header must be 64-byte aligned");
        let raw = decode(&bytes).unwrap();
        assert_eq!(raw.shape, vec![2, 3, 4]);
        assert_eq!(raw.to_f32().iter().copied().collect::<Vec<_>>(), data);
    }

    #[test]
    fn fortran_order_is_converted() {
        // 2x3 array [[0,1,2],[3,4,5]] stored column-major: 0,3,1,4,2,5
        let mut bytes = header_bytes(Dtype::I32, &[2, 3]);
        let s = String::from_utf8(bytes[10..].to_vec()).unwrap().replace("False", "True ");
        bytes.truncate(10);
        bytes.extend_from_slice(s.as_bytes());
        for v in [0i32, 3, 1, 4, 2, 5] {
            bytes.extend_from_slice(&v.to_le_bytes());
        }
        let raw = decode(&bytes).unwrap();
        assert_eq!(raw.to_i64().iter().copied().collect::<Vec<_>>(), vec![0, 1, 2, 3, 4, 5]);
    }

    #[test]
    fn truncated_and_garbage_are_errors() {
        let bytes = encode(&[10], &[1.0f32; 10]);
        assert!(matches!(decode(&bytes[..bytes.len() - 3]), Err(NpyError::Truncated { .. })));
        assert!(matches!(decode(b"hello world"), Err(NpyError::Header(_))));
        assert!(matches!(Npz::from_bytes(b"not a zip"), Err(NpyError::Zip(_))));
    }

    #[test]
    fn npz_roundtrip_is_deterministic() {
        let write = || {
            let mut w = NpzWriter::new(std::io::Cursor::new(Vec::new()));
            w.add("a", &[3], &[1.0f32, 2.0, 3.0]).unwrap();
            w.add("b", &[2], &[f16::from_f32(0.5), f16::from_f32(-1.0)]).unwrap();
            w.add_file("meta.json", b"{}").unwrap();
            w.finish().unwrap().into_inner()
        };
        let a = write();
        assert_eq!(a, write());
        let npz = Npz::from_bytes(&a).unwrap();
        assert_eq!(npz.get("b").unwrap().to_f32().as_slice().unwrap(), &[0.5, -1.0]);
        assert_eq!(npz.files["meta.json"], b"{}");
        assert!(matches!(npz.get("c"), Err(NpyError::Missing(_))));
    }
}
