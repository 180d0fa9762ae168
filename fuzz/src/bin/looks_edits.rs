//! AFL++ target: `symlight_core::fuzz::looks_and_edits` (see fuzz/README.md).
fn main() {
    afl::fuzz!(|data: &[u8]| symlight_core::fuzz::looks_and_edits(data));
}
