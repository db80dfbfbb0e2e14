//! Bad input: clear messages naming the file, line or argument; exit code 2; never a panic.

use crate::common::*;
use driveway_core::error::InputError;
use driveway_core::scene::{Layout, ObjMesh, Scene};
use driveway_core::voxel::{Resolution, VoxelParams};
use glam::Vec3;
use std::path::Path;

const CUBE: &str = "o floor\nv 0 0 0\nv 10 0 0\nv 10 0 10\nv 0 0 10\nf 1 3 2\nf 1 4 3\n";

fn obj_err(text: &[u8]) -> String {
    ObjMesh::parse(text, Path::new("bad.obj"))
        .unwrap_err()
        .to_string()
}

#[test]
fn obj_errors_name_the_file_and_line() {
    assert!(obj_err(b"").contains("bad.obj: empty file"));
    let e = obj_err(b"v 0 0 0\nv 1 0 0\nv 0 0 1\nf 1 2 7\n");
    assert!(
        e.starts_with("bad.obj:4:") && e.contains("vertex that does not exist"),
        "{e}"
    );
    let e = obj_err(b"v 0 0 0\nv 1 zero 0\n");
    assert!(
        e.starts_with("bad.obj:2:") && e.contains("malformed vertex"),
        "{e}"
    );
    // The face's own line, not the end of its object; the same without a final newline.
    let mesh = b"o a\nv 0 0 0\nv 1 0 0\nv 0 0 1\nf 1 2 3\nf 1 2 9\nf 1 3 2\nf 2 3 1\no b\nv 5 0 5\nf 4 1 2\n";
    let e = obj_err(mesh);
    assert!(
        e.starts_with("bad.obj:6:") && e.contains("vertex that does not exist"),
        "{e}"
    );
    let e = obj_err(b"v 0 0 0\nv 1 0 0\nv 0 0 1\nf 1 2 3\nf 1 2 -4");
    assert!(e.starts_with("bad.obj:5:"), "{e}");
    let e = obj_err(b"v 0 0 0\nv 1 0 0\nv 0 0 1\nf 1 2 3\nv 1 x 2");
    assert!(
        e.starts_with("bad.obj:5:") && e.contains("malformed vertex"),
        "{e}"
    );
    // Every single mutation of a valid mesh that breaks a face names the broken line.
    let good = "o a\nv 0 0 0\nv 1 0 0\nv 0 0 1\nv 1 0 1\nf 1 2 3\nf 2 4 3\nf 1 3 2\no b\nv 3 0 3\nf 5 1 2\n";
    assert!(ObjMesh::parse(good.as_bytes(), Path::new("bad.obj")).is_ok());
    let lines: Vec<&str> = good.lines().collect();
    for (i, l) in lines.iter().enumerate().filter(|(_, l)| l.starts_with('f')) {
        let mut broken = lines.clone();
        let bad = l.replacen(" 2", " 17", 1).replacen(" 1", " 17", 1);
        broken[i] = &bad;
        let e = obj_err(broken.join("\n").as_bytes());
        assert!(
            e.starts_with(&format!("bad.obj:{}:", i + 1)),
            "line {}: {e}",
            i + 1
        );
    }
    let e = obj_err(b"\x7fELF\x02\x01\x01\x00\x00\x00junk");
    assert!(e.contains("bad.obj:1:") && e.contains("binary"), "{e}");
    let e = obj_err(b"hello\nthis is not a mesh\n");
    assert!(e.contains("no faces"), "{e}");
    let e = obj_err(&[0xff, 0xfe, b'v', b'\n']);
    assert!(e.contains("UTF-8"), "{e}");
}

#[test]
fn degenerate_and_non_finite_triangles() {
    let m = ObjMesh::parse(
        b"v 0 0 0\nv 1 0 0\nv 2 0 0\nf 1 2 3\n",
        Path::new("flat.obj"),
    )
    .unwrap();
    let dir = scratch("degenerate");
    let p = write(&dir, "flat.obj", b"v 0 0 0\nv 1 0 0\nv 2 0 0\nf 1 2 3\n");
    assert_eq!(m.triangle_count(), 1);
    let e = Scene::load(&p).unwrap_err().to_string();
    assert!(
        e.contains("no usable triangles") && e.contains("1 degenerate"),
        "{e}"
    );
    let p = write(
        &dir,
        "nan.obj",
        format!("{CUBE}v nan 0 0\nv 1 inf 0\nv 0 0 1\nf 5 6 7\n"),
    );
    let s = Scene::load(&p).unwrap();
    assert_eq!(s.triangles.len(), 2);
    assert!(
        s.warnings
            .iter()
            .any(|w| w.contains("1 triangle(s) with NaN")),
        "{:?}",
        s.warnings
    );
}

#[test]
fn grid_limits_refuse_before_allocating() {
    let big = Vec3::new(5000.0, 10.0, 5000.0);
    let e = VoxelParams::resolve(Resolution::Cell(0.1), None, big).unwrap_err();
    let msg = e.to_string();
    assert!(
        msg.contains("--cell") && msg.contains("or coarser fits"),
        "{msg}"
    );
    // The suggested cell is accepted.
    let fit: f32 = msg
        .split("a cell of ")
        .nth(1)
        .and_then(|r| r.split(' ').next())
        .and_then(|c| c.parse().ok())
        .unwrap_or_else(|| panic!("no suggestion in: {msg}"));
    assert!(
        VoxelParams::resolve(Resolution::Cell(fit), None, big).is_ok(),
        "{fit}"
    );
    // A scene in the wrong unit: true counts, and no suggestion that would be refused.
    for across in [1e6f32, 1e30] {
        let msg =
            VoxelParams::resolve(Resolution::Cell(0.1), None, Vec3::new(across, 10.0, across))
                .unwrap_err()
                .to_string();
        assert!(
            !msg.contains("= 1 columns") && !msg.contains("inf m"),
            "{msg}"
        );
        assert!(
            msg.contains("millimetres") && !msg.contains("a cell of"),
            "{msg}"
        );
    }
    let msg = VoxelParams::resolve(Resolution::Cell(1.0), None, Vec3::new(10.0, 1e6, 10.0))
        .unwrap_err()
        .to_string();
    assert!(
        msg.contains("millimetres") && !msg.contains("use a cell height"),
        "{msg}"
    );
    let small = Vec3::new(10.0, 3.0, 10.0);
    for c in [0.0, -1.0, f32::NAN, 0.0001] {
        let e = VoxelParams::resolve(Resolution::Cell(c), None, small).unwrap_err();
        assert!(
            matches!(e, InputError::Argument { ref name, .. } if name == "--cell"),
            "{e}"
        );
    }
    assert!(VoxelParams::resolve(Resolution::Depth(0), None, small).is_err());
    assert!(VoxelParams::resolve(Resolution::Depth(40), None, small).is_err());
    let p = VoxelParams::resolve(Resolution::Depth(7), None, small).unwrap();
    assert!((p.cell - 10.0 / 128.0).abs() < 1e-6);
    assert!(VoxelParams::resolve(Resolution::Cell(0.1), Some(0.5), small).is_err());
}

#[test]
fn layout_errors_name_the_line() {
    let path = Path::new("plant.toml");
    let e = Layout::parse(
        "[[object]]\nname = \"a\"\nmesh = \"a.obj\"\nrole = \"spaceship\"\n",
        path,
    )
    .unwrap_err()
    .to_string();
    assert!(
        e.starts_with("plant.toml:4:") && e.contains("spaceship"),
        "{e}"
    );
    let e = Layout::parse(
        "[[object]]\nname = \"a\"\nmesh = \"a.obj\"\n\n[[vehicle]]\nname = \"f\"\nclass = \"forklift\"\nheight = -2.0\n",
        path,
    )
    .unwrap_err()
    .to_string();
    assert!(
        e.starts_with("plant.toml:5:") && e.contains("height"),
        "{e}"
    );
    let e = Layout::parse(
        "[[object]]\nname = \"a\"\nmesh = \"a.obj\"\n[[vehicle]]\nname = \"f\"\nclass = \"agv\"\nmax_slope_deg = 120\n",
        path,
    )
    .unwrap_err()
    .to_string();
    assert!(
        e.contains("max_slope_deg") && e.contains("between 0 and 90"),
        "{e}"
    );
    let e = Layout::parse(
        "[[object]]\nname = \"a\"\nmesh = \"a.obj\"\n\n[[object]]\nname = \"floor\"\nmesh = \"\"\n",
        path,
    )
    .unwrap_err()
    .to_string();
    assert!(
        e.starts_with("plant.toml:5:") && e.contains("'floor'") && e.contains("empty mesh path"),
        "{e}"
    );
    let e = Layout::parse("", path).unwrap_err().to_string();
    assert!(e.contains("empty layout"), "{e}");
    let e = Layout::parse("this is = = not toml", path)
        .unwrap_err()
        .to_string();
    assert!(e.starts_with("plant.toml:1:"), "{e}");
}

#[test]
fn layout_places_meshes_relative_to_itself() {
    let dir = scratch("layout");
    std::fs::create_dir_all(dir.join("meshes")).unwrap();
    write(&dir, "meshes/floor.obj", CUBE);
    let l = write(
        &dir,
        "plant.toml",
        "[[object]]\nname = \"floor_a\"\nmesh = \"meshes/floor.obj\"\nposition = [100.0, 0.0, 0.0]\n\
         [[object]]\nname = \"floor_b\"\nmesh = \"meshes/floor.obj\"\nrole = \"machine\"\nrotation_y_deg = 90.0\n\
         [[vehicle]]\nname = \"fl\"\nclass = \"forklift\"\nheight = 1.8\nhome = [105.0, 0.0, 5.0]\n",
    );
    let s = Scene::load(&l).unwrap();
    assert_eq!(s.objects.len(), 2);
    assert_eq!(s.objects[1].role, driveway_core::scene::Role::Machine);
    // floor_b turned 90° about +Y: x in 0..10 maps to z in -10..0.
    assert!((s.origin.z - -10.0).abs() < 1e-9, "{}", s.origin);
    assert_eq!(s.vehicles[0].vehicle_class().height, 1.8);
    // Missing mesh: named.
    let l2 = write(
        &dir,
        "missing.toml",
        "[[object]]\nname = \"x\"\nmesh = \"nope.obj\"\n",
    );
    let e = Scene::load(&l2).unwrap_err().to_string();
    assert!(e.contains("nope.obj") && e.contains("cannot open"), "{e}");
}

/// `n` copies of one `size` m square floor, as OBJ text.
fn repeated_quad(n: usize, size: f64) -> String {
    let mut s = String::from("o floor\n");
    s += &format!("v 0 0 0\nv {size} 0 0\nv {size} 0 {size}\nv 0 0 {size}\n");
    for _ in 0..n {
        s += "f 1 3 2\nf 1 4 3\n";
    }
    s
}

/// `n` stacked `size` m square shelves 0.1 m apart, as OBJ text.
fn stacked_quads(n: usize, size: f64) -> String {
    let mut s = String::from("o rack\n");
    for i in 0..n {
        let y = i as f64 * 0.1;
        s += &format!("v 0 {y} 0\nv {size} {y} 0\nv {size} {y} {size}\nv 0 {y} {size}\n");
        let b = 4 * i + 1;
        s += &format!("f {b} {} {}\nf {b} {} {}\n", b + 2, b + 1, b + 3, b + 2);
    }
    s
}

#[test]
fn repeated_faces_are_dropped_and_reported() {
    let dir = scratch("repeated");
    let scene = Scene::load(&write(&dir, "cad.obj", repeated_quad(16_000, 20.0))).unwrap();
    assert_eq!(scene.triangles.len(), 2);
    assert!(
        scene
            .warnings
            .iter()
            .any(|w| w.contains("cad.obj") && w.contains("31998 repeated")),
        "{:?}",
        scene.warnings
    );
}

#[test]
fn a_grid_over_the_span_budget_is_refused_with_a_cell_that_fits() {
    use driveway_core::voxel::{DEFAULT_MAX_SPANS, check_budget, span_bound};
    // Racks of 200 (19 KB, once 3 GB then an abort) and 2000 shelves of 50 x 50 m (213 KB,
    // once never finished): 50 M and 500 M spans at 0.1 m cells.
    let dir = scratch("budget");
    for shelves in [200, 2000] {
        let rack = write(&dir, "rack.obj", stacked_quads(shelves, 50.0));
        let scene = Scene::load(&rack).unwrap();
        let (_, hi) = scene.local_bounds();
        let params = VoxelParams::resolve(Resolution::Cell(0.1), None, hi).unwrap();
        let bound = span_bound(&scene, 0.1);
        // The bound covers the spans voxelizing really makes (checked small: 0.5 m cells).
        if shelves == 200 {
            let coarse = VoxelParams::resolve(Resolution::Cell(0.5), None, hi).unwrap();
            let vox = driveway_core::voxel::voxelize(&scene, &coarse, false);
            assert!(span_bound(&scene, 0.5) >= vox.spans.len() as u64);
        }
        assert!(bound > DEFAULT_MAX_SPANS, "{bound}");
        let e = check_budget(&scene, &params, DEFAULT_MAX_SPANS, &rack)
            .unwrap_err()
            .to_string();
        assert!(e.contains("rack.obj: ") && e.contains("--max-spans"), "{e}");
        assert!(e.contains(&bound.to_string()), "{e}");
        // The suggested cell is accepted.
        let fit: f32 = e
            .split("a cell of ")
            .nth(1)
            .and_then(|r| r.split(' ').next())
            .and_then(|c| c.parse().ok())
            .unwrap_or_else(|| panic!("no suggestion in: {e}"));
        let p = VoxelParams::resolve(Resolution::Cell(fit), None, hi).unwrap();
        check_budget(&scene, &p, DEFAULT_MAX_SPANS, &rack).unwrap();
        // At least sqrt(shelves * 50² / 50 M) m; the bound is conservative, not wild.
        let least = 50.0 * (shelves as f32 / 50e6).sqrt();
        assert!(fit >= least && fit < least * 1.6, "{shelves}: {fit}");
    }
}

#[test]
fn every_time_and_count_of_the_flow_is_checked_with_its_table_field_and_line() {
    let head = "[[object]]\nname = \"a\"\nmesh = \"a.obj\"\n\n";
    let cases = [
        (
            "[[station]]\nname = \"src\"\nkind = \"source\"\nposition = [0.0, 0.0, 0.0]\ninterval = { dist = \"fixed\", value = 0.0 }\n",
            "[[station]] \"src\" interval",
        ),
        (
            "[[station]]\nname = \"src\"\nkind = \"source\"\nposition = [0.0, 0.0, 0.0]\ninterval = { dist = \"uniform\", min = 5.0, max = 1.0 }\n",
            "[[station]] \"src\" interval",
        ),
        (
            "[[station]]\nname = \"src\"\nkind = \"source\"\nposition = [0.0, 0.0, 0.0]\ntimes = [5.0, -1.0]\n",
            "[[station]] \"src\" times",
        ),
        (
            "[[station]]\nname = \"m\"\nkind = \"machine\"\nposition = [0.0, 0.0, 0.0]\nprocess = { dist = \"exponential\", mean = -3.0 }\n",
            "[[station]] \"m\" process",
        ),
        (
            "[[station]]\nname = \"m\"\nkind = \"machine\"\nposition = [0.0, 0.0, 0.0]\nprocess = { dist = \"fixed\", value = 3.0 }\ncapacity = 0\n",
            "[[station]] \"m\" capacity",
        ),
        (
            "[[vehicle]]\nname = \"fl\"\nclass = \"forklift\"\nload_time = -8.0\n",
            "[[vehicle]] \"fl\" load_time",
        ),
        (
            "[[vehicle]]\nname = \"fl\"\nclass = \"forklift\"\nunload_time = nan\n",
            "[[vehicle]] \"fl\" unload_time",
        ),
        (
            "[[connection]]\nfrom = \"a\"\nto = \"b\"\nvehicles = []\n",
            "[[connection]] a -> b vehicles",
        ),
        (
            "[[station]]\nname = \"m\"\nkind = \"machine\"\nposition = [0.0, 0.0, 0.0]\nprocess = { dist = \"triangular\", min = 5.0, mode = 9.0, max = 7.0 }\n",
            "[[station]] \"m\" process: needs min <= mode <= max",
        ),
        (
            "[[station]]\nname = \"m\"\nkind = \"machine\"\nposition = [0.0, 0.0, 0.0]\nprocess = { dist = \"empirical\", values = [1.0, 2.0], weights = [1.0] }\n",
            "[[station]] \"m\" process: 1 weights for 2 values",
        ),
        (
            "[[station]]\nname = \"m\"\nkind = \"machine\"\nposition = [0.0, 0.0, 0.0]\nprocess = { dist = \"fixed\", value = 3.0 }\n[station.breakdown]\nmtbf = { dist = \"fixed\", value = 0.0 }\nmttr = { dist = \"exponential\", mean = 60.0 }\n",
            "[[station]] \"m\" breakdown.mtbf: must be longer than 0 s",
        ),
        (
            "[[vehicle]]\nname = \"fl\"\nclass = \"forklift\"\nbreakdown = { mtbf = { dist = \"weibull\", shape = 1.5, scale = 3600.0 }, mttr = { dist = \"lognormal\", mean = -5.0, sd = 1.0 } }\n",
            "[[vehicle]] \"fl\" breakdown.mttr: mean = -5",
        ),
    ];
    for (table, needle) in cases {
        let e = Layout::parse(&format!("{head}{table}"), Path::new("plant.toml"))
            .unwrap_err()
            .to_string();
        assert!(
            e.starts_with("plant.toml:5:") && e.contains(needle),
            "{needle}: {e}"
        );
    }
}
