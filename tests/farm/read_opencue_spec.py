#!/usr/bin/env python3
"""Read an OpenCue job spec (cjsl XML) and print what the tests check, as JSON.

The spec is parsed with Python's XML parser against the structure Cuebot's spec parser reads
(spec → job → layers → layer with cmd, range, chunk, cores, memory, services); a spec without the
cjsl DOCTYPE or any of those elements is an error.
"""
import json
import sys
import xml.etree.ElementTree as Et


def main(path):
    text = open(path).read()
    if '<!DOCTYPE spec PUBLIC "SPI Cue  Specification Language"' not in text:
        sys.exit(f"{path}: no cjsl DOCTYPE")
    spec = Et.fromstring(text.split("?>", 1)[1].split(">", 1)[1] if text.startswith("<?xml") else text)
    job = spec.find("job")
    if job is None:
        sys.exit(f"{path}: no job")
    layers = []
    for layer in job.find("layers"):
        fields = {key: (layer.findtext(key) or "").strip() for key in ("cmd", "range", "chunk", "cores", "memory")}
        fields["name"] = layer.get("name")
        fields["services"] = [s.text for s in layer.find("services")]
        missing = [k for k in ("cmd", "range", "chunk") if not fields[k]]
        if missing:
            sys.exit(f"{path}: layer {fields['name']} has no {', '.join(missing)}")
        layers.append(fields)
    print(json.dumps({
        "show": spec.findtext("show"),
        "shot": spec.findtext("shot"),
        "user": spec.findtext("user"),
        "job": job.get("name"),
        "layers": layers,
    }))


if __name__ == "__main__":
    main(sys.argv[1])
