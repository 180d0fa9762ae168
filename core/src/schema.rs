//! JSON Schema checks shared by the manifest and the looks file: each schema is compiled once,
//! and a violation names the file and the JSON pointer of every problem.

use std::path::Path;
use std::sync::OnceLock;

use crate::{Error, Result};

/// A bundled schema, compiled on first use.
pub(crate) struct Schema {
    text: &'static str,
    compiled: OnceLock<(jsonschema::Validator, serde_json::Value)>,
}

impl Schema {
    pub(crate) const fn new(text: &'static str) -> Self {
        Schema { text, compiled: OnceLock::new() }
    }

    /// Check `value`; the error is `path: schema violation at /ptr: …; at /ptr: …`, with "did
    /// you mean" for a misspelt key and the expected forms where no alternative matched.
    pub(crate) fn check(&self, value: &serde_json::Value, path: &Path) -> Result<()> {
        let (validator, schema) = self.compiled.get_or_init(|| {
            let schema: serde_json::Value = serde_json::from_str(self.text).expect("a bundled schema is valid JSON");
            (jsonschema::validator_for(&schema).expect("a bundled schema compiles"), schema)
        });
        let problems: Vec<String> = validator
            .iter_errors(value)
            .map(|e| {
                let at = e.instance_path().to_string();
                let node = navigate(schema, e.schema_path().as_str());
                format!("at {}: {}", if at.is_empty() { "/" } else { &at }, explain(&e, node, schema))
            })
            .collect();
        if problems.is_empty() {
            Ok(())
        } else {
            Err(Error::manifest(path, format!("schema violation {}", problems.join("; "))))
        }
    }
}

/// The schema node at `pointer` (a validator's schema path: `$ref` segments are followed to the
/// local definition they name); `None` where it leads nowhere.
fn navigate<'a>(schema: &'a serde_json::Value, pointer: &str) -> Option<&'a serde_json::Value> {
    let mut node = schema;
    for segment in pointer.split('/').skip(1) {
        let segment = segment.replace("~1", "/").replace("~0", "~");
        node = if segment == "$ref" {
            let target = node.get("$ref")?.as_str()?.strip_prefix('#')?;
            schema.pointer(target)?
        } else {
            match node {
                serde_json::Value::Array(items) => items.get(segment.parse::<usize>().ok()?)?,
                _ => node.get(&segment)?,
            }
        };
    }
    Some(node)
}

/// A violation in a person's words: the validator's message, plus "did you mean" for a key
/// the schema does not allow, and what was expected where no alternative of a `oneOf` matched.
fn explain(
    error: &jsonschema::ValidationError,
    node: Option<&serde_json::Value>,
    schema: &serde_json::Value,
) -> String {
    use jsonschema::error::ValidationErrorKind as Kind;
    let message = error.to_string();
    let parent = error.schema_path().as_str().rsplit_once('/').and_then(|(up, _)| navigate(schema, up));
    match error.kind() {
        Kind::AdditionalProperties { unexpected } => {
            let allowed: Vec<&str> = parent
                .and_then(|p| p.get("properties")?.as_object())
                .map(|o| o.keys().map(String::as_str).collect())
                .unwrap_or_default();
            let hints: Vec<String> = unexpected
                .iter()
                .filter_map(|key| {
                    let best = *crate::spelling::closest(key, allowed.iter().copied()).first()?;
                    similar(key, best).then(|| format!("did you mean {best:?} for {key:?}?"))
                })
                .collect();
            let known = if allowed.is_empty() { String::new() } else { format!(" (allowed: {})", allowed.join(", ")) };
            format!("{message}{}{known}", hints.iter().map(|h| format!("; {h}")).collect::<String>())
        }
        Kind::OneOfNotValid { .. } => {
            let forms: Vec<String> =
                node.and_then(|n| n.as_array()).map(|a| a.iter().map(form).collect()).unwrap_or_default();
            let what =
                parent.and_then(|p| p.get("description")?.as_str()).map(|d| format!(" ({d})")).unwrap_or_default();
            let got = match error.instance().as_ref() {
                serde_json::Value::String(_) => "a string",
                serde_json::Value::Number(_) => "a number",
                serde_json::Value::Array(_) => "an array",
                serde_json::Value::Object(_) => "an object",
                serde_json::Value::Bool(_) => "a boolean",
                serde_json::Value::Null => "null",
            };
            format!("{} is {got}, expected {}{what}", error.instance(), forms.join(" or "))
        }
        _ => message,
    }
}

/// Whether `typed` is plausibly a misspelling of `known` (a few edits, relative to its length).
fn similar(typed: &str, known: &str) -> bool {
    let distance = crate::spelling::edit_distance(&typed.to_lowercase(), &known.to_lowercase());
    distance <= 2.max(known.len() / 3)
}

/// One alternative of a `oneOf`, as a person would write it: `[3 numbers]`, `{"kelvin": …}`.
fn form(alternative: &serde_json::Value) -> String {
    let get = |k: &str| alternative.get(k);
    match get("type").and_then(|t| t.as_str()) {
        Some("array") => {
            let item = get("items").and_then(|i| i.get("type")).and_then(|t| t.as_str()).unwrap_or("value");
            match (get("minItems").and_then(|v| v.as_u64()), get("maxItems").and_then(|v| v.as_u64())) {
                (Some(a), Some(b)) if a == b => format!("an array of {a} {item}s"),
                _ => format!("an array of {item}s"),
            }
        }
        Some("object") => {
            let required: Vec<String> = get("required")
                .and_then(|r| r.as_array())
                .map(|r| r.iter().filter_map(|k| k.as_str()).map(|k| format!("{k:?}: …")).collect())
                .unwrap_or_default();
            format!("{{{}}}", required.join(", "))
        }
        Some(other) => format!("a {other}"),
        None => get("description").and_then(|d| d.as_str()).unwrap_or("another form").to_string(),
    }
}
