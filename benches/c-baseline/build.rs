//! Compiles the plain-C drive against the system SUNDIALS. Without the headers it compiles
//! nothing and the crate exposes nothing (evsim's no-SUNDIALS build has no CVODE to compare).

fn main() {
    println!("cargo::rerun-if-changed=c/ev_seed.c");
    println!("cargo::rerun-if-env-changed=SUNDIALS_INCLUDE_DIR");
    println!("cargo::rustc-check-cfg=cfg(has_sundials)");
    let include = std::env::var("SUNDIALS_INCLUDE_DIR").unwrap_or_else(|_| "/usr/include".into());
    if !std::path::Path::new(&include)
        .join("cvode/cvode.h")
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
    for lib in [
        "sundials_cvode",
        "sundials_nvecserial",
        "sundials_sunmatrixdense",
        "sundials_sunlinsoldense",
    ] {
        println!("cargo::rustc-link-lib=dylib={lib}");
    }
    println!("cargo::rustc-cfg=has_sundials");
}
