//! Files in and out that never hurt: inputs must be regular files within a size cap (a device
//! or a FIFO could be read forever), and outputs never replace what is not a regular file.

use crate::error::{InputError, Result};
use std::io::{Read, Write};
use std::path::{Path, PathBuf};

/// What a path is, in words, when it is not a regular file (`None` when it is one).
fn not_regular(meta: &std::fs::Metadata) -> Option<&'static str> {
    use std::os::unix::fs::FileTypeExt;
    let t = meta.file_type();
    if t.is_file() {
        None
    } else if t.is_dir() {
        Some("a directory")
    } else if t.is_fifo() {
        Some("a FIFO (named pipe)")
    } else if t.is_char_device() {
        Some("a character device")
    } else if t.is_block_device() {
        Some("a block device")
    } else if t.is_socket() {
        Some("a socket")
    } else {
        Some("not a regular file")
    }
}

/// Reads an input file: a regular file (symlinks followed) of at most `max` bytes. `what`
/// names the expected content in messages ("an OBJ file").
pub fn read_input(path: &Path, what: &str, max: u64) -> Result<Vec<u8>> {
    let meta = std::fs::metadata(path)
        .map_err(|e| InputError::file(path, None, format!("cannot open: {e}")))?;
    if let Some(kind) = not_regular(&meta) {
        return Err(InputError::file(
            path,
            None,
            format!("is {kind}, not {what}"),
        ));
    }
    if meta.len() > max {
        return Err(InputError::file(
            path,
            None,
            format!(
                "is {} bytes, larger than the limit of {} bytes for {what}",
                meta.len(),
                max
            ),
        ));
    }
    let file = std::fs::File::open(path)
        .map_err(|e| InputError::file(path, None, format!("cannot open: {e}")))?;
    // The file may grow while it is read: never take more than the cap.
    let mut bytes = Vec::with_capacity(meta.len() as usize);
    file.take(max + 1)
        .read_to_end(&mut bytes)
        .map_err(|e| InputError::file(path, None, format!("cannot read: {e}")))?;
    if bytes.len() as u64 > max {
        return Err(InputError::file(
            path,
            None,
            format!("grew past the limit of {max} bytes for {what} while it was read"),
        ));
    }
    Ok(bytes)
}

/// Writes an output file.
///
/// * `-` is standard output.
/// * A character device or FIFO (`/dev/null`, `/dev/stdout`, a pipe) is written to as a
///   stream: never replaced.
/// * A regular file, or a new one, is replaced atomically: written to a temporary file in the
///   same folder, synced, then renamed over it, with the old file's permissions kept, so a
///   reader never sees half a file and a failed write leaves the old one as it was.
/// * A symlink is followed: its target is what gets replaced, and the link stays.
/// * A directory (or a socket) is refused.
pub fn write_output(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    if path.as_os_str() == "-" {
        let mut out = std::io::stdout().lock();
        out.write_all(bytes)?;
        return out.flush();
    }
    let target = resolve_links(path)?;
    match std::fs::metadata(&target) {
        Ok(meta) => match not_regular(&meta) {
            None => replace_atomically(&target, bytes, Some(meta.permissions())),
            Some("a FIFO (named pipe)") | Some("a character device") => {
                let mut f = std::fs::OpenOptions::new().write(true).open(&target)?;
                f.write_all(bytes)?;
                f.flush()
            }
            Some(kind) => Err(std::io::Error::other(format!(
                "{} is {kind}: not replaced",
                target.display()
            ))),
        },
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
            replace_atomically(&target, bytes, None)
        }
        Err(e) => Err(e),
    }
}

/// The file a path finally names: symlinks followed one by one (a dangling link names the
/// file it would create).
fn resolve_links(path: &Path) -> std::io::Result<PathBuf> {
    let mut p = path.to_path_buf();
    for _ in 0..40 {
        match std::fs::symlink_metadata(&p) {
            Ok(m) if m.file_type().is_symlink() => {
                let link = std::fs::read_link(&p)?;
                p = match p.parent() {
                    Some(dir) if link.is_relative() => dir.join(link),
                    _ => link,
                };
            }
            _ => return Ok(p),
        }
    }
    Err(std::io::Error::other(format!(
        "{}: too many levels of symbolic links",
        path.display()
    )))
}

fn replace_atomically(
    path: &Path,
    bytes: &[u8],
    permissions: Option<std::fs::Permissions>,
) -> std::io::Result<()> {
    let dir = match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d,
        _ => Path::new("."),
    };
    let name = path
        .file_name()
        .ok_or_else(|| std::io::Error::other("output path has no file name"))?;
    let tmp = dir.join(format!(
        ".{}.tmp{}",
        name.to_string_lossy(),
        std::process::id()
    ));
    let result = (|| {
        let mut f = std::fs::File::create(&tmp)?;
        f.write_all(bytes)?;
        if let Some(p) = permissions {
            f.set_permissions(p)?;
        }
        f.sync_all()?;
        std::fs::rename(&tmp, path)
    })();
    if result.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    result
}
