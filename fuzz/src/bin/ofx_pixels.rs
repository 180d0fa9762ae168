//! AFL++ target: `symlight_ofx::fuzz::pixels` (see fuzz/README.md).
fn main() {
    afl::fuzz!(|data: &[u8]| symlight_ofx::fuzz::pixels(data));
}
