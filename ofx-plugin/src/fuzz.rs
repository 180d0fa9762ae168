//! The fuzz harness of the host's pixel access (feature `fuzz`): arbitrary bytes become an image
//! description (bounds, origin, row bytes, depth, channels), a render window, and the image's
//! memory; reading rows, the float fast path and writing the window must answer with a result or
//! an error, never a panic. Run under AFL++ by `fuzz/` and, bounded, by this crate's tests.
//!
//! Layout of the input: byte 0 depth, 1 components, 2–17 x1, y1, width, height (i32 LE), 18–25
//! row bytes (i64 LE), 26–29 origin (u32 LE), 30–45 the window (i32 LE, relative to x1, y1),
//! 46–49 the row read and its start (i16 LE each), then the pixels.

use crate::ffi::{Depth, ImageDesc, Window};
use crate::pixels::{Pixels, PixelsMut};

const HEADER: usize = 50;

/// One fuzz case (see the module docs for the byte layout).
pub fn pixels(data: &[u8]) {
    if data.len() < HEADER {
        return;
    }
    let i32_at = |at: usize| i32::from_le_bytes(data[at..at + 4].try_into().expect("four bytes"));
    let depth = [Depth::Byte, Depth::Short, Depth::Half, Depth::Float][usize::from(data[0] % 4)];
    let components = u32::from(data[1] % 6);
    let (x1, y1) = (i32_at(2), i32_at(6));
    let (x2, y2) = (x1.saturating_add(i32_at(10)), y1.saturating_add(i32_at(14)));
    let row_bytes = i64::from_le_bytes(data[18..26].try_into().expect("eight bytes"));
    let origin = u32::from_le_bytes(data[26..30].try_into().expect("four bytes")) as usize;
    let desc = ImageDesc { present: true, x1, y1, x2, y2, origin, row_bytes, components, depth };
    let window = Window {
        x1: x1.saturating_add(i32_at(30)),
        y1: y1.saturating_add(i32_at(34)),
        x2: x1.saturating_add(i32_at(38)),
        y2: y1.saturating_add(i32_at(42)),
    };
    let row = i32::from(i16::from_le_bytes([data[46], data[47]]));
    let start = i32::from(i16::from_le_bytes([data[48], data[49]]));
    let mut bytes = data[HEADER..].to_vec();
    if let Ok(Some(input)) = Pixels::new("Source", &desc, &bytes) {
        let len = usize::from(data[1] / 6 % 16) + 1;
        let mut planes = vec![vec![0.0f32; len]; 4];
        let mut refs: Vec<&mut [f32]> = planes.iter_mut().map(Vec::as_mut_slice).collect();
        let _ = input.read_row(y1.saturating_add(row), x1.saturating_add(start), &mut refs, &[0.0; 4]);
        let _ = input.float_row(y1.saturating_add(row), x1.saturating_add(start), len);
    }
    if let Ok(output) = PixelsMut::new("Output", &desc, &mut bytes) {
        if let Ok(mut rows) = output.rows(window) {
            for out in rows.iter_mut() {
                let planes: Vec<Vec<f32>> = (0..4).map(|_| vec![0.5; out.pixels()]).collect();
                let planes: Vec<&[f32]> = planes.iter().map(Vec::as_slice).collect();
                out.write(&planes);
            }
        }
    }
}
