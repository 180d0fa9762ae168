//! The rig description and its translation into USD specs.

use std::collections::HashMap;
use std::path::Path;

use openusd::gf;
use openusd::sdf::{self, ChildrenKey, FieldKey, ListOp, SpecType, Specifier, Value, Variability};
use openusd::usda::TextWriter;
use symlight_core::manifest::{FixtureType, Survey};

use crate::{Error, Result};

/// The name of the look variant holding frame 0's colours.
pub const CAPTURED: &str = "captured";

/// One fixture of the rig.
#[derive(Debug, Clone, PartialEq)]
pub struct Light {
    /// The fixture's name in the capture.
    pub fixture: String,
    /// What kind of light it is.
    pub kind: FixtureType,
    /// Where it was, if surveyed.
    pub survey: Option<Survey>,
}

/// The colours of one look: per light (rig order), RGB in the rendering space and a gain.
#[derive(Debug, Clone, PartialEq)]
pub struct LookColours {
    /// The look's name (made a valid variant name).
    pub name: String,
    /// Per light, `(colour, gain)`; the emitted light is `colour · gain`.
    pub lights: Vec<([f32; 3], f32)>,
}

/// Everything the rig layer says.
#[derive(Debug, Clone, PartialEq)]
pub struct Rig {
    /// The capture's name.
    pub name: String,
    /// The fixtures.
    pub lights: Vec<Light>,
    /// The looks; the first is the default selection (normally [`CAPTURED`]).
    pub looks: Vec<LookColours>,
    /// The solved EXR, relative to the layer (e.g. `./shot.exr`).
    pub solved: String,
    /// The capture manifest, relative to the layer.
    pub manifest: String,
    /// The rendering colour space the colours are in (e.g. `ACEScg`).
    pub colour_space: String,
}

/// Write the rig as usda to `path` (atomically: a temporary file renamed into place).
pub fn write_rig(path: &Path, rig: &Rig) -> Result<()> {
    symlight_core::io::write_bytes(path, &rig_usda(rig)?)?;
    Ok(())
}

/// The rig as usda text, for a caller that writes it with other files (all or nothing).
pub fn rig_usda(rig: &Rig) -> Result<Vec<u8>> {
    let data = build(rig)?;
    let mut text = Vec::new();
    TextWriter::write(&data, &mut text).map_err(|e| Error::Usd(e.to_string()))?;
    Ok(text)
}

fn usd_path(text: &str) -> Result<sdf::Path> {
    sdf::Path::new(text).map_err(|e| Error::Usd(format!("{text}: {e}")))
}

/// Builds specs with their parents' children lists kept in step.
struct Layer {
    data: sdf::Data,
}

impl Layer {
    fn prim(&mut self, path: &str, specifier: Specifier, type_name: Option<&str>) -> Result<()> {
        let spec = self.data.create_spec(usd_path(path)?, SpecType::Prim);
        spec.add(FieldKey::Specifier, Value::Specifier(specifier));
        if let Some(type_name) = type_name {
            spec.add(FieldKey::TypeName, Value::Token(type_name.into()));
        }
        Ok(())
    }

    fn field(&mut self, path: &str, key: impl AsRef<str>, value: Value) -> Result<()> {
        let path = usd_path(path)?;
        let spec = self.data.spec_mut(&path).ok_or_else(|| Error::Usd(format!("no spec at {path}")))?;
        spec.add(key, value);
        Ok(())
    }

    fn attribute(&mut self, prim: &str, name: &str, type_name: &str, value: Value, uniform: bool) -> Result<()> {
        let path = usd_path(&format!("{prim}.{name}"))?;
        let spec = self.data.create_spec(path, SpecType::Attribute);
        spec.add(FieldKey::TypeName, Value::Token(type_name.into()));
        spec.add(FieldKey::Default, value);
        if uniform {
            spec.add(FieldKey::Variability, Value::Variability(Variability::Uniform));
        }
        self.push_child(prim, ChildrenKey::PropertyChildren, name)
    }

    fn push_child(&mut self, parent: &str, key: ChildrenKey, child: &str) -> Result<()> {
        let path = usd_path(parent)?;
        let spec = self.data.spec_mut(&path).ok_or_else(|| Error::Usd(format!("no spec at {path}")))?;
        let mut children = match spec.get(key.as_ref()) {
            Some(Value::TokenVec(v)) => v.clone(),
            _ => Vec::new(),
        };
        children.push(child.into());
        spec.add(key, Value::TokenVec(children));
        Ok(())
    }
}

fn light_type(kind: FixtureType) -> &'static str {
    match kind {
        FixtureType::Rect => "RectLight",
        FixtureType::Disk => "DiskLight",
        FixtureType::Sphere | FixtureType::Spot => "SphereLight",
        FixtureType::Distant => "DistantLight",
    }
}

/// `inputs:color` normalised to a largest component of 1, and the intensity that restores it.
fn colour_and_intensity(colour: [f32; 3], gain: f32) -> ([f32; 3], f32) {
    let peak = colour.iter().cloned().fold(0.0f32, f32::max);
    if peak > 0.0 {
        (colour.map(|c| c / peak), peak * gain)
    } else {
        ([1.0; 3], 0.0)
    }
}

fn build(rig: &Rig) -> Result<sdf::Data> {
    if rig.looks.iter().any(|l| l.lights.len() != rig.lights.len()) {
        return Err(Error::Invalid("every look needs one colour per light".into()));
    }
    if rig.looks.is_empty() {
        return Err(Error::Invalid("a rig needs at least one look".into()));
    }
    let prim_names = crate::sanitise_all(&rig.lights.iter().map(|l| l.fixture.as_str()).collect::<Vec<_>>());
    let look_names = crate::sanitise_all(&rig.looks.iter().map(|l| l.name.as_str()).collect::<Vec<_>>());
    let mut layer = Layer { data: sdf::Data::new() };

    let root = layer.data.create_spec(sdf::Path::abs_root(), SpecType::PseudoRoot);
    root.add(FieldKey::DefaultPrim, Value::Token("LightRig".into()));
    root.add(FieldKey::Documentation, Value::String(format!("symlight light rig of capture {}", rig.name)));
    root.add("upAxis", Value::Token("Y".into()));
    root.add("metersPerUnit", Value::Double(1.0));
    root.add(ChildrenKey::PrimChildren, Value::TokenVec(vec!["LightRig".into()]));

    let rig_path = "/LightRig";
    layer.prim(rig_path, Specifier::Def, Some("Xform"))?;
    layer.field(rig_path, FieldKey::Kind, Value::Token("assembly".into()))?;
    layer.field(
        rig_path,
        FieldKey::VariantSetNames,
        Value::TokenListOp(ListOp { prepended_items: vec!["look".into()], ..Default::default() }),
    )?;
    let selection = HashMap::from([("look".to_string(), look_names[0].clone())]);
    layer.field(rig_path, FieldKey::VariantSelection, Value::VariantSelectionMap(selection))?;
    layer.field(rig_path, ChildrenKey::VariantSetChildren, Value::TokenVec(vec!["look".into()]))?;

    for (light, prim_name) in rig.lights.iter().zip(&prim_names) {
        let path = format!("{rig_path}/{prim_name}");
        layer.push_child(rig_path, ChildrenKey::PrimChildren, prim_name)?;
        layer.prim(&path, Specifier::Def, Some(light_type(light.kind)))?;
        let mut schemas = vec!["SymlightCaptureAPI".into()];
        if light.kind == FixtureType::Spot {
            schemas.push("ShapingAPI".into());
        }
        // An explicit list (`apiSchemas = [...]`), not a prepend: openusd 0.6.0 writes a one-item
        // prepend without the brackets USD's parser requires for apiSchemas.
        layer.field(&path, FieldKey::ApiSchemas, Value::TokenVec(schemas))?;
        author_placement(&mut layer, &path, light)?;
        let asset = |p: &str| Value::AssetPath(p.into());
        layer.attribute(&path, "symlight:solved", "asset", asset(&rig.solved), true)?;
        layer.attribute(
            &path,
            "symlight:betaChannel",
            "string",
            Value::String(format!("beta.{}", light.fixture)),
            true,
        )?;
        layer.attribute(&path, "symlight:reflectanceLayer", "string", Value::String("reflectance".into()), true)?;
        layer.attribute(&path, "symlight:colorSpace", "token", Value::Token(rig.colour_space.as_str().into()), true)?;
        layer.attribute(&path, "symlight:manifest", "asset", asset(&rig.manifest), true)?;
        layer.attribute(&path, "symlight:fixtureName", "string", Value::String(light.fixture.clone()), true)?;
    }

    let set_path = format!("{rig_path}{{look=}}");
    let vset = layer.data.create_spec(usd_path(&set_path)?, SpecType::VariantSet);
    vset.add(ChildrenKey::VariantChildren, Value::TokenVec(look_names.iter().map(|n| n.as_str().into()).collect()));
    for (look, variant) in rig.looks.iter().zip(&look_names) {
        let variant_path = format!("{rig_path}{{look={variant}}}");
        layer.data.create_spec(usd_path(&variant_path)?, SpecType::Variant);
        for (prim_name, (colour, gain)) in prim_names.iter().zip(&look.lights) {
            let over = format!("{variant_path}{prim_name}");
            layer.push_child(&variant_path, ChildrenKey::PrimChildren, prim_name)?;
            layer.prim(&over, Specifier::Over, None)?;
            let (colour, intensity) = colour_and_intensity(*colour, *gain);
            layer.attribute(
                &over,
                "inputs:color",
                "color3f",
                Value::Vec3f(gf::vec3f(colour[0], colour[1], colour[2])),
                false,
            )?;
            layer.attribute(&over, "inputs:intensity", "float", Value::Float(intensity), false)?;
            layer.attribute(&over, "inputs:exposure", "float", Value::Float(0.0), false)?;
        }
    }
    Ok(layer.data)
}

fn author_placement(layer: &mut Layer, path: &str, light: &Light) -> Result<()> {
    let survey = light.survey.unwrap_or_default();
    let surveyed = light.survey.is_some_and(|s| s.translate.is_some() || s.rotate.is_some());
    let placement = if surveyed { "surveyed" } else { "unknown" };
    layer.attribute(path, "symlight:placement", "token", Value::Token(placement.into()), true)?;
    let mut order = Vec::new();
    if let Some([x, y, z]) = survey.translate {
        layer.attribute(path, "xformOp:translate", "double3", Value::Vec3d(gf::vec3d(x, y, z)), false)?;
        order.push("xformOp:translate".into());
    }
    if let Some([x, y, z]) = survey.rotate {
        layer.attribute(
            path,
            "xformOp:rotateXYZ",
            "float3",
            Value::Vec3f(gf::vec3f(x as f32, y as f32, z as f32)),
            false,
        )?;
        order.push("xformOp:rotateXYZ".into());
    }
    if !order.is_empty() {
        layer.attribute(path, "xformOpOrder", "token[]", Value::TokenVec(order), true)?;
    }
    let float = |v: f64| Value::Float(v as f32);
    match light.kind {
        FixtureType::Rect => {
            if let Some(w) = survey.width {
                layer.attribute(path, "inputs:width", "float", float(w), false)?;
            }
            if let Some(h) = survey.height {
                layer.attribute(path, "inputs:height", "float", float(h), false)?;
            }
        }
        FixtureType::Disk | FixtureType::Sphere | FixtureType::Spot => {
            if let Some(r) = survey.radius {
                layer.attribute(path, "inputs:radius", "float", float(r), false)?;
            }
            if let (FixtureType::Spot, Some(a)) = (light.kind, survey.cone_angle) {
                layer.attribute(path, "inputs:shaping:cone:angle", "float", float(a), false)?;
            }
        }
        FixtureType::Distant => {
            if let Some(a) = survey.angle {
                layer.attribute(path, "inputs:angle", "float", float(a), false)?;
            }
        }
    }
    Ok(())
}
