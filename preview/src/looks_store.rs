//! Saving a look chosen on set: into the capture's looks file (`schemas/looks.schema.json`,
//! colours in the working space, merged by look name) and, where the capture has one, its USD
//! rig (one variant per look), so `symlight relight --look` and the lighting department see it.
//!
//! Saves are serialised by one lock and every file is written atomically (temporary file, then
//! rename), so two browsers saving at once lose neither look, and a reader never sees half a
//! file. The merged file is checked by the core's own looks parser before anything is written.

use std::collections::BTreeMap;
use std::sync::Mutex;

use serde::Deserialize;
use serde_json::{json, Map, Value};
use symlight_core::colour::ColourSystem;
use symlight_core::{io, looks};

use crate::catalog::Loaded;

/// A light as the page and the render API give it: a colour in the working space and a gain.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields)]
pub struct LightSetting {
    /// Linear RGB in the working space.
    pub colour: [f32; 3],
    /// Intensity gain.
    #[serde(default = "one")]
    pub gain: f32,
}

fn one() -> f32 {
    1.0
}

/// `{"<fixture>": {"colour": [r, g, b], "gain": g}}`.
pub type Lights = BTreeMap<String, LightSetting>;

static SAVING: Mutex<()> = Mutex::new(());

/// The rule for look names (the looks schema's).
pub fn valid_name(name: &str) -> bool {
    let mut chars = name.chars();
    chars.next().is_some_and(|c| c.is_ascii_alphanumeric() || c == '_')
        && name.len() <= 64
        && chars.all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-')
}

/// Save `lights` as look `name` of `loaded`; returns the files written.
pub fn save(loaded: &Loaded, name: &str, lights: &Lights, system: &dyn ColourSystem) -> anyhow::Result<Vec<String>> {
    anyhow::ensure!(valid_name(name), "look name {name:?}: letters, digits, _ and - (at most 64), not starting with -");
    let manifest = &loaded.solved.manifest;
    for (fixture, light) in lights {
        anyhow::ensure!(
            manifest.fixtures.contains(fixture),
            "no fixture {fixture:?} (fixtures: {})",
            manifest.fixtures.join(", ")
        );
        anyhow::ensure!(
            light.colour.iter().chain([&light.gain]).all(|v| v.is_finite() && *v >= 0.0 && *v <= 1e6),
            "{fixture}: colours and gains must be finite, 0 to 1e6"
        );
    }
    let _one_at_a_time = SAVING.lock().unwrap_or_else(|p| p.into_inner());
    let path = &loaded.entry.looks;
    let mut file: Value = match std::fs::read_to_string(path) {
        Ok(text) => {
            serde_json::from_str(&text).map_err(|e| anyhow::anyhow!("{}: not valid JSON: {e}", path.display()))?
        }
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
            json!({ "symlight": 1, "colorspace": loaded.working_space, "looks": {} })
        }
        Err(e) => anyhow::bail!("{}: {e}", path.display()),
    };
    // Colours are stored in the file's space (the working space for files this writes).
    let space = file.get("colorspace").and_then(Value::as_str).unwrap_or(&loaded.working_space).to_string();
    let mut settings = Map::new();
    for (fixture, light) in lights {
        let colour = system.convert_colour(light.colour, &loaded.working_space, &space)?;
        settings.insert(fixture.clone(), json!({ "colour": colour, "gain": light.gain }));
    }
    file["looks"][name] = Value::Object(settings);
    let text = serde_json::to_string_pretty(&file)?;
    let named = looks::parse(&text, path, manifest, system, &loaded.working_space)?;
    let mut written = vec![path.display().to_string()];
    io::write_text(path, &text)?;
    if let Some(rig) = &loaded.entry.rig {
        symlight_ingest::write_rig(rig, &loaded.solved, &named, system)?;
        written.push(rig.display().to_string());
    }
    tracing::info!(capture = %manifest.name, look = name, files = ?written, "look saved");
    Ok(written)
}
