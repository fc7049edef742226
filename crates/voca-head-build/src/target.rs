//! MakeHuman morph targets: text files (optionally gzipped) with one `index dx dy dz` line per
//! moved vertex of the base mesh, `#` comments.

use std::io::Read;
use std::path::Path;

use anyhow::{Context, Result, bail};

/// A sparse displacement field on the base mesh, in the mesh's units.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Target {
    /// `(vertex, displacement)`, in file order; a vertex listed twice adds up.
    pub offsets: Vec<(u32, [f64; 3])>,
}

impl Target {
    /// Reads a `.target` or `.target.gz` file.
    pub fn load(path: &Path) -> Result<Target> {
        let bytes = std::fs::read(path).with_context(|| format!("reading {}", path.display()))?;
        let text = if path.extension().is_some_and(|e| e == "gz") {
            let mut s = String::new();
            flate2::read::GzDecoder::new(&bytes[..]).read_to_string(&mut s).with_context(|| format!("decompressing {}", path.display()))?;
            s
        } else {
            String::from_utf8(bytes).with_context(|| format!("{} is not text", path.display()))?
        };
        Self::parse(&text).with_context(|| format!("parsing {}", path.display()))
    }

    /// Parses target text.
    pub fn parse(text: &str) -> Result<Target> {
        let mut offsets = Vec::new();
        for (ln, line) in text.lines().enumerate() {
            let line = line.trim();
            if line.is_empty() || line.starts_with('#') {
                continue;
            }
            let f: Vec<&str> = line.split_whitespace().collect();
            if f.len() < 4 {
                bail!("line {}: expected `index dx dy dz`, got `{line}`", ln + 1);
            }
            let i: u32 = f[0].parse().with_context(|| format!("line {}: bad index", ln + 1))?;
            let mut d = [0.0; 3];
            for c in 0..3 {
                d[c] = f[c + 1].parse().with_context(|| format!("line {}: bad number", ln + 1))?;
            }
            offsets.push((i, d));
        }
        Ok(Target { offsets })
    }

    /// The field as a dense array over `vertex_count` vertices (indices beyond are an error).
    pub fn dense(&self, vertex_count: usize) -> Result<Vec<[f64; 3]>> {
        let mut out = vec![[0.0; 3]; vertex_count];
        for &(i, d) in &self.offsets {
            let o = out.get_mut(i as usize).with_context(|| format!("target moves vertex {i}, the mesh has {vertex_count}"))?;
            for c in 0..3 {
                o[c] += d[c];
            }
        }
        Ok(out)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_and_densifies() {
        let t = Target::parse("# x\n2 0 -.5 1\n\n0 1 2 3\n2 0 .5 0\n").unwrap();
        assert_eq!(t.offsets.len(), 3);
        assert_eq!(t.dense(3).unwrap(), [[1.0, 2.0, 3.0], [0.0; 3], [0.0, 0.0, 1.0]]);
        assert!(t.dense(2).is_err());
        assert!(Target::parse("1 2 3\n").is_err());
    }
}
