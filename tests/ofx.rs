//! The OpenFX bundle, loaded through the C ABI by the test host (`ofx-plugin/testhost/`, on the
//! official HostSupport library), against `symlight solve` / `symlight relight` on the same
//! capture. Both are built by `make ofx` (which `make test` runs first).

use std::ffi::OsStr;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use symlight_core::colour::{ColourSystem, LinearSpace, LinearSpaces};
use symlight_core::scene::{compose, render, SceneSpec};
use symlight_core::{io, Image};

use crate::util::{solve, succeeds, swap_pair, symlight, temp, write_capture, CaptureOptions, FILL, KEY};

const NEW_KEY: [f32; 3] = [1.0, 0.6, 0.3];
const NEW_FILL: [f32; 3] = [0.2, 0.45, 1.0];
/// Odd sizes, so tiles of 32 leave ragged edges.
const SIZE: (usize, usize) = (97, 61);

fn ofx_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("target/ofx")
}

/// Run the test host on the built bundle.
fn host<I, S>(args: I) -> Output
where
    I: IntoIterator<Item = S>,
    S: AsRef<OsStr>,
{
    let binary = ofx_dir().join("symlight-ofx-host");
    assert!(binary.is_file(), "{} is missing: build the bundle and the test host with `make ofx`", binary.display());
    Command::new(binary)
        .arg("--plugin-path")
        .arg(ofx_dir())
        .args(args)
        .env_remove("OFX_PLUGIN_PATH")
        .output()
        .expect("the test host runs")
}

fn host_succeeds(output: &Output) {
    assert!(
        output.status.success(),
        "test host failed ({}):\nstdout: {}\nstderr: {}",
        output.status,
        String::from_utf8_lossy(&output.stdout),
        String::from_utf8_lossy(&output.stderr)
    );
}

/// The host failed the render with a message from the plugin (not a crash); returns stderr.
fn host_fails(output: &Output) -> String {
    let stderr = String::from_utf8_lossy(&output.stderr).into_owned();
    assert_eq!(output.status.code(), Some(2), "expected a failed render, got {}; stderr: {stderr}", output.status);
    assert!(stderr.contains("kOfxStatFailed"), "no kOfxStatFailed: {stderr}");
    stderr
}

/// Planar RGB (+ an optional alpha plane) → the host's raw RGBA float file.
fn write_raw(path: &Path, rgb: &Image, alpha: Option<&[f32]>) {
    let mut bytes = Vec::with_capacity(rgb.pixel_count() * 16);
    for p in 0..rgb.pixel_count() {
        for c in 0..3 {
            bytes.extend_from_slice(&rgb.channels[c][p].to_le_bytes());
        }
        bytes.extend_from_slice(&alpha.map_or(1.0, |a| a[p]).to_le_bytes());
    }
    std::fs::write(path, bytes).unwrap();
}

/// The host's raw RGBA output as four planes.
fn read_raw(path: &Path) -> [Vec<f32>; 4] {
    let bytes = std::fs::read(path).unwrap();
    let values: Vec<f32> = bytes.chunks_exact(4).map(|b| f32::from_le_bytes(b.try_into().unwrap())).collect();
    std::array::from_fn(|c| values.iter().skip(c).step_by(4).copied().collect())
}

fn rgb(colour: [f32; 3]) -> String {
    format!("{},{},{}", colour[0], colour[1], colour[2])
}

fn max_difference(a: &[f32], b: &[f32]) -> f32 {
    assert_eq!(a.len(), b.len());
    a.iter().zip(b).map(|(x, y)| (x - y).abs() / y.abs().max(1.0)).fold(0.0, f32::max)
}

/// A capture solved and relit by the CLI, and its frames as raw files for the host.
struct Fixture {
    dir: tempfile::TempDir,
    solved: symlight_core::Solved,
    relit: Image,
}

impl Fixture {
    fn new() -> Fixture {
        Fixture::with_specular(0.0)
    }

    /// With a white highlight of strength `specular` (which the β model cannot hold).
    fn with_specular(specular: f32) -> Fixture {
        let dir = temp();
        let mut spec = SceneSpec::two_fixtures(SIZE.0, SIZE.1, 5);
        spec.specular = specular;
        let scene = render(&spec);
        let manifest = write_capture(dir.path(), &scene, &swap_pair(), &CaptureOptions::default());
        let solved_path = solve(&manifest);
        let relit_path = dir.path().join("relit.exr");
        succeeds(&symlight([
            OsStr::new("relight"),
            solved_path.as_os_str(),
            OsStr::new("-o"),
            relit_path.as_os_str(),
            OsStr::new("--light"),
            OsStr::new(&format!("key={}", rgb(NEW_KEY))),
            OsStr::new("--light"),
            OsStr::new(&format!("fill={}", rgb(NEW_FILL))),
            OsStr::new("--gain"),
            OsStr::new("fill=1.5"),
        ]));
        for frame in ["A", "B"] {
            let image = io::read_rgb(&dir.path().join(format!("{frame}.exr"))).unwrap();
            write_raw(&dir.path().join(format!("{frame}.raw")), &image, None);
        }
        let solved = io::read_solved(&solved_path).unwrap();
        write_raw(&dir.path().join("solved.raw"), &solved.reflectance, Some(&solved.beta.channels[0]));
        if let Some(lights) = &solved.lights {
            for i in 0..2 {
                let light =
                    Image { width: SIZE.0, height: SIZE.1, channels: lights.channels[3 * i..3 * i + 3].to_vec() };
                write_raw(&dir.path().join(format!("light{}.raw", i + 1)), &light, None);
            }
        }
        Fixture { dir, solved, relit: io::read_rgb(&relit_path).unwrap() }
    }

    fn path(&self, name: &str) -> PathBuf {
        self.dir.path().join(name)
    }

    fn size_args(&self) -> Vec<String> {
        vec!["--size".into(), SIZE.0.to_string(), SIZE.1.to_string()]
    }

    /// Arguments for `org.symlight.RelightSolved` with the CLI's look, the given input clips
    /// (Source: the shuffled solve; Light1/Light2: the separated lights), on `threads` threads
    /// in tiles of `tile`, into `out`.
    fn relight_solved_args(&self, clips: &[&str], threads: usize, tile: usize, out: &Path) -> Vec<String> {
        let mut args: Vec<String> =
            ["--effect", "org.symlight.RelightSolved", "--context", "filter"].map(String::from).into();
        args.extend(self.size_args());
        for clip in clips {
            let file =
                if *clip == "Source" { "solved.raw".to_string() } else { format!("{}.raw", clip.to_lowercase()) };
            args.extend(["--input".to_string(), format!("{clip}={}", self.path(&file).display())]);
        }
        for (flag, value) in [
            ("--param", format!("colour1={}", rgb(NEW_KEY))),
            ("--param", format!("colour2={}", rgb(NEW_FILL))),
            ("--param", "gain2=1.5".into()),
            ("--threads", threads.to_string()),
            ("--tile", tile.to_string()),
            ("--out", out.display().to_string()),
        ] {
            args.extend([flag.to_string(), value]);
        }
        args
    }

    /// Arguments for `org.symlight.Relight` on the pair with the CLI's look.
    fn relight_args(&self, output: u32) -> Vec<String> {
        self.relight_args_in(self.dir.path(), output)
    }

    /// [`Self::relight_args`] with the pair's raw files from `dir`.
    fn relight_args_in(&self, dir: &Path, output: u32) -> Vec<String> {
        let mut args = vec!["--effect".into(), "org.symlight.Relight".into()];
        args.extend(self.size_args());
        for (flag, value) in [
            ("--input", format!("CaptureA={}", dir.join("A.raw").display())),
            ("--input", format!("CaptureB={}", dir.join("B.raw").display())),
            ("--param", format!("capturedColour1={}", rgb(KEY))),
            ("--param", format!("capturedColour2={}", rgb(FILL))),
            ("--param", format!("colour1={}", rgb(NEW_KEY))),
            ("--param", format!("colour2={}", rgb(NEW_FILL))),
            ("--param", "gain2=1.5".into()),
            ("--param", format!("output={output}")),
        ] {
            args.extend([flag.to_string(), value]);
        }
        args
    }
}

#[test]
fn relight_renders_tiles_on_four_threads_and_matches_the_cli() {
    let f = Fixture::new();
    let out = f.path("out.raw");
    let mut args = f.relight_args(0);
    args.extend(["--threads", "4", "--tile", "32", "--out"].map(String::from));
    args.push(out.display().to_string());
    host_succeeds(&host(&args));
    let planes = read_raw(&out);
    for (c, (plane, cli)) in planes.iter().zip(&f.relit.channels).enumerate() {
        let d = max_difference(plane, cli);
        assert!(d <= 1e-5, "channel {c}: the plugin differs from `symlight relight` by {d}");
    }
    assert!(planes[3].iter().all(|&a| a == 1.0), "relit alpha is 1");
}

/// A capture measured in Linear Rec.709 in a comp whose working space is ACEScg: with
/// `capturePrimaries` the plugin solves where the colours were measured, as the CLI does by
/// default, and the two agree; without it the plugin solves in ACEScg and does not.
#[test]
fn relight_with_capture_primaries_solves_in_the_capture_space_and_matches_the_cli() {
    let f = Fixture::new();
    let dir = f.path("rec709");
    std::fs::create_dir(&dir).unwrap();
    let scene = render(&SceneSpec::two_fixtures(SIZE.0, SIZE.1, 5));
    for (name, colours) in [("A", [KEY, FILL]), ("B", [FILL, KEY])] {
        let mut image = compose(&scene, &colours, false, 1.0);
        LinearSpaces.convert_image(&mut image, "lin_rec709", "ACEScg").unwrap();
        io::write_rgb(&dir.join(format!("{name}.exr")), &image, &io::Tag::linear(LinearSpace::AcesCg)).unwrap();
        write_raw(&dir.join(format!("{name}.raw")), &image, None);
    }
    let manifest = serde_json::json!({"symlight": 1, "name": "rec709", "colorspace": "ACEScg",
        "emit_colorspace": "lin_rec709", "fixtures": ["key", "fill"],
        "frames": [{"image": "A.exr", "emit": {"key": KEY, "fill": FILL}},
                   {"image": "B.exr", "emit": {"key": FILL, "fill": KEY}}]});
    let manifest_path = dir.join("capture.json");
    std::fs::write(&manifest_path, manifest.to_string()).unwrap();
    let solved = solve(&manifest_path);
    let relit = dir.join("relit.exr");
    let light = |name: &str, c: [f32; 3]| format!("{name}={}", rgb(c));
    let args = ["relight".to_string(), solved.display().to_string(), "-o".into(), relit.display().to_string()];
    let looks = ["--light".to_string(), light("key", NEW_KEY), "--light".into(), light("fill", NEW_FILL)];
    succeeds(&symlight(args.iter().chain(&looks).chain(&["--gain".to_string(), "fill=1.5".into()])));
    let cli = io::read_rgb(&relit).unwrap();
    let render_with = |capture: u32| {
        let out = dir.join(format!("ofx{capture}.raw"));
        let mut args = f.relight_args_in(&dir, 0);
        let primaries = ["workingPrimaries=1".to_string(), format!("capturePrimaries={capture}")];
        for p in primaries {
            args.extend(["--param".to_string(), p]);
        }
        args.extend(["--threads", "2", "--tile", "32", "--out"].map(String::from));
        args.push(out.display().to_string());
        host_succeeds(&host(&args));
        read_raw(&out)
    };
    // Option 1 of capturePrimaries: Linear Rec.709 (0 is "same as working space").
    let planes = render_with(1);
    for (c, (plane, cli)) in planes.iter().zip(&cli.channels).enumerate() {
        let d = max_difference(plane, cli);
        assert!(d <= 1e-5, "channel {c}: the plugin differs from `symlight relight` by {d}");
    }
    let solved_in_working = render_with(0);
    let d = (0..3).map(|c| max_difference(&solved_in_working[c], &cli.channels[c])).fold(0.0f32, f32::max);
    assert!(d > 1e-3, "solved in the working space, the plugin should miss: it differs by only {d}");
}

#[test]
fn relight_outputs_beta_and_reflectance_as_the_solve_writes_them() {
    let f = Fixture::new();
    for output in [1, 2] {
        let out = f.path(&format!("out{output}.raw"));
        let mut args = f.relight_args(output);
        args.extend(["--threads", "3", "--tile", "16", "--negative-row-bytes", "--out"].map(String::from));
        args.push(out.display().to_string());
        host_succeeds(&host(&args));
        let planes = read_raw(&out);
        let expected: [&[f32]; 4] = if output == 1 {
            let zeros: &'static [f32] = Vec::leak(vec![0.0; planes[2].len()]);
            let ones: &'static [f32] = Vec::leak(vec![1.0; planes[2].len()]);
            [&f.solved.beta.channels[0], &f.solved.beta.channels[1], zeros, ones]
        } else {
            let r = &f.solved.reflectance.channels;
            [&r[0], &r[1], &r[2], &f.solved.beta.channels[0]]
        };
        for c in 0..4 {
            let d = max_difference(&planes[c], expected[c]);
            assert!(d <= 1e-5, "output {output}, channel {c}: differs from `symlight solve` by {d}");
        }
    }
}

#[test]
fn relight_solved_from_a_shuffled_solve_matches_the_cli() {
    let f = Fixture::new();
    let out = f.path("solved_out.raw");
    host_succeeds(&host(f.relight_solved_args(&["Source"], 4, 24, &out)));
    let planes = read_raw(&out);
    for (c, (plane, cli)) in planes.iter().zip(&f.relit.channels).enumerate() {
        let d = max_difference(plane, cli);
        assert!(d <= 1e-5, "channel {c}: RelightSolved differs from `symlight relight` by {d}");
    }
}

#[test]
fn relight_solved_relights_the_separated_lights_as_the_cli_does() {
    let f = Fixture::with_specular(0.5);
    assert!(f.solved.lights.is_some(), "a highlight the β model cannot hold keeps the separated lights");
    let run = |clips: &[&str], out: &Path| host(f.relight_solved_args(clips, 3, 20, out));
    let (with_lights, without) = (f.path("with_lights.raw"), f.path("without.raw"));
    host_succeeds(&run(&["Source", "Light1", "Light2"], &with_lights));
    host_succeeds(&run(&["Source"], &without));
    let (planes, beta_model) = (read_raw(&with_lights), read_raw(&without));
    let mut beta_model_difference = 0.0f32;
    for c in 0..3 {
        let d = max_difference(&planes[c], &f.relit.channels[c]);
        assert!(d <= 1e-5, "channel {c}: RelightSolved with the lights differs from `symlight relight` by {d}");
        beta_model_difference = beta_model_difference.max(max_difference(&beta_model[c], &f.relit.channels[c]));
    }
    assert!(planes[3].iter().all(|&a| a == 1.0), "relit alpha is 1");
    eprintln!(
        "RelightSolved: with the separated lights ≤ 1e-5 of the CLI; the β model alone {beta_model_difference:.4} off"
    );
    assert!(beta_model_difference > 1e-2, "the β model alone should miss the highlight: {beta_model_difference}");
    let stderr = host_fails(&run(&["Source", "Light1"], &f.path("half.raw")));
    assert!(stderr.contains("connect both Light1 and Light2"), "{stderr}");
}

#[test]
fn a_render_window_writes_only_its_pixels() {
    let f = Fixture::new();
    let (full, part) = (f.path("full.raw"), f.path("part.raw"));
    let mut args = f.relight_args(0);
    args.extend(["--out".to_string(), full.display().to_string()]);
    host_succeeds(&host(&args));
    let mut args = f.relight_args(0);
    args.extend(["--window", "10", "7", "50", "33", "--tile", "8", "--threads", "4", "--out"].map(String::from));
    args.push(part.display().to_string());
    host_succeeds(&host(&args));
    let (full, part) = (read_raw(&full), read_raw(&part));
    for p in 0..SIZE.0 * SIZE.1 {
        let (x, y) = (p % SIZE.0, p / SIZE.0);
        let inside = (10..50).contains(&x) && (7..33).contains(&y);
        for c in 0..4 {
            let expected = if inside { full[c][p] } else { 0.0 };
            assert_eq!(part[c][p], expected, "pixel ({x}, {y}) channel {c}, inside the window: {inside}");
        }
    }
}

#[test]
fn muting_a_fixture_leaves_the_other_alone() {
    let f = Fixture::new();
    let out = f.path("muted.raw");
    let mut args = f.relight_args(0);
    args.extend(["--param", "mute2=1", "--out"].map(String::from));
    args.push(out.display().to_string());
    host_succeeds(&host(&args));
    let planes = read_raw(&out);
    let (s, beta) = (&f.solved.reflectance.channels, &f.solved.beta.channels[0]);
    for c in 0..3 {
        let expected: Vec<f32> = s[c].iter().zip(beta).map(|(s, b)| s * b * NEW_KEY[c]).collect();
        let d = max_difference(&planes[c], &expected);
        assert!(d <= 1e-5, "channel {c}: with fill muted, the key alone differs by {d}");
    }
}

/// A host without the message suite V2 (optional since OFX 1.2): both effects still render, as
/// exactly as with it, and a failure is still reported (through the V1 message).
#[test]
fn both_effects_render_in_a_host_without_the_message_suite_v2() {
    let f = Fixture::new();
    let out = f.path("no_v2.raw");
    let mut args = f.relight_args(0);
    args.extend(["--no-message-suite-v2", "--out"].map(String::from));
    args.push(out.display().to_string());
    host_succeeds(&host(&args));
    let planes = read_raw(&out);
    for (c, (plane, cli)) in planes.iter().zip(&f.relit.channels).enumerate() {
        let d = max_difference(plane, cli);
        assert!(d <= 1e-5, "Relight without message suite V2, channel {c}: differs from the CLI by {d}");
    }
    let solved_out = f.path("no_v2_solved.raw");
    let mut args = f.relight_solved_args(&["Source"], 2, 0, &solved_out);
    args.push("--no-message-suite-v2".into());
    host_succeeds(&host(&args));
    for (c, (plane, cli)) in read_raw(&solved_out).iter().zip(&f.relit.channels).enumerate() {
        let d = max_difference(plane, cli);
        assert!(d <= 1e-5, "RelightSolved without message suite V2, channel {c}: differs from the CLI by {d}");
    }
    let mut args = f.relight_args(0);
    args.extend(["--window", "10", "10", "10", "20", "--no-message-suite-v2"].map(String::from));
    let stderr = host_fails(&host(&args));
    assert!(stderr.contains("render window (10, 10)–(10, 20) is empty"), "{stderr}");
}

#[test]
fn a_missing_clip_an_empty_window_and_nan_pixels_fail_with_messages() {
    let f = Fixture::new();
    // CaptureB not connected.
    let mut args = f.relight_args(0);
    let b = args.iter().position(|a| a.starts_with("CaptureB=")).unwrap();
    args.drain(b - 1..=b);
    let stderr = host_fails(&host(&args));
    assert!(stderr.contains("the CaptureB clip is not connected"), "{stderr}");

    // A zero-size render window.
    let mut args = f.relight_args(0);
    args.extend(["--window", "10", "10", "10", "20"].map(String::from));
    let stderr = host_fails(&host(&args));
    assert!(stderr.contains("render window (10, 10)–(10, 20) is empty"), "{stderr}");

    // A NaN in CaptureA.
    let mut image = io::read_rgb(&f.path("A.exr")).unwrap();
    image.channels[1][3 * SIZE.0 + 5] = f32::NAN;
    write_raw(&f.path("A.raw"), &image, None);
    let stderr = host_fails(&host(f.relight_args(0)));
    assert!(stderr.contains("the CaptureA clip has a NaN or infinite sample in channel 1 at pixel (5, 3)"), "{stderr}");
    assert!(!stderr.contains("panicked"), "{stderr}");
}

#[test]
fn the_bundle_exports_only_the_ofx_entry_points_and_links_no_colour_libraries() {
    let binary = ofx_dir().join("symlight.ofx.bundle/Contents/Linux-x86-64/symlight.ofx");
    let plist = std::fs::read_to_string(ofx_dir().join("symlight.ofx.bundle/Contents/Info.plist")).unwrap();
    assert!(plist.contains("<key>CFBundleExecutable</key>\n  <string>symlight.ofx</string>"), "{plist}");
    let nm = Command::new("nm").args(["-D", "--defined-only"]).arg(&binary).output().expect("nm runs");
    let symbols: Vec<String> = String::from_utf8_lossy(&nm.stdout)
        .lines()
        .filter_map(|l| l.split_whitespace().nth(2).map(String::from))
        .filter(|s| s != "OFX_1.0")
        .collect();
    assert_eq!(symbols, ["OfxGetNumberOfPlugins@@OFX_1.0", "OfxGetPlugin@@OFX_1.0"]);
    let ldd = Command::new("ldd").arg(&binary).output().expect("ldd runs");
    let libraries = String::from_utf8_lossy(&ldd.stdout);
    assert!(ldd.status.success() && libraries.contains("libc.so"), "{libraries}");
    for forbidden in ["OpenColorIO", "OpenImageIO", "libstdc++"] {
        assert!(!libraries.contains(forbidden), "the bundle links {forbidden}:\n{libraries}");
    }
}

/// #18: `RelightSolved` with the Betas and Ambient clips relights 3 and 5 fixtures and adds the
/// dark frame back as `symlight relight` does (to 1e-5), from the solved EXR's layers shuffled as
/// `symlight nuke` wires them: Source = reflectance + β₁, Betas = β₁..β₄, Ambient = ambient.
#[test]
fn relight_solved_with_betas_and_ambient_matches_the_cli_for_3_and_5_fixtures() {
    use crate::util::FrameSpec;
    use symlight_core::scene::PointLight;
    const PALETTE: [[f32; 3]; 5] = [KEY, FILL, [0.2, 0.6, 0.1], [0.5, 0.4, 0.05], [0.1, 0.3, 0.6]];
    const NEW: [[f32; 3]; 5] = [[1.0, 0.6, 0.3], [0.2, 0.45, 1.0], [0.9, 0.9, 0.8], [0.3, 1.0, 0.4], [0.7, 0.2, 0.9]];
    const FRAMES: [&str; 5] = ["F0.exr", "F1.exr", "F2.exr", "F3.exr", "F4.exr"];
    const NAMES: [&str; 5] = ["key", "fill", "rim", "back", "light5"];
    for n in [3usize, 5] {
        let dir = temp();
        let mut spec = SceneSpec::two_fixtures(SIZE.0, SIZE.1, 11);
        spec.ambient = 0.15;
        let extra = [[0.5, 0.1, 0.5], [0.15, 0.85, 0.6], [0.9, 0.3, 0.35]];
        for position in extra.iter().take(n - 2) {
            spec.lights.push(PointLight { position: [position[0] * 1.5, position[1], position[2]], intensity: 0.3 });
        }
        let scene = render(&spec);
        let frames: Vec<FrameSpec> = (0..n)
            .map(|k| FrameSpec::new(FRAMES[k], &(0..n).map(|i| PALETTE[(i + k) % n]).collect::<Vec<_>>()))
            .collect();
        let manifest = write_capture(dir.path(), &scene, &frames, &CaptureOptions { ambient: true, noise: 0.0 });
        let solved_path = solve(&manifest);
        let solved = io::read_solved(&solved_path).unwrap();
        assert!(solved.lights.is_none(), "a diffuse scene: the β model holds, no separated lights");
        let relit_path = dir.path().join("relit.exr");
        let mut args = vec!["relight".to_string(), solved_path.display().to_string(), "-o".into()];
        args.push(relit_path.display().to_string());
        for i in 0..n {
            args.extend(["--light".to_string(), format!("{}={}", NAMES[i], rgb(NEW[i]))]);
            args.extend(["--gain".to_string(), format!("{}={}", NAMES[i], 0.5 + 0.25 * i as f32)]);
        }
        succeeds(&symlight(&args));
        let cli = io::read_rgb(&relit_path).unwrap();

        let beta = &solved.beta.channels;
        write_raw(&dir.path().join("source.raw"), &solved.reflectance, Some(&beta[0]));
        let betas = Image { width: SIZE.0, height: SIZE.1, channels: beta[..3].to_vec() };
        let fourth = if n >= 4 { beta[3].clone() } else { vec![0.0; SIZE.0 * SIZE.1] };
        write_raw(&dir.path().join("betas.raw"), &betas, Some(&fourth));
        write_raw(
            &dir.path().join("ambient.raw"),
            solved.ambient.as_ref().expect("the capture has a dark frame"),
            None,
        );
        let out = dir.path().join("out.raw");
        let mut args: Vec<String> =
            ["--effect", "org.symlight.RelightSolved", "--context", "filter"].map(String::from).into();
        args.extend(["--size".to_string(), SIZE.0.to_string(), SIZE.1.to_string()]);
        for (clip, file) in [("Source", "source.raw"), ("Betas", "betas.raw"), ("Ambient", "ambient.raw")] {
            args.extend(["--input".to_string(), format!("{clip}={}", dir.path().join(file).display())]);
        }
        args.extend(["--param".to_string(), format!("fixtures={}", n - 2)]);
        for (i, colour) in NEW.iter().enumerate().take(n) {
            args.extend(["--param".to_string(), format!("colour{}={}", i + 1, rgb(*colour))]);
            args.extend(["--param".to_string(), format!("gain{}={}", i + 1, 0.5 + 0.25 * i as f32)]);
        }
        args.extend(["--threads", "3", "--tile", "24", "--out"].map(String::from));
        args.push(out.display().to_string());
        host_succeeds(&host(&args));
        let planes = read_raw(&out);
        for (c, (plane, cli)) in planes.iter().zip(&cli.channels).enumerate() {
            let d = max_difference(plane, cli);
            assert!(d <= 1e-5, "{n} fixtures, channel {c}: RelightSolved differs from `symlight relight` by {d}");
        }
        // Without the Ambient clip the dark frame is missing: the comp must wire it.
        let without: Vec<String> = {
            let at = args.iter().position(|a| a.starts_with("Ambient=")).unwrap();
            args.iter().enumerate().filter(|(i, _)| *i + 1 != at && *i != at).map(|(_, a)| a.clone()).collect()
        };
        host_succeeds(&host(&without));
        let missing = (0..3).map(|c| max_difference(&read_raw(&out)[c], &cli.channels[c])).fold(0.0f32, f32::max);
        assert!(missing > 1e-3, "{n} fixtures without Ambient should miss the dark frame: {missing}");
    }
    // More than two fixtures without Betas is refused, naming the clip.
    let f = Fixture::new();
    let mut args = f.relight_solved_args(&["Source"], 1, 0, &f.path("refused.raw"));
    args.extend(["--param".to_string(), "fixtures=1".to_string()]);
    let stderr = host_fails(&host(&args));
    assert!(stderr.contains("3 fixtures need the Betas clip"), "{stderr}");
}

/// A Nuke script as `symlight nuke` writes it, parsed back: each node's class, knobs and inputs
/// (Nuke's stack: a node with `inputs k` takes the top k entries, input 0 the topmost).
struct NukeGraph {
    layers: std::collections::HashMap<String, Vec<String>>,
    nodes: Vec<NukeNode>,
}

struct NukeNode {
    class: String,
    knobs: std::collections::HashMap<String, String>,
    inputs: Vec<Option<usize>>,
}

impl NukeGraph {
    fn parse(text: &str) -> NukeGraph {
        let (mut layers, mut nodes, mut stack, mut vars) = (
            std::collections::HashMap::new(),
            Vec::new(),
            Vec::<Option<usize>>::new(),
            std::collections::HashMap::new(),
        );
        let mut lines = text.lines();
        while let Some(line) = lines.next() {
            let line = line.trim();
            if line.is_empty() || line.starts_with('#') || line.starts_with("version ") {
                continue;
            }
            if let Some(rest) = line.strip_prefix("add_layer {") {
                let words: Vec<String> = rest.trim_end_matches('}').split_whitespace().map(String::from).collect();
                layers.insert(words[0].clone(), words[1..].to_vec());
            } else if let Some(var) = line.strip_prefix("set ") {
                let (name, rest) = var.split_once(' ').unwrap();
                assert_eq!(rest, "[stack 0]", "{line}");
                vars.insert(name.to_string(), *stack.last().unwrap());
            } else if let Some(what) = line.strip_prefix("push ") {
                stack.push(if what == "0" { None } else { vars[what.trim_start_matches('$')] });
            } else if let Some(class) = line.strip_suffix(" {") {
                let mut knobs = std::collections::HashMap::new();
                for knob in lines.by_ref() {
                    if knob == "}" {
                        break;
                    }
                    let (key, value) = knob.trim().split_once(' ').unwrap_or_else(|| panic!("knob line {knob:?}"));
                    knobs.insert(key.to_string(), value.trim_matches('"').to_string());
                }
                let count: usize = knobs.get("inputs").map_or(1, |v| v.parse().unwrap());
                let inputs: Vec<Option<usize>> =
                    (0..count).map(|_| stack.pop().expect("an input on the stack")).collect();
                if class != "Root" {
                    stack.push(Some(nodes.len()));
                }
                nodes.push(NukeNode { class: class.to_string(), knobs, inputs });
            } else {
                panic!("a line this parser does not know: {line:?}");
            }
        }
        NukeGraph { layers, nodes }
    }

    fn find(&self, class: &str) -> usize {
        self.nodes.iter().position(|n| n.class == class).unwrap_or_else(|| panic!("no {class} node"))
    }
}

/// The EXR's channel names as Nuke calls them (`reflectance.R` → `reflectance.red`).
fn nuke_channel(exr: &str) -> String {
    match exr.rsplit_once('.') {
        Some((layer, c)) => {
            let c = match c {
                "R" => "red",
                "G" => "green",
                "B" => "blue",
                "A" => "alpha",
                other => other,
            };
            format!("{layer}.{c}")
        }
        None => exr.to_string(),
    }
}

/// #18: `symlight nuke` writes a script that, parsed back and evaluated node by node (Read,
/// Shuffles, Copy, the plugin in the test host, OCIOColorSpace), reproduces `symlight relight`
/// with no flags: a 3-fixture capture with a dark frame, measured in Linear Rec.709, working in
/// ACEScg.
#[test]
fn the_nuke_script_round_trips_and_relights_as_the_cli_does() {
    use crate::util::FrameSpec;
    use std::collections::HashMap;
    use symlight_core::scene::PointLight;
    let dir = temp();
    let mut spec = SceneSpec::two_fixtures(SIZE.0, SIZE.1, 21);
    spec.ambient = 0.1;
    spec.lights.push(PointLight { position: [0.7, 0.15, 0.5], intensity: 0.3 });
    let scene = render(&spec);
    let palette = [KEY, FILL, [0.2, 0.6, 0.1]];
    let frames: Vec<FrameSpec> = ["F0.exr", "F1.exr", "F2.exr"]
        .iter()
        .enumerate()
        .map(|(k, name)| FrameSpec::new(name, &(0..3).map(|i| palette[(i + k) % 3]).collect::<Vec<_>>()))
        .collect();
    let manifest = write_capture(dir.path(), &scene, &frames, &CaptureOptions { ambient: true, noise: 0.0 });
    // Measured in Linear Rec.709: the frames (tagged ACEScg) are Rec.709 renders converted.
    let mut text: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&manifest).unwrap()).unwrap();
    text["emit_colorspace"] = "lin_rec709".into();
    for name in ["F0.exr", "F1.exr", "F2.exr", "dark.exr"] {
        let path = dir.path().join(name);
        let mut image = io::read_rgb(&path).unwrap();
        LinearSpaces.convert_image(&mut image, "lin_rec709", "ACEScg").unwrap();
        io::write_rgb(&path, &image, &io::Tag::linear(LinearSpace::AcesCg)).unwrap();
    }
    std::fs::write(&manifest, text.to_string()).unwrap();
    let solved = solve(&manifest);
    let (relit, script) = (dir.path().join("relit.exr"), dir.path().join("relight.nk"));
    succeeds(&symlight([OsStr::new("relight"), solved.as_os_str(), "-o".as_ref(), relit.as_os_str()]));
    succeeds(&symlight([OsStr::new("nuke"), solved.as_os_str(), "-o".as_ref(), script.as_os_str()]));
    let graph = NukeGraph::parse(&std::fs::read_to_string(&script).unwrap());
    assert_eq!(graph.layers["beta"], ["beta.key", "beta.fill", "beta.rim"], "β in the manifest's order");

    // Evaluate the graph: every node to its channels.
    let exr = io::read_exr_channels(&solved).unwrap();
    let file: HashMap<String, Vec<f32>> = exr.channels.iter().map(|(n, p)| (nuke_channel(n), p.clone())).collect();
    let pixels = SIZE.0 * SIZE.1;
    let rgba = ["rgba.red", "rgba.green", "rgba.blue", "rgba.alpha"];
    let mut values: Vec<HashMap<String, Vec<f32>>> = Vec::new();
    for (index, node) in graph.nodes.iter().enumerate() {
        let input = |i: usize| &values[node.inputs[i].expect("connected")];
        let result = match node.class.as_str() {
            "Root" => HashMap::new(),
            "Read" => {
                assert_eq!(Path::new(&node.knobs["file"]), solved.canonicalize().unwrap());
                assert_eq!(node.knobs["raw"], "true", "the layers are in the capture space: no conversion");
                file.clone()
            }
            "Shuffle" => {
                let layer = &graph.layers[&node.knobs["in"]];
                let mut out = input(0).clone();
                for (c, target) in rgba.iter().enumerate() {
                    let plane = layer.get(c).map_or_else(|| vec![0.0; pixels], |ch| input(0)[ch].clone());
                    out.insert(target.to_string(), plane);
                }
                out
            }
            "Copy" => {
                let mut out = input(0).clone();
                out.insert(node.knobs["to0"].clone(), input(1)[&node.knobs["from0"]].clone());
                out
            }
            "OCIOColorSpace" => {
                let mut image = Image {
                    width: SIZE.0,
                    height: SIZE.1,
                    channels: rgba[..3].iter().map(|c| input(0)[*c].clone()).collect(),
                };
                LinearSpaces
                    .convert_image(&mut image, &node.knobs["in_colorspace"], &node.knobs["out_colorspace"])
                    .unwrap();
                let mut out = input(0).clone();
                for (c, plane) in image.channels.into_iter().enumerate() {
                    out.insert(rgba[c].to_string(), plane);
                }
                out
            }
            "OFXorg.symlight.RelightSolved_v1" => {
                let mut args: Vec<String> =
                    ["--effect", "org.symlight.RelightSolved", "--context", "filter"].map(String::from).into();
                args.extend(["--size".to_string(), SIZE.0.to_string(), SIZE.1.to_string()]);
                for (i, clip) in ["Source", "Betas", "Ambient"].iter().enumerate() {
                    let Some(from) = node.inputs[i] else { continue };
                    let planes = &values[from];
                    let raw = dir.path().join(format!("{clip}.raw"));
                    let image = Image {
                        width: SIZE.0,
                        height: SIZE.1,
                        channels: rgba[..3].iter().map(|c| planes[*c].clone()).collect(),
                    };
                    write_raw(&raw, &image, Some(&planes[rgba[3]]));
                    args.extend(["--input".to_string(), format!("{clip}={}", raw.display())]);
                }
                let count: usize = node.knobs["fixtures"].split(' ').next().unwrap().parse().unwrap();
                args.extend(["--param".to_string(), format!("fixtures={}", count - 2)]);
                for (key, value) in &node.knobs {
                    if key.starts_with("colour") || key.starts_with("gain") || key == "ambientGain" {
                        let numbers = value.trim_matches(['{', '}']).split_whitespace().collect::<Vec<_>>().join(",");
                        args.extend(["--param".to_string(), format!("{key}={numbers}")]);
                    }
                }
                let out = dir.path().join(format!("node{index}.raw"));
                args.extend(["--out".to_string(), out.display().to_string()]);
                host_succeeds(&host(&args));
                read_raw(&out).into_iter().enumerate().map(|(c, p)| (rgba[c].to_string(), p)).collect()
            }
            other => panic!("a node class the script should not hold: {other}"),
        };
        values.push(result);
    }
    let plugin = graph.find("OFXorg.symlight.RelightSolved_v1");
    assert!(graph.nodes[plugin].inputs.iter().all(Option::is_some), "Source, Betas and Ambient connected");
    assert!(
        graph.nodes[plugin].knobs["label"].contains("1 key") && graph.nodes[plugin].knobs["label"].contains("3 rim")
    );
    let last = values.last().unwrap();
    let cli = io::read_rgb(&relit).unwrap();
    for c in 0..3 {
        let d = max_difference(&last[rgba[c]], &cli.channels[c]);
        assert!(d <= 1e-4, "channel {c}: the script's result differs from `symlight relight` by {d}");
    }
    assert_eq!(graph.nodes.last().unwrap().class, "OCIOColorSpace", "capture → working space last");
}
