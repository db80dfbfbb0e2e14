//! STL and glTF meshes, and the up axis and unit a layout reads a mesh in. The files are
//! written here byte by byte from their specifications, not by the code that reads them.

use crate::common::*;
use driveway_core::scene::formats::{parse_gltf, parse_stl};
use driveway_core::scene::{Layout, ObjMesh, Scene};
use glam::{DVec3, Vec3};
use proptest::prelude::*;
use std::path::Path;

/// A 2 x 1 floor quad (two triangles) in the x-z plane, in millimetres and Z-up: x along x,
/// depth along +y, height z = 0.
fn quad_mm_zup() -> Vec<[[f32; 3]; 3]> {
    vec![
        [[0.0, 0.0, 0.0], [2000.0, 0.0, 0.0], [2000.0, 1000.0, 0.0]],
        [[0.0, 0.0, 0.0], [2000.0, 1000.0, 0.0], [0.0, 1000.0, 0.0]],
    ]
}

fn binary_stl(tris: &[[[f32; 3]; 3]], header: &[u8]) -> Vec<u8> {
    let mut b = vec![0u8; 80];
    b[..header.len()].copy_from_slice(header);
    b.extend((tris.len() as u32).to_le_bytes());
    for t in tris {
        b.extend([0f32; 3].iter().flat_map(|f| f.to_le_bytes()));
        for v in t {
            b.extend(v.iter().flat_map(|f| f.to_le_bytes()));
        }
        b.extend([0u8; 2]);
    }
    b
}

fn ascii_stl(tris: &[[[f32; 3]; 3]]) -> String {
    let mut s = String::from("solid part\n");
    for t in tris {
        s += "facet normal 0 0 1\n outer loop\n";
        for v in t {
            s += &format!("  vertex {} {} {}\n", v[0], v[1], v[2]);
        }
        s += " endloop\nendfacet\n";
    }
    s + "endsolid part\n"
}

/// A glTF with one mesh (the quad, in metres, Y-up: x, 0, z) under a node moved by +10 x
/// and a child node of it turned 90° about Y; `glb` packs it into one binary file.
fn gltf_files(dir: &Path, glb: bool) -> std::path::PathBuf {
    let pos: [[f32; 3]; 4] = [
        [0.0, 0.0, 0.0],
        [2.0, 0.0, 0.0],
        [2.0, 0.0, 1.0],
        [0.0, 0.0, 1.0],
    ];
    let idx: [u16; 6] = [0, 1, 2, 0, 2, 3];
    let mut bin: Vec<u8> = pos.iter().flatten().flat_map(|f| f.to_le_bytes()).collect();
    bin.extend(idx.iter().flat_map(|i| i.to_le_bytes()));
    while !bin.len().is_multiple_of(4) {
        bin.push(0);
    }
    let uri = if glb {
        String::new()
    } else {
        "\"uri\": \"quad.bin\", ".into()
    };
    // Rotation by 90° about +Y as a unit quaternion (x, y, z, w).
    let h = std::f32::consts::FRAC_1_SQRT_2;
    let json = format!(
        r#"{{"asset": {{"version": "2.0"}}, "scene": 0, "scenes": [{{"nodes": [0]}}],
  "nodes": [{{"name": "hall_floor", "mesh": 0, "translation": [10, 0, 0], "children": [1]}},
            {{"name": "turned", "mesh": 0, "rotation": [0, {h}, 0, {h}]}}],
  "meshes": [{{"name": "quad", "primitives": [{{"attributes": {{"POSITION": 0}}, "indices": 1}}]}}],
  "buffers": [{{{uri}"byteLength": {len}}}],
  "bufferViews": [{{"buffer": 0, "byteOffset": 0, "byteLength": 48}},
                  {{"buffer": 0, "byteOffset": 48, "byteLength": 12}}],
  "accessors": [{{"bufferView": 0, "componentType": 5126, "count": 4, "type": "VEC3",
                  "min": [0, 0, 0], "max": [2, 0, 1]}},
                {{"bufferView": 1, "componentType": 5123, "count": 6, "type": "SCALAR"}}]}}"#,
        len = bin.len()
    );
    if !glb {
        write(dir, "quad.bin", &bin);
        return write(dir, "hall.gltf", json);
    }
    let mut j = json.into_bytes();
    while !j.len().is_multiple_of(4) {
        j.push(b' ');
    }
    let mut out = Vec::new();
    out.extend(b"glTF");
    out.extend(2u32.to_le_bytes());
    out.extend((12 + 8 + j.len() as u32 + 8 + bin.len() as u32).to_le_bytes());
    out.extend((j.len() as u32).to_le_bytes());
    out.extend(b"JSON");
    out.extend(&j);
    out.extend((bin.len() as u32).to_le_bytes());
    out.extend(b"BIN\0");
    out.extend(&bin);
    write(dir, "hall.glb", out)
}

fn bounds(tris: &[[DVec3; 3]]) -> (DVec3, DVec3) {
    tris.iter().flatten().fold(
        (DVec3::splat(f64::INFINITY), DVec3::splat(f64::NEG_INFINITY)),
        |(lo, hi), p| (lo.min(*p), hi.max(*p)),
    )
}

#[test]
fn binary_and_ascii_stl_give_the_same_triangles_and_a_solid_header_stays_binary() {
    let dir = scratch("formats-stl");
    let tris = quad_mm_zup();
    let a = ObjMesh::load(&write(&dir, "part.stl", binary_stl(&tris, b"exported"))).unwrap();
    let b = ObjMesh::load(&write(&dir, "part_ascii.stl", ascii_stl(&tris))).unwrap();
    // Many CAD tools write "solid <name>" into a binary header.
    let c = ObjMesh::load(&write(&dir, "solid.STL", binary_stl(&tris, b"solid part"))).unwrap();
    for m in [&a, &b, &c] {
        assert_eq!(m.objects.len(), 1);
        assert_eq!(m.objects[0].1.len(), 2);
        assert_eq!(m.objects[0].1[0][2], Vec3::new(2000.0, 1000.0, 0.0));
    }
    assert_eq!(a.objects[0].0, "part");
}

#[test]
fn a_layout_reads_a_z_up_millimetre_stl_in_metres_with_y_up() {
    let dir = scratch("formats-frame");
    write(&dir, "hall.stl", binary_stl(&quad_mm_zup(), b""));
    let text = "[[object]]\nname = \"hall\"\nmesh = \"hall.stl\"\nrole = \"floor\"\n\
                up = \"z\"\nunit = \"mm\"\nposition = [1.0, 0.5, 0.0]\n";
    let layout = Layout::load(&write(&dir, "plant.toml", text)).unwrap();
    let scene = layout.to_scene().unwrap();
    let placed: Vec<[DVec3; 3]> = scene
        .triangles
        .iter()
        .map(|t| t.map(|p| p.as_dvec3() + scene.origin))
        .collect();
    let (lo, hi) = bounds(&placed);
    // (x, y, z) mm Z-up -> (x, z, -y) m: 2 m along x, 1 m along -z, flat at y = 0.5.
    for (got, want) in [
        (lo, DVec3::new(1.0, 0.5, -1.0)),
        (hi, DVec3::new(3.0, 0.5, 0.0)),
    ] {
        assert!(got.distance(want) < 1e-6, "{got} vs {want}");
    }
    // Saved and read back the same; defaults are not written.
    let out = dir.join("saved.toml");
    layout.save(&out).unwrap();
    let saved = std::fs::read_to_string(&out).unwrap();
    assert!(
        saved.contains("up = \"z\"") && saved.contains("unit = \"mm\""),
        "{saved}"
    );
    assert_eq!(Layout::load(&out).unwrap().objects, layout.objects);
    let bad = text.replace("\"mm\"", "\"furlong\"");
    let e = Layout::load(&write(&dir, "bad.toml", bad))
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("bad.toml:6") && e.contains("furlong") && e.contains("`mm`"),
        "{e}"
    );
}

#[test]
fn gltf_and_glb_keep_node_names_and_apply_node_transforms() {
    for glb in [false, true] {
        let dir = scratch(if glb { "formats-glb" } else { "formats-gltf" });
        let path = gltf_files(&dir, glb);
        let m = ObjMesh::load(&path).unwrap();
        let names: Vec<&str> = m.objects.iter().map(|o| o.0.as_str()).collect();
        assert_eq!(names.len(), 2, "{names:?}");
        assert!(names.contains(&"hall_floor") && names.contains(&"turned"));
        let of = |n: &str| &m.objects.iter().find(|o| o.0 == n).unwrap().1;
        // The parent: moved 10 m along x.
        let b = bounds(
            &of("hall_floor")
                .iter()
                .map(|t| t.map(|p| p.as_dvec3()))
                .collect::<Vec<_>>(),
        );
        assert!(b.0.distance(DVec3::new(10.0, 0.0, 0.0)) < 1e-5, "{b:?}");
        assert!(b.1.distance(DVec3::new(12.0, 0.0, 1.0)) < 1e-5, "{b:?}");
        // The child: turned 90° about +Y ((x, z) -> (z, -x)), then moved with its parent.
        let b = bounds(
            &of("turned")
                .iter()
                .map(|t| t.map(|p| p.as_dvec3()))
                .collect::<Vec<_>>(),
        );
        assert!(b.0.distance(DVec3::new(10.0, 0.0, -2.0)) < 1e-5, "{b:?}");
        assert!(b.1.distance(DVec3::new(11.0, 0.0, 0.0)) < 1e-5, "{b:?}");
        // And as a scene on its own.
        let s = Scene::load(&path).unwrap();
        assert_eq!(s.triangles.len(), 4);
    }
}

#[test]
fn broken_stl_and_gltf_files_are_refused_with_the_file_named() {
    let dir = scratch("formats-bad");
    let mut forged = binary_stl(&quad_mm_zup(), b"");
    forged[80..84].copy_from_slice(&u32::MAX.to_le_bytes());
    let cases: Vec<(&str, Vec<u8>, &str)> = vec![
        ("empty.stl", Vec::new(), "empty"),
        ("forged.stl", forged, "not an STL"),
        ("text.stl", b"hello".to_vec(), "not an STL"),
        (
            "cut.stl",
            ascii_stl(&quad_mm_zup()).as_bytes()[..60].to_vec(),
            "STL",
        ),
        ("junk.glb", b"glTF\x02\0\0\0junk".to_vec(), "glTF"),
        (
            "none.gltf",
            br#"{"asset": {"version": "2.0"}}"#.to_vec(),
            "no triangles",
        ),
    ];
    for (name, bytes, want) in cases {
        let p = write(&dir, name, &bytes);
        let e = ObjMesh::load(&p).unwrap_err().to_string();
        assert!(e.contains(name) && e.contains(want), "{name}: {e}");
    }
    // A .gltf whose .bin is missing or short.
    let path = gltf_files(&dir, false);
    std::fs::write(dir.join("quad.bin"), [0u8; 10]).unwrap();
    let e = ObjMesh::load(&path).unwrap_err().to_string();
    assert!(e.contains("hall.gltf") && e.contains("buffer"), "{e}");
    std::fs::remove_file(dir.join("quad.bin")).unwrap();
    let e = ObjMesh::load(&path).unwrap_err().to_string();
    assert!(e.contains("quad.bin"), "{e}");
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(200))]
    /// Any bytes, and any small change to a valid file: an answer or an error, no panic.
    #[test]
    fn the_new_parsers_never_panic(
        noise in proptest::collection::vec(any::<u8>(), 0..400),
        flips in proptest::collection::vec((any::<usize>(), any::<u8>()), 1..8),
    ) {
        let p = Path::new("fuzz.bin");
        let _ = parse_stl(&noise, p);
        let _ = parse_gltf(&noise, p);
        let mut stl = binary_stl(&quad_mm_zup(), b"");
        let mut ascii = ascii_stl(&quad_mm_zup()).into_bytes();
        let dir = scratch("formats-fuzz");
        let mut glb = std::fs::read(gltf_files(&dir, true)).unwrap();
        for (at, v) in &flips {
            for b in [&mut stl, &mut ascii, &mut glb] {
                let n = b.len();
                b[at % n] = *v;
            }
        }
        let _ = parse_stl(&stl, p);
        let _ = parse_stl(&ascii, p);
        let _ = parse_gltf(&glb, p);
    }
}
