//! #19: the on-set preview in a real browser (Debian's headless Chromium, WebGL2 through
//! SwiftShader, driven over WebDriver), against the CLI: the page's canvas after colours and
//! gains are set through its inputs is `symlight relight --light … --gain … --preview` to 2/255;
//! a brush edit is `symlight edit` + `relight --preview`; a saved look is in the looks file and
//! the USD rig (validated by pxr) and relights the same through `relight --look`; a wrong token
//! is refused and no path outside the served folder is read.

use std::ffi::OsStr;
use std::fs;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};

use serde_json::{json, Value};
use symlight_core::scene::{render, SceneSpec};

use crate::util::*;
use crate::webdriver::{free_port, http, Browser};

/// A running `symlight preview`, stopped when dropped (also when a test fails).
struct Server(Child);

impl Drop for Server {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

/// `symlight preview PATH` with `extra` flags; returns the process and the URL it printed.
fn serve(path: &Path, extra: &[&str]) -> (Server, String, u16) {
    let port = free_port();
    let bind = extra.contains(&"--bind");
    let mut command = Command::new(env!("CARGO_BIN_EXE_symlight"));
    command.arg("preview").arg(path);
    if !bind {
        command.args(["--bind", &format!("127.0.0.1:{port}")]);
    }
    let mut child = command
        .args(extra)
        .env_clear()
        .env("PATH", std::env::var_os("PATH").unwrap_or_default())
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let mut line = String::new();
    std::io::BufRead::read_line(&mut std::io::BufReader::new(child.stdout.take().unwrap()), &mut line).unwrap();
    let url = line.trim().to_string();
    let port: u16 = url.split(':').nth(2).unwrap().split('/').next().unwrap().parse().unwrap();
    (Server(child), url, port)
}

/// RGB bytes of a PNG (8-bit RGB or RGBA).
fn png_rgb(bytes: &[u8]) -> (usize, usize, Vec<u8>) {
    let mut reader = png::Decoder::new(std::io::Cursor::new(bytes)).read_info().unwrap();
    let mut buffer = vec![0; reader.output_buffer_size().unwrap()];
    let frame = reader.next_frame(&mut buffer).unwrap();
    let channels = frame.color_type.samples();
    let rgb = buffer[..frame.buffer_size()].chunks(channels).flat_map(|p| p[..3].to_vec()).collect();
    (frame.width as usize, frame.height as usize, rgb)
}

/// The share of samples that differ by more than 2/255, and the largest difference.
fn disagreement(a: &[u8], b: &[u8]) -> (f64, u8) {
    assert_eq!(a.len(), b.len());
    let over = a.iter().zip(b).filter(|(x, y)| x.abs_diff(**y) > 2).count();
    (over as f64 / a.len() as f64, a.iter().zip(b).map(|(x, y)| x.abs_diff(*y)).max().unwrap_or(0))
}

/// The canvas as RGB bytes.
fn canvas(browser: &Browser) -> Vec<u8> {
    use base64::Engine as _;
    let url = browser.run("return document.getElementById('view').toDataURL('image/png')", json!([]));
    let data = url.as_str().unwrap().split_once(',').unwrap().1;
    png_rgb(&base64::engine::general_purpose::STANDARD.decode(data).unwrap()).2
}

/// Two animation frames: the redraw an input scheduled has run.
fn settle(browser: &Browser) {
    browser.run_async(
        "const done = arguments[0]; requestAnimationFrame(() => requestAnimationFrame(() => done(true)));",
        json!([]),
    );
}

/// `--light`/`--gain` flags for the page's current lights.
fn light_flags(lights: &Value) -> Vec<String> {
    let mut flags = Vec::new();
    for (fixture, light) in lights.as_object().unwrap() {
        let c: Vec<f64> = light["colour"].as_array().unwrap().iter().map(|v| v.as_f64().unwrap()).collect();
        flags.extend(["--light".to_string(), format!("{fixture}={:.9},{:.9},{:.9}", c[0], c[1], c[2])]);
        flags.extend(["--gain".to_string(), format!("{fixture}={}", light["gain"].as_f64().unwrap())]);
    }
    flags
}

/// `symlight relight SOLVED --preview` with `flags`: the preview PNG's RGB bytes.
fn cli_preview(solved: &Path, flags: &[String], dir: &Path, tag: &str) -> Vec<u8> {
    let (exr, png) = (dir.join(format!("{tag}.exr")), dir.join(format!("{tag}.png")));
    let mut args: Vec<&OsStr> = vec!["relight".as_ref(), solved.as_os_str(), "-o".as_ref(), exr.as_os_str()];
    args.extend(["--preview".as_ref(), png.as_os_str()]);
    args.extend(flags.iter().map(OsStr::new));
    succeeds(&symlight(args));
    png_rgb(&fs::read(&png).unwrap()).2
}

fn ingest_sample(dir: &Path) -> (PathBuf, PathBuf) {
    let mut spec = SceneSpec::two_fixtures(120, 80, 7);
    spec.ambient = 0.1;
    let scene = render(&spec);
    let capture = dir.join("capture");
    fs::create_dir_all(&capture).unwrap();
    let manifest = write_capture(&capture, &scene, &swap_pair(), &CaptureOptions { ambient: true, noise: 0.0 });
    let out = dir.join("out");
    succeeds(&symlight([OsStr::new("ingest"), manifest.as_os_str(), "--out".as_ref(), out.as_os_str()]));
    let folder = out.join("test_shot");
    (folder.clone(), folder.join("test_shot.exr"))
}

#[test]
fn the_page_relights_edits_and_saves_looks_as_the_cli_does() {
    let dir = temp();
    let (folder, solved) = ingest_sample(dir.path());
    let (_server, url, _) = serve(&folder, &[]);
    let browser = Browser::start();
    browser.goto(&url);
    browser.wait_for("return !!window.symlight && window.symlight.ready()", 60, "the page loads");
    assert_eq!(browser.run("return window.symlight.webgl()", json!([])), true, "headless Chromium has WebGL2 here");

    // The default view is frame 0: the CLI's bare relight.
    settle(&browser);
    let (share, largest) = disagreement(&canvas(&browser), &cli_preview(&solved, &[], dir.path(), "frame0"));
    assert!(share <= 0.01, "frame 0: {:.2}% of samples over 2/255 (largest {largest})", 100.0 * share);

    // Colours and gains through the inputs.
    browser.run(
        "const set = (id, v, kind) => { const e = document.getElementById(id); e.value = v; e.dispatchEvent(new Event(kind)); };
         set('colour-key', '#ff9040', 'input'); set('colour-fill', '#3070ff', 'input');
         set('gain-key', '0.6', 'input'); set('gain-fill', '1.8', 'input');",
        json!([]),
    );
    settle(&browser);
    let lights = browser.run("return window.symlight.lights()", json!([]));
    assert!((lights["fill"]["gain"].as_f64().unwrap() - 1.8).abs() < 1e-9, "{lights}");
    let relit = canvas(&browser);
    let (share, largest) = disagreement(&relit, &cli_preview(&solved, &light_flags(&lights), dir.path(), "inputs"));
    eprintln!("preview: relit through the inputs, {:.3}% of samples over 2/255, largest {largest}", 100.0 * share);
    assert!(share <= 0.01, "relit: {:.2}% of samples over 2/255 (largest {largest})", 100.0 * share);

    // The server's render is the CLI's preview, exactly.
    let body = json!({ "lights": lights }).to_string();
    let port: u16 = url.split(':').nth(2).unwrap().split('/').next().unwrap().parse().unwrap();
    let (status, png) =
        http(port, "POST", "/api/captures/test_shot/render", &[("Content-Type", "application/json")], body.as_bytes());
    assert_eq!(status, 200, "{}", String::from_utf8_lossy(&png));
    assert_eq!(png_rgb(&png).2, cli_preview(&solved, &light_flags(&lights), dir.path(), "server"));

    // A brush edit: paint over the key's side, scale its gradients, apply.
    let origin = browser.element("#mask");
    let mut steps = vec![
        json!({"type": "pointerMove", "origin": origin, "x": -60, "y": -40}),
        json!({"type": "pointerDown", "button": 0}),
    ];
    for k in 0..12 {
        steps
            .push(json!({"type": "pointerMove", "origin": origin, "x": -60 + 8 * k, "y": -40 + 3 * k, "duration": 10}));
    }
    steps.push(json!({"type": "pointerUp", "button": 0}));
    browser.actions(
        json!([{ "type": "pointer", "id": "brush", "parameters": {"pointerType": "mouse"}, "actions": steps }]),
    );
    browser.run(
        "document.getElementById('brush-fixture').value = 'key'; document.getElementById('brush-op').value = 'scale';
         const a = document.getElementById('brush-amount'); a.value = '2'; a.dispatchEvent(new Event('input'));
         const s = document.getElementById('brush-strength'); s.value = '0.8'; s.dispatchEvent(new Event('input'));
         document.getElementById('brush-apply').click();",
        json!([]),
    );
    browser.wait_for(
        "return document.getElementById('status').textContent.startsWith('1 edit')",
        60,
        "the edit is applied",
    );
    settle(&browser);
    let edited_canvas = canvas(&browser);
    let document = browser.run("return window.symlight.edits()", json!([]));
    assert_eq!(document["edits"][0]["strength"], 0.8, "{}", document["edits"][0]);
    let edited = reproduce_edit(&document, &solved, dir.path());
    let (share, largest) =
        disagreement(&edited_canvas, &cli_preview(&edited, &light_flags(&lights), dir.path(), "edited"));
    eprintln!("preview: after a brush edit, {:.3}% of samples over 2/255, largest {largest}", 100.0 * share);
    assert!(share <= 0.01, "edited: {:.2}% of samples over 2/255 (largest {largest})", 100.0 * share);
    assert!(disagreement(&edited_canvas, &relit).0 > 0.001, "the edit changed the picture");
    // Undo returns to the unedited relight.
    browser.run("document.getElementById('undo').click()", json!([]));
    browser.wait_for("return document.getElementById('status').textContent.startsWith('0 edit')", 60, "undo");
    settle(&browser);
    assert!(disagreement(&canvas(&browser), &relit).0 <= 0.0001, "undo restores the relight");

    // Save the look: the looks file, the rig, `relight --look`, and a reload shows it.
    browser.run(
        "document.getElementById('look-name').value = 'onset'; document.getElementById('save-look').click();",
        json!([]),
    );
    browser.wait_for(
        "return document.getElementById('status').textContent.startsWith('saved look onset')",
        60,
        "the look is saved",
    );
    let looks_file = folder.join("test_shot.looks.json");
    let saved: Value = serde_json::from_str(&fs::read_to_string(&looks_file).unwrap()).unwrap();
    for fixture in ["key", "fill"] {
        let (given, kept) = (&lights[fixture], &saved["looks"]["onset"][fixture]);
        for c in 0..3 {
            let (a, b) = (given["colour"][c].as_f64().unwrap(), kept["colour"][c].as_f64().unwrap());
            assert!((a - b).abs() < 1e-6, "{fixture}: saved {kept} for {given}");
        }
        assert!((given["gain"].as_f64().unwrap() - kept["gain"].as_f64().unwrap()).abs() < 1e-6, "{fixture}: {kept}");
    }
    let report = crate::usd::check_rig(&folder.join("test_shot.usda"), true);
    assert_eq!(report["errors"], json!([]), "{report:#}");
    let variant = &report["looks"]["onset"];
    for fixture in ["key", "fill"] {
        let gain = lights[fixture]["gain"].as_f64().unwrap();
        for c in 0..3 {
            let expected = lights[fixture]["colour"][c].as_f64().unwrap() * gain;
            let got = variant[fixture][c].as_f64().unwrap();
            assert!(
                (expected - got).abs() <= 1e-4 * expected.abs().max(1.0),
                "{fixture} in the rig: {variant} vs {lights}"
            );
        }
    }
    let by_look = cli_preview(
        &solved,
        &["--looks".into(), looks_file.display().to_string(), "--look".into(), "onset".into()],
        dir.path(),
        "look",
    );
    assert!(disagreement(&by_look, &relit).0 <= 0.01, "relight --look onset is what the page showed");
    browser.goto(&url);
    browser.wait_for("return !!window.symlight && window.symlight.ready()", 60, "the page reloads");
    let listed =
        browser.run("return Array.from(document.getElementById('looks').options).map(o => o.value)", json!([]));
    assert_eq!(listed, json!(["onset"]));

    // Without WebGL2 the page shows the server's PNG of the same lights.
    browser.goto(&format!("{url}?nowebgl"));
    browser.wait_for("return !!window.symlight && window.symlight.ready()", 60, "the page loads without WebGL2");
    assert_eq!(browser.run("return window.symlight.webgl()", json!([])), false);
    let shown = browser.run("const i = document.getElementById('fallback'); return i.style.display === 'block' && i.src.startsWith('blob:')", json!([]));
    assert_eq!(shown, true, "the server-rendered PNG is shown");

    if std::env::var_os("SYMLIGHT_BLESS").is_some() {
        fs::write(Path::new(env!("CARGO_MANIFEST_DIR")).join("docs/preview.png"), browser.screenshot()).unwrap();
    }
}

/// The page's edit list through the CLI: its masks as PNGs, `symlight edit --edits`.
fn reproduce_edit(document: &Value, solved: &Path, dir: &Path) -> PathBuf {
    use base64::Engine as _;
    let mut edits = document["edits"].clone();
    for edit in edits.as_array_mut().unwrap() {
        let name = edit["mask"].as_str().unwrap().to_string();
        let mask = &document["masks"][&name];
        let (w, h) = (mask["width"].as_u64().unwrap() as u32, mask["height"].as_u64().unwrap() as u32);
        let bytes = base64::engine::general_purpose::STANDARD.decode(mask["data"].as_str().unwrap()).unwrap();
        let file = dir.join(format!("{name}.png"));
        let mut encoder = png::Encoder::new(fs::File::create(&file).unwrap(), w, h);
        encoder.set_color(png::ColorType::Rgb);
        encoder.set_depth(png::BitDepth::Eight);
        let rgb: Vec<u8> = bytes.iter().flat_map(|b| [*b; 3]).collect();
        encoder.write_header().unwrap().write_image_data(&rgb).unwrap();
        edit["mask"] = file.display().to_string().into();
    }
    let list = dir.join("edits.json");
    fs::write(&list, json!({ "symlight": 1, "edits": edits }).to_string()).unwrap();
    let out = dir.join("edited.exr");
    succeeds(&symlight([
        OsStr::new("edit"),
        solved.as_os_str(),
        "--edits".as_ref(),
        list.as_os_str(),
        "-o".as_ref(),
        out.as_os_str(),
    ]));
    out
}

/// Beyond loopback a token is required on every request; names are looked up, never paths.
#[test]
fn a_wrong_token_is_refused_and_no_path_escapes() {
    let dir = temp();
    let (folder, _) = ingest_sample(dir.path());
    let port = free_port();
    let bind = format!("0.0.0.0:{port}");
    let (_server, url, _) = serve(&folder, &["--bind", &bind, "--token", "s3cret"]);
    assert!(url.ends_with("/?token=s3cret"), "{url}");
    assert_eq!(http(port, "GET", "/api/captures", &[], b"").0, 401);
    assert_eq!(http(port, "GET", "/api/captures", &[("Authorization", "Bearer wrong")], b"").0, 401);
    assert_eq!(http(port, "GET", "/?token=wrong", &[], b"").0, 401);
    let (status, body) = http(port, "GET", "/api/captures?token=s3cret", &[], b"");
    assert_eq!(status, 200);
    let list: Value = serde_json::from_slice(&body).unwrap();
    assert_eq!(list[0]["name"], "test_shot");
    assert_eq!(list[0]["fixtures"], json!(["key", "fill"]));
    let auth = [("Authorization", "Bearer s3cret")];
    for path in [
        "/api/captures/..%2F..%2F..%2Fetc%2Fpasswd/layers",
        "/../../etc/passwd",
        "/api/captures/../../../etc/passwd/layers",
        "/api/captures/test_shot%2F..%2Ftest_shot/layers",
        "/etc/passwd",
    ] {
        let (status, body) = http(port, "GET", path, &auth, b"");
        assert_eq!(status, 404, "{path}: {}", String::from_utf8_lossy(&body));
    }
    // Bodies are capped and checked.
    let huge = vec![b' '; 200 * 1024];
    assert_eq!(http(port, "POST", "/api/captures/test_shot/looks", &auth, &huge).0, 413);
    let (status, body) =
        http(port, "POST", "/api/captures/test_shot/looks", &auth, br#"{"name": "../x", "lights": {}}"#);
    assert_eq!(status, 400, "{}", String::from_utf8_lossy(&body));
    let (status, _) = http(
        port,
        "POST",
        "/api/captures/test_shot/render",
        &auth,
        br#"{"lights": {"key": {"colour": [1, 0, 0], "gain": 1, "extra": 1}}}"#,
    );
    assert_eq!(status, 400);
    // Two saves at once lose neither look.
    let save = move |name: &str| {
        let body = json!({"name": name, "lights": {"key": {"colour": [1.0, 0.5, 0.2], "gain": 2.0}}}).to_string();
        http(
            port,
            "POST",
            "/api/captures/test_shot/looks",
            &[("Authorization", "Bearer s3cret"), ("Content-Type", "application/json")],
            body.as_bytes(),
        )
        .0
    };
    let threads: Vec<_> = (0..6).map(|k| std::thread::spawn(move || save(&format!("look{k}")))).collect();
    for t in threads {
        assert_eq!(t.join().unwrap(), 201);
    }
    let saved: Value = serde_json::from_str(&fs::read_to_string(folder.join("test_shot.looks.json")).unwrap()).unwrap();
    assert_eq!(saved["looks"].as_object().unwrap().len(), 6, "{saved}");
}

/// The numbers in docs/preview.md (not a pass/fail test: `cargo test --release --test tests --
/// --ignored preview::speed --nocapture`): frames per second at 1080p, the time from a slider
/// move to its frame, and the time to the first frame at 1080p and 4K, in headless Chromium on
/// SwiftShader (CPU). With SYMLIGHT_BLESS it also writes the README's screenshot.
#[test]
#[ignore]
fn speed() {
    let dir = temp();
    for (w, h) in [(1920usize, 1080usize), (3840, 2160)] {
        let mut spec = SceneSpec::two_fixtures(w, h, 7);
        spec.ambient = 0.1;
        let scene = render(&spec);
        let capture = dir.path().join(format!("c{w}"));
        fs::create_dir_all(&capture).unwrap();
        let manifest = write_capture(&capture, &scene, &swap_pair(), &CaptureOptions { ambient: true, noise: 0.0 });
        let solved = capture.join("solved.exr");
        succeeds(&symlight([
            OsStr::new("solve"),
            manifest.as_os_str(),
            "-o".as_ref(),
            solved.as_os_str(),
            "--no-align".as_ref(),
        ]));
        let (_server, url, _) = serve(&solved, &[]);
        let browser = Browser::start();
        browser.goto(&url);
        browser.wait_for("return !!window.symlight && window.symlight.ready()", 300, "the page loads");
        let first = browser.run("return window.symlight.firstFrameMs()", json!([]));
        let fps = browser.run("return window.symlight.benchmark(30)", json!([]));
        let mut latencies: Vec<f64> = (0..9)
            .map(|_| {
                browser.run_async("window.symlight.latency('fill').then(arguments[0])", json!([])).as_f64().unwrap()
            })
            .collect();
        latencies.sort_by(f64::total_cmp);
        eprintln!("preview {w}x{h}: first frame {first} ms, {fps} fps, slider to frame median {:.1} ms", latencies[4]);
        if w == 1920 && std::env::var_os("SYMLIGHT_BLESS").is_some() {
            fs::write(Path::new(env!("CARGO_MANIFEST_DIR")).join("docs/preview.png"), browser.screenshot()).unwrap();
        }
    }
}

/// A capture the watcher (here: a second `ingest`) rewrites is read again on the next request.
#[test]
fn a_rewritten_capture_is_served_anew() {
    let dir = temp();
    let (folder, _) = ingest_sample(dir.path());
    let (_server, _, port) = serve(folder.parent().unwrap(), &[]);
    let header = || {
        let (status, body) = http(port, "GET", "/api/captures/test_shot/layers", &[], b"");
        assert_eq!(status, 200);
        let length = u32::from_le_bytes(body[..4].try_into().unwrap()) as usize;
        serde_json::from_slice::<Value>(&body[4..4 + length]).unwrap()
    };
    let before = header();
    let manifest = dir.path().join("capture/capture.json");
    let mut text: Value = serde_json::from_str(&fs::read_to_string(&manifest).unwrap()).unwrap();
    text["frames"][0]["emit"]["key"][0] = json!(0.7);
    text["frames"][1]["emit"]["fill"][0] = json!(0.7);
    fs::write(&manifest, text.to_string()).unwrap();
    let out = dir.path().join("out");
    succeeds(&symlight([OsStr::new("ingest"), manifest.as_os_str(), "--out".as_ref(), out.as_os_str()]));
    let after = header();
    assert_ne!(before["captured"], after["captured"], "the new version is served: {after}");
}
