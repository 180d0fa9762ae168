//! Fixture and look names made into valid USD identifiers, deterministically.

use std::collections::HashSet;

/// A valid USD identifier (`[A-Za-z_][A-Za-z0-9_]*`) from any name: other characters become `_`,
/// a leading digit gets a `_` in front, an empty name becomes `_`.
pub fn sanitise(name: &str) -> String {
    let mut out: String = name.chars().map(|c| if c.is_ascii_alphanumeric() || c == '_' { c } else { '_' }).collect();
    if out.is_empty() || out.starts_with(|c: char| c.is_ascii_digit()) {
        out.insert(0, '_');
    }
    out
}

/// [`sanitise`] every name, keeping them unique: a clash gets `_2`, `_3`, … in order of appearance.
pub fn sanitise_all<S: AsRef<str>>(names: &[S]) -> Vec<String> {
    let mut taken = HashSet::new();
    names
        .iter()
        .map(|name| {
            let base = sanitise(name.as_ref());
            let mut candidate = base.clone();
            let mut n = 2;
            while !taken.insert(candidate.clone()) {
                candidate = format!("{base}_{n}");
                n += 1;
            }
            candidate
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_become_identifiers_deterministically() {
        assert_eq!(sanitise("key"), "key");
        assert_eq!(sanitise("Key Light #1"), "Key_Light__1");
        assert_eq!(sanitise("2nd-fill"), "_2nd_fill");
        assert_eq!(sanitise("lumière"), "lumi_re");
        assert_eq!(sanitise_all(&["a b", "a-b", "a_b"]), ["a_b", "a_b_2", "a_b_3"]);
    }
}
