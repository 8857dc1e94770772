//! Puts `memory.x` where the linker finds it and links with cortex-m-rt's `link.x` (and defmt's `defmt.x` with the
//! `defmt` feature).

use std::path::PathBuf;

fn main() {
    let out = PathBuf::from(std::env::var_os("OUT_DIR").expect("cargo sets OUT_DIR"));
    std::fs::write(out.join("memory.x"), include_bytes!("memory.x")).expect("writing memory.x into OUT_DIR");
    println!("cargo:rustc-link-search={}", out.display());
    println!("cargo:rerun-if-changed=memory.x");
    println!("cargo:rerun-if-changed=build.rs");
    // The board's configuration is read with option_env! in dexmouse-board; rebuild when it changes.
    println!("cargo:rerun-if-env-changed=DEXMOUSE_LOOP_RATE_HZ");
    println!("cargo:rerun-if-env-changed=DEXMOUSE_HOST_BAUD");

    println!("cargo:rustc-link-arg-bins=--nmagic");
    println!("cargo:rustc-link-arg-bins=-Tlink.x");
    if std::env::var_os("CARGO_FEATURE_DEFMT").is_some() {
        println!("cargo:rustc-link-arg-bins=-Tdefmt.x");
    }
}
