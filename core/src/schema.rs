//! JSON Schema checks shared by the manifest and the looks file: each schema is compiled once,
//! and a violation names the file and the JSON pointer of every problem.

use std::path::Path;
use std::sync::OnceLock;

use crate::{Error, Result};

/// A bundled schema, compiled on first use.
pub(crate) struct Schema {
    text: &'static str,
    compiled: OnceLock<jsonschema::Validator>,
}

impl Schema {
    pub(crate) const fn new(text: &'static str) -> Self {
        Schema { text, compiled: OnceLock::new() }
    }

    /// Check `value`; the error is `path: schema violation at /ptr: …; at /ptr: …`.
    pub(crate) fn check(&self, value: &serde_json::Value, path: &Path) -> Result<()> {
        let validator = self.compiled.get_or_init(|| {
            let schema: serde_json::Value = serde_json::from_str(self.text).expect("a bundled schema is valid JSON");
            jsonschema::validator_for(&schema).expect("a bundled schema compiles")
        });
        let problems: Vec<String> = validator
            .iter_errors(value)
            .map(|e| {
                let at = e.instance_path().to_string();
                format!("at {}: {e}", if at.is_empty() { "/" } else { &at })
            })
            .collect();
        if problems.is_empty() {
            Ok(())
        } else {
            Err(Error::manifest(path, format!("schema violation {}", problems.join("; "))))
        }
    }
}
