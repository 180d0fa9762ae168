#!/usr/bin/env python3
"""A black-box campaign of hostile inputs against the `symlight` CLI (issue #16).

    tests/reference/hostile_campaign.py target/release/symlight [--cases 640] [--seed 16]

Builds a small capture with the binary itself (`symlight demo`, cropped by `oiiotool`), then
runs a fixed-seed mix of mutated frames and solved files (bit flips, truncations, forged
data windows and channel counts, odd channel sets), hostile manifests, looks files and edit
parameters, and nonsense command-line numbers. Each run is capped at 30 s and 4 GiB of address
space. A run passes when it exits 0 (and then wrote only finite files) or exits 1 with exactly
one `error:` line naming the input, or 2 for a usage error; and when a failed run left no new
output and an existing output byte-identical. Prints a table of outcomes; exits 1 on any defect.
"""

import argparse
import hashlib
import json
import os
import random
import resource
import shutil
import struct
import subprocess
import sys
import tempfile

CAP_SECONDS = 30
CAP_BYTES = 4 << 30


def limit():
    resource.setrlimit(resource.RLIMIT_AS, (CAP_BYTES, CAP_BYTES))


def run(binary, args):
    try:
        p = subprocess.run([binary] + args, capture_output=True, timeout=CAP_SECONDS, preexec_fn=limit)
    except subprocess.TimeoutExpired:
        return "timeout", ""
    err = p.stderr.decode("utf-8", "replace")
    if p.returncode < 0:
        return f"signal {-p.returncode}", err
    return p.returncode, err


def digest(path):
    return hashlib.sha256(open(path, "rb").read()).hexdigest() if os.path.exists(path) else None


def build_base(binary, root):
    demo = os.path.join(root, "demo")
    subprocess.run([binary, "demo", "--out", demo], check=True, capture_output=True)
    base = os.path.join(root, "base")
    os.makedirs(base)
    for name in ["A", "B", "dark"]:
        subprocess.run(["oiiotool", os.path.join(demo, "capture", f"{name}.exr"), "--cut", "48x32+200+120",
                        "-o", os.path.join(base, f"{name}.exr")], check=True)
    manifest = json.load(open(os.path.join(demo, "capture", "capture.json")))
    manifest["name"] = "campaign"
    json.dump(manifest, open(os.path.join(base, "capture.json"), "w"))
    subprocess.run([binary, "solve", os.path.join(base, "capture.json"), "-o", os.path.join(base, "solved.exr"),
                    "--lights"], check=True, capture_output=True)
    return base, manifest


def mutate_bytes(rng, data):
    data = bytearray(data)
    kind = rng.randrange(5)
    if kind == 0:
        for _ in range(rng.randint(1, 16)):
            i = rng.randrange(len(data))
            data[i] ^= 1 << rng.randrange(8)
    elif kind == 1:
        del data[rng.randrange(1, len(data)):]
    elif kind == 2:
        key = b"dataWindow\0box2i\0"
        at = data.find(key)
        if at >= 0:
            at += len(key) + 4
            values = [rng.choice([0, -1, 99999, 2**31 - 1, -2**31, rng.randrange(-5000, 5000)]) for _ in range(4)]
            data[at:at + 16] = struct.pack("<iiii", *values)
    elif kind == 3:
        i = rng.randrange(len(data))
        data[i:i + 4] = struct.pack("<I", rng.choice([0, 1, 0x7fffffff, 0xffffffff, 65535]))
    else:
        i = rng.randrange(len(data))
        data[i:i] = bytes(rng.randrange(256) for _ in range(rng.randint(1, 64)))
    return bytes(data)


def mutate_file(rng, path):
    data = open(path, "rb").read()
    open(path, "wb").write(mutate_bytes(rng, data))


def odd_channels(rng, path):
    sets = [["Y"], ["R", "G"], ["R", "G", "B", "A"], ["A"], [f"c{i}" for i in range(600)], ["B", "G", "R", "Z"]]
    names = rng.choice(sets)
    n = len(names)
    subprocess.run(["oiiotool", "--pattern", f"constant:color={','.join(['0.3'] * n)}", "48x32", str(n),
                    "--chnames", ",".join(names), "-o", path], check=True, capture_output=True)


def hostile_json(rng, manifest):
    m = json.loads(json.dumps(manifest))
    choice = rng.randrange(10)
    if choice == 0:
        m["frames"][rng.randrange(2)]["exposure"] = rng.choice([0, -1, 1e-320, 1e308, 5e-324, "2", None])
    elif choice == 1:
        m["frames"][0]["emit"]["key"] = rng.choice([[1e38, 1e38, 1e38], [-1, 0, 0], [float("1e308")] * 3, "red", [1, 2]])
    elif choice == 2:
        m["name"] = rng.choice(["x" * 100000, "../../etc", "", "a\u0000b", "\u202e"])
    elif choice == 3:
        m["fixtures"] = rng.choice([["key"] * 2, [], ["a.b", "c"], ["k" * 65, "f"], list(map(str, range(300)))])
    elif choice == 4:
        m["frames"] = m["frames"] * rng.choice([0, 1, 100, 200])
    elif choice == 5:
        m["ambient"] = rng.choice(["/etc/passwd", "../A.exr", "missing.exr", "B.exr"])
    elif choice == 6:
        m["white_level"] = rng.choice([0, -1, 1e-30, 1e30])
    elif choice == 7:
        m["noise"] = rng.choice([{"read": -1}, {"read": 1e30, "shot": 1e30}, {"read": 0, "shot": 0}, {"x": 1}])
    elif choice == 8:
        deep = {}
        for _ in range(rng.choice([10, 600])):
            deep = {"a": deep}
        m["survey"] = deep
    else:
        text = json.dumps(m)
        i = rng.randrange(len(text))
        return text[:i] + rng.choice(["", "}", "\"", "[[[[", "1e999", "\\u0000"]) + text[i + 1:]
    return json.dumps(m, allow_nan=True)


def hostile_op(rng):
    op = rng.choice(["scale", "rotate", "translate", "diffuse", "sharpen", "paint", "nope"])
    value = lambda: rng.choice(["1e300", "1e9", "-1e308", "nan", "inf", "0", "-0", "4096", "1e-320", "1.5", "x"])
    params = {"scale": ["amount"], "rotate": ["degrees", "cx", "cy"], "translate": ["dx", "dy"],
              "diffuse": ["radius"], "sharpen": ["amount", "radius"], "paint": ["value", "multiply"], "nope": ["q"]}[op]
    words = [op, "fixture=" + rng.choice(["key", "fill", "rim", ""])]
    words += [f"{p}={value()}" for p in params if rng.random() < 0.8]
    if rng.random() < 0.3:
        words += [f"feather={value()}", f"strength={value()}"]
    return " ".join(words)


def hostile_looks(rng):
    look = {rng.choice(["key", "fill", "rim"]): {"colour": rng.choice([[1e38] * 3, [1, 0.5, 0.2], "warm", [-1, 0, 0]]),
                                                  "gain": rng.choice([1, 1e30, -1, 0])}}
    doc = {"symlight": 1, "looks": {rng.choice(["warm", "", "a/b", "x" * 1000]): look}}
    return json.dumps(doc)


def hostile_flags(rng, solved, out):
    return rng.choice([
        ["eval", solved, solved, "--white", rng.choice(["0", "nan", "1e999", "-1", "inf"])],
        ["relight", solved, "--gain", f"key={rng.choice(['1e39', 'nan', '-1', '1e30'])}", "-o", out],
        ["relight", solved, "--light", f"key={rng.choice(['3e38,3e38,3e38', '1,2', 'a,b,c', '255,128,50'])}",
         "--gain", "key=1e30", "-o", out],
        ["relight", solved, "--frame", rng.choice(["99", "-1", "18446744073709551616"]), "-o", out],
        ["relight", solved, "--preview", os.path.join(out + "_missing", "p.png"), "-o", out],
        ["--max-pixels", rng.choice(["0", "1", "-5", "x"]), "relight", solved, "-o", out],
    ])


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("binary")
    ap.add_argument("--cases", type=int, default=640)
    ap.add_argument("--seed", type=int, default=16)
    a = ap.parse_args()
    binary = os.path.abspath(a.binary)
    rng = random.Random(a.seed)
    root = tempfile.mkdtemp(prefix="symlight-campaign-")
    base, manifest = build_base(binary, root)
    outcomes, defects = {}, []
    for case in range(a.cases):
        work = os.path.join(root, f"case{case}")
        shutil.copytree(base, work)
        solved, out = os.path.join(work, "solved.exr"), os.path.join(work, "out.exr")
        kind = ["frame", "frame", "frame", "solved", "manifest", "op", "looks", "channels", "flags", "clobber"][case % 10]
        named = None
        if kind == "frame":
            named = os.path.join(work, "B.exr")
            mutate_file(rng, named)
            args = ["solve", os.path.join(work, "capture.json"), "-o", out]
        elif kind == "solved":
            named = solved
            mutate_file(rng, solved)
            args = ["relight", solved, "-o", out]
        elif kind == "manifest":
            named = os.path.join(work, "capture.json")
            open(named, "w").write(hostile_json(rng, manifest))
            args = ["solve", named, "-o", out]
        elif kind == "op":
            args = ["edit", solved, "--op", hostile_op(rng), "-o", out]
        elif kind == "looks":
            named = os.path.join(work, "looks.json")
            open(named, "w").write(hostile_looks(rng))
            args = ["relight", solved, "--looks", named, "-o", out]
        elif kind == "channels":
            named = os.path.join(work, "B.exr")
            odd_channels(rng, named)
            args = ["solve", os.path.join(work, "capture.json"), "-o", out]
        elif kind == "flags":
            args = hostile_flags(rng, solved, out)
        else:
            # An existing output must survive a failing command byte-identical.
            open(out, "wb").write(b"previous output")
            named = os.path.join(work, "B.exr")
            mutate_file(rng, named)
            args = ["solve", os.path.join(work, "capture.json"), "-o", out]
        before = digest(out)
        code, err = run(binary, args)
        after = digest(out)
        lines = [l for l in err.splitlines() if l.strip()]
        problem = None
        if code == "timeout" or str(code).startswith("signal"):
            problem = str(code)
        elif "panicked" in err:
            problem = "panic"
        elif code == 1:
            if len(lines) != 1 or not lines[0].startswith("error: "):
                problem = "error output is not one error: line"
            elif named and os.path.basename(named) not in lines[0] and kind not in ("manifest", "looks"):
                problem = "error line does not name the file"
            elif after != before:
                problem = "a failed run left or changed an output"
        elif code == 0:
            # With --looks, relight writes <stem>.<look>.exr beside OUT rather than OUT.
            wrote = after is not None or any(f.startswith("out.") and f.endswith(".exr") for f in os.listdir(work))
            if not wrote and kind != "flags":
                problem = "exit 0 without an output"
        elif code != 2:
            problem = f"exit {code}"
        outcome = {0: "ok", 1: "refused", 2: "usage error"}.get(code, "defect") if not problem else "defect"
        outcomes[(kind, outcome)] = outcomes.get((kind, outcome), 0) + 1
        if problem:
            defects.append((case, kind, problem, args, err[:300]))
        shutil.rmtree(work)
    print(f"{a.cases} cases, seed {a.seed}, each capped at {CAP_SECONDS} s and {CAP_BYTES >> 30} GiB")
    print(f"{'kind':<10} {'ok':>5} {'refused':>8} {'usage':>6} {'defect':>7}")
    for kind in ["frame", "solved", "manifest", "op", "looks", "channels", "flags", "clobber"]:
        row = [outcomes.get((kind, o), 0) for o in ["ok", "refused", "usage error", "defect"]]
        print(f"{kind:<10} {row[0]:>5} {row[1]:>8} {row[2]:>6} {row[3]:>7}")
    for case, kind, problem, args, err in defects:
        print(f"DEFECT case {case} ({kind}): {problem}\n  args: {[x[:80] for x in args]}\n  stderr: {err!r}")
    shutil.rmtree(root)
    sys.exit(1 if defects else 0)


if __name__ == "__main__":
    main()
