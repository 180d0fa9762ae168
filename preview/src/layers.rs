//! The body of `GET /api/captures/{name}/layers`: what the page uploads once as textures.
//!
//! Layout: a little-endian `u32` header length, the JSON header, zero padding to a multiple of 4
//! bytes, then each plane named in the header's `planes` as `width × height` little-endian half
//! floats, rows from the top. The header also carries what the page's arithmetic needs beyond
//! the planes: frame 0's exposure and colours, the matrices between the working, capture and
//! display-referred Rec.709 spaces, and colour temperature presets, all from the colour system
//! the CLI uses.

use serde_json::json;
use symlight_core::colour::{invert3, kelvin_to_xyz, ColourSystem};

use crate::catalog::Loaded;

/// Colour temperatures offered as presets (tungsten to daylight).
pub const PRESETS_KELVIN: [u32; 6] = [2700, 3200, 4300, 5600, 6500, 9000];

/// The header's JSON and the planes in its order.
pub fn describe<'a>(
    loaded: &'a Loaded,
    system: &dyn ColourSystem,
) -> anyhow::Result<(serde_json::Value, Vec<&'a [f32]>)> {
    let solved = &loaded.solved;
    let manifest = &solved.manifest;
    let (capture, working) = (loaded.capture_space.as_str(), loaded.working_space.as_str());
    let mut names = Vec::new();
    let mut planes: Vec<&[f32]> = Vec::new();
    for (fixture, plane) in manifest.fixtures.iter().zip(&solved.beta.channels) {
        names.push(format!("beta.{fixture}"));
        planes.push(plane);
    }
    for (c, plane) in ["R", "G", "B"].iter().zip(&solved.reflectance.channels) {
        names.push(format!("reflectance.{c}"));
        planes.push(plane);
    }
    if let Some(ambient) = &solved.ambient {
        for (c, plane) in ["R", "G", "B"].iter().zip(&ambient.channels) {
            names.push(format!("ambient.{c}"));
            planes.push(plane);
        }
    }
    if let Some(lights) = &solved.lights {
        for (i, fixture) in manifest.fixtures.iter().enumerate() {
            for (c, name) in ["R", "G", "B"].iter().enumerate() {
                names.push(format!("light.{fixture}.{name}"));
                planes.push(&lights.channels[3 * i + c]);
            }
        }
    }
    let rec709 = system.canonical("lin_rec709")?;
    let captured: serde_json::Map<String, serde_json::Value> = manifest
        .fixtures
        .iter()
        .enumerate()
        .map(|(i, f)| Ok((f.clone(), json!(system.convert_colour(manifest.emit(0, i), capture, working)?))))
        .collect::<anyhow::Result<_>>()?;
    let mut presets = serde_json::Map::new();
    for kelvin in PRESETS_KELVIN {
        let xyz = kelvin_to_xyz(f64::from(kelvin), 0.0)?;
        presets.insert(format!("{kelvin}K"), json!(system.xyz_to(xyz, working)?));
    }
    let header = json!({
        "name": manifest.name,
        "width": solved.width(),
        "height": solved.height(),
        "fixtures": manifest.fixtures,
        "captureColorspace": capture,
        "workingColorspace": working,
        "exposure": manifest.frames[0].exposure,
        "ambient": solved.ambient.is_some(),
        "lights": solved.lights.is_some(),
        "planes": names,
        "captured": captured,
        "presets": presets,
        "workingToCapture": matrix(system, working, capture)?,
        "captureToWorking": matrix(system, capture, working)?,
        "rec709ToWorking": matrix(system, &rec709, working)?,
        "workingToRec709": matrix(system, working, &rec709)?,
    });
    Ok((header, planes))
}

/// The linear map `from` → `to` (row-major), through the system's D65-adapted XYZ.
pub fn matrix(system: &dyn ColourSystem, from: &str, to: &str) -> anyhow::Result<[[f64; 3]; 3]> {
    if system.canonical(from)? == system.canonical(to)? {
        return Ok([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]);
    }
    let (a, b) = (system.rgb_to_xyz(from)?, invert3(&system.rgb_to_xyz(to)?));
    Ok(std::array::from_fn(|r| std::array::from_fn(|c| (0..3).map(|k| b[r][k] * a[k][c]).sum())))
}

/// Header + planes as the binary body.
pub fn encode(header: &serde_json::Value, planes: &[&[f32]]) -> Vec<u8> {
    let text = header.to_string();
    let mut body = Vec::with_capacity(8 + text.len() + planes.iter().map(|p| p.len() * 2).sum::<usize>());
    body.extend_from_slice(&(text.len() as u32).to_le_bytes());
    body.extend_from_slice(text.as_bytes());
    while body.len() % 4 != 0 {
        body.push(0);
    }
    for plane in planes {
        for v in plane.iter() {
            body.extend_from_slice(&half::f16::from_f32(*v).to_le_bytes());
        }
    }
    body
}

/// The β planes alone (after an edit), in the layers body's layout.
pub fn encode_beta(loaded: &Loaded, beta: &symlight_core::Image) -> Vec<u8> {
    let names: Vec<String> = loaded.solved.manifest.fixtures.iter().map(|f| format!("beta.{f}")).collect();
    let planes: Vec<&[f32]> = beta.channels.iter().map(Vec::as_slice).collect();
    encode(&json!({ "width": beta.width, "height": beta.height, "planes": names }), &planes)
}
