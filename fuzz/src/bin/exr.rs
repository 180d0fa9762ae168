//! AFL++ target: `symlight_core::fuzz::exr` (see fuzz/README.md).
fn main() {
    afl::fuzz!(|data: &[u8]| symlight_core::fuzz::exr(data));
}
