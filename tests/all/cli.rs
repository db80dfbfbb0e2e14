//! The command line as a user runs it: exit codes, messages, JSON and exported files.

use crate::common::*;

const CUBE: &str = "o floor\nv 0 0 0\nv 10 0 0\nv 10 0 10\nv 0 0 10\nf 1 3 2\nf 1 4 3\n";

#[test]
fn cli_bad_input_exits_2_with_a_message() {
    let dir = scratch("cli");
    let good = write(&dir, "floor.obj", CUBE);
    let good = good.to_str().unwrap();
    let junk = write(&dir, "junk.obj", [0u8, 1, 2, 3, 255, 254]);
    let cases: Vec<(Vec<&str>, &str)> = vec![
        (
            vec!["surface", "/nonexistent/x.obj", "--seed", "1,0,1"],
            "cannot open",
        ),
        (
            vec!["surface", junk.to_str().unwrap(), "--seed", "1,0,1"],
            "binary",
        ),
        (
            vec!["surface", good, "--seed", "1,0"],
            "three comma-separated",
        ),
        (vec!["surface", good, "--seed", "1,a,0"], "not a number"),
        (
            vec!["surface", good, "--seed", "5,0,5", "--cell", "0"],
            "--cell",
        ),
        (
            vec!["surface", good, "--seed", "5,0,5", "--cell", "-0.1"],
            "--cell",
        ),
        (
            vec!["surface", good, "--seed", "5,0,5", "--height", "-1"],
            "--height",
        ),
        (
            vec!["surface", good, "--seed", "5,0,5", "--max-slope", "95"],
            "--max-slope",
        ),
        (
            vec!["surface", good, "--seed", "5,0,5", "--vehicle", "tank"],
            "unknown vehicle",
        ),
        (vec!["surface", good, "--seed", "50,0,50"], "--seed"),
        (vec!["surface", good], "--seed"),
        (
            vec![
                "surface", good, "--seed", "5,0,5", "--cell", "0.1", "--depth", "5",
            ],
            "cannot be used with",
        ),
        (vec!["nosuchcommand"], "unrecognized subcommand"),
    ];
    for (args, needle) in cases {
        let out = cli(&args);
        assert_eq!(out.code, 2, "{args:?}: {}", out.stderr);
        assert!(out.stderr.contains(needle), "{args:?}: {}", out.stderr);
        assert!(!out.stderr.contains("panicked"), "{args:?}: {}", out.stderr);
    }
}

#[test]
fn cli_surface_json_and_export() {
    let dir = scratch("cli-json");
    let good = write(&dir, "floor.obj", CUBE);
    let export = dir.join("rects.obj");
    let out = cli(&[
        "surface",
        good.to_str().unwrap(),
        "--seed",
        "5,0,5",
        "--vehicle",
        "worker",
        "--json",
        "--export",
        export.to_str().unwrap(),
    ]);
    assert_eq!(out.code, 0, "{}", out.stderr);
    let v: serde_json::Value = serde_json::from_str(&out.stdout).unwrap();
    for key in [
        "area_m2",
        "cells",
        "rectangles",
        "levels",
        "bounds",
        "timings_ms",
    ] {
        assert!(v.get(key).is_some(), "missing {key}: {v}");
    }
    for key in ["load", "voxelize", "surface", "rectangles"] {
        assert!(v["timings_ms"][key].as_f64().unwrap() >= 0.0);
    }
    // 10 x 10 m minus the worker's 0.3 m radius all round.
    let area = v["area_m2"].as_f64().unwrap();
    assert!((area - 9.4 * 9.4).abs() < 1.0, "{area}");
    // One rectangle per 3.2 m surface tile the square meets (4 x 4).
    assert_eq!(v["rectangles"], 16);
    assert_eq!(v["levels"], serde_json::json!([0.0]));
    let text = std::fs::read_to_string(&export).unwrap();
    assert_eq!(text.lines().filter(|l| l.starts_with("l ")).count(), 16);
    assert_eq!(text.lines().filter(|l| l.starts_with("v ")).count(), 64);
    // Human summary.
    let out = cli(&["surface", good.to_str().unwrap(), "--seed", "5,0,5"]);
    assert_eq!(out.code, 0);
    assert!(
        out.stdout.contains("forklift:") && out.stdout.contains("rectangles"),
        "{}",
        out.stdout
    );
}

#[test]
fn outputs_go_to_devices_and_stdout_without_replacing_them() {
    let dir = scratch("cli-out");
    let good = write(&dir, "floor.obj", CUBE);
    let good = good.to_str().unwrap();
    // `/dev/null` stays a device; `-` is standard output.
    let out = cli(&["surface", good, "--seed", "5,0,5", "--export", "/dev/null"]);
    assert_eq!(out.code, 0, "{}", out.stderr);
    use std::os::unix::fs::FileTypeExt;
    assert!(
        std::fs::metadata("/dev/null")
            .unwrap()
            .file_type()
            .is_char_device()
    );
    let out = cli(&[
        "surface", good, "--seed", "5,0,5", "--json", "--export", "-",
    ]);
    assert_eq!(out.code, 0, "{}", out.stderr);
    assert!(
        out.stdout.contains("\nl "),
        "the OBJ loops on stdout: {}",
        out.stdout
    );
    // A folder cannot be an output: exit 2, naming the flag.
    let out = cli(&[
        "surface",
        good,
        "--seed",
        "5,0,5",
        "--export",
        dir.to_str().unwrap(),
    ]);
    assert_eq!(out.code, 2);
    assert!(
        out.stderr.contains("--export") && out.stderr.contains("directory"),
        "{}",
        out.stderr
    );
}

#[test]
fn negative_numbers_are_values_not_flags() {
    let dir = scratch("cli-negative");
    let good = write(&dir, "floor.obj", CUBE);
    let good = good.to_str().unwrap();
    // `--up -y` as documented: a crane's surface on the undersides (the cube has none).
    let out = cli(&["surface", good, "--seed", "5,0,5", "--up", "-y"]);
    assert!(
        !out.stderr.contains("unexpected argument"),
        "{}",
        out.stderr
    );
    assert!(
        out.stderr.contains("--seed") || out.code == 0,
        "{}",
        out.stderr
    );
    let layout = write(
        &dir,
        "layout.toml",
        "[[object]]\nname = \"floor\"\nmesh = \"floor.obj\"\n",
    );
    let out = cli(&["simulate", layout.to_str().unwrap(), "--until", "-1"]);
    assert_eq!(out.code, 2);
    assert!(
        !out.stderr.contains("unexpected argument"),
        "{}",
        out.stderr
    );
    let out = cli(&["path", good, "--from", "-5,0,5", "--to", "5,0,5"]);
    assert!(
        !out.stderr.contains("unexpected argument"),
        "{}",
        out.stderr
    );
}

#[test]
fn a_home_off_the_surface_names_the_layout_field_not_a_flag() {
    let dir = scratch("cli-home");
    // The floor and a 0.3 m wide shelf 1 m above it.
    let shelf = "v 5 1 0\nv 5.3 1 0\nv 5.3 1 10\nv 5 1 10\nf 5 7 6\nf 5 8 7\n";
    write(&dir, "floor.obj", format!("{CUBE}{shelf}"));
    // Outside the 10 m floor; on the shelf, too narrow for a forklift.
    for (home, says) in [
        ("[50.0, 0.0, 50.0]", "outside the scene"),
        ("[5.15, 1.0, 5.0]", "the nearest place it fits is "),
    ] {
        let layout = write(
            &dir,
            "plant.toml",
            format!(
                "[[object]]\nname = \"floor\"\nmesh = \"floor.obj\"\n\n[[vehicle]]\nname = \"fork\"\nclass = \"forklift\"\nhome = {home}\n"
            ),
        );
        let out = cli(&["surface", layout.to_str().unwrap(), "--vehicle", "fork"]);
        assert_eq!(out.code, 2);
        assert!(
            out.stderr.contains("plant.toml")
                && out.stderr.contains("[[vehicle]] \"fork\" home")
                && out.stderr.contains(says),
            "{}",
            out.stderr
        );
        assert!(!out.stderr.contains("--seed"), "{}", out.stderr);
    }
}

#[test]
fn a_full_device_is_an_error_and_stays_a_device() {
    let dir = scratch("cli-full");
    let good = write(&dir, "floor.obj", CUBE);
    let out = cli(&[
        "surface",
        good.to_str().unwrap(),
        "--seed",
        "5,0,5",
        "--export",
        "/dev/full",
    ]);
    assert_eq!(out.code, 2, "{}", out.stderr);
    assert!(
        out.stderr.contains("--export") && out.stderr.contains("/dev/full"),
        "{}",
        out.stderr
    );
    use std::os::unix::fs::FileTypeExt;
    assert!(
        std::fs::metadata("/dev/full")
            .unwrap()
            .file_type()
            .is_char_device()
    );
}

#[test]
fn a_scene_in_the_wrong_unit_names_its_file_and_the_true_size() {
    let dir = scratch("cli-huge");
    let huge = write(
        &dir,
        "hall_mm.obj",
        "o floor\nv 0 0 0\nv 1e30 0 0\nv 1e30 0 1e30\nv 0 0 1e30\nf 1 3 2\nf 1 4 3\n",
    );
    let out = cli(&["surface", huge.to_str().unwrap(), "--seed", "5,0,5"]);
    assert_eq!(out.code, 2);
    assert!(out.stderr.contains("hall_mm.obj"), "{}", out.stderr);
    assert!(out.stderr.contains("millimetres"), "{}", out.stderr);
    assert!(
        !out.stderr.contains("= 1 columns") && !out.stderr.contains("inf m"),
        "{}",
        out.stderr
    );
}

/// What the editor opens on when the layout cannot be opened: an empty layout at that path and
/// the message its window shows, naming the file (the window itself is checked by screenshot).
#[test]
fn a_layout_that_cannot_be_opened_opens_the_editor_empty_with_the_reason() {
    let dir = scratch("cli-editor-open");
    write(&dir, "floor.obj", CUBE);
    for (name, text, says) in [
        ("garbage.toml", "[[object]\nname = 3\n", "garbage.toml:1"),
        (
            "missing.toml",
            "[[object]]\nname = \"floor\"\nmesh = \"nowhere.obj\"\n",
            "nowhere.obj",
        ),
        ("empty.toml", "", "empty.toml"),
    ] {
        let p = write(&dir, name, text);
        let (layout, error) = driveway::cli::open_for_editing(&p);
        let e = error.expect("refused").to_string();
        assert!(e.contains(says), "{name}: {e}");
        assert!(layout.objects.is_empty() && layout.path == p, "{name}");
    }
    let good = write(
        &dir,
        "good.toml",
        "[[object]]\nname = \"floor\"\nmesh = \"floor.obj\"\n",
    );
    let (layout, error) = driveway::cli::open_for_editing(&good);
    assert!(error.is_none() && layout.objects.len() == 1);
}

/// The README's example run is what `simulate` prints on the committed demo factory (its
/// time in ms aside), and the committed demo factory is what `driveway factory` writes.
/// `DRIVEWAY_BLESS=1 cargo test readme_example` rewrites the README's block.
#[test]
fn the_readme_example_is_what_simulate_prints_on_the_committed_demo() {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
    let dir = scratch("readme-factory");
    let out = cli(&["factory", "--out", dir.to_str().unwrap()]);
    assert_eq!(out.code, 0, "{}", out.stderr);
    let committed = root.join("assets/factory");
    for entry in walk(&dir) {
        let rel = entry.strip_prefix(&dir).unwrap();
        let ours = std::fs::read(committed.join(rel)).unwrap_or_default();
        assert!(
            ours == std::fs::read(&entry).unwrap(),
            "assets/factory/{} differs from what `driveway factory` writes: run it",
            rel.display()
        );
    }
    let command = "simulate assets/factory/factory.toml --until 28800";
    let layout = committed.join("factory.toml");
    let out = cli(&["simulate", layout.to_str().unwrap(), "--until", "28800"]);
    assert_eq!(out.code, 0, "{}", out.stderr);
    let mut block = format!("    $ driveway {command}\n");
    for line in out.stdout.lines() {
        block += &format!("    {line}\n");
    }
    // The run's wall time is the one figure that changes from run to run.
    let timeless = |s: &str| {
        let Some(i) = s.find("simulated in ") else {
            return s.to_string();
        };
        let rest = &s[i + "simulated in ".len()..];
        let j = rest.find(" ms").unwrap_or(0);
        format!("{}simulated in _{}", &s[..i], &rest[j..])
    };
    let readme_path = root.join("README.md");
    let readme = std::fs::read_to_string(&readme_path).unwrap();
    let (begin, end) = (
        "<!-- simulate example: begin -->\n",
        "<!-- simulate example: end -->",
    );
    let start = readme.find(begin).expect("README has the example block") + begin.len();
    let stop = start + readme[start..].find(end).expect("the block ends");
    if std::env::var_os("DRIVEWAY_BLESS").is_some() {
        let new = format!("{}{block}{}", &readme[..start], &readme[stop..]);
        std::fs::write(&readme_path, new).unwrap();
        return;
    }
    assert_eq!(
        timeless(&readme[start..stop]),
        timeless(&block),
        "the README's example is stale: DRIVEWAY_BLESS=1 cargo test readme_example"
    );
}

fn walk(dir: &std::path::Path) -> Vec<std::path::PathBuf> {
    let mut out = Vec::new();
    for e in std::fs::read_dir(dir).unwrap() {
        let p = e.unwrap().path();
        if p.is_dir() {
            out.extend(walk(&p));
        } else {
            out.push(p);
        }
    }
    out
}

/// `simulate --traffic` and `--trajectories` as a user runs them: the CSV's header and rows,
/// the layout's `traffic = false` the same as `--traffic off`, and the refusals.
#[test]
fn simulate_writes_trajectories_and_traffic_off_is_the_layout_switch() {
    let dir = scratch("cli-traffic");
    write(
        &dir,
        "floor.obj",
        "o floor\nv 0 0 0\nv 30 0 0\nv 30 0 6\nv 0 0 6\nf 1 3 2\nf 1 4 3\n",
    );
    let body = "[[object]]\nname = \"floor\"\nmesh = \"floor.obj\"\nrole = \"floor\"\n\n\
        [[vehicle]]\nname = \"a\"\nclass = \"forklift\"\nhome = [3.0, 0.0, 1.5]\n\n\
        [[vehicle]]\nname = \"b\"\nclass = \"forklift\"\nhome = [27.0, 0.0, 4.5]\n\n\
        [[station]]\nname = \"w\"\nkind = \"source\"\nposition = [2.0, 0.0, 3.0]\ntimes = [10.0, 20.0]\n\n\
        [[station]]\nname = \"e\"\nkind = \"sink\"\nposition = [28.0, 0.0, 3.0]\n\n\
        [[connection]]\nfrom = \"w\"\nto = \"e\"\nvehicles = [\"a\", \"b\"]\n";
    let on = write(&dir, "on.toml", body);
    let off = write(&dir, "off.toml", format!("traffic = false\n{body}"));
    let (on, off) = (on.to_str().unwrap(), off.to_str().unwrap());
    let csv = dir.join("trajectories.csv");
    let csv_arg = csv.to_str().unwrap();
    let out = cli(&["simulate", on, "--until", "600", "--trajectories", csv_arg]);
    assert_eq!(out.code, 0, "{}", out.stderr);
    assert!(out.stdout.contains("traffic on:"), "{}", out.stdout);
    let text = std::fs::read_to_string(&csv).unwrap();
    let mut lines = text.lines();
    assert_eq!(lines.next(), Some("time_s,vehicle,x,y,z,heading_deg"));
    let rows: Vec<Vec<&str>> = lines.map(|l| l.split(',').collect()).collect();
    assert!(rows.len() > 4, "{text}");
    for r in &rows {
        assert_eq!(r.len(), 6, "{r:?}");
        for f in [0, 2, 3, 4, 5] {
            assert!(r[f].parse::<f64>().is_ok(), "{r:?}");
        }
    }
    assert!(rows.iter().any(|r| r[1] == "a") && rows.iter().any(|r| r[1] == "b"));
    // The layout's switch and the argument give the same run.
    let timeless = |s: &str| {
        s.lines()
            .map(|l| match l.find(" ms:") {
                Some(i) => l[i..].to_string(),
                None => l.to_string(),
            })
            .collect::<Vec<_>>()
    };
    let a = cli(&["simulate", off, "--until", "600"]);
    let b = cli(&["simulate", on, "--until", "600", "--traffic", "off"]);
    assert_eq!(a.code, 0, "{}", a.stderr);
    assert_eq!(timeless(&a.stdout), timeless(&b.stdout));
    assert!(a.stdout.contains("traffic off"), "{}", a.stdout);
    // No trajectories without traffic; an unknown switch value.
    let bad = cli(&["simulate", off, "--until", "600", "--trajectories", csv_arg]);
    assert_eq!(bad.code, 2);
    assert!(bad.stderr.contains("--trajectories"), "{}", bad.stderr);
    let bad = cli(&["simulate", on, "--until", "600", "--traffic", "maybe"]);
    assert_eq!(bad.code, 2, "{}", bad.stderr);
    let bad = cli(&["simulate", on, "--until", "600", "--drive-round", "maybe"]);
    assert_eq!(bad.code, 2, "{}", bad.stderr);
    // On the demo the forklifts drive round each other, unless told only to wait.
    let demo = "assets/factory/factory.toml";
    let drove = |args: &[&str]| {
        let out = cli(&[&["simulate", demo, "--until", "28800"], args].concat());
        assert_eq!(out.code, 0, "{}", out.stderr);
        let line = out
            .stdout
            .lines()
            .find(|l| l.contains("drove round"))
            .unwrap();
        let n = line.split(", ").nth(1).unwrap().split(' ').next().unwrap();
        n.parse::<u64>().unwrap()
    };
    assert!(drove(&[]) > 0);
    assert_eq!(drove(&["--drive-round", "off"]), 0);
}

/// A closed box as OBJ text, `x0..x1` by `y0..y1` by `z0..z1`.
fn box_obj(name: &str, [x0, y0, z0]: [f64; 3], [x1, y1, z1]: [f64; 3]) -> String {
    let mut b = driveway_core::scene::builder::SceneBuilder::new();
    b.cuboid(
        name,
        driveway_core::scene::Role::Static,
        glam::DVec3::new(x0, y0, z0),
        glam::DVec3::new(x1, y1, z1),
    );
    b.to_obj()
}

#[test]
fn replan_replays_a_drag_locally_and_matches_planning_from_scratch() {
    let dir = scratch("cli-replan");
    write(
        &dir,
        "floor.obj",
        "o floor\nv 0 0 0\nv 24 0 0\nv 24 0 10\nv 0 0 10\nf 1 3 2\nf 1 4 3\n",
    );
    // A wall across the hall with a gap at its north end, and a crate that can fill it.
    write(
        &dir,
        "wall.obj",
        box_obj("wall", [11.5, 0.0, 0.0], [12.5, 2.5, 6.5]),
    );
    write(
        &dir,
        "crate.obj",
        box_obj("crate", [-1.0, 0.0, -1.0], [1.0, 1.5, 1.0]),
    );
    let layout = write(
        &dir,
        "hall.toml",
        "[[object]]\nname = \"floor\"\nmesh = \"floor.obj\"\nrole = \"floor\"\n\n\
         [[object]]\nname = \"wall\"\nmesh = \"wall.obj\"\nrole = \"static\"\n\n\
         [[object]]\nname = \"crate\"\nmesh = \"crate.obj\"\nrole = \"machine\"\nposition = [4.0, 0.0, 2.0]\n\n\
         [[vehicle]]\nname = \"f\"\nclass = \"forklift\"\nhome = [2.0, 0.0, 8.0]\n\n\
         [[station]]\nname = \"w\"\nkind = \"source\"\nposition = [3.0, 0.0, 3.0]\ntimes = [10.0]\n\n\
         [[station]]\nname = \"e\"\nkind = \"sink\"\nposition = [21.0, 0.0, 3.0]\n\n\
         [[connection]]\nfrom = \"w\"\nto = \"e\"\nvehicles = [\"f\"]\n",
    );
    let l = layout.to_str().unwrap();
    let run = |to: &str, steps: &str| {
        let out = cli(&["replan", l, "--move", to, "--steps", steps, "--json"]);
        assert_eq!(out.code, 0, "{}", out.stderr);
        serde_json::from_str::<serde_json::Value>(&out.stdout).unwrap()
    };
    // Dragged into the gap in 6 steps: the way east closes.
    let shut = run("crate:12.0,0,8.3", "6");
    assert_eq!(shut["identical"], true, "{shut}");
    assert_eq!(shut["local"], true, "{shut}");
    assert_eq!(shut["step_ms"].as_array().unwrap().len(), 6);
    assert!(shut["full_ms"].as_f64().unwrap() > 0.0);
    for part in ["voxels", "surfaces", "routes"] {
        assert!(
            shut["stage_median_ms"][part].as_f64().unwrap() >= 0.0,
            "{shut}"
        );
    }
    let route = &shut["routes"][0];
    assert_eq!(route["vehicle"], "f");
    assert_eq!(
        (route["from"].as_str(), route["to"].as_str()),
        (Some("w"), Some("e"))
    );
    assert_eq!(route["found"], false, "{shut}");
    // Dragged along the hall instead: the gap stays open, the route goes through it.
    let open = run("crate:6.0,0,2.0", "3");
    assert_eq!(open["identical"], true, "{open}");
    let route = &open["routes"][0];
    assert_eq!(route["found"], true, "{open}");
    let len = route["length_m"].as_f64().unwrap();
    assert!(len > 18.0 && len < 30.0, "through the gap: {len}");
    // The summary names the object and the comparison.
    let text = cli(&["replan", l, "--move", "crate:6,0,2"]);
    assert_eq!(text.code, 0, "{}", text.stderr);
    assert!(text.stdout.contains("crate dragged to"), "{}", text.stdout);
    assert!(
        text.stdout
            .contains("identical to planning from scratch: yes"),
        "{}",
        text.stdout
    );
    // Bad arguments: exit 2 naming what is wrong.
    for (args, expect) in [
        (vec!["--move", "forklift:1,0,1"], "no object 'forklift'"),
        (vec!["--move", "crate:1,0"], "--move"),
        (vec!["--move", "crate"], "OBJECT:X,Y,Z"),
        (vec!["--move", "crate:1,0,1", "--steps", "0"], "--steps"),
    ] {
        let mut a = vec!["replan", l];
        a.extend(args);
        let out = cli(&a);
        assert_eq!(out.code, 2, "{a:?}: {}", out.stdout);
        assert!(out.stderr.contains(expect), "{a:?}: {}", out.stderr);
    }
    let _ = std::fs::remove_dir_all(&dir);
}

/// `factory --style` writes one OBJ of the corpus scene, which the other commands read;
/// bad sizes and styles exit 2.
#[test]
fn factory_style_writes_a_corpus_scene() {
    let dir = scratch("corpus");
    let d = dir.to_str().unwrap();
    let out = cli(&[
        "factory",
        "--style",
        "tanks",
        "--triangles",
        "5000",
        "--out",
        d,
    ]);
    assert_eq!(out.code, 0, "{}", out.stderr);
    assert!(out.stdout.contains("tanks.obj"), "{}", out.stdout);
    let obj = dir.join("tanks.obj");
    let s = cli(&[
        "surface",
        obj.to_str().unwrap(),
        "--seed",
        "3,0,42",
        "--json",
    ]);
    assert_eq!(s.code, 0, "{}", s.stderr);
    let v: serde_json::Value = serde_json::from_str(&s.stdout).unwrap();
    assert_eq!(v["levels"].as_array().unwrap().len(), 2, "{v}");
    for (args, expect) in [
        (vec!["--style", "tanks", "--triangles", "10"], "--triangles"),
        (vec!["--style", "teapots"], "teapots"),
    ] {
        let mut a = vec!["factory", "--out", d];
        a.extend(args);
        let r = cli(&a);
        assert_eq!(r.code, 2, "{a:?}");
        assert!(r.stderr.contains(expect), "{a:?}: {}", r.stderr);
    }
    let _ = std::fs::remove_dir_all(&dir);
}
