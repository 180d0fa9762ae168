//! OpenColorIO through one small cxx bridge (`cpp/ocio_bridge.{h,cc}`): a config and CPU
//! processors. Every C++ call that can throw is declared `-> Result`, so OCIO's exceptions
//! ("Color space 'X' could not be found.") arrive as errors, never as a terminated process.

use std::path::{Path, PathBuf};

use rayon::prelude::*;

use super::{informal_meanings, unknown_space, ColourError, ColourResult, ColourSystem};
use crate::{Error, Image, Result};

/// The config symlight writes for itself (used when `$OCIO` is not set).
pub const BUILTIN_CONFIG: &str = include_str!("builtin.ocio");

#[allow(unsafe_code)]
#[cxx::bridge(namespace = "symlight")]
mod ffi {
    unsafe extern "C++" {
        include!("symlight-core/cpp/ocio_bridge.h");

        type OcioConfig;
        type OcioProcessor;

        fn ocio_config_from_file(path: &str) -> Result<UniquePtr<OcioConfig>>;
        fn ocio_config_from_yaml(yaml: &str) -> Result<UniquePtr<OcioConfig>>;
        fn ocio_colour_spaces(config: &OcioConfig) -> Result<Vec<String>>;
        fn ocio_canonical_name(config: &OcioConfig, name: &str) -> Result<String>;
        fn ocio_is_data(config: &OcioConfig, name: &str) -> Result<bool>;
        fn ocio_encoding(config: &OcioConfig, name: &str) -> Result<String>;
        fn ocio_default_display(config: &OcioConfig) -> Result<String>;
        fn ocio_default_view(config: &OcioConfig, display: &str) -> Result<String>;
        fn ocio_processor(config: &OcioConfig, source: &str, target: &str) -> Result<UniquePtr<OcioProcessor>>;
        fn ocio_display_processor(
            config: &OcioConfig,
            source: &str,
            display: &str,
            view: &str,
        ) -> Result<UniquePtr<OcioProcessor>>;
        fn ocio_apply_planar(processor: &OcioProcessor, r: &mut [f32], g: &mut [f32], b: &mut [f32]) -> Result<()>;
    }
}

/// A validated OpenColorIO config.
pub struct Config {
    inner: cxx::UniquePtr<ffi::OcioConfig>,
    source: String,
    spaces: Vec<String>,
}

// SAFETY: an OCIO config is immutable once built (ConstConfigRcPtr) and documented as safe to
// share between threads; processors likewise.
#[allow(unsafe_code)]
unsafe impl Send for Config {}
#[allow(unsafe_code)]
unsafe impl Sync for Config {}

struct Processor(cxx::UniquePtr<ffi::OcioProcessor>);

#[allow(unsafe_code)]
unsafe impl Send for Processor {}
#[allow(unsafe_code)]
unsafe impl Sync for Processor {}

/// Pixels per call into OCIO when converting in parallel.
const CHUNK: usize = 16384;

impl Processor {
    fn apply(&self, image: &mut Image) -> ColourResult<()> {
        let [r, g, b] = &mut image.channels[..] else { return Err(ColourError::NotRgb) };
        r.par_chunks_mut(CHUNK)
            .zip(g.par_chunks_mut(CHUNK))
            .zip(b.par_chunks_mut(CHUNK))
            .try_for_each(|((r, g), b)| ffi::ocio_apply_planar(&self.0, r, g, b).map_err(ocio_error))
    }
}

impl Config {
    /// `$OCIO` if set (an error if it cannot be loaded), else the built-in config.
    pub fn from_env() -> Result<Config> {
        match std::env::var_os("OCIO").filter(|v| !v.is_empty()) {
            Some(path) => Config::from_file(&PathBuf::from(path)).map_err(|e| match e {
                Error::Image { path, message } => Error::Invalid(format!("$OCIO={}: {message}", path.display())),
                other => other,
            }),
            None => Config::builtin(),
        }
    }

    /// The config symlight ships ([`BUILTIN_CONFIG`]).
    pub fn builtin() -> Result<Config> {
        let inner = ffi::ocio_config_from_yaml(BUILTIN_CONFIG)
            .map_err(|e| Error::Invalid(format!("the built-in OpenColorIO config is broken: {e}")))?;
        Config::wrap(inner, "the built-in OpenColorIO config".into())
    }

    /// Load and validate a config file.
    pub fn from_file(path: &Path) -> Result<Config> {
        let text = path.to_str().ok_or_else(|| Error::image(path, "path is not UTF-8"))?;
        let inner = ffi::ocio_config_from_file(text)
            .map_err(|e| Error::image(path, format!("not a usable OpenColorIO config: {e}")))?;
        Config::wrap(inner, format!("OpenColorIO config {}", path.display()))
    }

    fn wrap(inner: cxx::UniquePtr<ffi::OcioConfig>, source: String) -> Result<Config> {
        let spaces = ffi::ocio_colour_spaces(&inner).map_err(|e| Error::Invalid(format!("{source}: {e}")))?;
        Ok(Config { inner, source, spaces })
    }

    /// Every colour space name in the config.
    pub fn colour_spaces(&self) -> &[String] {
        &self.spaces
    }

    /// Whether a space holds data rather than colour (β is written tagged with one).
    pub fn is_data(&self, space: &str) -> bool {
        ffi::ocio_is_data(&self.inner, space).unwrap_or(false)
    }

    fn processor(&self, from: &str, to: &str) -> ColourResult<Processor> {
        ffi::ocio_processor(&self.inner, from, to).map(Processor).map_err(ocio_error)
    }

    fn xyz_space(&self) -> ColourResult<String> {
        ["cie_xyz_d65_interchange", "CIE-XYZ-D65"].iter().find_map(|n| self.canonical(n).ok()).ok_or_else(|| {
            ColourError::Missing(format!("{} has no cie_xyz_d65_interchange role or CIE-XYZ-D65 space", self.source))
        })
    }
}

impl ColourSystem for Config {
    fn describe(&self) -> String {
        self.source.clone()
    }

    fn canonical(&self, name: &str) -> ColourResult<String> {
        let found = ffi::ocio_canonical_name(&self.inner, name).map_err(ocio_error)?;
        if !found.is_empty() {
            return Ok(found);
        }
        let mut meant: Vec<String> = Vec::new();
        for candidate in informal_meanings(name) {
            let found = ffi::ocio_canonical_name(&self.inner, candidate).unwrap_or_default();
            if !found.is_empty() && !meant.contains(&found) {
                meant.push(found);
            }
        }
        Err(unknown_space(name, &format!("in {}", self.source), meant, self.spaces.iter().map(String::as_str)))
    }

    fn default_working_space(&self, _capture_space: &str) -> ColourResult<String> {
        self.canonical("scene_linear")
            .map_err(|_| ColourError::Missing(format!("{} has no scene_linear role", self.source)))
    }

    fn is_linear(&self, space: &str) -> bool {
        ffi::ocio_encoding(&self.inner, space).is_ok_and(|e| e == "scene-linear" || e == "display-linear")
    }

    fn convert_image(&self, image: &mut Image, from: &str, to: &str) -> ColourResult<()> {
        if self.canonical(from)? == self.canonical(to)? {
            return Ok(());
        }
        self.processor(from, to)?.apply(image)
    }

    fn xyz_to(&self, xyz: [f64; 3], to: &str) -> ColourResult<[f32; 3]> {
        self.convert_colour(xyz.map(|v| v as f32), &self.xyz_space()?, to)
    }

    fn rgb_to_xyz(&self, space: &str) -> ColourResult<[[f64; 3]; 3]> {
        let xyz = self.xyz_space()?;
        let mut columns = [[0.0; 3]; 3];
        for (c, column) in columns.iter_mut().enumerate() {
            let mut unit = [0.0f32; 3];
            unit[c] = 1.0;
            *column = self.convert_colour(unit, space, &xyz)?.map(f64::from);
        }
        Ok([0, 1, 2].map(|r| [columns[0][r], columns[1][r], columns[2][r]]))
    }

    fn display(&self, image: &Image, from: &str) -> ColourResult<Image> {
        let display = ffi::ocio_default_display(&self.inner).map_err(ocio_error)?;
        let view = ffi::ocio_default_view(&self.inner, &display).map_err(ocio_error)?;
        let processor =
            ffi::ocio_display_processor(&self.inner, from, &display, &view).map(Processor).map_err(ocio_error)?;
        let mut out = image.clone();
        processor.apply(&mut out)?;
        Ok(out)
    }
}

/// An exception OpenColorIO threw, as an error.
fn ocio_error(e: cxx::Exception) -> ColourError {
    ColourError::Ocio(e.to_string())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(got: [f32; 3], want: [f32; 3]) -> bool {
        got.iter().zip(want).all(|(g, w)| (g - w).abs() < 1e-5)
    }

    #[test]
    fn builtin_config_gives_the_published_numbers() {
        let config = Config::builtin().unwrap();
        let grey = config.convert_colour([0.5; 3], "srgb_tx", "ACEScg").unwrap();
        assert!(close(grey, [0.214041; 3]), "sRGB texture 0.5 → {grey:?}");
        let red = config.convert_colour([1.0, 0.0, 0.0], "lin_rec709", "ACEScg").unwrap();
        assert!(close(red, [0.613097, 0.070194, 0.020616]), "Rec.709 red → {red:?}");
        let log = config.convert_colour([0.18; 3], "ACEScg", "ACEScct").unwrap();
        assert!(close(log, [0.413588; 3]), "ACEScg 0.18 → ACEScct {log:?}");
        assert_eq!(config.canonical("scene_linear").unwrap(), "ACEScg");
        assert!(config.is_data("Raw") && !config.is_data("ACEScg"));
    }

    /// The OpenFX plugin converts between these spaces with [`super::super::LinearSpaces`]
    /// (no OpenColorIO in a host); the CLI through this config. They must agree for the two to
    /// give the same relight.
    #[test]
    fn builtin_camera_gamuts_convert_as_the_linear_spaces_do() {
        use super::super::linear::LinearSpace;
        let config = Config::builtin().unwrap();
        let colour = [0.3f32, 0.12, 0.05];
        for from in LinearSpace::ALL {
            for to in ["ACEScg", "lin_rec709", "ACES2065-1"] {
                let ocio = config.convert_colour(colour, from.name(), to).unwrap();
                let ours = super::super::LinearSpaces.convert_colour(colour, from.name(), to).unwrap();
                assert!(
                    ocio.iter().zip(ours).all(|(a, b)| (a - b).abs() < 2e-5),
                    "{from:?} → {to}: {ocio:?} vs {ours:?}"
                );
            }
        }
    }

    #[test]
    fn builtin_matrices_agree_with_the_linear_spaces() {
        let config = Config::builtin().unwrap();
        for space in ["lin_rec709", "ACEScg"] {
            let ocio = config.rgb_to_xyz(space).unwrap();
            let ours = super::super::LinearSpaces.rgb_to_xyz(space).unwrap();
            for r in 0..3 {
                for c in 0..3 {
                    assert!(
                        (ocio[r][c] - ours[r][c]).abs() < 2e-4,
                        "{space} [{r}][{c}]: {} vs {}",
                        ocio[r][c],
                        ours[r][c]
                    );
                }
            }
        }
    }

    #[test]
    fn unknown_space_names_the_closest() {
        let err = Config::builtin().unwrap().canonical("ACEScgg").unwrap_err();
        let ColourError::UnknownSpace { closest, .. } = &err else { panic!("{err:?}") };
        assert_eq!(closest.first().map(String::as_str), Some("ACEScg"), "{err}");
        let err = err.to_string();
        assert!(
            err.contains("unknown colour space \"ACEScgg\"") && err.contains("closest by spelling: ACEScg"),
            "{err}"
        );
    }

    /// Informal names no config spells that way get what they usually mean, not the names
    /// nearest by spelling (`linear` was offered Raw, ACEScg, ACEScct).
    #[test]
    fn informal_names_suggest_what_they_mean() {
        let config = Config::builtin().unwrap();
        for (name, meant) in [
            ("linear", "did you mean Linear Rec.709 (sRGB) or ACEScg?"),
            ("rec709", "did you mean Linear Rec.709 (sRGB) or sRGB - Texture?"),
            ("sRGB", "did you mean sRGB - Texture or Linear Rec.709 (sRGB)?"),
            ("AWG4", "did you mean Linear ARRI Wide Gamut 4?"),
        ] {
            let err = config.canonical(name).unwrap_err().to_string();
            assert!(err.contains(meant), "{name}: {err}");
        }
        let without = crate::colour::LinearSpaces.canonical("linear").unwrap_err().to_string();
        assert!(without.contains("did you mean lin_rec709 or ACEScg?"), "{without}");
    }

    #[test]
    fn broken_config_says_why() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("broken.ocio");
        std::fs::write(&path, BUILTIN_CONFIG.replace("scene_linear: ACEScg", "scene_linear: NoSuchSpace")).unwrap();
        let err = Config::from_file(&path).err().unwrap().to_string();
        assert!(err.contains("broken.ocio") && err.contains("NoSuchSpace"), "{err}");
    }
}
