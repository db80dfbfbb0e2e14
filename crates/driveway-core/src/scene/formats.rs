//! Meshes from CAD exports besides OBJ: STL (binary or ASCII) and glTF 2.0 (`.gltf` with its
//! `.bin` files, or `.glb`), read into the same named objects an OBJ gives; and the up axis
//! and unit a layout object reads its mesh in.

use super::*;
use glam::Mat4;

/// The axis a mesh file calls up. Z-up exports map (x, y, z) to (x, z, −y), as Y-up
/// exporters do.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum MeshUp {
    #[default]
    Y,
    Z,
}

/// The length unit of a mesh file's coordinates.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum MeshUnit {
    #[default]
    M,
    Mm,
    Cm,
    In,
    Ft,
}

impl MeshUnit {
    pub const ALL: [MeshUnit; 5] = [
        MeshUnit::M,
        MeshUnit::Mm,
        MeshUnit::Cm,
        MeshUnit::In,
        MeshUnit::Ft,
    ];

    /// Metres per unit.
    pub fn metres(self) -> f64 {
        match self {
            MeshUnit::M => 1.0,
            MeshUnit::Mm => 0.001,
            MeshUnit::Cm => 0.01,
            MeshUnit::In => 0.0254,
            MeshUnit::Ft => 0.3048,
        }
    }

    pub fn name(self) -> &'static str {
        match self {
            MeshUnit::M => "m",
            MeshUnit::Mm => "mm",
            MeshUnit::Cm => "cm",
            MeshUnit::In => "in",
            MeshUnit::Ft => "ft",
        }
    }
}

/// How a layout object reads its mesh's coordinates: scaled to metres, then turned Y-up.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Hash)]
pub struct MeshFrame {
    pub up: MeshUp,
    pub unit: MeshUnit,
}

impl MeshFrame {
    pub fn is_identity(&self) -> bool {
        *self == MeshFrame::default()
    }

    /// A mesh point in metres, Y up.
    pub fn apply(&self, p: DVec3) -> DVec3 {
        let p = p * self.unit.metres();
        match self.up {
            MeshUp::Y => p,
            MeshUp::Z => DVec3::new(p.x, p.z, -p.y),
        }
    }

    pub fn apply_f32(&self, p: Vec3) -> Vec3 {
        self.apply(p.as_dvec3()).as_vec3()
    }
}

/// Largest STL or glTF file we read (bytes), as for OBJ.
const MAX_BYTES: u64 = MAX_OBJ_BYTES;

/// Reads an STL file, binary or ASCII, as one object named after the file.
pub(super) fn load_stl(path: &Path) -> Result<ObjMesh> {
    let bytes = crate::io::read_input(path, "an STL file", MAX_BYTES)?;
    parse_stl(&bytes, path)
}

/// Parses STL bytes; `path` names the object and the messages.
pub fn parse_stl(bytes: &[u8], path: &Path) -> Result<ObjMesh> {
    let bad = |what: String| InputError::file(path, None, what);
    if bytes.is_empty() {
        return Err(bad("empty file: no triangles".into()));
    }
    let ascii = bytes.starts_with(b"solid ");
    // A binary file's size follows from its triangle count; checked first, so a forged
    // count cannot ask for memory the file does not hold.
    let binary = bytes.len() >= 84 && {
        let n = u32::from_le_bytes([bytes[80], bytes[81], bytes[82], bytes[83]]) as u64;
        84 + 50 * n == bytes.len() as u64
    };
    if !ascii && !binary {
        return Err(bad(format!(
            "not an STL file: neither ASCII (starting \"solid \") nor binary ({} bytes do not \
             match the triangle count in the header)",
            bytes.len()
        )));
    }
    // A binary file whose 80-byte header (free text) starts with "solid " would be taken
    // for ASCII: its header is blanked, which a binary reader ignores anyway.
    let blanked;
    let bytes = if binary && ascii {
        let mut b = bytes.to_vec();
        b[..6].copy_from_slice(b"binary");
        blanked = b;
        &blanked[..]
    } else {
        bytes
    };
    let mut cursor = std::io::Cursor::new(bytes);
    let triangles: std::result::Result<Vec<stl_io::Triangle>, _> =
        stl_io::create_stl_reader(&mut cursor).and_then(|r| r.collect());
    let triangles = triangles.map_err(|e| bad(format!("not a readable STL file: {e}")))?;
    let mut seen = std::collections::HashSet::with_capacity(triangles.len());
    let mut tris = Vec::with_capacity(triangles.len());
    let mut repeated = 0;
    for t in triangles {
        let t = t.vertices.map(|v| Vec3::new(v[0], v[1], v[2]));
        if seen.insert(face_key(&t)) {
            tris.push(t);
        } else {
            repeated += 1;
        }
    }
    if tris.is_empty() {
        return Err(bad("no triangles in the STL file".into()));
    }
    let name = path
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_else(|| "stl".into());
    Ok(ObjMesh {
        objects: vec![(name, tris)],
        repeated,
        facets: Default::default(),
    })
}

/// Reads a glTF 2.0 file (`.gltf` with its buffers beside it, or `.glb`).
pub(super) fn load_gltf(path: &Path) -> Result<ObjMesh> {
    let bytes = crate::io::read_input(path, "a glTF file", MAX_BYTES)?;
    parse_gltf(&bytes, path)
}

thread_local! {
    /// Set while a glTF is parsed: a panic there is the parser's, caught and reported.
    static QUIET: std::cell::Cell<bool> = const { std::cell::Cell::new(false) };
}

/// Parses glTF bytes: the triangles of every mesh the default scene's nodes hold, with the
/// nodes' transforms, one object per node (its name kept). External buffers are read from
/// `path`'s folder.
pub fn parse_gltf(bytes: &[u8], path: &Path) -> Result<ObjMesh> {
    // The gltf crate's validation indexes some arrays unchecked (found by the fuzz test):
    // such a file is malformed, and says so instead of taking the program down.
    static HOOK: std::sync::Once = std::sync::Once::new();
    HOOK.call_once(|| {
        let previous = std::panic::take_hook();
        std::panic::set_hook(Box::new(move |info| {
            if !QUIET.with(|q| q.get()) {
                previous(info);
            }
        }));
    });
    QUIET.with(|q| q.set(true));
    let r = std::panic::catch_unwind(|| parse_gltf_checked(bytes, path));
    QUIET.with(|q| q.set(false));
    r.unwrap_or_else(|_| {
        Err(InputError::file(
            path,
            None,
            "not a valid glTF: it refers to parts it does not hold",
        ))
    })
}

fn parse_gltf_checked(bytes: &[u8], path: &Path) -> Result<ObjMesh> {
    let bad = |what: String| InputError::file(path, None, what);
    if bytes.is_empty() {
        return Err(bad("empty file: no triangles".into()));
    }
    let gltf = gltf::Gltf::from_slice(bytes).map_err(|e| bad(format!("not a valid glTF: {e}")))?;
    let dir = path.parent().unwrap_or(Path::new("."));
    let mut buffers: Vec<Vec<u8>> = Vec::new();
    for b in gltf.document.buffers() {
        let data = match b.source() {
            gltf::buffer::Source::Bin => gltf.blob.clone().ok_or_else(|| {
                bad("buffer refers to the GLB binary chunk, which is missing".into())
            })?,
            gltf::buffer::Source::Uri(uri) if uri.starts_with("data:") => {
                return Err(bad(format!(
                    "buffer {}: embedded data URIs are not read; export the buffers as a \
                     separate .bin or as .glb",
                    b.index()
                )));
            }
            gltf::buffer::Source::Uri(uri) => {
                let file = dir.join(uri);
                crate::io::read_input(&file, "a glTF buffer", MAX_BYTES)?
            }
        };
        if data.len() < b.length() {
            return Err(bad(format!(
                "buffer {} holds {} bytes where the file says {}",
                b.index(),
                data.len(),
                b.length()
            )));
        }
        buffers.push(data);
    }
    // The reader indexes the buffers by the accessors' offsets; a file whose views lie past
    // its buffers is refused rather than read out of bounds.
    for v in gltf.document.views() {
        let end = v.offset() as u64 + v.length() as u64;
        if end > v.buffer().length() as u64 {
            return Err(bad(format!(
                "buffer view {} lies past its buffer",
                v.index()
            )));
        }
    }
    for a in gltf.document.accessors() {
        if let Some(v) = a.view() {
            let stride = v.stride().unwrap_or(a.size()) as u64;
            let need =
                a.offset() as u64 + stride * (a.count() as u64).saturating_sub(1) + a.size() as u64;
            if a.count() > 0 && need > v.length() as u64 {
                return Err(bad(format!(
                    "accessor {} reads past its buffer view",
                    a.index()
                )));
            }
        }
    }
    let roots: Vec<gltf::Node> = match gltf
        .document
        .default_scene()
        .or_else(|| gltf.document.scenes().next())
    {
        Some(s) => s.nodes().collect(),
        None => gltf.document.nodes().collect(),
    };
    let mut mesh = ObjMesh::default();
    let mut stack: Vec<(gltf::Node, Mat4, u32)> =
        roots.into_iter().map(|n| (n, Mat4::IDENTITY, 0)).collect();
    while let Some((node, parent, depth)) = stack.pop() {
        if depth > 64 {
            return Err(bad("the node tree is deeper than 64 levels".into()));
        }
        let m = parent * Mat4::from_cols_array_2d(&node.transform().matrix());
        if let Some(me) = node.mesh() {
            let mut tris = Vec::new();
            let mut seen = std::collections::HashSet::new();
            for prim in me.primitives() {
                if prim.mode() != gltf::mesh::Mode::Triangles {
                    continue;
                }
                let reader = prim.reader(|b| buffers.get(b.index()).map(|d| &d[..]));
                let Some(positions) = reader.read_positions() else {
                    continue;
                };
                let pos: Vec<Vec3> = positions
                    .map(|p| m.transform_point3(Vec3::from(p)))
                    .collect();
                let idx: Vec<u32> = match reader.read_indices() {
                    Some(i) => i.into_u32().collect(),
                    None => (0..pos.len() as u32).collect(),
                };
                for f in idx.chunks_exact(3) {
                    let Some(t) = f
                        .iter()
                        .map(|&i| pos.get(i as usize).copied())
                        .collect::<Option<Vec<Vec3>>>()
                    else {
                        return Err(bad(format!(
                            "mesh '{}': an index points past its vertices",
                            me.name().unwrap_or("?")
                        )));
                    };
                    let t = [t[0], t[1], t[2]];
                    if seen.insert(face_key(&t)) {
                        tris.push(t);
                    } else {
                        mesh.repeated += 1;
                    }
                }
            }
            if !tris.is_empty() {
                let name = node
                    .name()
                    .or(me.name())
                    .map(str::to_string)
                    .unwrap_or_else(|| format!("node_{}", node.index()));
                mesh.objects.push((name, tris));
            }
        }
        for c in node.children() {
            stack.push((c, m, depth + 1));
        }
    }
    if mesh.objects.is_empty() {
        return Err(bad("no triangles in the glTF scene".into()));
    }
    Ok(mesh)
}
