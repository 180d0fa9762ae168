//! The fuzz harnesses (`symlight_core::fuzz`) over the committed seed corpora in
//! `fuzz/corpus/`, and from each seed deterministic mutations (bit flips, boundary bytes,
//! truncations, duplicated spans): what AFL++ runs for longer (`fuzz/`), bounded so `cargo
//! test` finds the shallow crashes on every run. A panic anywhere fails the test, naming the
//! harness, the seed and the mutation.

use std::path::{Path, PathBuf};

use symlight_core::fuzz;

/// Mutations per seed.
const MUTATIONS: usize = 300;

fn seeds(target: &str) -> Vec<(PathBuf, Vec<u8>)> {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../fuzz/corpus").join(target);
    let mut seeds: Vec<(PathBuf, Vec<u8>)> = std::fs::read_dir(&dir)
        .unwrap_or_else(|e| panic!("{}: {e}", dir.display()))
        .map(|e| e.unwrap().path())
        .map(|p| {
            let bytes = std::fs::read(&p).unwrap();
            (p, bytes)
        })
        .collect();
    seeds.sort();
    seeds
}

/// SplitMix64.
struct Mutator(u64);

impl Mutator {
    fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^ (z >> 31)
    }

    fn mutate(&mut self, seed: &[u8]) -> Vec<u8> {
        let mut case = seed.to_vec();
        for _ in 0..1 + self.next() % 4 {
            if case.is_empty() {
                break;
            }
            let at = self.next() as usize % case.len();
            match self.next() % 5 {
                0 => case[at] ^= 1 << (self.next() % 8),
                1 => case[at] = [0x00, 0x01, 0x7f, 0x80, 0xff, b'"', b'9', b'-'][self.next() as usize % 8],
                2 => case.truncate(at),
                3 => {
                    let end = (at + 1 + self.next() as usize % 16).min(case.len());
                    let span = case[at..end].to_vec();
                    case.splice(at..at, span);
                }
                _ => {
                    // Four bytes as an extreme little-endian integer (a size or an offset).
                    let value = [0u32, 1, 0x7fff_ffff, 0x8000_0000, u32::MAX][self.next() as usize % 5];
                    for (i, b) in value.to_le_bytes().iter().enumerate() {
                        if let Some(slot) = case.get_mut(at + i) {
                            *slot = *b;
                        }
                    }
                }
            }
        }
        case
    }
}

fn survive(target: &str, harness: fn(&[u8]), minimum_seeds: usize) {
    let seeds = seeds(target);
    assert!(seeds.len() >= minimum_seeds, "{target}: {} seeds, expected at least {minimum_seeds}", seeds.len());
    let mut mutator = Mutator(0xf022_u64 ^ target.len() as u64);
    for (path, seed) in &seeds {
        let run = |case: &[u8], what: &str| {
            let outcome = std::panic::catch_unwind(|| harness(case));
            assert!(outcome.is_ok(), "{target}: {} ({what}) panicked", path.display());
        };
        run(seed, "the seed itself");
        for n in 0..MUTATIONS {
            let case = mutator.mutate(seed);
            run(&case, &format!("mutation {n}"));
        }
    }
}

#[test]
fn the_manifest_harness_survives_its_corpus() {
    survive("manifest", fuzz::manifest, 2);
}

#[test]
fn the_looks_and_edits_harness_survives_its_corpus() {
    survive("looks_edits", fuzz::looks_and_edits, 3);
}

#[test]
fn the_exr_harness_survives_its_corpus() {
    survive("exr", fuzz::exr, 5);
}
