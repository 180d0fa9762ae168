//! AFL++ target: `symlight_core::fuzz::manifest` (see fuzz/README.md).
fn main() {
    afl::fuzz!(|data: &[u8]| symlight_core::fuzz::manifest(data));
}
