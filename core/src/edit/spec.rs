//! Edits as written by people: `--op 'scale fixture=key amount=1.5'` strings and JSON edit lists
//! (`schemas/edit.schema.json`), both checked by the same schema, then resolved against a capture.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use super::blur::feather_mask;
use super::ops::{forget_unedited, restore_shares, Edit, Operation};
use crate::relight::fixture_index;
use crate::schema::Schema;
use crate::{io, Error, Image, Result, Solved};

/// The JSON Schema of edit lists (one edit is `#/$defs/edit`).
pub const EDIT_SCHEMA: &str = include_str!("../../../schemas/edit.schema.json");

static SCHEMA: Schema = Schema::new(EDIT_SCHEMA);

/// One edit as specified: the operation and where it applies.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EditSpec {
    /// The fixture whose β is edited.
    pub fixture: String,
    /// The operation and its parameters.
    #[serde(flatten)]
    pub operation: Operation,
    /// The mask image, if the edit is local.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub mask: Option<PathBuf>,
    /// The mask's channel (R, G or B).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub channel: Option<String>,
    /// Feather of the mask in pixels.
    #[serde(default)]
    pub feather: f64,
    /// Strength (0..1).
    #[serde(default = "one")]
    pub strength: f64,
}

fn one() -> f64 {
    1.0
}

#[derive(Deserialize)]
struct EditList {
    edits: Vec<EditSpec>,
}

/// Parse `scale fixture=key amount=1.5 mask=m.png` (the `--op` form). Numbers stay numbers; the
/// result is checked against the same schema as a JSON edit.
pub fn parse_op(text: &str) -> Result<EditSpec> {
    let mut words = text.split_whitespace();
    let op = words.next().ok_or_else(|| Error::Invalid("--op: empty edit".into()))?;
    let mut object = serde_json::Map::new();
    object.insert("op".into(), op.into());
    for word in words {
        let (key, value) =
            word.split_once('=').ok_or_else(|| Error::Invalid(format!("--op '{text}': {word:?} is not key=value")))?;
        let value = match value.parse::<f64>() {
            Ok(number) if !matches!(key, "fixture" | "mask" | "channel") => serde_json::json!(number),
            _ => serde_json::json!(value),
        };
        object.insert(key.into(), value);
    }
    let list = serde_json::json!({ "symlight": 1, "edits": [object] });
    let path = PathBuf::from(format!("--op '{text}'"));
    SCHEMA.check(&list, &path)?;
    let list: EditList = serde_json::from_value(list).map_err(|e| Error::Invalid(format!("--op '{text}': {e}")))?;
    Ok(list.edits.into_iter().next().expect("one edit"))
}

/// Read a JSON edit list; mask paths in it become relative to its folder.
pub fn load_edit_list(path: &Path) -> Result<Vec<EditSpec>> {
    let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
    parse_edit_list(&text, path)
}

/// [`load_edit_list`] on text already read; `path` names the file in errors and anchors the
/// masks' relative paths.
pub fn parse_edit_list(text: &str, path: &Path) -> Result<Vec<EditSpec>> {
    let value: serde_json::Value =
        serde_json::from_str(text).map_err(|e| Error::manifest(path, format!("not valid JSON: {e}")))?;
    SCHEMA.check(&value, path)?;
    let list: EditList = serde_json::from_value(value).map_err(|e| Error::manifest(path, e.to_string()))?;
    let dir = path.parent().unwrap_or(Path::new(""));
    Ok(list
        .edits
        .into_iter()
        .map(|mut e| {
            e.mask = e.mask.map(|m| dir.join(m));
            e
        })
        .collect())
}

/// Turn specs into edits for `solved`: fixtures looked up, masks read, checked and feathered.
pub fn resolve(specs: &[EditSpec], solved: &Solved) -> Result<Vec<Edit>> {
    resolve_with(specs, solved, &io::read_mask)
}

/// [`resolve`] with each edit's mask image given by `mask(path, channel)` (its `mask` path as the
/// edit names it, and its channel): the on-set preview's masks are painted in the browser, not
/// files. An image of one plane is the mask whatever the channel; of more, the channel's plane.
pub fn resolve_with(
    specs: &[EditSpec],
    solved: &Solved,
    mask: &dyn Fn(&Path, &str) -> Result<Image>,
) -> Result<Vec<Edit>> {
    let (w, h) = (solved.width(), solved.height());
    specs
        .iter()
        .map(|spec| {
            let fixture = fixture_index(&solved.manifest, &spec.fixture)?;
            let mask = match &spec.mask {
                None => None,
                Some(path) => {
                    let channel = spec.channel.as_deref().unwrap_or("R");
                    let image = mask(path, channel)?;
                    if (image.width, image.height) != (w, h) {
                        return Err(Error::image(
                            path,
                            format!("mask is {}x{} but the capture is {w}x{h}", image.width, image.height),
                        ));
                    }
                    let c = match channel {
                        "G" => 1,
                        "B" => 2,
                        _ => 0,
                    };
                    let c = c.min(image.channels.len().saturating_sub(1));
                    let plane: Vec<f32> =
                        image.channels[c].iter().map(|v| if v.is_finite() { v.clamp(0.0, 1.0) } else { 0.0 }).collect();
                    Some(feather_mask(&plane, w, h, spec.feather))
                }
            };
            Ok(Edit { operation: spec.operation, fixture, mask, strength: spec.strength })
        })
        .collect()
}

/// What [`import_beta`] found and fixed.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ImportReport {
    /// β channels taken from the file.
    pub channels: usize,
    /// Samples outside [0, 1] that were clamped.
    pub clamped: usize,
    /// Pixels whose shares did not sum to 1 (within 1e-3) and were renormalised.
    pub renormalised: usize,
}

/// Replace β with maps edited elsewhere: `beta.<fixture>` channels of an EXR (any subset), or,
/// with `fixture`, the first channel of any image for that one fixture. Sizes must match and
/// samples be finite; values are clamped to [0, 1] and the shares restored to sum to 1. Like
/// [`super::apply`], drops what described the old β.
pub fn import_beta(solved: &mut Solved, path: &Path, fixture: Option<&str>) -> Result<ImportReport> {
    let (w, h) = (solved.width(), solved.height());
    let mut imported: Vec<(usize, Vec<f32>)> = Vec::new();
    match fixture {
        Some(name) => {
            let image = io::read_frame(path, None)?.image;
            check_size(path, image.width, image.height, w, h)?;
            imported.push((fixture_index(&solved.manifest, name)?, image.channels[0].clone()));
        }
        None => {
            let exr = io::read_exr_channels(path)?;
            check_size(path, exr.width, exr.height, w, h)?;
            for (i, name) in solved.manifest.fixtures.iter().enumerate() {
                if let Some(plane) = exr.channel(&io::beta_channel(name)) {
                    imported.push((i, plane.to_vec()));
                }
            }
            if imported.is_empty() {
                let names: Vec<String> = solved.manifest.fixtures.iter().map(|f| io::beta_channel(f)).collect();
                return Err(Error::image(path, format!("has none of the channels {}", names.join(", "))));
            }
        }
    }
    let mut report = ImportReport { channels: imported.len(), ..Default::default() };
    for (i, plane) in &imported {
        if let Some(p) = plane.iter().position(|v| !v.is_finite()) {
            return Err(Error::image(
                path,
                format!("β of {} is not finite at pixel {},{}", solved.manifest.fixtures[*i], p % w, p / w),
            ));
        }
        report.clamped += plane.iter().filter(|v| !(0.0..=1.0).contains(*v)).count();
        solved.beta.channels[*i] = plane.iter().map(|v| v.clamp(0.0, 1.0)).collect();
    }
    if let [(only, _)] = imported[..] {
        restore_shares(&mut solved.beta, only);
    } else {
        report.renormalised = normalise(&mut solved.beta);
    }
    forget_unedited(solved);
    Ok(report)
}

fn check_size(path: &Path, width: usize, height: usize, w: usize, h: usize) -> Result<()> {
    if (width, height) != (w, h) {
        return Err(Error::image(path, format!("is {width}x{height} but the capture is {w}x{h}")));
    }
    Ok(())
}

/// Divide every pixel's shares by their sum (equal shares where all are 0); returns how many
/// pixels were off by more than 1e-3.
fn normalise(beta: &mut Image) -> usize {
    let n = beta.channels.len();
    let mut fixed = 0;
    for p in 0..beta.pixel_count() {
        let sum: f32 = beta.channels.iter().map(|c| c[p]).sum();
        if (sum - 1.0).abs() > 1e-3 {
            fixed += 1;
        }
        for c in beta.channels.iter_mut() {
            c[p] = if sum > 0.0 { c[p] / sum } else { 1.0 / n as f32 };
        }
    }
    fixed
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn op_strings_parse_and_check() {
        let spec = parse_op("scale fixture=key amount=1.5 mask=m.png feather=8").unwrap();
        assert_eq!(spec.operation, Operation::Scale { amount: 1.5 });
        assert_eq!(
            (spec.fixture.as_str(), spec.mask.as_deref(), spec.feather, spec.strength),
            ("key", Some(Path::new("m.png")), 8.0, 1.0)
        );
        let spec = parse_op("sharpen fixture=2 amount=0.5").unwrap();
        assert_eq!(spec.fixture, "2", "a fixture named like a number stays a name");
        assert_eq!(spec.operation, Operation::Sharpen { amount: 0.5, radius: 4.0 });
        for bad in [
            "scale fixture=key",
            "blur fixture=key radius=2",
            "scale fixture=key amount=2 colour=red",
            "paint fixture=key",
        ] {
            assert!(parse_op(bad).is_err(), "{bad} accepted");
        }
        let err = parse_op("translate fixture=key dx=3").unwrap_err().to_string();
        assert!(err.contains("--op 'translate fixture=key dx=3'") && err.contains("schema violation"), "{err}");
    }
}
