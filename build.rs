//! Packs the binary's relative relocations (DT_RELR) where the linker and C library allow:
//! the editor's half million of them otherwise cost 13 MB of memory and their start-up
//! time in every headless command.

use std::process::Command;

fn main() {
    println!("cargo:rerun-if-changed=build.rs");
    println!("cargo:rerun-if-env-changed=CC");
    let linux_gnu = std::env::var("CARGO_CFG_TARGET_OS").as_deref() == Ok("linux")
        && std::env::var("CARGO_CFG_TARGET_ENV").as_deref() == Ok("gnu");
    if !linux_gnu {
        return;
    }
    // An older linker rejects the option: try it on an empty program first.
    let out = std::path::PathBuf::from(std::env::var("OUT_DIR").unwrap_or_default());
    let src = out.join("relr_probe.c");
    if std::fs::write(&src, "int main(void) { return 0; }\n").is_err() {
        return;
    }
    let cc = std::env::var("CC").unwrap_or_else(|_| "cc".into());
    let ok = Command::new(cc)
        .arg(&src)
        .arg("-o")
        .arg(out.join("relr_probe"))
        .arg("-Wl,-z,pack-relative-relocs")
        .status()
        .is_ok_and(|s| s.success());
    if ok {
        println!("cargo:rustc-link-arg-bins=-Wl,-z,pack-relative-relocs");
    }
}
