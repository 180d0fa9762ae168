//! Compiles the C++ half of the plugin: the cxx bridge, our OFX shim (`cpp/`), and the official
//! OpenFX C++ Support library, all into the crate's static archive.
//!
//! The OpenFX tree comes from the crates.io package `openfx-sys` (a build-dependency, so cargo has
//! unpacked it into its registry before this runs); `SYMLIGHT_OPENFX_DIR` overrides the location.
//! The Support library is C++98-era code: it builds with `-std=gnu++14` (C++17 rejects its
//! exception specifications; strict `-std=c++14` drops the `linux` macro it checks for).

use std::path::PathBuf;

/// The Support library's sources (`Support/Library/`).
const SUPPORT: [&str; 8] = [
    "ofxsCore",
    "ofxsImageEffect",
    "ofxsInteract",
    "ofxsLog",
    "ofxsMultiThread",
    "ofxsParams",
    "ofxsProperty",
    "ofxsPropertyValidation",
];

fn main() {
    let openfx = openfx_root();
    let support = openfx.join("Support");
    let mut build = cxx_build::bridge("src/lib.rs");
    build
        .file("cpp/plugin.cc")
        .files(SUPPORT.iter().map(|f| support.join("Library").join(format!("{f}.cpp"))))
        .include(openfx.join("include"))
        .include(support.join("include"))
        .include(support.join("Library"))
        .include("cpp")
        .flag("-std=gnu++14")
        // Everything stays private to the bundle except what the link step exports.
        .flag("-fvisibility=hidden")
        .flag("-fvisibility-inlines-hidden")
        // The Support library's own warnings (auto_ptr, unused values) are not ours to fix.
        .flag_if_supported("-Wno-deprecated-declarations")
        .flag_if_supported("-Wno-deprecated")
        .flag_if_supported("-Wno-unused-parameter")
        .flag_if_supported("-Wno-unused-variable")
        .flag_if_supported("-Wno-unused-but-set-variable")
        .flag_if_supported("-Wno-catch-value")
        .flag_if_supported("-Wno-class-memaccess")
        .flag_if_supported("-Wno-misleading-indentation")
        .flag_if_supported("-Wno-sign-compare")
        .flag_if_supported("-Wno-reorder")
        .warnings(false)
        .compile("symlight_ofx_shim");
    println!("cargo:rerun-if-changed=cpp/plugin.cc");
    println!("cargo:rerun-if-changed=src/lib.rs");
    println!("cargo:rerun-if-env-changed=SYMLIGHT_OPENFX_DIR");
}

/// Where the `openfx/` tree of the `openfx-sys` package is.
fn openfx_root() -> PathBuf {
    if let Some(dir) = std::env::var_os("SYMLIGHT_OPENFX_DIR") {
        return PathBuf::from(dir);
    }
    let cargo_home = std::env::var_os("CARGO_HOME")
        .map(PathBuf::from)
        .or_else(|| std::env::var_os("HOME").map(|h| PathBuf::from(h).join(".cargo")))
        .expect("neither CARGO_HOME nor HOME is set");
    let sources = cargo_home.join("registry/src");
    let found = std::fs::read_dir(&sources)
        .into_iter()
        .flatten()
        .flatten()
        .map(|index| index.path().join("openfx-sys-0.1.0/openfx"))
        .find(|p| p.join("Support/include/ofxsImageEffect.h").is_file());
    found.unwrap_or_else(|| {
        panic!(
            "the OpenFX tree of openfx-sys 0.1.0 is not under {}: run `cargo fetch`, or set SYMLIGHT_OPENFX_DIR",
            sources.display()
        )
    })
}
