//! Reads the legacy ASCII VTK polydata that PCL's `saveVTKFile` writes (what
//! `pcl_gp3_surface` outputs), so PCL's meshes can be measured with [`super::quality`].

use super::Mesh;

/// Why a VTK file could not be read.
#[derive(Debug, thiserror::Error, Clone, PartialEq)]
pub enum VtkError {
    /// Not the layout PCL writes, with what was expected.
    #[error("VTK: {0}")]
    Format(String),
}

/// Parses ASCII VTK polydata: `POINTS n float` then `n` points, and `POLYGONS m size`
/// then `m` polygons (`k i0 .. ik-1`, fanned into triangles). Other sections are skipped.
/// The mesh keeps every point (used or not) as a vertex, `source` the identity.
pub fn parse_vtk(text: &str) -> Result<Mesh, VtkError> {
    let bad = |m: String| VtkError::Format(m);
    let mut tokens = text.split_whitespace().peekable();
    let mut mesh = Mesh::default();
    let mut have_points = false;
    while let Some(t) = tokens.next() {
        match t {
            "POINTS" => {
                let n: usize = tokens
                    .next()
                    .and_then(|v| v.parse().ok())
                    .ok_or_else(|| bad("POINTS without a count".into()))?;
                tokens.next(); // the type
                if n > text.len() {
                    return Err(bad(format!("POINTS {n} is more than the file holds")));
                }
                for i in 0..n {
                    let mut p = [0f32; 3];
                    for c in &mut p {
                        *c = tokens
                            .next()
                            .and_then(|v| v.parse().ok())
                            .ok_or_else(|| bad(format!("point {i} of {n} is cut short")))?;
                    }
                    mesh.vertices.push(p);
                }
                have_points = true;
            }
            "POLYGONS" => {
                let m: usize = tokens
                    .next()
                    .and_then(|v| v.parse().ok())
                    .ok_or_else(|| bad("POLYGONS without a count".into()))?;
                tokens.next(); // total size
                let n = mesh.vertices.len();
                for f in 0..m {
                    let k: usize = tokens
                        .next()
                        .and_then(|v| v.parse().ok())
                        .ok_or_else(|| bad(format!("polygon {f} of {m} is cut short")))?;
                    let mut idx = Vec::with_capacity(k);
                    for _ in 0..k {
                        let i: u32 = tokens
                            .next()
                            .and_then(|v| v.parse().ok())
                            .ok_or_else(|| bad(format!("polygon {f} of {m} is cut short")))?;
                        if i as usize >= n {
                            return Err(bad(format!("polygon {f} uses point {i} of {n} points")));
                        }
                        idx.push(i);
                    }
                    for j in 1..k.saturating_sub(1) {
                        mesh.triangles.push([idx[0], idx[j], idx[j + 1]]);
                    }
                }
            }
            _ => {}
        }
    }
    if !have_points {
        return Err(bad("no POINTS section".into()));
    }
    mesh.source = (0..mesh.vertices.len() as u32).collect();
    Ok(mesh)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reads_what_pcl_writes() {
        let text = "# vtk DataFile Version 3.0\nvtk output\nASCII\nDATASET POLYDATA\n\
                    POINTS 4 float\n0 0 0\n1 0 0\n0 1 0\n1 1 0\n\n\
                    VERTICES 4 8\n1 0\n1 1\n1 2\n1 3\n\nPOLYGONS 2 8\n3 0 1 2\n3 1 3 2\n";
        let m = parse_vtk(text).expect("parses");
        assert_eq!(m.vertices.len(), 4);
        assert_eq!(m.triangles, vec![[0, 1, 2], [1, 3, 2]]);
        assert!(parse_vtk("POINTS 2 float\n0 0 0\n1").is_err());
        assert!(parse_vtk("POINTS 1 float\n0 0 0\nPOLYGONS 1 4\n3 0 1 2").is_err());
        assert!(parse_vtk("").is_err());
    }
}
