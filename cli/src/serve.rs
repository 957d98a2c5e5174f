//! `patina serve`: a local web server for live editing and checking.
//!
//! The page (`cli/assets/`, embedded in the binary with `web/patina.js`, the
//! browser host module) lists the programs under the served directory and
//! renders one live with WebGPU in the browser, with controls generated from
//! the reflection. A file watcher pushes every save to the page over
//! server-sent events; the page recompiles and redraws, or shows the
//! diagnostics and keeps its last image. "Check on this GPU" sends the
//! browser's render back here, where the bounded interpreter judges it by the
//! rule of `patina diff` (docs/ACCURACY.md).
//!
//! Safety: only files under the served root are read (no `..`, no absolute
//! paths, no symlinks that leave it); request bodies and render sizes have
//! limits; CPU renders run on blocking threads, at most [`RENDER_SLOTS`] at a
//! time and each within [`RENDER_SECONDS`], so one runaway program cannot
//! stall the server. The server binds 127.0.0.1 unless `--host` says otherwise.

use axum::body::Bytes;
use axum::extract::{DefaultBodyLimit, Query, State};
use axum::http::{header, StatusCode};
use axum::response::sse::{Event, KeepAlive, Sse};
use axum::response::{IntoResponse, Response};
use axum::routing::{get, post};
use axum::{Json, Router};
use patina_runtime::compiler::back::Target;
use patina_runtime::{Backend, Emit, Emitted, Error, Image, Profile, Program, Request, Runtime, SceneOptions};
use serde_json::{json, Value};
use std::collections::HashMap;
use std::convert::Infallible;
use std::path::{Component, Path, PathBuf};
use std::sync::{Arc, Mutex};
use std::time::Duration;

/// CPU renders (thumbnails, fallback frames, checks) that run at once.
pub const RENDER_SLOTS: usize = 2;
/// The longest a CPU render may take before its request is answered with an error.
pub const RENDER_SECONDS: u64 = 30;
/// The largest side of a render the page may ask for.
pub const MAX_SERVE_SIDE: u32 = 1024;
/// The largest request body: a 1024 x 1024 RGBA f32 image and a little more.
pub const MAX_BODY: usize = 1024 * 1024 * 16 + 4096;
/// The most programs the index lists.
const MAX_PROGRAMS: usize = 1000;
/// How deep the index looks into subdirectories.
const MAX_DEPTH: usize = 6;
/// The side of the index's thumbnails.
const THUMBNAIL: u32 = 96;

const INDEX_HTML: &str = include_str!("../assets/index.html");
const APP_JS: &str = include_str!("../assets/app.js");
const STYLE_CSS: &str = include_str!("../assets/style.css");
const PATINA_JS: &str = include_str!("../../web/patina.js");

/// What `patina serve` was asked to do.
#[derive(Debug)]
pub struct ServeOptions {
    /// The directory served, or a file in it to open first.
    pub target: PathBuf,
    pub port: u16,
    /// The address to bind; 127.0.0.1 when not given.
    pub host: Option<String>,
    /// Open the page in the system's browser once the server listens.
    pub open: bool,
}

#[derive(Debug)]
struct AppState {
    /// The canonical served directory.
    root: PathBuf,
    /// Paths (relative to the root, `/`-separated) of saved files, for the pages.
    changes: tokio::sync::broadcast::Sender<String>,
    renders: Arc<tokio::sync::Semaphore>,
    /// Thumbnails by path and modification time.
    thumbnails: Mutex<HashMap<(PathBuf, std::time::SystemTime), Vec<u8>>>,
    /// Images uploaded from pages, by id: files in a directory of the server's own.
    uploads: Mutex<HashMap<String, PathBuf>>,
    uploads_dir: PathBuf,
}

/// The most images pages may upload in one run of the server.
const MAX_UPLOADS: usize = 256;

/// The image formats an upload may have, as `--bind` reads them.
const UPLOAD_FORMATS: [&str; 8] = ["png", "jpg", "jpeg", "exr", "hdr", "ktx2", "dds", "raw"];

type Shared = Arc<AppState>;

/// An answer that is not a success: a status and a message for the page.
#[derive(Debug)]
struct Refused(StatusCode, String);

impl IntoResponse for Refused {
    fn into_response(self) -> Response {
        (self.0, Json(json!({ "error": self.1 }))).into_response()
    }
}

fn bad(m: impl Into<String>) -> Refused {
    Refused(StatusCode::BAD_REQUEST, m.into())
}

/// Runs the server until the process is stopped; prints the address it serves.
pub fn serve(o: ServeOptions) -> Result<(), String> {
    let target = o.target.canonicalize().map_err(|e| format!("cannot open {}: {e}", o.target.display()))?;
    let (root, first) = if target.is_dir() {
        (target, None)
    } else {
        let dir = target.parent().map(Path::to_path_buf).unwrap_or_default();
        let name = target.file_name().map(|n| n.to_string_lossy().into_owned());
        (dir, name)
    };
    let runtime = tokio::runtime::Builder::new_multi_thread()
        .enable_all()
        .build()
        .map_err(|e| format!("cannot start the server's runtime: {e}"))?;
    runtime.block_on(run(root, first, o.port, o.host, o.open))
}

/// Opens `url` with the platform's opener; a failure is only reported.
fn open_browser(url: &str) {
    let opener = if cfg!(target_os = "macos") {
        std::process::Command::new("open").arg(url).spawn()
    } else if cfg!(windows) {
        std::process::Command::new("cmd").args(["/C", "start", "", url]).spawn()
    } else {
        std::process::Command::new("xdg-open").arg(url).spawn()
    };
    if let Err(e) = opener {
        eprintln!("patina serve: cannot open a browser ({e}); open {url} yourself");
    }
}

async fn run(root: PathBuf, first: Option<String>, port: u16, host: Option<String>, open: bool) -> Result<(), String> {
    let (changes, _) = tokio::sync::broadcast::channel(64);
    let state = Arc::new(AppState {
        root: root.clone(),
        changes: changes.clone(),
        renders: Arc::new(tokio::sync::Semaphore::new(RENDER_SLOTS)),
        thumbnails: Mutex::new(HashMap::new()),
        uploads: Mutex::new(HashMap::new()),
        uploads_dir: std::env::temp_dir().join(format!("patina-serve-uploads-{}", std::process::id())),
    });
    // The watcher lives as long as the server: it sends each saved file's relative path.
    let watch_root = root.clone();
    let mut watcher = notify::recommended_watcher(move |event: notify::Result<notify::Event>| {
        let Ok(event) = event else { return };
        if !(event.kind.is_modify() || event.kind.is_create()) {
            return;
        }
        for path in event.paths {
            if let Ok(rel) = path.strip_prefix(&watch_root) {
                let rel = rel.components().map(|c| c.as_os_str().to_string_lossy()).collect::<Vec<_>>().join("/");
                // No page listening is not an error.
                let _ = changes.send(rel);
            }
        }
    })
    .map_err(|e| format!("cannot watch {}: {e}", root.display()))?;
    notify::Watcher::watch(&mut watcher, &root, notify::RecursiveMode::Recursive)
        .map_err(|e| format!("cannot watch {}: {e}", root.display()))?;

    let app = Router::new()
        .route("/", get(|| async { asset("text/html; charset=utf-8", INDEX_HTML) }))
        .route("/app.js", get(|| async { asset("text/javascript", APP_JS) }))
        .route("/patina.js", get(|| async { asset("text/javascript", PATINA_JS) }))
        .route("/style.css", get(|| async { asset("text/css", STYLE_CSS) }))
        .route("/api/programs", get(programs))
        .route("/api/program", get(program))
        .route("/api/texels", get(texels))
        .route("/api/thumbnail", get(thumbnail))
        .route("/api/render", get(render_png))
        .route("/api/check", post(check))
        .route("/api/upload", post(upload))
        .route("/api/events", get(events))
        .layer(DefaultBodyLimit::max(MAX_BODY))
        .with_state(state);
    let host = host.unwrap_or_else(|| "127.0.0.1".into());
    let listener = tokio::net::TcpListener::bind((host.as_str(), port))
        .await
        .map_err(|e| format!("cannot listen on {host}:{port}: {e}"))?;
    let addr = listener.local_addr().map_err(|e| e.to_string())?;
    let url = format!("http://{addr}/{}", first.map(|f| format!("#/view?path={f}")).unwrap_or_default());
    println!("patina serve: {url} (serving {})", root.display());
    // The tests read the address from standard output.
    let _ = std::io::Write::flush(&mut std::io::stdout());
    if open {
        open_browser(&url);
    }
    axum::serve(listener, app).await.map_err(|e| format!("the server stopped: {e}"))
}

fn asset(kind: &'static str, body: &'static str) -> Response {
    ([(header::CONTENT_TYPE, kind), (header::CACHE_CONTROL, "no-cache")], body).into_response()
}

/// The file `rel` names under the root: relative, without `..`, and (after
/// following links) still under the root.
fn resolve(root: &Path, rel: &str) -> Result<PathBuf, Refused> {
    let forbidden = || Refused(StatusCode::FORBIDDEN, format!("`{rel}` is outside the served directory"));
    if rel.is_empty() || rel.len() > 1024 || rel.contains('\\') || rel.contains('\0') {
        return Err(bad(format!("`{rel}` is not a file name under the served directory")));
    }
    let path = Path::new(rel);
    if !path.components().all(|c| matches!(c, Component::Normal(_))) {
        return Err(forbidden());
    }
    let full = root
        .join(path)
        .canonicalize()
        .map_err(|_| Refused(StatusCode::NOT_FOUND, format!("no file `{rel}` in the served directory")))?;
    if !full.starts_with(root) {
        return Err(forbidden());
    }
    Ok(full)
}

/// `resolve` for a program: a `.ptn` file.
fn resolve_program(root: &Path, q: &HashMap<String, String>) -> Result<PathBuf, Refused> {
    let rel = q.get("path").ok_or_else(|| bad("no `path`"))?;
    if !rel.ends_with(".ptn") {
        return Err(bad(format!("`{rel}` is not a Patina source file (.ptn)")));
    }
    resolve(root, rel)
}

/// Runs `work` on a blocking thread, within the render slots and time limit.
async fn blocking<T: Send + 'static>(
    state: &Shared,
    work: impl FnOnce() -> Result<T, Refused> + Send + 'static,
) -> Result<T, Refused> {
    let slots = state.renders.clone();
    let permit =
        slots.acquire_owned().await.map_err(|_| Refused(StatusCode::SERVICE_UNAVAILABLE, "stopping".into()))?;
    let task = tokio::task::spawn_blocking(move || {
        let r = work();
        drop(permit);
        r
    });
    match tokio::time::timeout(Duration::from_secs(RENDER_SECONDS), task).await {
        Ok(Ok(r)) => r,
        Ok(Err(e)) => Err(Refused(StatusCode::INTERNAL_SERVER_ERROR, format!("the render failed: {e}"))),
        Err(_) => Err(Refused(
            StatusCode::SERVICE_UNAVAILABLE,
            format!("the render took longer than {RENDER_SECONDS} s and was abandoned"),
        )),
    }
}

/// The index: every `.ptn` file under the root, with its leading doc comment.
async fn programs(State(state): State<Shared>) -> Result<Json<Value>, Refused> {
    let root = state.root.clone();
    let list = tokio::task::spawn_blocking(move || {
        let mut found = Vec::new();
        collect(&root, &root, 0, &mut found);
        found.sort();
        found
            .into_iter()
            .map(|(rel, path)| {
                // Only the leading doc comment is read; a huge file is skipped.
                let small = std::fs::metadata(&path).is_ok_and(|m| m.len() <= 1 << 20);
                let source = if small { std::fs::read_to_string(&path).unwrap_or_default() } else { String::new() };
                let doc: Vec<&str> = source
                    .lines()
                    .take_while(|l| l.trim_start().starts_with("///"))
                    .map(|l| l.trim_start().trim_start_matches("///").trim())
                    .collect();
                let name = path.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default();
                json!({ "path": rel, "name": name, "doc": doc.join(" ") })
            })
            .collect::<Vec<_>>()
    })
    .await
    .map_err(|e| Refused(StatusCode::INTERNAL_SERVER_ERROR, e.to_string()))?;
    Ok(Json(json!({ "root": state.root.display().to_string(), "programs": list })))
}

fn collect(root: &Path, dir: &Path, depth: usize, out: &mut Vec<(String, PathBuf)>) {
    let Ok(entries) = std::fs::read_dir(dir) else { return };
    let mut entries: Vec<_> = entries.filter_map(Result::ok).collect();
    entries.sort_by_key(|e| e.file_name());
    for e in entries {
        if out.len() >= MAX_PROGRAMS {
            return;
        }
        let name = e.file_name().to_string_lossy().into_owned();
        if name.starts_with('.') || name == "target" || name == "node_modules" {
            continue;
        }
        // Links are followed only where they stay under the root.
        let Ok(path) = e.path().canonicalize() else { continue };
        if !path.starts_with(root) {
            continue;
        }
        if path.is_dir() && depth < MAX_DEPTH {
            collect(root, &path, depth + 1, out);
        } else if name.ends_with(".ptn") {
            if let Ok(rel) = e.path().strip_prefix(root) {
                let rel = rel.components().map(|c| c.as_os_str().to_string_lossy()).collect::<Vec<_>>().join("/");
                out.push((rel, path));
            }
        }
    }
}

/// A program ready to show: compiled, its images bound, and the entry point
/// that shows the chosen one (a material in its declared scene).
struct View {
    program: Program,
    /// The entry points the source declares.
    declared: Vec<String>,
    /// The one asked for (or the default).
    entry: String,
    /// The one that shows it.
    shown: usize,
}

/// Why a view could not be built: the source's diagnostics, or another error.
enum ViewError {
    Diagnostics { text: String, codes: Vec<String>, json: Value },
    Other { code: String, message: String },
}

fn view(
    root: &Path,
    path: &Path,
    entry: Option<&str>,
    binds: &[(String, PathBuf)],
    scene: &SceneOptions,
) -> Result<View, ViewError> {
    let other = |e: Error| ViewError::Other { code: e.code().to_string(), message: e.to_string() };
    let mut program = match Program::load(path) {
        Ok(p) => p,
        Err(Error::Compile(d)) => {
            return Err(ViewError::Diagnostics {
                text: d.render(),
                codes: d.codes().iter().map(|c| c.as_str().to_string()).collect(),
                json: serde_json::from_str(&d.to_json()).unwrap_or(Value::Null),
            })
        }
        Err(e) => return Err(other(e)),
    };
    let declared: Vec<String> = program.entry_points().iter().map(ToString::to_string).collect();
    let index = match entry {
        Some(name) => program.entry_index(name).map_err(other)?,
        // A material if there is one (its other entry points filter its lights), else the default.
        None => match (0..declared.len()).find(|e| program.is_material(*e)) {
            Some(e) => e,
            None => program.default_entry().map_err(other)?,
        },
    };
    // Uploaded images replace what the source's `// bind:` lines name, which must be under the root too.
    let replaced: Vec<String> = binds.iter().map(|(n, _)| n.clone()).collect();
    let dir = path.parent().unwrap_or(root);
    for b in &program.directives().bindings {
        // A UDIM tile set's files, or a cube map's six faces, are in one directory, which must be under the root.
        let named = dir.join(&b.path);
        let checked = match named.file_name().and_then(|n| n.to_str()) {
            Some(n) if n.contains("<UDIM>") || n.contains("<FACE>") => {
                named.parent().map(Path::to_path_buf).unwrap_or_default()
            }
            _ => named,
        };
        let inside = checked.canonicalize().is_ok_and(|p| p.starts_with(root));
        if !inside && !replaced.contains(&b.parameter) {
            return Err(ViewError::Other {
                code: "E1002".into(),
                message: format!(
                    "line {}: `// bind: {}={}` names no file under the served directory, the only files `patina serve` reads",
                    b.line, b.parameter, b.path
                ),
            });
        }
    }
    program.bind_declared_except(&replaced).map_err(other)?;
    for (name, file) in binds {
        program.bind(name, file).map_err(other)?;
    }
    let shown = program.prepare(index, scene, 256, 256).map_err(other)?;
    Ok(View { entry: declared[index].clone(), declared, shown, program })
}

fn view_error(e: ViewError) -> Value {
    match e {
        ViewError::Diagnostics { text, codes, json } => {
            json!({ "ok": false, "diagnostics": text, "codes": codes, "json": json })
        }
        ViewError::Other { code, message } => {
            json!({ "ok": false, "diagnostics": format!("error[{code}]: {message}"), "codes": [code] })
        }
    }
}

/// The compiled view: WGSL, reflection and the bound textures' level sizes, or the diagnostics.
async fn program(
    State(state): State<Shared>,
    Query(q): Query<HashMap<String, String>>,
) -> Result<Json<Value>, Refused> {
    let path = resolve_program(&state.root, &q)?;
    let binds = uploaded(&state, &q)?;
    let scene = scene_of(&q)?;
    let root = state.root.clone();
    let entry = q.get("entry").cloned();
    let answer = blocking(&state, move || {
        let v = match view(&root, &path, entry.as_deref(), &binds, &scene) {
            Ok(v) => v,
            Err(e) => return Ok(view_error(e)),
        };
        let shown = v.program.entry_points()[v.shown].to_string();
        let wgsl = match v.program.emit(Emit::Shader(Target::Wgsl), Some(&shown)) {
            Ok(Emitted::Text(t)) => t,
            Ok(Emitted::Spirv(_)) => return Err(Refused(StatusCode::INTERNAL_SERVER_ERROR, "binary WGSL".into())),
            Err(e) => return Ok(json!({ "ok": false, "diagnostics": format!("error[{}]: {e}", e.code()) })),
        };
        let reflection = v.program.reflection_for(Some(&shown)).map_err(|e| bad(e.to_string()))?;
        let request = v.program.request_at(v.shown, 1, 1);
        let module = v.program.module();
        let ep = &module.entry_points[v.shown];
        let textures: Vec<Value> = request
            .textures
            .iter()
            .map(|(p, t)| {
                let levels: Vec<Value> = t
                    .levels
                    .iter()
                    .map(|l| json!({ "width": l.width, "height": l.height, "depth": l.depth }))
                    .collect();
                json!({ "name": ep.params[*p].name, "type": module.type_name(ep.params[*p].ty), "levels": levels })
            })
            .collect();
        let declared = &v.program.directives().scene;
        let material = v.program.entry_index(&v.entry).is_ok_and(|e| v.program.is_material(e));
        Ok(json!({
            "ok": true,
            "material": material,
            "declared_scene": {
                "scene": declared.scene, "camera": declared.camera, "lights": declared.lights,
                "ambient": declared.ambient, "background": declared.background,
            },
            "entries": v.declared,
            "entry": v.entry,
            "shown": shown,
            "wgsl": wgsl,
            "reflection": reflection,
            "textures": textures,
            "warnings": v.program.warnings().render(),
        }))
    })
    .await?;
    Ok(Json(answer))
}

/// One level of a bound texture's prepared texels: little-endian f32 RGBA.
async fn texels(State(state): State<Shared>, Query(q): Query<HashMap<String, String>>) -> Result<Response, Refused> {
    let path = resolve_program(&state.root, &q)?;
    let binds = uploaded(&state, &q)?;
    let scene = scene_of(&q)?;
    let root = state.root.clone();
    let entry = q.get("entry").cloned();
    let name = q.get("name").cloned().ok_or_else(|| bad("no texture `name`"))?;
    let level: usize = q.get("level").and_then(|l| l.parse().ok()).unwrap_or(0);
    let bytes = blocking(&state, move || {
        let v =
            view(&root, &path, entry.as_deref(), &binds, &scene).map_err(|_| bad("the program does not compile"))?;
        let request = v.program.request_at(v.shown, 1, 1);
        let ep = &v.program.module().entry_points[v.shown];
        let (_, t) = request
            .textures
            .iter()
            .find(|(p, _)| ep.params[*p].name == name)
            .ok_or_else(|| Refused(StatusCode::NOT_FOUND, format!("no texture `{name}` is bound")))?;
        let l = t.levels.get(level).ok_or_else(|| Refused(StatusCode::NOT_FOUND, format!("no level {level}")))?;
        Ok(l.texels.iter().flatten().flat_map(|v| v.to_le_bytes()).collect::<Vec<u8>>())
    })
    .await?;
    Ok(([(header::CONTENT_TYPE, "application/octet-stream")], bytes).into_response())
}

/// A size from the query, within [`MAX_SERVE_SIDE`].
fn side(q: &HashMap<String, String>, key: &str, default: u32) -> Result<u32, Refused> {
    match q.get(key) {
        None => Ok(default),
        Some(s) => match s.parse::<u32>() {
            Ok(v) if (1..=MAX_SERVE_SIDE).contains(&v) => Ok(v),
            _ => Err(bad(format!("`{key}` must be a whole number from 1 to {MAX_SERVE_SIDE}, not `{s}`"))),
        },
    }
}

/// The request the page describes: size, time and parameter values (in their
/// command-line form, `--set`'s), for the entry point that shows the view.
fn page_request(v: &View, q: &HashMap<String, String>, default_side: u32) -> Result<Request, Refused> {
    let (w, h) = (side(q, "width", default_side)?, side(q, "height", default_side)?);
    let mut r = if v.program.is_volume(v.shown) {
        Request { depth: 1, ..v.program.request_at(v.shown, w, h) }
    } else {
        v.program.request_at(v.shown, w, h)
    };
    if let Some(t) = q.get("time") {
        r.time = t.parse::<f32>().ok().filter(|t| t.is_finite()).ok_or_else(|| bad(format!("`time` is `{t}`")))?;
    }
    if let Some(values) = q.get("values") {
        let values: HashMap<String, String> =
            serde_json::from_str(values).map_err(|e| bad(format!("`values` is not a JSON object of strings: {e}")))?;
        for (name, text) in values {
            v.program.set_text_for(&mut r, &name, &text).map_err(|e| bad(format!("error[{}]: {e}", e.code())))?;
        }
    }
    Ok(r)
}

fn render_cpu(v: &View, r: &Request) -> Result<Image, Refused> {
    v.program
        .render(&Runtime::cpu(), Backend::Cpu, r)
        .map_err(|e| Refused(StatusCode::UNPROCESSABLE_ENTITY, format!("error[{}]: {e}", e.code())))
}

fn png(image: &Image) -> Result<Response, Refused> {
    let bytes = image.png_bytes().map_err(|e| Refused(StatusCode::INTERNAL_SERVER_ERROR, e.to_string()))?;
    Ok(([(header::CONTENT_TYPE, "image/png"), (header::CACHE_CONTROL, "no-cache")], bytes).into_response())
}

/// The index's picture of a program: a small CPU render, kept until the file changes.
async fn thumbnail(State(state): State<Shared>, Query(q): Query<HashMap<String, String>>) -> Result<Response, Refused> {
    let path = resolve_program(&state.root, &q)?;
    let modified = std::fs::metadata(&path).and_then(|m| m.modified()).map_err(|e| bad(e.to_string()))?;
    let key = (path.clone(), modified);
    let root = state.root.clone();
    if let Some(bytes) = state.thumbnails.lock().ok().and_then(|t| t.get(&key).cloned()) {
        return Ok(([(header::CONTENT_TYPE, "image/png")], bytes).into_response());
    }
    let image = blocking(&state, move || {
        let v = view(&root, &path, None, &[], &SceneOptions::default())
            .map_err(|_| Refused(StatusCode::UNPROCESSABLE_ENTITY, "does not compile".into()))?;
        let r = page_request(&v, &HashMap::new(), THUMBNAIL)?;
        render_cpu(&v, &r)
    })
    .await?;
    let bytes = image.png_bytes().map_err(|e| Refused(StatusCode::INTERNAL_SERVER_ERROR, e.to_string()))?;
    if let Ok(mut t) = state.thumbnails.lock() {
        t.insert(key, bytes.clone());
    }
    Ok(([(header::CONTENT_TYPE, "image/png")], bytes).into_response())
}

/// A CPU render as PNG, for pages without WebGPU.
async fn render_png(
    State(state): State<Shared>,
    Query(q): Query<HashMap<String, String>>,
) -> Result<Response, Refused> {
    let path = resolve_program(&state.root, &q)?;
    let binds = uploaded(&state, &q)?;
    let scene = scene_of(&q)?;
    let root = state.root.clone();
    let image = blocking(&state, move || {
        let v = view(&root, &path, q.get("entry").map(String::as_str), &binds, &scene)
            .map_err(|_| Refused(StatusCode::UNPROCESSABLE_ENTITY, "the program does not compile".into()))?;
        let r = page_request(&v, &q, 256)?;
        render_cpu(&v, &r)
    })
    .await?;
    png(&image)
}

/// Judges the browser's render (the body: little-endian f32 RGBA texels, rows
/// from the top) against the bounded interpreter, as `patina diff --against` does.
async fn check(
    State(state): State<Shared>,
    Query(q): Query<HashMap<String, String>>,
    body: Bytes,
) -> Result<Json<Value>, Refused> {
    let path = resolve_program(&state.root, &q)?;
    let binds = uploaded(&state, &q)?;
    let scene = scene_of(&q)?;
    let root = state.root.clone();
    let answer = blocking(&state, move || {
        let v = match view(&root, &path, q.get("entry").map(String::as_str), &binds, &scene) {
            Ok(v) => v,
            Err(e) => return Ok(view_error(e)),
        };
        let r = page_request(&v, &q, 128)?;
        let gpu = Image::from_texel_bytes(r.width, r.height, 1, &body).map_err(|e| bad(e.to_string()))?;
        let bounded = v.program.render_bounded(&r, Profile::Practical).map_err(|e| bad(e.to_string()))?;
        let verdict = bounded.judge(&gpu).map_err(|e| bad(e.to_string()))?;
        let heatmap = bounded.heatmap(&gpu).png_bytes().map_err(|e| bad(e.to_string()))?;
        let worst = verdict.worst.as_ref().map(|w| {
            format!(
                "at ({}, {}) channel {}: the interpreter {:.6}, this GPU {:.6}, bound {:.1e}",
                w.x, w.y, w.channel, w.cpu, w.gpu, w.bound
            )
        });
        let causes: Vec<Value> = bounded
            .causes
            .iter()
            .take(5)
            .map(|c| {
                json!({
                    "at": v.program.sources().locate(c.file, c.span).to_string(),
                    "function": c.function,
                    "reason": c.reason,
                    "pixels": c.pixels,
                    "unspecified": c.unspecified,
                })
            })
            .collect();
        Ok(json!({
            "ok": true,
            "pass": verdict.passes(),
            "stable": verdict.stable,
            "unstable": verdict.unstable,
            "unspecified": verdict.unspecified,
            "failures": verdict.failures,
            "worst": worst,
            "median_bound": verdict.median_bound,
            "p99_bound": verdict.p99_bound,
            "causes": causes,
            "heatmap": base64(&heatmap),
        }))
    })
    .await?;
    Ok(Json(answer))
}

/// Server-sent events: the relative path of each file saved under the root.
async fn events(State(state): State<Shared>) -> Sse<impl tokio_stream::Stream<Item = Result<Event, Infallible>>> {
    use tokio_stream::StreamExt;
    let stream = tokio_stream::wrappers::BroadcastStream::new(state.changes.subscribe())
        .filter_map(|m| m.ok())
        .map(|path| Ok(Event::default().event("change").data(path)));
    Sse::new(stream).keep_alive(KeepAlive::new().interval(Duration::from_secs(15)))
}

/// The scene the query's `scene` (a JSON object of `--scene`, `--camera`,
/// `--ambient` and `--background` texts and a list of `--light` texts) gives a material.
fn scene_of(q: &HashMap<String, String>) -> Result<SceneOptions, Refused> {
    let Some(text) = q.get("scene") else { return Ok(SceneOptions::default()) };
    let v: Value = serde_json::from_str(text).map_err(|e| bad(format!("`scene` is not JSON: {e}")))?;
    let field = |k: &str| v.get(k).and_then(Value::as_str).filter(|s| !s.is_empty()).map(str::to_string);
    let lights = match v.get("lights") {
        Some(Value::Array(l)) => l.iter().filter_map(Value::as_str).map(str::to_string).collect(),
        _ => Vec::new(),
    };
    Ok(SceneOptions {
        scene: field("scene"),
        camera: field("camera"),
        lights,
        ambient: field("ambient"),
        background: field("background"),
        channel: None,
    })
}

/// The uploads the query's `bind` (a JSON object of texture parameter names
/// and upload ids) names.
fn uploaded(state: &Shared, q: &HashMap<String, String>) -> Result<Vec<(String, PathBuf)>, Refused> {
    let Some(bind) = q.get("bind") else { return Ok(Vec::new()) };
    let bind: HashMap<String, String> =
        serde_json::from_str(bind).map_err(|e| bad(format!("`bind` is not a JSON object of strings: {e}")))?;
    let uploads = state.uploads.lock().map_err(|_| Refused(StatusCode::INTERNAL_SERVER_ERROR, "poisoned".into()))?;
    bind.into_iter()
        .map(|(name, id)| match uploads.get(&id) {
            Some(file) => Ok((name, file.clone())),
            None => Err(Refused(StatusCode::NOT_FOUND, format!("no upload `{id}`"))),
        })
        .collect()
}

/// An image from the page (the body), kept for `bind`: its `name`'s extension
/// says its format, and binding it decodes it within the image limits as
/// `--bind` does. Answers its id.
async fn upload(
    State(state): State<Shared>,
    Query(q): Query<HashMap<String, String>>,
    body: Bytes,
) -> Result<Json<Value>, Refused> {
    let name = q.get("name").ok_or_else(|| bad("no file `name`"))?;
    let ext = Path::new(name).extension().map(|e| e.to_string_lossy().to_ascii_lowercase()).unwrap_or_default();
    if !UPLOAD_FORMATS.contains(&ext.as_str()) {
        return Err(bad(format!("`{name}` is not an image this runtime reads ({})", UPLOAD_FORMATS.join(", "))));
    }
    let mut uploads =
        state.uploads.lock().map_err(|_| Refused(StatusCode::INTERNAL_SERVER_ERROR, "poisoned".into()))?;
    if uploads.len() >= MAX_UPLOADS {
        return Err(Refused(
            StatusCode::INSUFFICIENT_STORAGE,
            format!("{MAX_UPLOADS} uploads is the most one server keeps"),
        ));
    }
    let id = format!("u{}", uploads.len() + 1);
    std::fs::create_dir_all(&state.uploads_dir)
        .map_err(|e| Refused(StatusCode::INTERNAL_SERVER_ERROR, e.to_string()))?;
    let file = state.uploads_dir.join(format!("{id}.{ext}"));
    std::fs::write(&file, &body).map_err(|e| Refused(StatusCode::INTERNAL_SERVER_ERROR, e.to_string()))?;
    uploads.insert(id.clone(), file);
    Ok(Json(json!({ "id": id })))
}

/// Standard base64 of `bytes` (for the heatmap's data URL).
fn base64(bytes: &[u8]) -> String {
    const ABC: &[u8; 64] = b"ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
    let mut out = String::with_capacity(bytes.len().div_ceil(3) * 4);
    for chunk in bytes.chunks(3) {
        let b = [chunk[0], chunk.get(1).copied().unwrap_or(0), chunk.get(2).copied().unwrap_or(0)];
        let n = (u32::from(b[0]) << 16) | (u32::from(b[1]) << 8) | u32::from(b[2]);
        for k in 0..4 {
            if k <= chunk.len() {
                out.push(ABC[(n >> (18 - 6 * k) & 63) as usize] as char);
            } else {
                out.push('=');
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn base64_matches_the_standard_alphabet() {
        assert_eq!(base64(b""), "");
        assert_eq!(base64(b"f"), "Zg==");
        assert_eq!(base64(b"fo"), "Zm8=");
        assert_eq!(base64(b"foo"), "Zm9v");
        assert_eq!(base64(b"foobar"), "Zm9vYmFy");
    }

    #[test]
    fn paths_outside_the_root_are_refused() {
        let dir = std::env::temp_dir().join(format!("patina-serve-{}", std::process::id()));
        std::fs::create_dir_all(dir.join("sub")).unwrap_or_default();
        std::fs::write(dir.join("sub/a.ptn"), "texture a() -> float { 0.5 }").unwrap_or_default();
        let root = dir.canonicalize().unwrap_or(dir.clone());
        assert!(resolve(&root, "sub/a.ptn").is_ok());
        for bad_path in ["../a.ptn", "sub/../../a.ptn", "/etc/passwd", "sub\\a.ptn", "", "./sub/a.ptn"] {
            assert!(resolve(&root, bad_path).is_err(), "{bad_path} was accepted");
        }
        let _ = std::fs::remove_dir_all(&dir);
    }
}
