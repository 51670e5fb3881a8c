//! Compiles the plain-C drive against the system SUNDIALS. Without the headers it compiles
//! nothing and the crate exposes nothing (evsim's no-SUNDIALS build has no CVODE to compare).
//!
//! Nor when evsim is built on its vendored SUNDIALS 7 (`sundials-vendored` turns on this
//! crate's `vendored-sundials`): the C code is written for the system's SUNDIALS 6, and its
//! dylibs would sit in one process beside the static SUNDIALS 7 evsim links, with the same
//! symbol names.

fn main() {
    println!("cargo::rerun-if-changed=c/ev_seed.c");
    println!("cargo::rerun-if-env-changed=SUNDIALS_INCLUDE_DIR");
    println!("cargo::rustc-check-cfg=cfg(has_sundials)");
    if std::env::var_os("CARGO_FEATURE_VENDORED_SUNDIALS").is_some() {
        return;
    }
    let include = std::env::var("SUNDIALS_INCLUDE_DIR").unwrap_or_else(|_| "/usr/include".into());
    if !std::path::Path::new(&include)
        .join("cvodes/cvodes.h")
        .is_file()
    {
        println!("cargo::warning=SUNDIALS headers not found: the C baseline is not built");
        return;
    }
    cc::Build::new()
        .file("c/ev_seed.c")
        .include(&include)
        .opt_level(3)
        .flag_if_supported("-std=c99")
        .compile("ev_seed");
    // CVODES, not CVODE: evsim links CVODES, and the two export the same symbols.
    for lib in [
        "sundials_cvodes",
        "sundials_nvecserial",
        "sundials_sunmatrixdense",
        "sundials_sunlinsoldense",
    ] {
        println!("cargo::rustc-link-lib=dylib={lib}");
    }
    println!("cargo::rustc-cfg=has_sundials");
}
