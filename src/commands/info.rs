//! `symlight info FILE [--json]`: what a solved or relit EXR, a capture manifest, a looks file or
//! a light rig holds — fixtures, captured colours, capture and working spaces, layers, looks and
//! provenance — read from headers and text only, never a pixel.

use std::path::Path;

use anyhow::{bail, Context};
use serde_json::{json, Map, Value};
use symlight_core::io::{self, ExrHeader};
use symlight_core::manifest::ResolvedManifest;
use symlight_core::Capture;

pub fn run(file: &Path, as_json: bool) -> anyhow::Result<()> {
    let info = describe(file)?;
    if as_json {
        println!("{}", serde_json::to_string_pretty(&info)?);
    } else {
        print_value(&info, 0);
    }
    Ok(())
}

/// The file's description, by what it is.
fn describe(file: &Path) -> anyhow::Result<Value> {
    let extension = file.extension().and_then(|e| e.to_str()).map(str::to_ascii_lowercase).unwrap_or_default();
    let mut info = match extension.as_str() {
        "exr" => exr(file)?,
        "json" => json_file(file)?,
        "usda" => rig(file)?,
        _ => bail!("{}: not an EXR, a manifest or looks file (.json) or a light rig (.usda)", file.display()),
    };
    info.insert("file".into(), file.display().to_string().into());
    Ok(Value::Object(info))
}

fn exr(file: &Path) -> anyhow::Result<Map<String, Value>> {
    let header = io::read_header(file)?;
    let attribute = |name: &str| header.attribute(name).map(str::to_string);
    let mut info = Map::new();
    info.insert("width".into(), header.width.into());
    info.insert("height".into(), header.height.into());
    info.insert("layers".into(), layers(&header));
    info.insert("compression".into(), header.compression.clone().into());
    if let Some(text) = attribute(io::MANIFEST_ATTRIBUTE) {
        let manifest = ResolvedManifest::parse(&text, file).context("its symlight:manifest attribute")?;
        info.insert("kind".into(), "solved".into());
        let capture = attribute(io::CAPTURE_COLORSPACE_ATTRIBUTE).or(attribute(io::COLORSPACE_ATTRIBUTE));
        info.insert("capture_colorspace".into(), capture.into());
        info.insert("working_colorspace".into(), attribute(io::WORKING_COLORSPACE_ATTRIBUTE).into());
        describe_manifest(&manifest, &mut info);
        info.insert("provenance".into(), provenance(&header, &["symlight:version"]));
    } else if let Some(lights) = attribute("symlight:lights") {
        info.insert("kind".into(), "relit".into());
        info.insert("colorspace".into(), attribute(io::COLORSPACE_ATTRIBUTE).into());
        info.insert("look".into(), attribute("symlight:look").into());
        info.insert("lights".into(), serde_json::from_str(&lights).unwrap_or(Value::String(lights)));
        info.insert("provenance".into(), provenance(&header, &["symlight:solved", "symlight:ambient"]));
    } else {
        info.insert("kind".into(), "image".into());
        info.insert("colorspace".into(), attribute(io::COLORSPACE_ATTRIBUTE).into());
    }
    if let Some(c) = header.tags.chromaticities {
        info.insert("chromaticities".into(), json!({"red": c.red, "green": c.green, "blue": c.blue, "white": c.white}));
    }
    Ok(info)
}

/// Channels grouped by layer (`beta.key` → layer `beta`), each with its sample types.
fn layers(header: &ExrHeader) -> Value {
    let mut layers: Vec<(String, Vec<String>, Vec<String>)> = Vec::new();
    for (name, kind) in &header.channels {
        let (layer, channel) = name.rsplit_once('.').unwrap_or(("", name));
        let layer = if layer.is_empty() { "(unnamed)".to_string() } else { layer.to_string() };
        match layers.iter_mut().find(|(l, _, _)| *l == layer) {
            Some((_, channels, kinds)) => {
                channels.push(channel.to_string());
                if !kinds.contains(kind) {
                    kinds.push(kind.clone());
                }
            }
            None => layers.push((layer, vec![channel.to_string()], vec![kind.clone()])),
        }
    }
    Value::Array(
        layers
            .into_iter()
            .map(|(layer, channels, kinds)| json!({"layer": layer, "channels": channels, "type": kinds.join("/")}))
            .collect(),
    )
}

/// An `f32` as the shortest decimal that reads back to it (0.07, not 0.07000000029802322).
pub fn tidy(value: f32) -> f64 {
    format!("{value}").parse().unwrap_or(f64::from(value))
}

fn provenance(header: &ExrHeader, names: &[&str]) -> Value {
    let found = header.text_attributes.iter().filter(|(k, _)| names.contains(&k.as_str()));
    Value::Object(found.map(|(k, v)| (k.clone(), Value::String(v.clone()))).collect())
}

/// Fixtures, each frame's colours (the captured looks), the ambient frame, the noise model.
fn describe_manifest(manifest: &ResolvedManifest, info: &mut Map<String, Value>) {
    info.insert("name".into(), manifest.name.clone().into());
    info.insert("fixtures".into(), manifest.fixtures.clone().into());
    let frames: Vec<Value> = (0..manifest.frames.len())
        .map(|k| {
            let colours: Map<String, Value> = manifest
                .fixtures
                .iter()
                .enumerate()
                .map(|(i, f)| (f.clone(), json!(manifest.emit(k, i).map(tidy))))
                .collect();
            json!({"image": manifest.frames[k].image, "emit": colours, "exposure": manifest.frames[k].exposure})
        })
        .collect();
    info.insert("captured".into(), frames.into());
    info.insert("ambient".into(), manifest.ambient.clone().into());
    if let Some(noise) = &manifest.noise {
        info.insert("noise".into(), json!({"read": noise.read, "shot": noise.shot}));
    }
}

fn json_file(file: &Path) -> anyhow::Result<Map<String, Value>> {
    let text = std::fs::read_to_string(file).with_context(|| format!("cannot read {}", file.display()))?;
    let value: Value = serde_json::from_str(&text).with_context(|| format!("{}: not valid JSON", file.display()))?;
    let mut info = Map::new();
    if value.get("frames").is_some() {
        let capture = Capture::load(file)?;
        let manifest = &capture.manifest;
        info.insert("kind".into(), "manifest".into());
        info.insert("colorspace".into(), manifest.colorspace.clone().into());
        info.insert("emit_colorspace".into(), manifest.emit_colorspace.clone().into());
        info.insert("name".into(), manifest.name.clone().into());
        info.insert("fixtures".into(), manifest.fixtures.clone().into());
        let frames = value.get("frames").cloned().unwrap_or_default();
        info.insert("captured".into(), frames);
        info.insert("ambient".into(), manifest.ambient.clone().into());
    } else if let Some(looks) = value.get("looks").and_then(Value::as_object) {
        info.insert("kind".into(), "looks".into());
        info.insert("colorspace".into(), value.get("colorspace").cloned().unwrap_or(Value::Null));
        info.insert("looks".into(), Value::Object(looks.clone()));
    } else {
        bail!("{}: neither a capture manifest (\"frames\") nor a looks file (\"looks\")", file.display());
    }
    Ok(info)
}

/// A rig as `symlight ingest` writes it: its lights, their capture attributes, and per look
/// variant the colour × intensity of each light.
fn rig(file: &Path) -> anyhow::Result<Map<String, Value>> {
    let text = std::fs::read_to_string(file).with_context(|| format!("cannot read {}", file.display()))?;
    if !text.starts_with("#usda") {
        bail!("{}: not a USD text layer (#usda)", file.display());
    }
    let quoted = |line: &str| line.split('"').nth(1).map(str::to_string);
    let value_of = |line: &str| line.split_once('=').map(|(_, v)| v.trim().to_string());
    let (mut lights, mut looks) = (Vec::new(), Map::new());
    let (mut look, mut light): (Option<String>, Option<String>) = (None, None);
    let mut defs = false;
    let mut attributes = Map::new();
    let mut colour: Option<[f64; 3]> = None;
    for line in text.lines().map(str::trim) {
        let light_def = line.split_whitespace().nth(1).is_some_and(|kind| kind.ends_with("Light"));
        if line.starts_with("def ") && light_def {
            light = quoted(line);
            lights.extend(light.clone());
            (look, defs) = (None, true);
        } else if line.ends_with('{') && line.starts_with('"') && !defs {
            look = quoted(line);
        } else if line.starts_with("over ") {
            light = quoted(line);
        } else if let (Some(l), Some(f)) = (&look, &light) {
            if line.starts_with("color3f inputs:color") {
                let numbers: Vec<f64> = value_of(line)
                    .unwrap_or_default()
                    .trim_matches(['(', ')'])
                    .split(',')
                    .filter_map(|v| v.trim().parse().ok())
                    .collect();
                colour = numbers.try_into().ok();
            } else if line.starts_with("float inputs:intensity") {
                let intensity: f64 = value_of(line).and_then(|v| v.parse().ok()).unwrap_or(1.0);
                let rgb = colour.take().unwrap_or([1.0; 3]).map(|c| tidy((c * intensity) as f32));
                let entry = looks.entry(l.clone()).or_insert_with(|| Value::Object(Map::new()));
                entry[f.as_str()] = json!({ "colour": rgb });
            }
        } else if light.is_some() && line.starts_with("uniform") && line.contains("symlight:") {
            let key = line.split_whitespace().nth(2).unwrap_or_default().to_string();
            if key == "symlight:fixtureName" || key == "symlight:betaChannel" {
                continue; // per light, not of the rig
            }
            let value = value_of(line).unwrap_or_default().trim_matches(['"', '@']).to_string();
            attributes.entry(key).or_insert(Value::String(value));
        }
    }
    let mut info = Map::new();
    info.insert("kind".into(), "rig".into());
    info.insert("fixtures".into(), lights.into());
    info.insert("colorspace".into(), attributes.get("symlight:colorSpace").cloned().unwrap_or(Value::Null));
    info.insert("looks".into(), Value::Object(looks));
    info.insert("provenance".into(), Value::Object(attributes));
    Ok(info)
}

/// The description as indented `key: value` lines.
fn print_value(value: &Value, depth: usize) {
    let pad = "  ".repeat(depth);
    match value {
        Value::Object(map) => {
            for (key, v) in map {
                match v {
                    Value::Object(_) => {
                        println!("{pad}{key}:");
                        print_value(v, depth + 1);
                    }
                    Value::Array(items) if items.iter().any(|i| i.is_object()) => {
                        println!("{pad}{key}:");
                        for item in items {
                            println!("{pad}  -");
                            print_value(item, depth + 2);
                        }
                    }
                    Value::Null => println!("{pad}{key}: -"),
                    _ => println!("{pad}{key}: {}", scalar(v)),
                }
            }
        }
        other => println!("{pad}{}", scalar(other)),
    }
}

fn scalar(value: &Value) -> String {
    match value {
        Value::String(s) => s.clone(),
        Value::Array(items) => items.iter().map(scalar).collect::<Vec<_>>().join(", "),
        other => other.to_string(),
    }
}
