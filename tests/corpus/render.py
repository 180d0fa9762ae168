#!/usr/bin/env python3
"""Render the path-traced evaluation corpus: each fixture of each scene alone, white emission.

The fidelity tests compose capture frames from these by linearity (a frame is Σ colourᵢ ·
fixtureᵢ, per channel), so the truth for any look is known exactly. The scenes are made to break
what this project's own generator never breaks: inter-reflections between coloured walls
(a fixture's light changes colour at every bounce), glossy plastic and rough metal (white and
tinted highlights), textures at pixel scale and in flat single-colour regions, hard shadows from a
small source and soft shadows from a large one.

    python3 -m venv /tmp/mi && /tmp/mi/bin/pip install mitsuba==3.9.1 numpy
    /tmp/mi/bin/python tests/corpus/render.py tests/corpus

Mitsuba 3's `scalar_rgb` variant (the LLVM variants abort with Debian's LLVM 15): renders are in
linear Rec.709 primaries. Written as half-float EXR, ZIP-compressed, a few hundred kB in all; CI
does not render. ~10 s per image on one core at the default size.
"""
import sys
from pathlib import Path

import mitsuba as mi

mi.set_variant("scalar_rgb")

WIDTH, HEIGHT, SPP = 160, 120, 4096


def diffuse(rgb):
    return {"type": "diffuse", "reflectance": {"type": "rgb", "value": rgb}}


def checker(a, b, scale):
    return {
        "type": "diffuse",
        "reflectance": {
            "type": "checkerboard",
            "color0": {"type": "rgb", "value": a},
            "color1": {"type": "rgb", "value": b},
            "to_uv": mi.ScalarTransform4f().scale([scale, scale, 1]),
        },
    }


def rect(to_world, bsdf):
    return {"type": "rectangle", "to_world": to_world, "bsdf": bsdf}


T = mi.ScalarTransform4f


def room():
    """A closed room: red and green side walls, a white ceiling, a checkered floor, a back wall
    of fine checks (pixel-scale texture), a glossy blue plastic sphere, a rough gold box and a
    small checkered cube."""
    return {
        "floor": rect(T().translate([0, 0, 0]).rotate([1, 0, 0], -90).scale(2), checker([0.8, 0.8, 0.75], [0.25, 0.3, 0.35], 4)),
        "ceiling": rect(T().translate([0, 2, 0]).rotate([1, 0, 0], 90).scale(2), diffuse([0.75, 0.75, 0.75])),
        "back": rect(T().translate([0, 1, -1]).scale(2), checker([0.7, 0.6, 0.4], [0.5, 0.55, 0.6], 24)),
        "front": rect(T().translate([0, 1, 4]).rotate([0, 1, 0], 180).scale(2), diffuse([0.6, 0.6, 0.6])),
        "left": rect(T().translate([-1, 1, 0]).rotate([0, 1, 0], 90).scale(2), diffuse([0.63, 0.065, 0.05])),
        "right": rect(T().translate([1, 1, 0]).rotate([0, 1, 0], -90).scale(2), diffuse([0.14, 0.45, 0.091])),
        "sphere": {
            "type": "sphere", "center": [-0.38, 0.3, -0.2], "radius": 0.3,
            "bsdf": {"type": "roughplastic", "distribution": "ggx", "alpha": 0.08,
                     "diffuse_reflectance": {"type": "rgb", "value": [0.1, 0.2, 0.6]}},
        },
        "metal": {
            "type": "cube", "to_world": T().translate([0.4, 0.35, -0.35]).rotate([0, 1, 0], 25).scale([0.22, 0.35, 0.22]),
            "bsdf": {"type": "roughconductor", "material": "Au", "distribution": "ggx", "alpha": 0.25},
        },
        "block": {
            "type": "cube", "to_world": T().translate([0.1, 0.12, 0.35]).rotate([0, 1, 0], -20).scale(0.12),
            "bsdf": checker([0.9, 0.5, 0.1], [0.1, 0.4, 0.2], 2),
        },
    }


def area(center, size, target):
    """A one-sided rectangular area light of white radiance, facing `target`."""
    return {
        "type": "rectangle",
        "to_world": T().look_at(origin=center, target=target, up=[0, 1, 0]).scale(size),
        "emitter": {"type": "area", "radiance": {"type": "rgb", "value": [1.0, 1.0, 1.0]}},
        "bsdf": diffuse([0.0, 0.0, 0.0]),
    }


# The fixtures: a small key (hard shadows), a large fill (soft), a spot from the right.
FIXTURES = {
    "key": lambda: area([-0.6, 1.9, 0.6], [0.08, 0.08, 1], [0.0, 0.3, -0.2]) | {"emitter": {"type": "area", "radiance": {"type": "rgb", "value": [300.0, 300.0, 300.0]}}},
    "fill": lambda: area([0.7, 1.3, 2.5], [0.5, 0.4, 1], [0.0, 0.6, -0.5]) | {"emitter": {"type": "area", "radiance": {"type": "rgb", "value": [15.0, 15.0, 15.0]}}},
    "rim": lambda: {"type": "spot", "to_world": T().look_at(origin=[0.9, 1.8, -0.8], target=[-0.2, 0.3, 0.0], up=[0, 1, 0]),
                    "intensity": {"type": "rgb", "value": [20.0, 20.0, 20.0]}, "cutoff_angle": 30, "beam_width": 22},
}


def scene(fixture):
    shapes = room()
    shapes["light"] = FIXTURES[fixture]()
    return mi.load_dict({
        "type": "scene",
        "integrator": {"type": "path", "max_depth": 8},
        "sensor": {
            "type": "perspective", "fov": 50,
            "to_world": T().look_at(origin=[0, 1.0, 3.2], target=[0, 0.75, 0], up=[0, 1, 0]),
            "sampler": {"type": "independent", "sample_count": SPP},
            "film": {"type": "hdrfilm", "width": WIDTH, "height": HEIGHT, "pixel_format": "rgb",
                     "rfilter": {"type": "box"}},
        },
        **shapes,
    })


def main(out):
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    for fixture in FIXTURES:
        image = mi.render(scene(fixture), seed=1)
        bitmap = mi.Bitmap(image, pixel_format=mi.Bitmap.PixelFormat.RGB).convert(
            component_format=mi.Struct.Type.Float16)
        path = out / f"room.{fixture}.exr"
        bitmap.write(str(path))
        print(path)


if __name__ == "__main__":
    main(sys.argv[1] if len(sys.argv) > 1 else "tests/corpus")
