//! A frame's own colour tags against the space its manifest declares for it. A frame tagged
//! ACEScg read as lin_rec709 solves without complaint and relights wrong by several ΔE00, so a
//! contradiction is an error naming both (or, when the manifest is to be trusted over the file,
//! a warning).

use std::path::Path;

use crate::colour::{ColourSystem, LinearSpace};
use crate::error::{Error, Result};
use crate::io::{self, ColourTags};

/// Check the frame at `path` against `declared` (canonical), said at `pointer` of the manifest
/// at `manifest`. With `trust_manifest` a contradiction is logged and the manifest's space used.
pub fn check_frame(
    path: &Path,
    declared: &str,
    (manifest, pointer): (&Path, &str),
    system: &dyn ColourSystem,
    trust_manifest: bool,
) -> Result<()> {
    let tags = io::read_colour_tags(path)?;
    let Some(said) = contradiction(&tags, declared, system) else { return Ok(()) };
    let message = format!(
        "the file is tagged {said}, but {} {pointer} declares {declared}: fix the manifest's colour space (or the file's tags), or pass --trust-manifest to read it as {declared} anyway",
        manifest.display()
    );
    if trust_manifest {
        tracing::warn!(file = %path.display(), "{message} (--trust-manifest: reading it as {declared})");
        return Ok(());
    }
    Err(Error::image(path, message))
}

/// What the tags say that `declared` contradicts, in words; `None` when nothing does (no tags,
/// tags naming a space the colour system does not know, or chromaticities of an encoded space).
fn contradiction(tags: &ColourTags, declared: &str, system: &dyn ColourSystem) -> Option<String> {
    if let Some(tagged) = &tags.colorspace {
        if let Ok(canonical) = system.canonical(tagged) {
            if canonical != declared {
                return Some(format!("{canonical} (symlight:colorspace {tagged:?})"));
            }
        }
    }
    let found = tags.chromaticities?;
    let expected = LinearSpace::from_name(declared)?;
    let known = LinearSpace::from_chromaticities(&found);
    if known == Some(expected) {
        return None;
    }
    Some(match known {
        Some(space) => format!("{} (its chromaticities)", space.name()),
        None => format!(
            "with chromaticities red {:?} green {:?} blue {:?} white {:?}, not {declared}'s",
            found.red, found.green, found.blue, found.white
        ),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::colour::{Chromaticities, LinearSpaces};

    fn tags(colorspace: Option<&str>, space: Option<LinearSpace>) -> ColourTags {
        ColourTags { colorspace: colorspace.map(str::to_string), chromaticities: space.map(|s| s.chromaticities()) }
    }

    #[test]
    fn contradictions_are_named_and_agreement_or_silence_passes() {
        let system = LinearSpaces;
        let rec709 = "lin_rec709";
        assert_eq!(contradiction(&ColourTags::default(), rec709, &system), None);
        assert_eq!(contradiction(&tags(Some("lin_rec709"), Some(LinearSpace::Rec709)), rec709, &system), None);
        let by_name = contradiction(&tags(Some("ACEScg"), None), rec709, &system).unwrap();
        assert!(by_name.starts_with("ACEScg") && by_name.contains("symlight:colorspace"), "{by_name}");
        let by_primaries = contradiction(&tags(None, Some(LinearSpace::AcesCg)), rec709, &system).unwrap();
        assert_eq!(by_primaries, "ACEScg (its chromaticities)");
        let odd = ColourTags {
            chromaticities: Some(Chromaticities { red: [0.7, 0.3], ..LinearSpace::Rec709.chromaticities() }),
            colorspace: None,
        };
        assert!(contradiction(&odd, rec709, &system).unwrap().contains("[0.7, 0.3]"));
        // A name the system does not know is no evidence either way.
        assert_eq!(contradiction(&tags(Some("MyStudioLog"), None), rec709, &system), None);
    }
}
