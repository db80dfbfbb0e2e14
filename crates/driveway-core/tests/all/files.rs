//! Files in and out: outputs never replace what is not a regular file, a symlink's target is
//! what gets replaced, a failed write leaves the old file; inputs must be regular files.

use crate::common::*;
use driveway_core::io::{read_input, write_output};
use driveway_core::scene::{Layout, ObjMesh};
use std::os::unix::fs::{FileTypeExt, PermissionsExt};
use std::path::Path;

const TRIANGLE: &str = "o floor\nv 0 0 0\nv 1 0 0\nv 1 0 1\nf 1 3 2\n";

fn mkfifo(p: &Path) {
    let ok = std::process::Command::new("mkfifo")
        .arg(p)
        .status()
        .expect("mkfifo")
        .success();
    assert!(ok, "mkfifo {}", p.display());
}

#[test]
fn a_regular_file_is_replaced_with_its_permissions_kept() {
    let dir = scratch("out-regular");
    let p = write(&dir, "out.csv", "old");
    std::fs::set_permissions(&p, std::fs::Permissions::from_mode(0o640)).unwrap();
    write_output(&p, b"new").unwrap();
    assert_eq!(std::fs::read_to_string(&p).unwrap(), "new");
    let mode = std::fs::metadata(&p).unwrap().permissions().mode() & 0o777;
    assert_eq!(mode, 0o640);
    // A new file is created; no temporary file is left beside either.
    write_output(&dir.join("fresh.obj"), b"v 0 0 0\n").unwrap();
    let names: Vec<String> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    assert!(names.iter().all(|n| !n.contains(".tmp")), "{names:?}");
}

#[test]
fn a_symlink_stays_and_its_target_is_replaced() {
    let dir = scratch("out-symlink");
    let target = write(&dir, "real.toml", "old");
    let link = dir.join("link.toml");
    std::os::unix::fs::symlink("real.toml", &link).unwrap();
    write_output(&link, b"new").unwrap();
    assert!(
        std::fs::symlink_metadata(&link)
            .unwrap()
            .file_type()
            .is_symlink()
    );
    assert_eq!(std::fs::read_to_string(&target).unwrap(), "new");
}

#[test]
fn devices_and_fifos_are_written_as_streams_never_replaced() {
    write_output(Path::new("/dev/null"), b"discarded").unwrap();
    assert!(
        std::fs::metadata("/dev/null")
            .unwrap()
            .file_type()
            .is_char_device()
    );
    let dir = scratch("out-fifo");
    let fifo = dir.join("events.csv");
    mkfifo(&fifo);
    let reader = {
        let fifo = fifo.clone();
        std::thread::spawn(move || std::fs::read_to_string(fifo).unwrap())
    };
    write_output(&fifo, b"time,event\n").unwrap();
    assert_eq!(reader.join().unwrap(), "time,event\n");
    assert!(std::fs::metadata(&fifo).unwrap().file_type().is_fifo());
    // A directory is refused, and stays a directory.
    assert!(write_output(&dir, b"x").is_err());
    assert!(dir.is_dir());
}

#[test]
fn a_failed_write_leaves_the_old_file() {
    let dir = scratch("out-readonly");
    let p = write(&dir, "layout.toml", "old");
    std::fs::set_permissions(&dir, std::fs::Permissions::from_mode(0o555)).unwrap();
    // Root may write anywhere: then this folder cannot make the write fail.
    let privileged = std::fs::write(dir.join("probe"), "").is_ok();
    if privileged {
        eprintln!("skipping the read-only folder check: running with root's rights");
    } else {
        assert!(write_output(&p, b"new").is_err());
        assert_eq!(std::fs::read_to_string(&p).unwrap(), "old");
    }
    std::fs::set_permissions(&dir, std::fs::Permissions::from_mode(0o755)).unwrap();
    // Whatever the rights: a folder where the temporary file would go makes the write fail
    // halfway, and the old file is left as it was, with no stray file beside it.
    let blocker = dir.join(format!(".layout.toml.tmp{}", std::process::id()));
    std::fs::create_dir(&blocker).unwrap();
    assert!(write_output(&p, b"new").is_err());
    assert_eq!(std::fs::read_to_string(&p).unwrap(), "old");
    std::fs::remove_dir(&blocker).unwrap();
    write_output(&p, b"new").unwrap();
    assert_eq!(std::fs::read_to_string(&p).unwrap(), "new");
}

#[test]
fn inputs_must_be_regular_files() {
    let dir = scratch("in-kinds");
    let fifo = dir.join("mesh.obj");
    mkfifo(&fifo);
    // A FIFO with no writer would block the read forever: refused before it is opened.
    let e = ObjMesh::load(&fifo).unwrap_err().to_string();
    assert!(e.contains("mesh.obj") && e.contains("FIFO"), "{e}");
    let e = Layout::load(&fifo).unwrap_err().to_string();
    assert!(e.contains("FIFO") && e.contains("layout"), "{e}");
    // A character device reads forever (/dev/zero) or nothing (/dev/null).
    for dev in ["/dev/zero", "/dev/null"] {
        let e = ObjMesh::load(Path::new(dev)).unwrap_err().to_string();
        assert!(e.contains(dev) && e.contains("character device"), "{e}");
    }
    let e = ObjMesh::load(&dir).unwrap_err().to_string();
    assert!(e.contains("is a directory, not an OBJ file"), "{e}");
    // A layout whose mesh is a device names the layout's mesh.
    let layout = write(
        &dir,
        "layout.toml",
        "[[object]]\nname = \"floor\"\nmesh = \"/dev/zero\"\n",
    );
    let e = Layout::load(&layout)
        .and_then(|l| l.to_scene())
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("/dev/zero") && e.contains("character device"),
        "{e}"
    );
    // Over the cap: refused without reading it all.
    let big = write(&dir, "big.obj", TRIANGLE.repeat(10));
    let e = read_input(&big, "an OBJ file", 16).unwrap_err().to_string();
    assert!(e.contains("larger than the limit of 16 bytes"), "{e}");
    let ok = write(&dir, "ok.obj", TRIANGLE);
    assert_eq!(ObjMesh::load(&ok).unwrap().objects.len(), 1);
    // Symlinks to regular files are fine.
    let link = dir.join("link.obj");
    std::os::unix::fs::symlink(&ok, &link).unwrap();
    assert!(ObjMesh::load(&link).is_ok());
}
