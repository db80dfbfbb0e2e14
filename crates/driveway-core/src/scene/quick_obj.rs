//! The OBJ files CAD tools and our own generator write, read in one pass without a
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
const UNNAMED: &str = "unnamed_object";

/// A face corner's position index (0-based), `None` where `tobj` would refuse it or where
/// this reader leaves it to `tobj` (a texture or normal index not yet defined).
fn corner(token: &str, positions: usize, texcoords: usize, normals: usize) -> Option<usize> {
    let mut parts = token.split('/');
    let resolve = |s: &str, n: usize| -> Option<usize> {
        let x: isize = s.parse().ok()?;
        let i = if x < 0 { n as isize + x } else { x - 1 };
        (0..n as isize).contains(&i).then_some(i as usize)
    };
    let v = resolve(parts.next()?, positions)?;
    for n in [texcoords, normals] {
        match parts.next() {
            None => break,
            Some("") => {}
            Some(s) => {
                resolve(s, n)?;
            }
        }
    }
    parts.next().is_none().then_some(v)
}

/// Whether the rest of a `vt` / `vn` line starts with `n` numbers (what `tobj` reads).
fn numbers(words: &mut std::str::SplitWhitespace, n: usize) -> bool {
    (0..n).all(|_| words.next().is_some_and(|w| w.parse::<f32>().is_ok()))
}

/// The models of OBJ text, or `None` to leave the file to `tobj`.
pub(super) fn read(text: &str) -> Option<Vec<Model>> {
    let mut pos: Vec<Vec3> = Vec::new();
    let (mut texcoords, mut normals) = (0usize, 0usize);
    let mut models: Vec<Model> = Vec::new();
    let mut name = UNNAMED.to_string();
    // The current model's triangles as position indices; faces may name positions defined
    // later in the model, so they are looked up when it ends.
    let mut faces: Vec<[u32; 3]> = Vec::new();
    let end = |name: String, faces: &[[u32; 3]], pos: &[Vec3]| -> Option<Model> {
        let tris = faces
            .iter()
            .map(|f| {
                let p = |i: u32| pos.get(i as usize).copied();
                Some([p(f[0])?, p(f[1])?, p(f[2])?])
            })
            .collect::<Option<Vec<Triangle>>>()?;
        Some((name, tris))
    };
    for line in text.lines() {
        let mut words = line.split_whitespace();
        match words.next() {
            None => {}
            Some("v") => {
                let mut xyz = [0f32; 3];
                for c in &mut xyz {
                    *c = words.next()?.parse().ok()?;
                }
                // A w or a colour: left to tobj.
                if words.next().is_some() {
                    return None;
                }
                pos.push(Vec3::from_array(xyz));
            }
            Some("vt") => {
                if !numbers(&mut words, 2) {
                    return None;
                }
                texcoords += 1;
            }
            Some("vn") => {
                if !numbers(&mut words, 3) {
                    return None;
                }
                normals += 1;
            }
            Some("f") => {
                let mut corners = [0u32; 3];
                let mut n = 0usize;
                for w in words {
                    let c = corner(w, pos.len(), texcoords, normals)? as u32;
                    match n {
                        0 | 1 => corners[n] = c,
                        _ => {
                            corners[2] = c;
                            faces.push(corners);
                            corners[1] = c;
                        }
                    }
                    n += 1;
                }
                // Points and lines: left to tobj (they still open a model there).
                if n < 3 {
                    return None;
                }
            }
            Some("o") | Some("g") => {
                // tobj takes the name after the line's first character.
                if !(line.starts_with('o') || line.starts_with('g')) {
                    return None;
                }
                if !faces.is_empty() {
                    models.push(end(std::mem::take(&mut name), &faces, &pos)?);
                    faces.clear();
                }
                name = line[1..].trim().to_string();
                if name.is_empty() {
                    name = UNNAMED.to_string();
                }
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
    models.push(end(name, &faces, &pos)?);
    Some(models)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::ObjMesh;
    use proptest::prelude::*;
    use std::path::Path;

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
        ] {
            assert_eq!(read(text), None, "{text:?}");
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
            prop_assert_eq!(read(&text), by_tobj(&text), "{}", text);
        }
    }
}
