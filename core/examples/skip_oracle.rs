//! What a test that skips the separation where "the β model already holds" could save, on the
//! path-traced room (`tests/corpus`: each fixture rendered alone, so the truth of each fixture's
//! light is known): per 16 × 16 block, the estimated lights' squared error against the truth
//! with the separation, and with the β model alone (`β_i · S`, what a skip would keep). A block
//! where the β model alone is at least as close is one an oracle could skip for free; a cheap
//! test can only skip fewer without losing fidelity. A three-frame cyclic schedule, camera
//! noise from 1% to 17% of the mean signal, the S filter on (the default path's estimate).
//!
//!     cargo run --release -p symlight-core --example skip_oracle

use std::path::Path;

use symlight_core::scene::add_sensor_noise;
use symlight_core::{estimate, io, solve, EstimateOptions, Image, NoiseModel, ResolvedManifest, Schedule};

const FIXTURES: [&str; 3] = ["key", "fill", "rim"];
const PALETTE: [[f32; 3]; 3] = [[0.9, 0.15, 0.1], [0.15, 0.8, 0.2], [0.1, 0.2, 0.9]];
const BLOCK: usize = 16;

fn main() {
    let corpus = Path::new(env!("CARGO_MANIFEST_DIR")).join("../tests/corpus");
    let fixtures: Vec<Image> =
        FIXTURES.iter().map(|f| io::read_rgb(&corpus.join(format!("room.{f}.exr"))).expect("the corpus")).collect();
    let (width, height) = (fixtures[0].width, fixtures[0].height);
    let colour = |frame: usize, fixture: usize| PALETTE[(fixture + frame) % 3];
    let frames: Vec<serde_json::Value> = (0..3)
        .map(|k| {
            let emit: serde_json::Map<_, _> =
                (0..3).map(|i| (FIXTURES[i].to_string(), serde_json::json!(colour(k, i)))).collect();
            serde_json::json!({"image": format!("{k}.exr"), "emit": emit})
        })
        .collect();
    let text = serde_json::json!({"symlight": 1, "name": "room", "colorspace": "lin_rec709",
        "fixtures": FIXTURES, "frames": frames});
    let manifest = ResolvedManifest::parse(&text.to_string(), Path::new("room")).expect("a valid manifest");
    let schedule = Schedule::compile(&manifest).expect("the cyclic schedule solves");
    println!("noise at the mean signal | blocks the β model alone serves as well | rms error: separation, β model");
    for (read, shot) in [(0.0002f32, 0.00002f32), (0.0005, 0.0001), (0.0005, 0.0005), (0.002, 0.002), (0.005, 0.005)] {
        let frames: Vec<Image> = (0..3)
            .map(|k| {
                let mut frame = Image::zeros(width, height, 3);
                for (i, fixture) in fixtures.iter().enumerate() {
                    for (c, plane) in frame.channels.iter_mut().enumerate() {
                        plane.iter_mut().zip(&fixture.channels[c]).for_each(|(out, v)| *out += colour(k, i)[c] * v);
                    }
                }
                add_sensor_noise(&mut frame, read, shot, 7 + k as u64);
                frame
            })
            .collect();
        let solved = solve(&manifest, &schedule, &frames, None).expect("the capture solves");
        let mut s = solved.reflectance.clone();
        let options =
            EstimateOptions { noise: Some(NoiseModel { read, shot }), filter_reflectance: true, ..Default::default() };
        let separation = estimate(&schedule, &frames, None, &solved.beta, &mut s, &options);
        let (mut served, mut blocks, mut separated_error, mut model_error) = (0, 0, 0.0f64, 0.0f64);
        for top in (0..height).step_by(BLOCK) {
            for left in (0..width).step_by(BLOCK) {
                let (mut separated, mut model) = (0.0f64, 0.0f64);
                for y in top..(top + BLOCK).min(height) {
                    for p in y * width + left..y * width + (left + BLOCK).min(width) {
                        for (i, fixture) in fixtures.iter().enumerate() {
                            for (c, truth) in fixture.channels.iter().enumerate() {
                                let truth = f64::from(truth[p]);
                                separated += (f64::from(separation.lights.channels[3 * i + c][p]) - truth).powi(2);
                                model += (f64::from(solved.beta.channels[i][p] * s.channels[c][p]) - truth).powi(2);
                            }
                        }
                    }
                }
                blocks += 1;
                served += usize::from(model <= separated);
                (separated_error, model_error) = (separated_error + separated, model_error + model);
            }
        }
        let mean =
            frames[0].channels.iter().flatten().map(|v| f64::from(*v)).sum::<f64>() / (3 * width * height) as f64;
        let sigma = (f64::from(read * read) + f64::from(shot) * mean).sqrt();
        let rms = |squares: f64| (squares / (9 * width * height) as f64).sqrt();
        println!(
            "{:>5.1}% | {served:>3} of {blocks} ({:>3.0}%) | {:.5}, {:.5}",
            100.0 * sigma / mean,
            100.0 * served as f64 / blocks as f64,
            rms(separated_error),
            rms(model_error)
        );
    }
}
