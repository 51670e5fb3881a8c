//! Build script: with the `sundials` feature, checks the SUNDIALS installation that
//! `sundials-sys` will bind to, and emits `sundials_major="N"` for the wrapper.
//!
//! `sundials-sys` generates the full bindings itself. This script only asks bindgen for the
//! configuration (version, real and index types) so a wrong installation fails here, with one
//! message that says what to install, instead of as a type error deep inside the wrapper.
//!
//! With `sundials-vendored`, sundials-sys builds the SUNDIALS 7.1.1 it vendors (double
//! precision, 64-bit indices) and nothing is probed: the major version is 7. The wrapper
//! asserts at compile time that the bindings agree with the version chosen here.

use std::env;
#[cfg(feature = "sundials")]
use std::path::{Path, PathBuf};

#[cfg(feature = "sundials")]
const INSTALL_HINT: &str = "install the Debian packages with `sudo apt-get install libsundials-dev libclang-dev` \
     (or run `make deps`), point SUNDIALS_INCLUDE_DIR at the headers, \
     build the SUNDIALS 7.1.1 that sundials-sys vendors with `--features sundials-vendored` (needs cmake), \
     or build without the CVODE backend: `cargo build --no-default-features`";

fn main() {
    println!("cargo::rerun-if-changed=build.rs");
    println!("cargo::rerun-if-env-changed=SUNDIALS_INCLUDE_DIR");
    println!("cargo::rustc-check-cfg=cfg(sundials_major, values(\"6\", \"7\"))");
    if env::var_os("CARGO_FEATURE_SUNDIALS").is_none() {
        #[allow(clippy::needless_return)]
        return;
    }
    if env::var_os("CARGO_FEATURE_SUNDIALS_VENDORED").is_some() {
        println!("cargo::rustc-cfg=sundials_major=\"7\"");
    } else {
        #[cfg(feature = "sundials")]
        sundials::check();
    }
}

/// Print one clear message and stop the build.
#[cfg(feature = "sundials")]
fn fail(message: &str) -> ! {
    // `cargo::error` shows the message once, at the top of cargo's output; stderr keeps it
    // visible for older cargo versions too.
    println!("cargo::error={message}");
    eprintln!("error: {message}");
    std::process::exit(1);
}

/// Candidate include directories: the override first, then the compiler's defaults.
#[cfg(feature = "sundials")]
fn include_dirs() -> Vec<PathBuf> {
    match env::var_os("SUNDIALS_INCLUDE_DIR") {
        Some(dir) => vec![PathBuf::from(dir)],
        None => vec![
            PathBuf::from("/usr/include"),
            PathBuf::from("/usr/local/include"),
        ],
    }
}

#[cfg(feature = "sundials")]
fn find_config_header(dirs: &[PathBuf]) -> Option<&Path> {
    dirs.iter()
        .map(PathBuf::as_path)
        .find(|dir| dir.join("sundials/sundials_config.h").is_file())
}

#[cfg(feature = "sundials")]
mod sundials {
    use super::*;

    /// Static assertions evaluated by clang while bindgen parses the configuration: the
    /// wrapper passes `&[f64]` and `i64` lengths straight to SUNDIALS.
    const PROBE: &str = r#"
#include <sundials/sundials_config.h>
#include <sundials/sundials_types.h>
_Static_assert(sizeof(sunrealtype) == sizeof(double),
               "evsim needs SUNDIALS built with double precision (sunrealtype = double)");
_Static_assert(sizeof(sunindextype) == 8 && (sunindextype)-1 < 0,
               "evsim needs SUNDIALS built with 64-bit signed indices (sunindextype = int64_t)");
"#;

    pub fn check() {
        let dirs = include_dirs();
        let Some(include) = find_config_header(&dirs) else {
            let looked: Vec<String> = dirs.iter().map(|d| d.display().to_string()).collect();
            fail(&format!(
                "SUNDIALS headers not found (no sundials/sundials_config.h under {}); {INSTALL_HINT}",
                looked.join(", ")
            ));
        };
        println!(
            "cargo::rerun-if-changed={}",
            include.join("sundials/sundials_config.h").display()
        );

        // bindgen loads libclang at run time and panics when it cannot: turn that into the
        // same one-line message.
        let generated = std::panic::catch_unwind(|| {
            bindgen::Builder::default()
                .header_contents("evsim_sundials_probe.h", PROBE)
                .clang_arg(format!("-I{}", include.display()))
                .allowlist_var("SUNDIALS_VERSION_(MAJOR|MINOR|PATCH)")
                .allowlist_var("SUNDIALS_(DOUBLE|SINGLE|EXTENDED)_PRECISION")
                .generate()
        });
        let bindings = match generated {
            Ok(Ok(bindings)) => bindings.to_string(),
            Ok(Err(err)) => fail(&format!(
                "bindgen could not read the SUNDIALS configuration under {} ({err}); \
                 clang's diagnostics above say which check failed; {INSTALL_HINT}",
                include.display()
            )),
            Err(_) => fail(&format!(
                "libclang could not be loaded for bindgen; {INSTALL_HINT}"
            )),
        };

        let major = constant(&bindings, "SUNDIALS_VERSION_MAJOR").unwrap_or_else(|| {
            fail("SUNDIALS_VERSION_MAJOR missing from sundials_config.h; is this SUNDIALS 6 or 7?")
        });
        if constant(&bindings, "SUNDIALS_DOUBLE_PRECISION").is_none() {
            fail(
                "SUNDIALS is not configured for double precision; evsim needs sunrealtype = double",
            );
        }
        if !(6..=7).contains(&major) {
            fail(&format!(
                "SUNDIALS {major} found; evsim supports SUNDIALS 6 and 7; {INSTALL_HINT}"
            ));
        }
        println!("cargo::rustc-cfg=sundials_major=\"{major}\"");
    }

    /// Value of `pub const NAME: <type> = <value>;` in bindgen's output.
    fn constant(bindings: &str, name: &str) -> Option<u64> {
        let prefix = format!("pub const {name}:");
        bindings.lines().find_map(|line| {
            let rest = line.trim().strip_prefix(&prefix)?;
            let value = rest.split('=').nth(1)?.trim().trim_end_matches(';').trim();
            value.parse().ok()
        })
    }
}
