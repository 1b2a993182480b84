//! Mesh files: one reader per format, each from the crate made for it.

use std::io::BufReader;
use std::path::Path;

use nalgebra::{Matrix4, Point3};

use crate::{MeshError, TriMesh};

/// The extensions [`read_mesh`] reads (lower case).
pub const MESH_EXTENSIONS: [&str; 5] = ["obj", "stl", "ply", "glb", "gltf"];

/// Files larger than this are refused before parsing, bytes.
pub(crate) const MAX_FILE_BYTES: u64 = 1 << 30;

/// Reads a mesh file by its extension, welded (see [`TriMesh::welded`]) and checked: every
/// problem is an error naming the file.
pub fn read_mesh(path: &Path) -> Result<TriMesh, MeshError> {
    read_mesh_bytes(path, &crate::object::read_file(path)?)
}

/// [`read_mesh`] on a file's bytes already read; `path` names the format (its extension) and
/// the file in errors, and is where a `.gltf` file's external buffers are looked for.
pub fn read_mesh_bytes(path: &Path, bytes: &[u8]) -> Result<TriMesh, MeshError> {
    let ext = path
        .extension()
        .and_then(|e| e.to_str())
        .map(str::to_ascii_lowercase)
        .unwrap_or_default();
    let mesh = match ext.as_str() {
        "obj" => read_obj(path, bytes)?,
        "stl" => read_stl(path, bytes)?,
        "ply" => read_ply(path, bytes)?,
        "glb" | "gltf" => read_gltf(path, bytes)?,
        _ => {
            return Err(MeshError::invalid(
                path,
                format!(
                    "not a mesh file this reads: expected the extension .obj, .stl, .ply, .glb \
                     or .gltf, found {}",
                    if ext.is_empty() {
                        "none".to_string()
                    } else {
                        format!(".{ext}")
                    }
                ),
            ));
        }
    };
    mesh.check(path)?;
    let welded = mesh.welded();
    welded.check(path)?;
    Ok(welded)
}

fn read_obj(path: &Path, bytes: &[u8]) -> Result<TriMesh, MeshError> {
    let opts = tobj::LoadOptions {
        triangulate: true,
        single_index: false,
        ignore_points: true,
        ignore_lines: true,
    };
    // materials are not needed: a missing .mtl file is no error
    let (models, _) =
        tobj::load_obj_buf(
            &mut BufReader::new(bytes),
            &opts,
            |_| Ok(Default::default()),
        )
        .map_err(|e| MeshError::invalid(path, format!("not a readable OBJ file: {e}")))?;
    let mut mesh = TriMesh::default();
    for m in &models {
        let base = mesh.vertices.len() as u32;
        let p = &m.mesh.positions;
        mesh.vertices.extend(
            p.chunks_exact(3)
                .map(|v| [f64::from(v[0]), f64::from(v[1]), f64::from(v[2])]),
        );
        let n = (p.len() / 3) as u32;
        for (k, t) in m.mesh.indices.chunks_exact(3).enumerate() {
            if let Some(&bad) = t.iter().find(|&&i| i >= n) {
                return Err(MeshError::invalid(
                    path,
                    format!(
                        "object {:?}, face {}: vertex index {} is past the {n} vertices",
                        m.name,
                        k + 1,
                        bad + 1
                    ),
                ));
            }
            mesh.triangles.push([base + t[0], base + t[1], base + t[2]]);
        }
    }
    Ok(mesh)
}

fn read_stl(path: &Path, bytes: &[u8]) -> Result<TriMesh, MeshError> {
    // a binary file's header gives its triangle count: refuse a huge one before reading it
    if !bytes.starts_with(b"solid") && bytes.len() >= 84 {
        let n = u32::from_le_bytes(bytes[80..84].try_into().expect("4 bytes")) as usize;
        if n > crate::MAX_TRIANGLES {
            return Err(MeshError::invalid(
                path,
                format!(
                    "its header gives {n} triangles, more than the {} a grasped object may \
                     have: simplify the mesh first (e.g. Blender's Decimate modifier)",
                    crate::MAX_TRIANGLES
                ),
            ));
        }
    }
    let stl = stl_io::read_stl(&mut std::io::Cursor::new(bytes))
        .map_err(|e| MeshError::invalid(path, format!("not a readable STL file: {e}")))?;
    let vertices = stl
        .vertices
        .iter()
        .map(|v| v.0.map(f64::from))
        .collect::<Vec<_>>();
    let triangles = stl
        .faces
        .iter()
        .map(|f| f.vertices.map(|i| i as u32))
        .collect();
    Ok(TriMesh {
        vertices,
        triangles,
    })
}

fn read_ply(path: &Path, bytes: &[u8]) -> Result<TriMesh, MeshError> {
    use ply_rs_bw::parser::Parser;
    use ply_rs_bw::ply::{DefaultElement, Property};
    let ply = Parser::<DefaultElement>::new()
        .read_ply(&mut BufReader::new(bytes))
        .map_err(|e| MeshError::invalid(path, format!("not a readable PLY file: {e}")))?;
    let scalar = |p: &Property| -> Option<f64> {
        Some(match *p {
            Property::Float(x) => f64::from(x),
            Property::Double(x) => x,
            Property::Char(x) => f64::from(x),
            Property::UChar(x) => f64::from(x),
            Property::Short(x) => f64::from(x),
            Property::UShort(x) => f64::from(x),
            Property::Int(x) => f64::from(x),
            Property::UInt(x) => f64::from(x),
            _ => return None,
        })
    };
    let list = |p: &Property| -> Option<Vec<i64>> {
        Some(match p {
            Property::ListChar(v) => v.iter().map(|&x| i64::from(x)).collect(),
            Property::ListUChar(v) => v.iter().map(|&x| i64::from(x)).collect(),
            Property::ListShort(v) => v.iter().map(|&x| i64::from(x)).collect(),
            Property::ListUShort(v) => v.iter().map(|&x| i64::from(x)).collect(),
            Property::ListInt(v) => v.iter().map(|&x| i64::from(x)).collect(),
            Property::ListUInt(v) => v.iter().map(|&x| i64::from(x)).collect(),
            _ => return None,
        })
    };
    let Some(verts) = ply.payload.get("vertex") else {
        return Err(MeshError::invalid(
            path,
            "the PLY file has no vertex element",
        ));
    };
    let mut mesh = TriMesh::default();
    for (k, v) in verts.iter().enumerate() {
        let mut p = [0.0; 3];
        for (i, axis) in ["x", "y", "z"].into_iter().enumerate() {
            p[i] = v.get(axis).and_then(scalar).ok_or_else(|| {
                MeshError::invalid(
                    path,
                    format!("vertex {}: no numeric {axis} property", k + 1),
                )
            })?;
        }
        mesh.vertices.push(p);
    }
    let n = mesh.vertices.len() as i64;
    for (k, f) in ply.payload.get("face").into_iter().flatten().enumerate() {
        let idx = f
            .get("vertex_indices")
            .or_else(|| f.get("vertex_index"))
            .and_then(list)
            .ok_or_else(|| {
                MeshError::invalid(
                    path,
                    format!("face {}: no vertex_indices list of integers", k + 1),
                )
            })?;
        if let Some(&bad) = idx.iter().find(|&&i| i < 0 || i >= n) {
            return Err(MeshError::invalid(
                path,
                format!("face {}: vertex index {bad} is outside 0..{n}", k + 1),
            ));
        }
        // a fan: exact for the convex polygons PLY faces are
        for j in 1..idx.len().saturating_sub(1) {
            mesh.triangles
                .push([idx[0] as u32, idx[j] as u32, idx[j + 1] as u32]);
        }
    }
    Ok(mesh)
}

fn read_gltf(path: &Path, bytes: &[u8]) -> Result<TriMesh, MeshError> {
    use base64::Engine;
    let bad = |m: String| MeshError::invalid(path, m);
    let doc =
        gltf::Gltf::from_slice(bytes).map_err(|e| bad(format!("not a readable glTF file: {e}")))?;
    let mut buffers = Vec::new();
    for b in doc.buffers() {
        let data = match b.source() {
            gltf::buffer::Source::Bin => doc
                .blob
                .clone()
                .ok_or_else(|| bad("buffer 0 is the binary chunk, but the file has none".into()))?,
            gltf::buffer::Source::Uri(uri) => {
                if let Some(rest) = uri.strip_prefix("data:") {
                    let b64 = rest.split_once(";base64,").map(|(_, d)| d).ok_or_else(|| {
                        bad(format!(
                            "buffer {}: a data: URI that is not base64",
                            b.index()
                        ))
                    })?;
                    base64::engine::general_purpose::STANDARD
                        .decode(b64)
                        .map_err(|e| bad(format!("buffer {}: bad base64: {e}", b.index())))?
                } else {
                    let file = path.parent().unwrap_or(Path::new(".")).join(uri);
                    std::fs::read(&file).map_err(|e| {
                        bad(format!(
                            "buffer {}: cannot read {}: {e}",
                            b.index(),
                            file.display()
                        ))
                    })?
                }
            }
        };
        if data.len() < b.length() {
            return Err(bad(format!(
                "buffer {} holds {} bytes, {} declared",
                b.index(),
                data.len(),
                b.length()
            )));
        }
        buffers.push(data);
    }
    let mut mesh = TriMesh::default();
    let scene = doc
        .default_scene()
        .or_else(|| doc.scenes().next())
        .ok_or_else(|| bad("the glTF file has no scene".into()))?;
    let mut stack: Vec<(gltf::Node, Matrix4<f64>)> =
        scene.nodes().map(|n| (n, Matrix4::identity())).collect();
    while let Some((node, parent)) = stack.pop() {
        let local = Matrix4::from(node.transform().matrix()).cast::<f64>();
        let world = parent * local;
        if let Some(m) = node.mesh() {
            for (k, prim) in m.primitives().enumerate() {
                if prim.mode() != gltf::mesh::Mode::Triangles {
                    continue;
                }
                let reader = prim.reader(|b| buffers.get(b.index()).map(Vec::as_slice));
                let Some(pos) = reader.read_positions() else {
                    return Err(bad(format!(
                        "mesh {:?}, primitive {k}: no POSITION attribute",
                        m.name().unwrap_or("")
                    )));
                };
                let base = mesh.vertices.len() as u32;
                mesh.vertices.extend(pos.map(|p| {
                    let q = world.transform_point(&Point3::from(p.map(f64::from)));
                    [q.x, q.y, q.z]
                }));
                let n = mesh.vertices.len() as u32 - base;
                let idx: Vec<u32> = match reader.read_indices() {
                    Some(i) => i.into_u32().collect(),
                    None => (0..n).collect(),
                };
                if let Some(&i) = idx.iter().find(|&&i| i >= n) {
                    return Err(bad(format!(
                        "mesh {:?}, primitive {k}: index {i} is past its {n} vertices",
                        m.name().unwrap_or("")
                    )));
                }
                // a mirroring transform turns the winding inside out
                let mirrored = world.fixed_view::<3, 3>(0, 0).determinant() < 0.0;
                for t in idx.chunks_exact(3) {
                    let t = [base + t[0], base + t[1], base + t[2]];
                    mesh.triangles
                        .push(if mirrored { [t[0], t[2], t[1]] } else { t });
                }
            }
        }
        stack.extend(node.children().map(|c| (c, world)));
    }
    Ok(mesh)
}
