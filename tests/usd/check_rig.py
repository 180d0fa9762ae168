"""Read a symlight light rig with Pixar's USD (PyPI usd-core) and report, as JSON, what the
end-to-end tests assert: validation errors (all registered validators), the rig's structure,
each light's attributes, and the emitted colour of every light under every look variant.

usage: python check_rig.py RIG.usda   (set PXR_PLUGINPATH_NAME to schemas/usd to load the schema)
"""

import json
import sys

from pxr import Usd, UsdGeom, UsdLux, UsdValidation


def validation(stage):
    registry = UsdValidation.ValidationRegistry()
    context = UsdValidation.ValidationContext(registry.GetOrLoadAllValidators())
    errors, warnings = [], []
    for error in context.Validate(stage):
        text = f"{error.GetName()}: {error.GetMessage()}"
        (errors if error.GetType() == UsdValidation.ValidationErrorType.Error else warnings).append(text)
    return errors, warnings


def main(path):
    stage = Usd.Stage.Open(path)
    errors, warnings = validation(stage)
    rig = stage.GetDefaultPrim()
    report = {
        "errors": errors,
        "warnings": warnings,
        "schema_registered": Usd.SchemaRegistry().FindAppliedAPIPrimDefinition("SymlightCaptureAPI") is not None,
        "default_prim": str(rig.GetPath()),
        "type": rig.GetTypeName(),
        "kind": Usd.ModelAPI(rig).GetKind(),
        "up_axis": UsdGeom.GetStageUpAxis(stage),
        "meters_per_unit": UsdGeom.GetStageMetersPerUnit(stage),
        "lights": {},
        "looks": {},
    }
    lights = [p for p in rig.GetChildren() if p.HasAPI(UsdLux.LightAPI)]
    for prim in lights:
        info = {"type": prim.GetTypeName(), "api_schemas": list(prim.GetAppliedSchemas())}
        for attr in prim.GetAttributes():
            name = attr.GetName()
            if name.startswith("symlight:") or name.startswith("xformOp") or name in (
                    "inputs:width", "inputs:height", "inputs:radius", "inputs:angle", "inputs:shaping:cone:angle"):
                value = attr.Get()
                if hasattr(value, "resolvedPath"):
                    info[name] = {"path": value.path, "resolved": value.resolvedPath}
                elif value is not None:
                    info[name] = list(value) if hasattr(value, "__len__") and not isinstance(value, str) else value
        # What is authored on the light outside the variants (it must not be colour).
        info["local_colour_opinions"] = [
            spec.name for spec in stage.GetRootLayer().GetPrimAtPath(prim.GetPath()).properties
            if spec.name in ("inputs:color", "inputs:intensity", "inputs:exposure")
        ]
        report["lights"][prim.GetName()] = info

    stage.SetEditTarget(stage.GetSessionLayer())
    looks = rig.GetVariantSets().GetVariantSet("look")
    report["default_look"] = looks.GetVariantSelection()
    for name in looks.GetVariantNames():
        looks.SetVariantSelection(name)
        emitted = {}
        for prim in lights:
            light = UsdLux.LightAPI(prim)
            colour = light.GetColorAttr().Get()
            scale = light.GetIntensityAttr().Get() * 2.0 ** light.GetExposureAttr().Get()
            emitted[prim.GetName()] = [c * scale for c in colour]
        report["looks"][name] = emitted
    print(json.dumps(report, indent=1, default=str))


if __name__ == "__main__":
    main(sys.argv[1])
