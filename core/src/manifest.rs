//! The capture manifest: what was shot, under which colours, and where the frames are.
//!
//! Loading goes through three gates, each naming the manifest and the place in it that failed:
//! JSON syntax, the JSON Schema in `schemas/capture.schema.json` (the published contract), and
//! the rules a schema cannot express (fixtures named in `emit` must exist; image paths must stay
//! inside the manifest's folder, symlinks included).

use std::collections::BTreeMap;
use std::path::{Component, Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::colour::{kelvin_to_xyz, ColourError, ColourResult, ColourSystem};
use crate::error::{Error, Result};
use crate::noise::NoiseModel;
use crate::schema::Schema;

/// The JSON Schema every manifest must satisfy (the file under `schemas/`, compiled in).
pub const SCHEMA: &str = include_str!("../../schemas/capture.schema.json");

/// The manifest format version this build reads and writes.
pub const VERSION: u32 = 1;

/// A capture manifest, as written by the capture crew.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Manifest {
    /// Format version, always [`VERSION`].
    pub symlight: u32,
    /// The capture's name (shot and take), used for output names.
    pub name: String,
    /// The colour space of the frames (and of the emit colours unless `emit_colorspace` says).
    pub colorspace: String,
    /// The colour space of the emit colours, when not `colorspace`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub emit_colorspace: Option<String>,
    /// Fixture names, in the order of the solved β channels.
    pub fixtures: Vec<String>,
    /// The frames of the colour schedule; frame 0 is the reference.
    pub frames: Vec<FrameSpec>,
    /// Optional dark frame (every fixture off).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub ambient: Option<String>,
    /// Per fixture, what kind of light it is (for the USD rig; default rect).
    #[serde(default, skip_serializing_if = "BTreeMap::is_empty")]
    pub fixture_type: BTreeMap<String, FixtureType>,
    /// Per fixture, where it was on set (for the USD rig).
    #[serde(default, skip_serializing_if = "BTreeMap::is_empty")]
    pub survey: BTreeMap<String, Survey>,
    /// The sensor's white level, in the frames' stored values: samples at or above it are
    /// clipped (detected from a plateau at a channel's maximum if absent).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub white_level: Option<f32>,
    /// The sensor's noise, in the working space's units (estimated from the frames if absent).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub noise: Option<NoiseModel>,
}

/// The kind of a fixture, as the USD rig represents it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum FixtureType {
    /// An area light (UsdLux RectLight); the default.
    #[default]
    Rect,
    /// A disk (UsdLux DiskLight).
    Disk,
    /// A sphere (UsdLux SphereLight).
    Sphere,
    /// A spot: a sphere with a cone (SphereLight + ShapingAPI).
    Spot,
    /// The sun or a far-away source (UsdLux DistantLight).
    Distant,
}

/// Survey data of one fixture: metres, Y up, degrees.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Survey {
    /// Position.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub translate: Option<[f64; 3]>,
    /// Rotation about X, then Y, then Z.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rotate: Option<[f64; 3]>,
    /// Rect width.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub width: Option<f64>,
    /// Rect height.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub height: Option<f64>,
    /// Disk, sphere or spot radius.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub radius: Option<f64>,
    /// Spot cone half-angle.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub cone_angle: Option<f64>,
    /// Distant angular diameter.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub angle: Option<f64>,
}

/// One frame of the schedule.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FrameSpec {
    /// Image path relative to the manifest's folder.
    pub image: String,
    /// The EXR layer (or part) holding the frame's R, G, B; the unnamed layer when absent.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub layer: Option<String>,
    /// The frame's colour space, when not the manifest's `colorspace`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub colorspace: Option<String>,
    /// The colour each fixture gave; a fixture left out was off.
    pub emit: BTreeMap<String, Emit>,
    /// Exposure gain of the frame relative to the ambient frame.
    #[serde(default = "unit_exposure", skip_serializing_if = "is_unit")]
    pub exposure: f32,
}

/// A fixture's colour in one frame: RGB, or a correlated colour temperature.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum Emit {
    /// Linear RGB in the emit colour space.
    Rgb([f32; 3]),
    /// A black body at `kelvin`, `tint` Δuv off the Planckian locus (positive = green), with
    /// luminance `intensity`, converted through D65-adapted CIE XYZ.
    Temperature {
        /// Correlated colour temperature, 1667–25000 K.
        kelvin: f32,
        /// Δuv from the locus.
        #[serde(default)]
        tint: f32,
        /// Luminance (Y) of the light.
        #[serde(default = "unit_exposure")]
        intensity: f32,
    },
}

impl Emit {
    /// The colour as RGB in `working`: RGB converted from `rgb_space`, a temperature through
    /// D65-adapted XYZ.
    pub fn in_space(&self, system: &dyn ColourSystem, rgb_space: &str, working: &str) -> ColourResult<[f32; 3]> {
        match *self {
            Emit::Rgb(rgb) => system.convert_colour(rgb, rgb_space, working),
            Emit::Temperature { kelvin, tint, intensity } => {
                let xyz = kelvin_to_xyz(f64::from(kelvin), f64::from(tint))?;
                system.xyz_to(xyz.map(|v| v * f64::from(intensity)), working)
            }
        }
    }
}

fn unit_exposure() -> f32 {
    1.0
}

fn is_unit(v: &f32) -> bool {
    *v == 1.0
}

impl Manifest {
    /// Parse and check a manifest's text; `path` is only used to name the file in errors.
    pub fn parse(text: &str, path: &Path) -> Result<Manifest> {
        let value: serde_json::Value =
            serde_json::from_str(text).map_err(|e| Error::manifest(path, format!("not valid JSON: {e}")))?;
        CAPTURE_SCHEMA.check(&value, path)?;
        let manifest: Manifest = serde_json::from_value(value)
            .map_err(|e| Error::manifest(path, format!("does not match the manifest format: {e}")))?;
        manifest.check(path)?;
        Ok(manifest)
    }

    /// Whether every colour is RGB in one space (what [`Manifest::in_working_space`] returns).
    fn is_resolved(&self) -> bool {
        self.emit_colorspace.is_none()
            && self.frames.iter().all(|f| f.colorspace.is_none() && f.emit.values().all(|e| matches!(e, Emit::Rgb(_))))
    }

    /// The space the fixture colours were measured in, where the physics is per channel and so
    /// where the capture is solved: `emit_colorspace`, else `colorspace`, if it is scene-linear;
    /// `None` if the colours are given in an encoded space (then no space is theirs, and the
    /// caller picks a linear one). `path` names the manifest in errors.
    pub fn capture_space(&self, system: &dyn ColourSystem, path: &Path) -> Result<Option<String>> {
        let (pointer, name) = match &self.emit_colorspace {
            Some(name) => ("/emit_colorspace", name),
            None => ("/colorspace", &self.colorspace),
        };
        let space = system.canonical(name).map_err(|e| Error::manifest(path, format!("{pointer}: {e}")))?;
        Ok(system.is_linear(&space).then_some(space))
    }

    /// This manifest with every emit colour converted to RGB in `working` (temperatures through
    /// D65-adapted XYZ), `colorspace` set to `working`, and no per-frame or emit colour spaces:
    /// the form the solver and a solved file hold. `path` names the manifest in errors.
    pub fn in_working_space(&self, system: &dyn ColourSystem, working: &str, path: &Path) -> Result<ResolvedManifest> {
        let emit_space = self.emit_colorspace.as_deref().unwrap_or(&self.colorspace);
        let pointer = if self.emit_colorspace.is_some() { "/emit_colorspace" } else { "/colorspace" };
        let emit_space = system.canonical(emit_space).map_err(|e| Error::manifest(path, format!("{pointer}: {e}")))?;
        let mut resolved = self.clone();
        for (k, frame) in resolved.frames.iter_mut().enumerate() {
            frame.colorspace = None;
            for (name, emit) in frame.emit.iter_mut() {
                let at = |e: ColourError| Error::manifest(path, format!("/frames/{k}/emit/{name}: {e}"));
                let rgb = emit.in_space(system, &emit_space, working).map_err(at)?;
                *emit = Emit::Rgb(rgb.map(|v| v.max(0.0)));
            }
        }
        resolved.colorspace = working.to_string();
        resolved.emit_colorspace = None;
        Ok(ResolvedManifest(resolved))
    }

    /// The rules the schema cannot express.
    fn check(&self, path: &Path) -> Result<()> {
        for (key, names) in
            [("fixture_type", self.fixture_type.keys().collect::<Vec<_>>()), ("survey", self.survey.keys().collect())]
        {
            if let Some(name) = names.into_iter().find(|n| !self.fixtures.contains(n)) {
                return Err(Error::manifest(
                    path,
                    format!("/{key}: fixture {name:?} is not in \"fixtures\" ({})", self.fixtures.join(", ")),
                ));
            }
        }
        for (k, frame) in self.frames.iter().enumerate() {
            for name in frame.emit.keys() {
                if !self.fixtures.contains(name) {
                    return Err(Error::manifest(
                        path,
                        format!(
                            "/frames/{k}/emit: fixture {name:?} is not in \"fixtures\" ({})",
                            self.fixtures.join(", ")
                        ),
                    ));
                }
            }
            for (name, emit) in &frame.emit {
                if let Emit::Rgb(rgb) = emit {
                    if rgb.iter().all(|v| v.is_finite()) {
                        continue;
                    }
                    return Err(Error::manifest(path, format!("/frames/{k}/emit/{name}: colour is not finite")));
                }
            }
        }
        Ok(())
    }
}

static CAPTURE_SCHEMA: Schema = Schema::new(SCHEMA);

/// A manifest whose colours are all RGB in its `colorspace` (no temperatures, no per-frame or
/// emit colour spaces): the form the solver compiles and a solved file holds. Only
/// [`Manifest::in_working_space`] and [`ResolvedManifest::new`] make one, so code holding one
/// can read every emit colour without a failure case.
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(transparent)]
pub struct ResolvedManifest(Manifest);

impl ResolvedManifest {
    /// A manifest already in resolved form (a solved file's, or one written with RGB colours in
    /// `colorspace` only); refused, naming `path`, if a colour still needs converting.
    pub fn new(manifest: Manifest, path: &Path) -> Result<ResolvedManifest> {
        if !manifest.is_resolved() {
            return Err(Error::manifest(
                path,
                "the colours must be RGB in \"colorspace\" (no temperatures, emit_colorspace or per-frame colorspace); convert them with Manifest::in_working_space",
            ));
        }
        Ok(ResolvedManifest(manifest))
    }

    /// Parse a manifest whose colours are already resolved (see [`ResolvedManifest::new`]).
    pub fn parse(text: &str, path: &Path) -> Result<ResolvedManifest> {
        ResolvedManifest::new(Manifest::parse(text, path)?, path)
    }

    /// The RGB fixture `fixture` (an index into `fixtures`) gave in frame `frame`; off is black.
    pub fn emit(&self, frame: usize, fixture: usize) -> [f32; 3] {
        match self.0.frames[frame].emit.get(&self.0.fixtures[fixture]) {
            Some(Emit::Rgb(rgb)) => *rgb,
            // Unreachable by construction; black keeps the API total.
            Some(Emit::Temperature { .. }) | None => [0.0; 3],
        }
    }

    /// The same manifest recording the noise model a solve used (a solved file says which).
    pub fn with_noise(mut self, noise: NoiseModel) -> ResolvedManifest {
        self.0.noise = Some(noise);
        self
    }

    /// The manifest itself.
    pub fn into_inner(self) -> Manifest {
        self.0
    }
}

impl std::ops::Deref for ResolvedManifest {
    type Target = Manifest;

    fn deref(&self) -> &Manifest {
        &self.0
    }
}

/// A manifest loaded from disk, with its folder, so frame paths can be resolved safely.
#[derive(Debug, Clone)]
pub struct Capture {
    /// The parsed manifest.
    pub manifest: Manifest,
    /// The manifest file as given.
    pub path: PathBuf,
    /// The folder image paths are relative to.
    pub dir: PathBuf,
}

impl Capture {
    /// Read and check the manifest at `path`.
    pub fn load(path: &Path) -> Result<Capture> {
        let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
        let manifest = Manifest::parse(&text, path)?;
        let dir = path.parent().map(Path::to_path_buf).unwrap_or_default();
        let capture = Capture { manifest, path: path.to_path_buf(), dir };
        for k in 0..capture.manifest.frames.len() {
            capture.frame_path(k)?;
        }
        capture.ambient_path()?;
        Ok(capture)
    }

    /// Where frame `k` is, checked to stay inside the manifest's folder.
    pub fn frame_path(&self, k: usize) -> Result<PathBuf> {
        self.resolve(&self.manifest.frames[k].image, &format!("/frames/{k}/image"))
    }

    /// Where the ambient frame is, if there is one.
    pub fn ambient_path(&self) -> Result<Option<PathBuf>> {
        self.manifest.ambient.as_deref().map(|p| self.resolve(p, "/ambient")).transpose()
    }

    fn resolve(&self, relative: &str, pointer: &str) -> Result<PathBuf> {
        let refuse = |why: &str| Error::manifest(&self.path, format!("{pointer}: {relative:?} {why}"));
        let rel = Path::new(relative);
        if rel.is_absolute() || relative.starts_with('\\') || relative.contains(':') {
            return Err(refuse("is absolute; image paths must be relative to the manifest's folder"));
        }
        let mut depth = 0usize;
        for part in rel.components() {
            match part {
                Component::Normal(_) => depth += 1,
                Component::CurDir => {}
                Component::ParentDir if depth > 0 => depth -= 1,
                _ => return Err(refuse("leaves the manifest's folder")),
            }
        }
        let joined = self.dir.join(rel);
        // A symlink may point anywhere: compare where it really lands.
        if let (Ok(real), Ok(root)) = (joined.canonicalize(), self.dir_canonical()) {
            if !real.starts_with(&root) {
                return Err(refuse(&format!("resolves to {}, outside the manifest's folder", real.display())));
            }
        }
        Ok(joined)
    }

    fn dir_canonical(&self) -> std::io::Result<PathBuf> {
        let dir = if self.dir.as_os_str().is_empty() { Path::new(".") } else { &self.dir };
        dir.canonicalize()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const GOOD: &str = r#"{ "symlight": 1, "name": "shot010_take03", "colorspace": "lin_rec709",
      "fixtures": ["key", "fill"],
      "frames": [ {"image": "A.exr", "emit": {"key": [0.77, 0.11, 0.19], "fill": [0.07, 0.08, 0.23]}},
                  {"image": "B.exr", "emit": {"key": [0.07, 0.08, 0.23], "fill": [0.77, 0.11, 0.19]}} ],
      "ambient": "dark.exr" }"#;

    fn parse(text: &str) -> Result<Manifest> {
        Manifest::parse(text, Path::new("shot/capture.json"))
    }

    #[test]
    fn the_issue_example_parses() {
        let m = parse(GOOD).unwrap();
        assert_eq!(m.fixtures, ["key", "fill"]);
        let resolved = ResolvedManifest::new(m.clone(), Path::new("shot/capture.json")).unwrap();
        assert_eq!(resolved.emit(1, 0), [0.07, 0.08, 0.23]);
        assert_eq!(m.frames[0].exposure, 1.0);
        assert_eq!(m.ambient.as_deref(), Some("dark.exr"));
    }

    #[test]
    fn a_temperature_is_not_taken_for_resolved() {
        let warm = GOOD.replacen("\"key\": [0.77, 0.11, 0.19]", "\"key\": {\"kelvin\": 3200}", 1);
        let err = ResolvedManifest::new(parse(&warm).unwrap(), Path::new("m.json")).unwrap_err().to_string();
        assert!(err.starts_with("m.json: the colours must be RGB"), "{err}");
    }

    #[test]
    fn schema_violation_says_where() {
        let bad = GOOD.replace("[0.07, 0.08, 0.23]}}", "[0.07, 0.08]}}");
        let err = parse(&bad).unwrap_err().to_string();
        assert!(err.starts_with("shot/capture.json: schema violation at /frames/0/emit/fill"), "{err}");
    }

    #[test]
    fn unknown_fixture_in_emit_is_named() {
        let bad = GOOD.replacen("\"fill\": [0.07", "\"rim\": [0.07", 1);
        let err = parse(&bad).unwrap_err().to_string();
        assert!(err.contains("/frames/0/emit: fixture \"rim\" is not in \"fixtures\""), "{err}");
    }

    #[test]
    fn paths_may_not_leave_the_folder() {
        let m = parse(GOOD).unwrap();
        let capture = Capture { manifest: m, path: "shot/capture.json".into(), dir: "shot".into() };
        assert!(capture.resolve("sub/../A.exr", "/x").is_ok());
        for bad in ["../A.exr", "/etc/passwd", "sub/../../A.exr"] {
            assert!(capture.resolve(bad, "/x").is_err(), "{bad} accepted");
        }
    }
}
