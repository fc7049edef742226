//! A Wavefront OBJ reader for the MakeHuman base mesh: positions, texture coordinates,
//! polygons and the group (`g`) each polygon belongs to. Normals, materials and smoothing
//! groups are ignored.

use std::path::Path;

use anyhow::{Context, Result, bail};

/// One polygon: vertex indices, the texture coordinate index of each corner, its group.
#[derive(Clone, Debug, PartialEq)]
pub struct Polygon {
    /// Vertex indices (0-based).
    pub verts: Vec<u32>,
    /// Texture coordinate index of each corner (0-based), if the file gives them.
    pub uvs: Option<Vec<u32>>,
    /// Index into [`ObjMesh::groups`].
    pub group: usize,
}

/// The contents of an OBJ file.
#[derive(Clone, Debug, Default)]
pub struct ObjMesh {
    /// Vertex positions, in the file's units.
    pub positions: Vec<[f64; 3]>,
    /// Texture coordinates `(u, v)`, origin at the bottom left as OBJ defines them.
    pub uvs: Vec<[f64; 2]>,
    /// Polygons in file order.
    pub polygons: Vec<Polygon>,
    /// Group names in order of first appearance (`default` for polygons before any `g`).
    pub groups: Vec<String>,
}

impl ObjMesh {
    /// Reads an OBJ file.
    pub fn load(path: &Path) -> Result<ObjMesh> {
        let text = std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
        Self::parse(&text).with_context(|| format!("parsing {}", path.display()))
    }

    /// Parses OBJ text.
    pub fn parse(text: &str) -> Result<ObjMesh> {
        let mut m = ObjMesh::default();
        let mut group: Option<usize> = None;
        for (ln, line) in text.lines().enumerate() {
            let line = line.trim();
            let mut it = line.split_whitespace();
            let Some(tag) = it.next() else { continue };
            let err = || format!("line {}: `{line}`", ln + 1);
            match tag {
                "v" => {
                    let p: Vec<f64> = it.take(3).map(str::parse).collect::<Result<_, _>>().with_context(err)?;
                    if p.len() != 3 {
                        bail!("{}: a vertex needs three coordinates", err());
                    }
                    m.positions.push([p[0], p[1], p[2]]);
                }
                "vt" => {
                    let p: Vec<f64> = it.take(2).map(str::parse).collect::<Result<_, _>>().with_context(err)?;
                    if p.len() != 2 {
                        bail!("{}: a texture coordinate needs two values", err());
                    }
                    m.uvs.push([p[0], p[1]]);
                }
                "g" => {
                    let name = it.next().unwrap_or("default").to_string();
                    group = Some(match m.groups.iter().position(|g| *g == name) {
                        Some(i) => i,
                        None => {
                            m.groups.push(name);
                            m.groups.len() - 1
                        }
                    });
                }
                "f" => {
                    let g = match group {
                        Some(g) => g,
                        None => {
                            m.groups.push("default".into());
                            let g = m.groups.len() - 1;
                            group = Some(g);
                            g
                        }
                    };
                    let mut verts = Vec::new();
                    let mut uvs = Vec::new();
                    let mut all_uv = true;
                    for c in it {
                        let mut parts = c.split('/');
                        let v = index(parts.next().unwrap_or(""), m.positions.len()).with_context(err)?;
                        verts.push(v);
                        match parts.next().filter(|s| !s.is_empty()) {
                            Some(t) => uvs.push(index(t, m.uvs.len()).with_context(err)?),
                            None => all_uv = false,
                        }
                    }
                    if verts.len() < 3 {
                        bail!("{}: a face needs at least three corners", err());
                    }
                    m.polygons.push(Polygon { verts, uvs: (all_uv && !uvs.is_empty()).then_some(uvs), group: g });
                }
                _ => {}
            }
        }
        for p in &m.polygons {
            if p.verts.iter().any(|&v| v as usize >= m.positions.len()) {
                bail!("a face refers to a vertex beyond the {} in the file", m.positions.len());
            }
            if p.uvs.as_ref().is_some_and(|u| u.iter().any(|&t| t as usize >= m.uvs.len())) {
                bail!("a face refers to a texture coordinate beyond the {} in the file", m.uvs.len());
            }
        }
        Ok(m)
    }

    /// Index of a group by name.
    pub fn group(&self, name: &str) -> Option<usize> {
        self.groups.iter().position(|g| g == name)
    }

    /// Sorted, de-duplicated vertices of the polygons in a group.
    pub fn group_vertices(&self, group: usize) -> Vec<u32> {
        let mut v: Vec<u32> = self.polygons.iter().filter(|p| p.group == group).flat_map(|p| p.verts.iter().copied()).collect();
        v.sort_unstable();
        v.dedup();
        v
    }
}

/// A 1-based (or negative, relative) OBJ index to a 0-based one.
fn index(s: &str, count: usize) -> Result<u32> {
    let i: i64 = s.parse().with_context(|| format!("bad index `{s}`"))?;
    let i = if i < 0 { count as i64 + i } else { i - 1 };
    if i < 0 {
        bail!("index `{s}` out of range");
    }
    Ok(i as u32)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_groups_uvs_and_relative_indices() {
        let m = ObjMesh::parse(
            "# comment\nv 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nvt 0 0\nvt 1 0\nvt 1 1\nvt 0 1\ng body\nf 1/1 2/2 3/3 4/4\ng eye\nf -4 -3 -2\n",
        )
        .unwrap();
        assert_eq!(m.positions.len(), 4);
        assert_eq!(m.groups, ["body", "eye"]);
        assert_eq!(m.polygons[0].verts, [0, 1, 2, 3]);
        assert_eq!(m.polygons[0].uvs.as_deref(), Some(&[0, 1, 2, 3][..]));
        assert_eq!(m.polygons[1].verts, [0, 1, 2]);
        assert_eq!(m.polygons[1].uvs, None);
        assert_eq!(m.group_vertices(1), [0, 1, 2]);
        assert!(ObjMesh::parse("v 0 0 0\nf 1 2 3\n").is_err());
    }
}
