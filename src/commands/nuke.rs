//! `symlight nuke SOLVED.exr -o relight.nk`: a Nuke script that relights a solved capture with
//! the OpenFX plugin, wired the way the plugin needs it.
//!
//! The graph, from the top: a `Read` of the solved EXR (raw: the layers are in the capture
//! space, where the relight is exact, so Nuke must not convert them); `Shuffle`s of its
//! `reflectance`, `beta` (fixtures 1–4 in rgba, in the manifest's order) and `ambient` layers; a
//! `Copy` of fixture 1's β into the reflectance's alpha (the `Source` clip); `RelightSolved`
//! with `Source`, `Betas` (3 or more fixtures) and `Ambient` connected, its colours set to the
//! captured ones (frame 0), so the script reproduces frame 0 until someone turns a knob; and
//! an `OCIOColorSpace` from the capture space into the working space when they differ. Fixture
//! names are in the node's label.

use std::fmt::Write as _;
use std::path::Path;

use anyhow::{bail, Context};
use symlight_core::io;

/// The Nuke class of the plugin's `org.symlight.RelightSolved` (OFX identifier, major version 1).
pub const RELIGHT_SOLVED_CLASS: &str = "OFXorg.symlight.RelightSolved_v1";

/// The most fixtures one RelightSolved node relights.
const MAX_FIXTURES: usize = 5;

pub fn run(solved_path: &Path, output: &Path) -> anyhow::Result<()> {
    let solved = io::read_solved(solved_path)?;
    let header = io::read_header(solved_path)?;
    let attribute = |name: &str| header.attribute(name).map(str::to_string);
    let manifest = &solved.manifest;
    let n = manifest.fixtures.len();
    if n > MAX_FIXTURES {
        bail!("{}: {n} fixtures; one RelightSolved node relights at most {MAX_FIXTURES}", solved_path.display());
    }
    let file = solved_path.canonicalize().with_context(|| format!("{}", solved_path.display()))?;
    let capture = attribute(io::CAPTURE_COLORSPACE_ATTRIBUTE).unwrap_or_else(|| manifest.colorspace.clone());
    let working = attribute(io::WORKING_COLORSPACE_ATTRIBUTE).unwrap_or_else(|| capture.clone());
    let script = Script {
        name: node_name(&manifest.name),
        file: file.display().to_string(),
        size: (solved.width(), solved.height()),
        fixtures: manifest.fixtures.clone(),
        captured: (0..n).map(|i| manifest.emit(0, i)).collect(),
        ambient: solved.ambient.is_some(),
        capture,
        working,
    };
    io::write_text(output, &script.render())?;
    println!("{}", output.display());
    Ok(())
}

/// What the script is made of.
struct Script {
    name: String,
    file: String,
    size: (usize, usize),
    fixtures: Vec<String>,
    captured: Vec<[f32; 3]>,
    ambient: bool,
    capture: String,
    working: String,
}

impl Script {
    fn render(&self) -> String {
        let (w, h) = self.size;
        let name = &self.name;
        let mut nk = String::new();
        let mut line = |text: String| {
            nk.push_str(&text);
            nk.push('\n');
        };
        line("#! symlight: relight a solved capture with the OpenFX plugin (symlight nuke)".into());
        line("version 14.0 v1".into());
        line("add_layer {reflectance reflectance.red reflectance.green reflectance.blue}".into());
        let betas: Vec<String> = self.fixtures.iter().map(|f| format!("beta.{f}")).collect();
        line(format!("add_layer {{beta {}}}", betas.join(" ")));
        if self.ambient {
            line("add_layer {ambient ambient.red ambient.green ambient.blue}".into());
        }
        line(format!("Root {{\n inputs 0\n format \"{w} {h} 0 0 {w} {h} 1 symlight_{name}\"\n}}"));
        line(format!(
            "Read {{\n inputs 0\n file {}\n format \"{w} {h} 0 0 {w} {h} 1 \"\n raw true\n name Read_{name}\n label \"solved, layers in {}\"\n}}",
            quote(&self.file),
            tcl_escape(&self.capture)
        ));
        line("set N_solved [stack 0]".into());
        line(format!("Shuffle {{\n in reflectance\n name Reflectance_{name}\n}}"));
        line("set N_reflectance [stack 0]".into());
        line("push $N_solved".into());
        line("push $N_reflectance".into());
        line(format!(
            "Copy {{\n inputs 2\n from0 beta.{}\n to0 rgba.alpha\n name Source_{name}\n label \"reflectance + beta of {}\"\n}}",
            self.fixtures[0], self.fixtures[0]
        ));
        line("set N_source [stack 0]".into());
        let many = self.fixtures.len() > 2;
        if many {
            line("push $N_solved".into());
            line(format!(
                "Shuffle {{\n in beta\n name Betas_{name}\n label \"{}\"\n}}",
                self.fixtures[..4.min(self.fixtures.len())].join(" ")
            ));
            line("set N_betas [stack 0]".into());
        }
        if self.ambient {
            line("push $N_solved".into());
            line(format!("Shuffle {{\n in ambient\n name Ambient_{name}\n}}"));
            line("set N_ambient [stack 0]".into());
        }
        // Input 0 is the top of the stack: push Ambient, Betas, then Source.
        line(if self.ambient { "push $N_ambient".into() } else { "push 0".into() });
        line(if many { "push $N_betas".into() } else { "push 0".into() });
        line("push $N_source".into());
        let mut knobs = format!(" inputs 3\n fixtures \"{} fixtures\"\n", self.fixtures.len());
        for (i, colour) in self.captured.iter().enumerate() {
            let _ = write!(
                knobs,
                " colour{} {{{} {} {}}}\n gain{} 1\n mute{} false\n",
                i + 1,
                colour[0],
                colour[1],
                colour[2],
                i + 1,
                i + 1
            );
        }
        let labels: Vec<String> = self.fixtures.iter().enumerate().map(|(i, f)| format!("{} {f}", i + 1)).collect();
        let _ = write!(
            knobs,
            " ambientGain {}\n name RelightSolved_{name}\n label \"{}\"",
            if self.ambient { 1 } else { 0 },
            labels.join("\\n")
        );
        line(format!("{RELIGHT_SOLVED_CLASS} {{\n{knobs}\n}}"));
        if self.capture != self.working {
            line(format!(
                "OCIOColorSpace {{\n in_colorspace {}\n out_colorspace {}\n name ToWorking_{name}\n}}",
                quote(&self.capture),
                quote(&self.working)
            ));
        }
        nk
    }
}

/// A Nuke node name from a capture name: letters, digits and underscores.
fn node_name(name: &str) -> String {
    name.chars().map(|c| if c.is_ascii_alphanumeric() { c } else { '_' }).collect()
}

/// A Tcl word in double quotes (`"`, `\`, `$` and `[` escaped).
fn quote(text: &str) -> String {
    format!("\"{}\"", tcl_escape(text))
}

fn tcl_escape(text: &str) -> String {
    text.chars()
        .flat_map(|c| match c {
            '"' | '\\' | '$' | '[' | ']' => vec!['\\', c],
            c => vec![c],
        })
        .collect()
}
