//! Solve a swapped pair rendered by the scene generator and relight it, all in memory, with the
//! core alone (no OpenColorIO, no OpenImageIO: what the OpenFX plugin links).
//!
//! `cargo run -p symlight-core --example relight_in_memory`

use symlight_core::colour::LinearSpaces;
use symlight_core::scene::{compose, render, SceneSpec};
use symlight_core::{eval, relight, solve, Look, ResolvedManifest, Schedule};

fn main() -> Result<(), symlight_core::Error> {
    let (key, fill) = ([0.77, 0.11, 0.19], [0.07, 0.08, 0.23]);
    let manifest = ResolvedManifest::parse(
        &serde_json::json!({
            "symlight": 1, "name": "example", "colorspace": "ACEScg", "fixtures": ["key", "fill"],
            "frames": [{"image": "A.exr", "emit": {"key": key, "fill": fill}},
                       {"image": "B.exr", "emit": {"key": fill, "fill": key}}]
        })
        .to_string(),
        "example.json".as_ref(),
    )?;
    let scene = render(&SceneSpec::two_fixtures(320, 200, 1));
    let frames = [compose(&scene, &[key, fill], false, 1.0), compose(&scene, &[fill, key], false, 1.0)];
    let solved = solve(&manifest, &Schedule::compile(&manifest)?, &frames, None)?;

    let mut look = Look::captured(&manifest);
    look.set_colour(&manifest, "fill", [0.2, 0.45, 1.0])?;
    let relit = relight(&solved, &look);
    let truth = compose(&scene, &[key, [0.2, 0.45, 1.0]], false, 1.0);
    let stats = eval::compare(&relit, &truth, &LinearSpaces, "ACEScg", 1.0)?;
    println!("relit 320x200 with a new fill colour: mean ΔE00 {:.6} against ground truth", stats.mean);
    Ok(())
}
