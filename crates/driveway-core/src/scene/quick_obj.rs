//! The OBJ files CAD tools and our own generator write, read in parallel stretches without a
//! line buffer per line: vertices, faces (`v`, `v/vt`, `v//vn`, `v/vt/vn`, negative indices,
//! polygons as fans), objects and groups, comments, normals, texture coordinates and the
//! statements that do not shape a mesh. It yields exactly what `tobj` (triangulating,
//! ignoring points and lines, no material file) yields; a line outside that subset, or any
//! error, returns `None`, and `tobj` reads the file instead and names the line at fault.

use super::Triangle;
use glam::Vec3;

/// One model as `tobj` ends it: its name and its triangles in face order.
pub(super) type Model = (String, Vec<Triangle>);

/// The name `tobj` gives a model without one.
pub(super) const UNNAMED: &str = "unnamed_object";

/// A face corner as written: position, texture and normal numbers (0: absent). 32 bits
/// each (a larger number is out of range in any file we read, and goes to `tobj`): a
/// stretch holds every corner of its faces until the faces are resolved.
type Corner = [i32; 3];

/// Index `x` as written among `n` defined so far (negative: counted back), if in range.
fn resolve(x: i32, n: u64) -> Option<u32> {
    let x = x as i64;
    let i = if x < 0 { n as i64 + x } else { x - 1 };
    (0..n as i64).contains(&i).then_some(i as u32)
}

/// A face corner token (`v`, `v/vt`, `v//vn`, `v/vt/vn`) as written.
fn corner(token: &str) -> Option<Corner> {
    let mut c = [0i32; 3];
    for (k, part) in token.split('/').enumerate() {
        match (k, part) {
            (3.., _) => return None,
            (1 | 2, "") => {}
            (_, s) => c[k] = s.parse().ok().filter(|&x| x != 0)?,
        }
    }
    Some(c)
}

/// Whether the rest of a `vt` / `vn` line starts with `n` numbers (what `tobj` reads).
fn numbers(words: &mut std::str::SplitWhitespace, n: usize) -> bool {
    (0..n).all(|_| words.next().is_some_and(|w| w.parse::<f32>().is_ok()))
}

/// What a stretch of lines holds, read without knowing what came before it.
#[derive(Default)]
struct Chunk<'a> {
    pos: Vec<Vec3>,
    corners: Vec<Corner>,
    /// Faces and object names in order: a face's corners and how many positions, texture
    /// coordinates and normals this chunk defined before it.
    items: Vec<Item<'a>>,
    texcoords: usize,
    normals: usize,
}

enum Item<'a> {
    /// Corners `start..end` of the chunk's.
    Face {
        start: u32,
        end: u32,
        before: [u32; 3],
    },
    Name(&'a str),
}

fn read_chunk(text: &str) -> Option<Chunk<'_>> {
    let mut c = Chunk::default();
    for line in text.lines() {
        let mut words = line.split_whitespace();
        match words.next() {
            None => {}
            Some("v") => {
                let mut xyz = [0f32; 3];
                for v in &mut xyz {
                    *v = words.next()?.parse().ok()?;
                }
                // A w or a colour: left to tobj.
                if words.next().is_some() {
                    return None;
                }
                c.pos.push(Vec3::from_array(xyz));
            }
            Some("vt") => {
                if !numbers(&mut words, 2) {
                    return None;
                }
                c.texcoords += 1;
            }
            Some("vn") => {
                if !numbers(&mut words, 3) {
                    return None;
                }
                c.normals += 1;
            }
            Some("f") => {
                let first = c.corners.len();
                for w in words {
                    c.corners.push(corner(w)?);
                }
                // Points and lines: left to tobj (they still open a model there).
                if c.corners.len() - first < 3 {
                    return None;
                }
                let n = |x: usize| u32::try_from(x).ok();
                c.items.push(Item::Face {
                    start: n(first)?,
                    end: n(c.corners.len())?,
                    before: [n(c.pos.len())?, n(c.texcoords)?, n(c.normals)?],
                });
            }
            Some("o") | Some("g") => {
                // tobj takes the name after the line's first character.
                if !(line.starts_with('o') || line.starts_with('g')) {
                    return None;
                }
                c.items.push(Item::Name(line[1..].trim()));
            }
            // No material is ever loaded, so a material never splits a model; tobj refuses
            // an empty name.
            Some("usemtl") if line.split_once(' ').unwrap_or_default().1.trim().is_empty() => {
                return None;
            }
            Some("l") => return None,
            // Comments, mtllib, smoothing groups and statements tobj skips.
            Some(_) => {}
        }
    }
    Some(c)
}

/// The text cut into about `n` stretches of whole lines.
fn stretches(text: &str, n: usize) -> Vec<&str> {
    let bytes = text.as_bytes();
    let size = text.len().div_ceil(n.max(1)).max(1);
    let mut out = Vec::with_capacity(n);
    let mut start = 0;
    while start < text.len() {
        let mut end = (start + size).min(text.len());
        while end < text.len() && bytes[end - 1] != b'\n' {
            end += 1;
        }
        out.push(&text[start..end]);
        start = end;
    }
    out
}

/// Stretches smaller than this are not worth a thread.
const STRETCH_BYTES: usize = 1 << 20;

/// The models of OBJ text, or `None` to leave the file to `tobj`. Stretches of lines are
/// read in parallel (the numbers are the work); faces are resolved and models cut in order.
pub(super) fn read(text: &str) -> Option<Vec<Model>> {
    use rayon::prelude::*;
    let n = (text.len() / STRETCH_BYTES).clamp(1, 4 * rayon::current_num_threads());
    read_in(text, n, |parts| {
        parts.par_iter().map(|t| read_chunk(t)).collect()
    })
}

fn read_in<'a>(
    text: &'a str,
    n: usize,
    each: impl FnOnce(&[&'a str]) -> Vec<Option<Chunk<'a>>>,
) -> Option<Vec<Model>> {
    let chunks: Vec<Chunk> = each(&stretches(text, n))
        .into_iter()
        .collect::<Option<_>>()?;
    let mut pos: Vec<Vec3> = Vec::with_capacity(chunks.iter().map(|c| c.pos.len()).sum());
    let (mut texcoords, mut normals) = (0u64, 0u64);
    let mut models: Vec<Model> = Vec::new();
    let mut name = UNNAMED.to_string();
    // The current model's triangles as position indices, looked up when it ends.
    let mut faces: Vec<[u32; 3]> = Vec::new();
    let end = |name: String, faces: &[[u32; 3]], pos: &[Vec3]| -> Model {
        let tris = faces.iter().map(|f| f.map(|i| pos[i as usize])).collect();
        (name, tris)
    };
    // Each chunk is dropped once resolved, so its corners are not all held to the end.
    for c in chunks {
        // A face names only what is defined before it: the chunk's positions can join now.
        let base = [pos.len() as u64, texcoords, normals];
        pos.extend_from_slice(&c.pos);
        texcoords += c.texcoords as u64;
        normals += c.normals as u64;
        for item in &c.items {
            match *item {
                Item::Face {
                    start,
                    end: stop,
                    before,
                } => {
                    let n = [0, 1, 2].map(|k| base[k] + before[k] as u64);
                    let mut v = [0u32; 3];
                    for (k, cr) in c.corners[start as usize..stop as usize].iter().enumerate() {
                        for m in 1..3 {
                            if cr[m] != 0 {
                                resolve(cr[m], n[m])?;
                            }
                        }
                        let p = resolve(cr[0], n[0])?;
                        match k {
                            0 | 1 => v[k] = p,
                            _ => {
                                v[2] = p;
                                faces.push(v);
                                v[1] = p;
                            }
                        }
                    }
                }
                Item::Name(s) => {
                    if !faces.is_empty() {
                        models.push(end(std::mem::take(&mut name), &faces, &pos));
                        faces.clear();
                    }
                    name = if s.is_empty() { UNNAMED } else { s }.to_string();
                }
            }
        }
    }
    models.push(end(name, &faces, &pos));
    Some(models)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::ObjMesh;
    use proptest::prelude::*;
    use std::path::Path;

    /// `read` with the text cut into `n` stretches, read one after another.
    fn read_cut(text: &str, n: usize) -> Option<Vec<Model>> {
        read_in(text, n, |parts| {
            parts.iter().map(|t| read_chunk(t)).collect()
        })
    }

    /// What tobj reads, as models; `None` where it refuses the text.
    fn by_tobj(text: &str) -> Option<Vec<Model>> {
        ObjMesh::read_with_tobj(text.as_bytes(), Path::new("t.obj")).ok()
    }

    #[test]
    fn the_forms_cad_tools_write_read_as_tobj_reads_them() {
        let cases = [
            // Triangles, a quad and a pentagon (fans), one object.
            "v 0 0 0\nv 1 0 0\nv 1 0 1\nv 0 0 1\nv 0.5 0 1.5\nf 1 2 3\nf 1 2 3 4\nf 1 2 3 4 5\n",
            // Negative indices, v//vn and v/vt/vn, CRLF, comments and smoothing groups.
            "# cad\r\nv 0 0 0\r\nv 1 0 0\r\nv 1 1 0\r\nvn 0 0 1\r\nvt 0 0\r\ns 1\r\nf -3//1 -2//1 -1//1\r\nf 1/1/1 2/1/1 3/1/1\r\n",
            // Objects and groups, an empty group, a nameless one, usemtl and mtllib.
            "mtllib a.mtl\no first\nv 0 0 0\nv 1 0 0\nv 0 0 1\nf 1 2 3\ng\ng empty\no  second one \nusemtl steel\nv 0 1 0\nf 1 2 4\n",
            // A name only at the end: a last model without faces.
            "v 0 0 0\nv 1 0 0\nv 0 0 1\nf 1 2 3\no tail\n",
            // Exponents, signs and no newline at the end.
            "v 1e-3 -2.5E+1 +3\nv 0 0 0\nv 1 1 1\nf 3 2 1",
        ];
        for text in cases {
            let quick = read(text);
            assert!(quick.is_some(), "{text:?}");
            assert_eq!(quick, by_tobj(text), "{text:?}");
            for n in 2..6 {
                assert_eq!(read_cut(text, n), quick, "{text:?} in {n}");
            }
        }
    }

    #[test]
    fn what_it_does_not_read_is_left_to_tobj() {
        for text in [
            "v 0 0 0 2\nv 1 0 0\nv 0 0 1\nf 1 2 3\n",       // w
            "v 0 0 0 1 0 0\nv 1 0 0\nv 0 0 1\nf 1 2 3\n",   // colour
            "v 0 0 0\nv 1 0 0\nl 1 2\n",                    // line
            "v 0 0 0\nv 1 0 0\nf 1 2\n",                    // a face of two corners
            "f 1 2 3\nv 0 0 0\nv 1 0 0\nv 0 0 1\n",         // faces before their vertices
            "v 0 0 0\nv 1 0 0\nv 0 0 1\nf 1 2 4\n",         // out of range
            "v 0 0 0\nv 1 0 0\nv 0 0 1\nf 1/2 2/2 3/2\n",   // no such texture coordinate
            "v 0 0 x\n",                                    // not a number
            "v 0 0 0\nv 1 0 0\nv 0 0 1\nusemtl\nf 1 2 3\n", // usemtl without a name
            "  o indented\nv 0 0 0\nv 1 0 0\nv 0 0 1\nf 1 2 3\n",
            "v 0 0 0\nv 1 0 0\nv 0 0 1\nf 1 2 3000000000\n", // beyond 32 bits
            "v 0 0 0\nv 1 0 0\nv 0 0 1\nf 1 2 -3000000000\n",
        ] {
            assert_eq!(read(text), None, "{text:?}");
            assert_eq!(read_cut(text, 3), None, "{text:?}");
        }
    }

    proptest! {
        /// Random files of the subset: the same models as tobj, name for name and
        /// triangle for triangle.
        #[test]
        fn random_files_read_as_tobj_reads_them(
            lines in proptest::collection::vec((0u8..8, -3i32..6, proptest::collection::vec(-4i32..8, 3..6)), 1..40),
        ) {
            let mut text = String::new();
            let mut verts = 0i32;
            for (kind, a, idx) in lines {
                match kind {
                    0..=2 => {
                        text += &format!("v {a} {}.5 -{a}e-1\n", a * 3);
                        verts += 1;
                    }
                    3 | 4 if verts > 0 => {
                        // Indices in range, positive or negative.
                        let f: Vec<String> = idx
                            .iter()
                            .map(|&i| {
                                let k = i.rem_euclid(verts);
                                if i < 0 { format!("{}", k - verts) } else { format!("{}", k + 1) }
                            })
                            .collect();
                        text += &format!("f {}\n", f.join(" "));
                    }
                    5 => text += &format!("o part{a}\n"),
                    6 => text += "g\n",
                    _ => text += "# note\n\n",
                }
            }
            let tobj = by_tobj(&text);
            prop_assert_eq!(read(&text), tobj.clone(), "{}", text);
            for n in [2, 3, 7] {
                prop_assert_eq!(read_cut(&text, n), tobj.clone(), "{} in {}", text, n);
            }
        }
    }
}
