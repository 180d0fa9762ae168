//! Builds the C++ halves of the optional OpenColorIO (`ocio`) and OpenImageIO (`oiio`) bridges.
//! Without those features this script does nothing and the crate links no C++ library.

fn main() {
    #[cfg(feature = "ocio")]
    bridge("OpenColorIO", "src/colour/ocio.rs", "cpp/ocio_bridge.cc", "cpp/ocio_bridge.h", "symlight-ocio");
    #[cfg(feature = "oiio")]
    bridge("OpenImageIO", "src/io/oiio.rs", "cpp/oiio_bridge.cc", "cpp/oiio_bridge.h", "symlight-oiio");
}

#[cfg(any(feature = "ocio", feature = "oiio"))]
fn bridge(package: &str, rust: &str, cc: &str, header: &str, name: &str) {
    let library = pkg_config::Config::new().probe(package).unwrap_or_else(|e| {
        panic!(
            "{package} not found by pkg-config ({e}); on Debian/Ubuntu: apt-get install lib{}-dev",
            package.to_lowercase()
        )
    });
    cxx_build::bridge(rust)
        .file(cc)
        .includes(&library.include_paths)
        .std("c++17")
        .flag_if_supported("-w")
        .compile(name);
    for path in [rust, cc, header] {
        println!("cargo:rerun-if-changed={path}");
    }
}
