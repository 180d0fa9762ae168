//! The core's shape, checked: its modules form layers whose imports point down only (no cycle),
//! and no library function outside the per-pixel kernels grows past [`LONGEST_FUNCTION`] lines.
//!
//! The module graph is also written into `docs/architecture.md` between its markers; after a
//! change of imports, `SYMLIGHT_BLESS=1 cargo test -p symlight-core --test architecture`
//! regenerates it (and without that the test fails when the page is stale).

use std::collections::{BTreeMap, BTreeSet};
use std::fs;
use std::path::{Path, PathBuf};

/// The layers, bottom first. A module may import from its own layer or any below; within a
/// layer the imports must still form no cycle.
const LAYERS: &[(&str, &[&str])] = &[
    (
        "foundation",
        &["error", "spelling", "schema", "image", "rng", "numeric", "lanes", "shrink", "colour", "recycle", "window"],
    ),
    ("data", &["noise", "manifest", "schedule", "solved"]),
    ("edges", &["io", "eval"]),
    ("kernels", &["solve", "relight_avx", "relight", "relight_half", "unmix"]),
    (
        "stages",
        &[
            "align",
            "clip",
            "denoise",
            "noise_estimate",
            "noise_measure",
            "separate",
            "edit",
            "looks",
            "calibrate",
            "tags",
        ],
    ),
    ("pipeline", &["pipeline"]),
    ("tools", &["scene", "bench", "fuzz"]),
];

/// The longest a function may be outside tests and the kernels (whose fused loops are long by
/// design).
const LONGEST_FUNCTION: usize = 80;

/// Modules whose functions may be longer: the per-pixel kernels.
const KERNELS: &[&str] = &["solve", "relight_avx", "relight", "relight_half", "unmix"];

const BEGIN: &str = "<!-- module graph: begin -->";
const END: &str = "<!-- module graph: end -->";

fn core_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// Every `.rs` file under `dir`, sorted.
fn sources(dir: &Path) -> Vec<PathBuf> {
    let mut files = Vec::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(dir) = stack.pop() {
        for entry in fs::read_dir(&dir).unwrap() {
            let path = entry.unwrap().path();
            if path.is_dir() {
                stack.push(path);
            } else if path.extension().is_some_and(|e| e == "rs") {
                files.push(path);
            }
        }
    }
    files.sort();
    files
}

/// A file's code without its `#[cfg(test)]` module (always last in this crate) and without
/// comments.
fn production_code(text: &str) -> String {
    let end = text.find("\n#[cfg(test)]\nmod tests").unwrap_or(text.len());
    text[..end].lines().filter(|l| !l.trim_start().starts_with("//")).collect::<Vec<_>>().join("\n")
}

/// The top-level module a file of `core/src` belongs to (`edit/ops.rs` → `edit`).
fn module_of(file: &Path) -> Option<String> {
    let relative = file.strip_prefix(core_dir().join("src")).unwrap();
    let first = relative.components().next()?.as_os_str().to_str()?.to_string();
    let name = first.trim_end_matches(".rs").to_string();
    (name != "lib").then_some(name)
}

/// The crate-root re-exports (`pub use module::{A, B}` in lib.rs): `crate::A` means `module`.
fn root_items() -> BTreeMap<String, String> {
    let lib = fs::read_to_string(core_dir().join("src/lib.rs")).unwrap();
    let mut items = BTreeMap::new();
    for line in lib.lines().filter_map(|l| l.strip_prefix("pub use ")) {
        let (module, names) = line.trim_end_matches(';').split_once("::").unwrap();
        for name in names.trim_matches(|c| c == '{' || c == '}').split(',') {
            items.insert(name.trim().to_string(), module.to_string());
        }
    }
    items
}

/// The modules a piece of code names through `crate::…` (a `use crate::{a, b::c}` group too).
fn imports(code: &str, root: &BTreeMap<String, String>) -> BTreeSet<String> {
    let mut found = BTreeSet::new();
    let mut rest = code;
    while let Some(at) = rest.find("crate::") {
        rest = &rest[at + "crate::".len()..];
        let heads: Vec<&str> = match rest.strip_prefix('{') {
            Some(group) => group[..group.find('}').unwrap()].split(',').map(str::trim).collect(),
            None => vec![rest],
        };
        for head in heads {
            let name: String = head.chars().take_while(|c| c.is_alphanumeric() || *c == '_').collect();
            let module = root.get(&name).cloned().unwrap_or(name);
            if !module.is_empty() {
                found.insert(module);
            }
        }
    }
    found
}

/// module → the modules it imports, over the whole crate.
fn graph() -> BTreeMap<String, BTreeSet<String>> {
    let root = root_items();
    let mut graph: BTreeMap<String, BTreeSet<String>> = BTreeMap::new();
    for file in sources(&core_dir().join("src")) {
        let Some(module) = module_of(&file) else { continue };
        let code = production_code(&fs::read_to_string(&file).unwrap());
        let entry = graph.entry(module.clone()).or_default();
        entry.extend(imports(&code, &root).into_iter().filter(|m| *m != module));
    }
    graph
}

fn layer_of(module: &str) -> Option<usize> {
    LAYERS.iter().position(|(_, modules)| modules.contains(&module))
}

/// The graph as text, layer by layer from the top: `module → imports`.
fn render(graph: &BTreeMap<String, BTreeSet<String>>) -> String {
    let mut text = String::from("```text\n");
    for (name, modules) in LAYERS.iter().rev() {
        text += &format!("{name}\n");
        for module in *modules {
            let imports: Vec<&str> = graph.get(*module).map_or(Vec::new(), |s| s.iter().map(String::as_str).collect());
            let arrow = if imports.is_empty() { String::new() } else { format!(" → {}", imports.join(", ")) };
            text += &format!("  {module}{arrow}\n");
        }
    }
    text + "```\n"
}

#[test]
fn every_module_has_a_layer_and_imports_point_down() {
    let graph = graph();
    let mut wrong = Vec::new();
    for (module, imports) in &graph {
        let Some(own) = layer_of(module) else {
            wrong.push(format!("{module} is in no layer: add it to LAYERS"));
            continue;
        };
        for import in imports {
            match layer_of(import) {
                Some(layer) if layer <= own => {}
                Some(layer) => wrong.push(format!(
                    "{module} ({}) imports {import} ({}), a layer above it",
                    LAYERS[own].0, LAYERS[layer].0
                )),
                None => wrong.push(format!("{module} imports {import}, which is in no layer")),
            }
        }
    }
    assert!(wrong.is_empty(), "{}", wrong.join("\n"));
    assert!(graph.len() >= 25, "the scan found only {} modules", graph.len());
}

#[test]
fn the_module_graph_has_no_cycle() {
    let graph = graph();
    // Kahn's algorithm: repeatedly take a module whose imports are all taken.
    let mut taken: BTreeSet<&str> = BTreeSet::new();
    loop {
        let ready: Vec<&str> = graph
            .iter()
            .filter(|(m, imports)| {
                !taken.contains(m.as_str())
                    && imports.iter().all(|i| taken.contains(i.as_str()) || !graph.contains_key(i))
            })
            .map(|(m, _)| m.as_str())
            .collect();
        if ready.is_empty() {
            break;
        }
        taken.extend(ready);
    }
    let cyclic: Vec<&String> = graph.keys().filter(|m| !taken.contains(m.as_str())).collect();
    assert!(cyclic.is_empty(), "modules on an import cycle: {cyclic:?}");
}

#[test]
fn the_architecture_page_shows_the_current_graph() {
    let page_path = core_dir().join("../docs/architecture.md");
    let page = fs::read_to_string(&page_path).unwrap();
    let (begin, end) = (page.find(BEGIN).unwrap() + BEGIN.len(), page.find(END).unwrap());
    let current = format!("\n{}", render(&graph()));
    if std::env::var_os("SYMLIGHT_BLESS").is_some() {
        fs::write(&page_path, format!("{}{current}{}", &page[..begin], &page[end..])).unwrap();
        return;
    }
    assert_eq!(
        page[begin..end],
        current,
        "docs/architecture.md is stale: run SYMLIGHT_BLESS=1 cargo test -p symlight-core --test architecture"
    );
}

/// Each function's name and length in lines, found by matching braces from `fn NAME(`.
fn function_lengths(code: &str) -> Vec<(String, usize)> {
    let mut lengths = Vec::new();
    let lines: Vec<&str> = code.lines().collect();
    for (start, line) in lines.iter().enumerate() {
        let trimmed = line.trim_start();
        let Some(at) = trimmed.find("fn ") else { continue };
        let before = &trimmed[..at];
        if !(before.is_empty() || before.ends_with("pub ") || before.ends_with(") ") || before.ends_with("const ")) {
            continue;
        }
        let name: String = trimmed[at + 3..].chars().take_while(|c| c.is_alphanumeric() || *c == '_').collect();
        let mut depth = 0i32;
        let mut opened = false;
        for (end, body) in lines.iter().enumerate().skip(start) {
            for c in body.chars() {
                match c {
                    '{' => {
                        depth += 1;
                        opened = true;
                    }
                    '}' => depth -= 1,
                    ';' if !opened && depth == 0 => break,
                    _ => {}
                }
            }
            if (opened && depth == 0) || (!opened && body.trim_end().ends_with(';')) {
                lengths.push((name.clone(), end - start + 1));
                break;
            }
        }
    }
    lengths
}

#[test]
fn no_library_function_outside_the_kernels_is_long() {
    let workspace = core_dir().join("..");
    let mut long = Vec::new();
    for krate in ["core", "ingest", "watcher", "usd-export", "ofx-plugin"] {
        let dir = if krate == "core" { core_dir() } else { workspace.join(krate) };
        for file in sources(&dir.join("src")) {
            if krate == "core" && module_of(&file).is_some_and(|m| KERNELS.contains(&m.as_str())) {
                continue;
            }
            let code = production_code(&fs::read_to_string(&file).unwrap());
            for (name, lines) in function_lengths(&code) {
                if lines > LONGEST_FUNCTION {
                    long.push(format!("{}: fn {name} is {lines} lines", file.display()));
                }
            }
        }
    }
    assert!(long.is_empty(), "over {LONGEST_FUNCTION} lines:\n{}", long.join("\n"));
}
