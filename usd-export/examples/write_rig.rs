//! Write a two-fixture rig with one extra look: `cargo run -p symlight-usd --example write_rig -- out.usda`

use symlight_core::manifest::{FixtureType, Survey};
use symlight_usd::{write_rig, Light, LookColours, Rig, CAPTURED};

fn main() -> Result<(), symlight_usd::Error> {
    let out = std::env::args().nth(1).unwrap_or_else(|| "rig.usda".into());
    let rig = Rig {
        name: "shot010_take03".into(),
        lights: vec![
            Light {
                fixture: "key".into(),
                kind: FixtureType::Spot,
                survey: Some(Survey {
                    translate: Some([1.0, 2.0, 3.0]),
                    radius: Some(0.1),
                    cone_angle: Some(30.0),
                    ..Default::default()
                }),
            },
            Light { fixture: "fill light".into(), kind: FixtureType::Rect, survey: None },
        ],
        looks: vec![
            LookColours { name: CAPTURED.into(), lights: vec![([0.77, 0.11, 0.19], 1.0), ([0.07, 0.08, 0.23], 1.0)] },
            LookColours { name: "warm".into(), lights: vec![([1.0, 0.6, 0.3], 2.0), ([0.0; 3], 1.0)] },
        ],
        solved: "./shot010_take03.exr".into(),
        manifest: "./shot010_take03.capture.json".into(),
        colour_space: "ACEScg".into(),
    };
    write_rig(out.as_ref(), &rig)
}
