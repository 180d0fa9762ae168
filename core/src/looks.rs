//! Looks files (`schemas/looks.schema.json`): named sets of fixture colours and gains, shared by
//! `symlight relight --looks` and the USD rig's `look` variants.

use std::collections::BTreeMap;
use std::path::Path;

use serde::Deserialize;

use crate::colour::ColourSystem;
use crate::manifest::{Emit, ResolvedManifest};
use crate::relight::{fixture_index, Look};
use crate::schema::Schema;
use crate::{Error, Result};

/// The JSON Schema every looks file must satisfy.
pub const SCHEMA: &str = include_str!("../../schemas/looks.schema.json");

#[derive(Debug, Clone, Deserialize)]
struct LooksFile {
    #[allow(dead_code)]
    symlight: u32,
    colorspace: Option<String>,
    looks: BTreeMap<String, BTreeMap<String, Setting>>,
}

#[derive(Debug, Clone, Deserialize)]
struct Setting {
    colour: Option<Emit>,
    gain: Option<f32>,
}

/// A named look, resolved against one solved capture.
#[derive(Debug, Clone, PartialEq)]
pub struct NamedLook {
    /// The look's name.
    pub name: String,
    /// Colours and gains per fixture, in the capture's working space.
    pub look: Look,
}

static LOOKS_SCHEMA: Schema = Schema::new(SCHEMA);

/// Read a looks file and resolve it for `manifest` (a solved capture's, in its capture space):
/// colours are converted from the file's `colorspace` (default: `working`, the working space
/// people give colours in) into the capture space through `system`.
pub fn load(
    path: &Path,
    manifest: &ResolvedManifest,
    system: &dyn ColourSystem,
    working: &str,
) -> Result<Vec<NamedLook>> {
    let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
    parse(&text, path, manifest, system, working)
}

/// [`load`] on text already read; `path` names the file in errors.
///
/// ```
/// use symlight_core::{colour::LinearSpaces, looks, ResolvedManifest};
///
/// let manifest = ResolvedManifest::parse(r#"{"symlight": 1, "name": "doc", "colorspace": "ACEScg",
///     "fixtures": ["key", "fill"],
///     "frames": [{"image": "A.exr", "emit": {"key": [0.7, 0.2, 0.1], "fill": [0.1, 0.2, 0.7]}},
///                {"image": "B.exr", "emit": {"key": [0.1, 0.2, 0.7], "fill": [0.7, 0.2, 0.1]}}]}"#,
///     "doc.json".as_ref())?;
/// let text = r#"{"symlight": 1, "looks": {"night": {"key": {"gain": 0.2}, "fill": {"colour": [0.2, 0.3, 1.0]}}}}"#;
/// let night = &looks::parse(text, "looks.json".as_ref(), &manifest, &LinearSpaces, "ACEScg")?[0];
/// assert_eq!((night.name.as_str(), night.look.gains[0]), ("night", 0.2));
/// # Ok::<(), symlight_core::Error>(())
/// ```
pub fn parse(
    text: &str,
    path: &Path,
    manifest: &ResolvedManifest,
    system: &dyn ColourSystem,
    working: &str,
) -> Result<Vec<NamedLook>> {
    let fail = |message: String| Error::manifest(path, message);
    let value: serde_json::Value = serde_json::from_str(text).map_err(|e| fail(format!("not valid JSON: {e}")))?;
    LOOKS_SCHEMA.check(&value, path)?;
    let file: LooksFile = serde_json::from_value(value).map_err(|e| fail(format!("not a looks file: {e}")))?;
    let capture = &manifest.colorspace;
    let space = match &file.colorspace {
        Some(name) => system.canonical(name).map_err(|e| fail(format!("/colorspace: {e}")))?,
        None => working.to_string(),
    };
    let mut looks = Vec::new();
    for (name, settings) in &file.looks {
        let mut look = Look::captured(manifest);
        for (fixture, setting) in settings {
            let at = |e: String| fail(format!("/looks/{name}/{fixture}: {e}"));
            let i = fixture_index(manifest, fixture).map_err(|e| at(e.to_string()))?;
            if let Some(colour) = setting.colour {
                look.colours[i] = colour.in_space(system, &space, capture).map_err(|e| at(e.to_string()))?;
            }
            if let Some(gain) = setting.gain {
                look.gains[i] = gain;
            }
        }
        looks.push(NamedLook { name: name.clone(), look });
    }
    Ok(looks)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::colour::LinearSpaces;

    fn manifest() -> ResolvedManifest {
        let text = serde_json::json!({
            "symlight": 1, "name": "t", "colorspace": "ACEScg", "fixtures": ["key", "fill"],
            "frames": [ {"image": "A.exr", "emit": {"key": [0.7, 0.2, 0.1], "fill": [0.1, 0.2, 0.7]}},
                        {"image": "B.exr", "emit": {"key": [0.1, 0.2, 0.7], "fill": [0.7, 0.2, 0.1]}} ] });
        ResolvedManifest::parse(&text.to_string(), Path::new("m.json")).unwrap()
    }

    #[test]
    fn looks_resolve_against_the_capture() {
        let text = r#"{"symlight": 1, "looks": {"warm": {"key": {"colour": [1, 0.5, 0.2], "gain": 2}}, "dark": {"fill": {"gain": 0}}}}"#;
        let looks = parse(text, Path::new("l.json"), &manifest(), &LinearSpaces, "ACEScg").unwrap();
        assert_eq!(looks.len(), 2);
        let warm = &looks.iter().find(|l| l.name == "warm").unwrap().look;
        assert_eq!(warm.colours, vec![[1.0, 0.5, 0.2], [0.1, 0.2, 0.7]]);
        assert_eq!(warm.gains, vec![2.0, 1.0]);
    }

    #[test]
    fn unknown_fixture_and_schema_errors_say_where() {
        let err = parse(
            r#"{"symlight": 1, "looks": {"x": {"rim": {"gain": 1}}}}"#,
            Path::new("l.json"),
            &manifest(),
            &LinearSpaces,
            "ACEScg",
        )
        .unwrap_err()
        .to_string();
        assert!(err.contains("l.json: /looks/x/rim: no fixture \"rim\""), "{err}");
        let err = parse(
            r#"{"symlight": 1, "looks": {"x": {"key": {"gain": -1}}}}"#,
            Path::new("l.json"),
            &manifest(),
            &LinearSpaces,
            "ACEScg",
        )
        .unwrap_err()
        .to_string();
        assert!(err.contains("schema violation at /looks/x/key/gain"), "{err}");
    }
}
