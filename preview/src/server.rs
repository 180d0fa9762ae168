//! The HTTP side: the page, the API, the token check and the body limits (axum on tokio,
//! tower-http's limits). Every handler does its work on a blocking thread with its own colour
//! system (OpenColorIO configs are not shared between threads), and answers JSON errors as
//! `{"error": "..."}` with a 4xx or 5xx status.

use std::net::SocketAddr;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use axum::body::{Body, Bytes};
use axum::extract::{Path as UrlPath, Request, State};
use axum::http::{header, HeaderMap, HeaderValue, StatusCode};
use axum::middleware::{self, Next};
use axum::response::{IntoResponse, Response};
use axum::routing::{get, post};
use axum::{Json, Router};
use serde::Deserialize;
use serde_json::{json, Value};
use symlight_core::colour::{default_system, ColourSystem};
use symlight_core::edit::{self, EditSpec};
use symlight_core::{io, looks, relight_into, Image, Look};
use tower_http::limit::RequestBodyLimitLayer;

use crate::catalog::{Catalog, Loaded};
use crate::layers;
use crate::looks_store::{self, Lights};
use crate::lut;

/// How to serve.
#[derive(Debug, Clone)]
pub struct Options {
    /// An ingest folder, an ingest root or a solved EXR.
    pub path: PathBuf,
    /// Where to listen (default 127.0.0.1:8750).
    pub bind: SocketAddr,
    /// The token every request must carry; required (and generated when not given) for any
    /// address but loopback.
    pub token: Option<String>,
}

/// The largest looks or render request (JSON of a few fixtures).
pub const SMALL_BODY: usize = 64 * 1024;
/// The largest edit request: the edits and their masks (one byte per pixel, base64).
pub const EDIT_BODY: usize = 48 * 1024 * 1024;

const INDEX: &str = include_str!("../assets/index.html");
const SCRIPT: &str = include_str!("../assets/app.js");

struct App {
    catalog: Catalog,
    token: Option<String>,
}

/// Serve until SIGINT or SIGTERM; prints the page's URL (with the token) on stdout.
pub fn serve(options: Options) -> anyhow::Result<()> {
    let token = match (&options.token, options.bind.ip().is_loopback()) {
        (Some(t), _) => Some(t.clone()),
        (None, true) => None,
        (None, false) => Some(generate_token()?),
    };
    let app = Arc::new(App { catalog: Catalog::open(&options.path)?, token: token.clone() });
    let runtime = tokio::runtime::Builder::new_multi_thread().enable_all().build()?;
    runtime.block_on(async move {
        let listener = tokio::net::TcpListener::bind(options.bind)
            .await
            .map_err(|e| anyhow::anyhow!("cannot listen on {}: {e}", options.bind))?;
        let address = listener.local_addr()?;
        let query = token.as_ref().map(|t| format!("?token={t}")).unwrap_or_default();
        println!("http://{address}/{query}");
        tracing::info!(%address, path = %options.path.display(), token = token.is_some(), "serving the preview");
        axum::serve(listener, router(app)).with_graceful_shutdown(stopped()).await?;
        Ok(())
    })
}

fn router(app: Arc<App>) -> Router {
    let small = RequestBodyLimitLayer::new(SMALL_BODY);
    Router::new()
        .route("/", get(|| async { page(index(), "text/html; charset=utf-8") }))
        .route("/app.js", get(|| async { page(SCRIPT, "text/javascript; charset=utf-8") }))
        .route("/api/captures", get(captures))
        .route("/api/captures/{name}/layers", get(capture_layers))
        .route("/api/captures/{name}/lut", get(capture_lut))
        .route("/api/captures/{name}/render", post(render).layer(small))
        .route("/api/captures/{name}/looks", post(save_look).get(saved_looks).layer(small))
        .route("/api/captures/{name}/edit", post(apply_edits).layer(RequestBodyLimitLayer::new(EDIT_BODY)))
        .fallback(|| async { failure(StatusCode::NOT_FOUND, "not found".into()) })
        .layer(middleware::from_fn_with_state(app.clone(), check_token))
        .with_state(app)
}

async fn stopped() {
    let interrupt = tokio::signal::ctrl_c();
    let mut terminate = tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate()).ok();
    tokio::select! {
        _ = interrupt => {}
        _ = async { if let Some(t) = terminate.as_mut() { t.recv().await; } else { std::future::pending::<()>().await } } => {}
    }
}

/// 16 random bytes from the kernel, as hex.
fn generate_token() -> anyhow::Result<String> {
    let mut bytes = [0u8; 16];
    std::io::Read::read_exact(&mut std::fs::File::open("/dev/urandom")?, &mut bytes)?;
    Ok(bytes.iter().map(|b| format!("{b:02x}")).collect())
}

/// Every request carries the token when there is one: `Authorization: Bearer T` or `?token=T`.
async fn check_token(State(app): State<Arc<App>>, request: Request, next: Next) -> Response {
    let Some(token) = &app.token else { return next.run(request).await };
    let bearer = request
        .headers()
        .get(header::AUTHORIZATION)
        .and_then(|v| v.to_str().ok())
        .and_then(|v| v.strip_prefix("Bearer "));
    let query = request.uri().query().unwrap_or("").split('&').find_map(|p| p.strip_prefix("token="));
    if bearer.or(query).is_some_and(|given| constant_time_eq(given.as_bytes(), token.as_bytes())) {
        next.run(request).await
    } else {
        failure(StatusCode::UNAUTHORIZED, "a token is required: open the URL symlight preview printed".into())
    }
}

fn constant_time_eq(a: &[u8], b: &[u8]) -> bool {
    a.len() == b.len() && a.iter().zip(b).fold(0u8, |d, (x, y)| d | (x ^ y)) == 0
}

/// The page with its script inline: one request, which carries the token in its URL.
fn index() -> &'static str {
    static PAGE: std::sync::OnceLock<String> = std::sync::OnceLock::new();
    PAGE.get_or_init(|| INDEX.replace(r#"<script src="app.js"></script>"#, &format!("<script>\n{SCRIPT}</script>")))
}

fn page(text: &'static str, kind: &'static str) -> Response {
    let mut headers = HeaderMap::new();
    headers.insert(header::CONTENT_TYPE, HeaderValue::from_static(kind));
    headers.insert(header::CACHE_CONTROL, HeaderValue::from_static("no-store"));
    (headers, text).into_response()
}

fn failure(status: StatusCode, message: String) -> Response {
    (status, Json(json!({ "error": message }))).into_response()
}

fn binary(body: Vec<u8>, kind: &'static str) -> Response {
    ([(header::CONTENT_TYPE, kind)], Body::from(body)).into_response()
}

/// Run `work` on a blocking thread with a colour system; its error is a 400 (bad input) or,
/// for a capture that is not there, a 404.
async fn blocking(work: impl FnOnce(&dyn ColourSystem) -> Result<Response, Problem> + Send + 'static) -> Response {
    let done = tokio::task::spawn_blocking(move || {
        let system = default_system().map_err(|e| Problem::Server(e.to_string()))?;
        work(system.as_ref())
    })
    .await;
    match done {
        Ok(Ok(response)) => response,
        Ok(Err(Problem::Missing(what))) => failure(StatusCode::NOT_FOUND, what),
        Ok(Err(Problem::Bad(why))) => failure(StatusCode::BAD_REQUEST, why),
        Ok(Err(Problem::Server(why))) => failure(StatusCode::INTERNAL_SERVER_ERROR, why),
        Err(_) => failure(StatusCode::INTERNAL_SERVER_ERROR, "the request's worker failed".into()),
    }
}

/// Why a request failed.
enum Problem {
    /// No such capture (404).
    Missing(String),
    /// The request is wrong (400).
    Bad(String),
    /// The server could not do it (500).
    Server(String),
}

fn bad(e: impl std::fmt::Display) -> Problem {
    Problem::Bad(format!("{e:#}"))
}

fn capture(app: &App, name: &str, system: &dyn ColourSystem) -> Result<Arc<Loaded>, Problem> {
    match app.catalog.get(name, system) {
        Ok(Some(loaded)) => Ok(loaded),
        Ok(None) => Err(Problem::Missing(format!("no capture {name:?}"))),
        Err(e) => Err(Problem::Server(format!("{e:#}"))),
    }
}

async fn captures(State(app): State<Arc<App>>) -> Response {
    blocking(move |system| {
        let mut list = Vec::new();
        for entry in app.catalog.entries() {
            let Ok(loaded) = capture(&app, &entry.name, system) else { continue };
            let s = &loaded.solved;
            list.push(json!({"name": entry.name, "fixtures": s.manifest.fixtures, "width": s.width(),
                "height": s.height(), "captureColorspace": loaded.capture_space,
                "workingColorspace": loaded.working_space}));
        }
        Ok(Json(Value::Array(list)).into_response())
    })
    .await
}

async fn capture_layers(State(app): State<Arc<App>>, UrlPath(name): UrlPath<String>) -> Response {
    blocking(move |system| {
        let loaded = capture(&app, &name, system)?;
        let (header, planes) = layers::describe(&loaded, system).map_err(|e| Problem::Server(format!("{e:#}")))?;
        Ok(binary(layers::encode(&header, &planes), "application/octet-stream"))
    })
    .await
}

async fn capture_lut(State(app): State<Arc<App>>, UrlPath(name): UrlPath<String>) -> Response {
    blocking(move |system| {
        let loaded = capture(&app, &name, system)?;
        let body = lut::bake(system, &loaded.working_space).map_err(|e| Problem::Server(format!("{e:#}")))?;
        Ok(binary(body, "application/octet-stream"))
    })
    .await
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RenderRequest {
    lights: Lights,
    #[serde(default = "one")]
    exposure: f32,
}

fn one() -> f32 {
    1.0
}

/// The look `lights` (working-space colours) ask for, in the capture space: fixtures not named
/// keep frame 0's colour and gain 1.
fn look_of(loaded: &Loaded, lights: &Lights, system: &dyn ColourSystem) -> Result<Look, Problem> {
    let manifest = &loaded.solved.manifest;
    let mut look = Look::captured(manifest);
    for (fixture, light) in lights {
        let colour = system.convert_colour(light.colour, &loaded.working_space, &loaded.capture_space).map_err(bad)?;
        if !colour.iter().chain([&light.gain]).all(|v| v.is_finite() && *v >= 0.0) {
            return Err(Problem::Bad(format!("{fixture}: colours and gains must be finite and non-negative")));
        }
        look.set_colour(manifest, fixture, colour).map_err(bad)?;
        look.set_gain(manifest, fixture, light.gain).map_err(bad)?;
    }
    Ok(look)
}

/// `POST …/render {"lights": …}` → the PNG `symlight relight --light … --gain … --preview` writes.
async fn render(State(app): State<Arc<App>>, UrlPath(name): UrlPath<String>, body: Bytes) -> Response {
    blocking(move |system| {
        let request: RenderRequest = serde_json::from_slice(&body).map_err(bad)?;
        if !(request.exposure.is_finite() && request.exposure > 0.0) {
            return Err(Problem::Bad("exposure must be a finite number above 0".into()));
        }
        let loaded = capture(&app, &name, system)?;
        let look = look_of(&loaded, &request.lights, system)?;
        let image = relight_into(&loaded.solved, &look, system, &loaded.working_space).map_err(bad)?;
        Ok(binary(preview_png(&image, request.exposure, system, &loaded.working_space)?, "image/png"))
    })
    .await
}

/// The preview PNG's bytes (the CLI's writer, through a temporary file).
fn preview_png(image: &Image, exposure: f32, system: &dyn ColourSystem, space: &str) -> Result<Vec<u8>, Problem> {
    let dir = tempfile::tempdir().map_err(|e| Problem::Server(e.to_string()))?;
    let path = dir.path().join("preview.png");
    io::write_preview_png(&path, image, exposure, system, space).map_err(|e| Problem::Server(e.to_string()))?;
    std::fs::read(&path).map_err(|e| Problem::Server(e.to_string()))
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct SaveLook {
    name: String,
    lights: Lights,
}

/// `POST …/looks {"name", "lights"}` → 201: the look is in the looks file and the rig.
async fn save_look(State(app): State<Arc<App>>, UrlPath(name): UrlPath<String>, body: Bytes) -> Response {
    blocking(move |system| {
        let request: SaveLook = serde_json::from_slice(&body).map_err(bad)?;
        let loaded = capture(&app, &name, system)?;
        let written = looks_store::save(&loaded, &request.name, &request.lights, system).map_err(bad)?;
        Ok((StatusCode::CREATED, Json(json!({ "look": request.name, "written": written }))).into_response())
    })
    .await
}

/// `GET …/looks` → the saved looks as `{"<look>": {"<fixture>": {"colour", "gain"}}}`,
/// colours in the working space.
async fn saved_looks(State(app): State<Arc<App>>, UrlPath(name): UrlPath<String>) -> Response {
    blocking(move |system| {
        let loaded = capture(&app, &name, system)?;
        let path = &loaded.entry.looks;
        if !path.is_file() {
            return Ok(Json(json!({})).into_response());
        }
        let manifest = &loaded.solved.manifest;
        let named = looks::load(path, manifest, system, &loaded.working_space).map_err(bad)?;
        let mut out = serde_json::Map::new();
        for look in named {
            let mut lights = serde_json::Map::new();
            for (i, fixture) in manifest.fixtures.iter().enumerate() {
                let colour = system
                    .convert_colour(look.look.colours[i], &loaded.capture_space, &loaded.working_space)
                    .map_err(bad)?;
                lights.insert(fixture.clone(), json!({ "colour": colour, "gain": look.look.gains[i] }));
            }
            out.insert(look.name, Value::Object(lights));
        }
        Ok(Json(Value::Object(out)).into_response())
    })
    .await
}

#[derive(Deserialize)]
struct MaskData {
    width: usize,
    height: usize,
    /// One byte per pixel (0–255), rows from the top, base64.
    data: String,
}

/// `POST …/edit` with an edits document (`schemas/edit.schema.json`) whose `mask`s name
/// entries of a `masks` object → the edited β (the layers body's layout, β planes only).
async fn apply_edits(State(app): State<Arc<App>>, UrlPath(name): UrlPath<String>, body: Bytes) -> Response {
    blocking(move |system| {
        let mut document: Value = serde_json::from_slice(&body).map_err(bad)?;
        let masks: std::collections::HashMap<String, MaskData> =
            match document.as_object_mut().and_then(|o| o.remove("masks")) {
                Some(m) => serde_json::from_value(m).map_err(|e| Problem::Bad(format!("masks: {e}")))?,
                None => Default::default(),
            };
        let specs: Vec<EditSpec> =
            edit::parse_edit_list(&document.to_string(), Path::new("edits.json")).map_err(bad)?;
        let loaded = capture(&app, &name, system)?;
        let mask = |path: &Path, _channel: &str| -> symlight_core::Result<Image> {
            let key = path.file_name().and_then(|n| n.to_str()).unwrap_or_default();
            let data = masks
                .get(key)
                .ok_or_else(|| symlight_core::Error::Invalid(format!("mask {key:?} is not in \"masks\"")))?;
            decode_mask(key, data)
        };
        let resolved = edit::resolve_with(&specs, &loaded.solved, &mask).map_err(bad)?;
        let mut solved = loaded.solved.clone();
        edit::apply(&mut solved, &resolved).map_err(bad)?;
        Ok(binary(layers::encode_beta(&loaded, &solved.beta), "application/octet-stream"))
    })
    .await
}

fn decode_mask(key: &str, data: &MaskData) -> symlight_core::Result<Image> {
    use base64::Engine as _;
    let invalid = |why: String| symlight_core::Error::Invalid(format!("mask {key:?}: {why}"));
    let bytes = base64::engine::general_purpose::STANDARD.decode(&data.data).map_err(|e| invalid(e.to_string()))?;
    if bytes.len() != data.width.saturating_mul(data.height) {
        return Err(invalid(format!("{} bytes for {}x{}", bytes.len(), data.width, data.height)));
    }
    let plane = bytes.iter().map(|b| f32::from(*b) / 255.0).collect();
    Ok(Image { width: data.width, height: data.height, channels: vec![plane] })
}
