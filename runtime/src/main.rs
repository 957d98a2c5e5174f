//! `patina`: the command-line compiler.
//!
//! `patina check FILE...` parses and checks programs and prints diagnostics.
//! Exit status: 0 when every file is clean (warnings allowed), 1 when any
//! error was reported, 2 for usage or IO errors.

use clap::{Parser, Subcommand, ValueEnum};

/// Writes to stderr, ignoring failures such as a closed pipe.
macro_rules! say_err {
    ($($t:tt)*) => {{
        use std::io::Write as _;
        let _ = writeln!(std::io::stderr(), $($t)*);
    }};
}

/// Writes to stdout, ignoring failures such as a closed pipe.
macro_rules! say_out {
    ($($t:tt)*) => {{
        use std::io::Write as _;
        let _ = write!(std::io::stdout(), $($t)*);
    }};
}
use patina_compiler::diagnostic;
use patina_compiler::parser::MAX_SOURCE_LEN;
use patina_compiler::{Compilation, ModuleLoader};
use patina_runtime::scene::SceneOptions;
use std::io::{Read, Write};
use std::path::{Path, PathBuf};
use std::process::ExitCode;

#[derive(Parser)]
#[command(name = "patina", version, about = "The Patina procedural texture language")]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Parse and type-check programs, printing diagnostics.
    Check {
        /// Source files (`.ptn`).
        #[arg(required = true)]
        files: Vec<PathBuf>,
        /// How to print diagnostics.
        #[arg(long, value_enum, default_value_t = Format::Text)]
        format: Format,
        /// Also print an intermediate form of clean programs.
        #[arg(long, value_enum)]
        emit: Option<Emit>,
        /// Colour diagnostics: auto, always or never.
        #[arg(long, value_enum, default_value_t = ColorChoice::Auto)]
        color: ColorChoice,
    },
    /// Compile a program to shader code or its reflection.
    Compile {
        /// Source file (`.ptn`).
        file: PathBuf,
        /// The entry point to compile; default: the only one, or all of them.
        #[arg(long)]
        entry: Option<String>,
        /// What to write.
        #[arg(long, value_enum)]
        emit: CompileEmit,
        /// Output file; text goes to stdout without it.
        #[arg(short, long)]
        output: Option<PathBuf>,
        /// Colour diagnostics: auto, always or never.
        #[arg(long, value_enum, default_value_t = ColorChoice::Auto)]
        color: ColorChoice,
    },
    /// Render an entry point to an image.
    Render {
        /// Source file (`.ptn`).
        file: PathBuf,
        /// The entry point; default: the only one.
        #[arg(long)]
        entry: Option<String>,
        /// N, WxH, or WxHxD for a volume.
        #[arg(long, default_value = "512")]
        size: String,
        /// Where to run.
        #[arg(long, value_enum, default_value_t = RenderBackend::Cpu)]
        backend: RenderBackend,
        /// Set a parameter: NAME=VALUE (repeatable).
        #[arg(long = "set", value_name = "NAME=VALUE")]
        set: Vec<String>,
        /// Bind an image to a texture parameter: NAME=FILE (repeatable).
        #[arg(long = "bind", value_name = "NAME=FILE")]
        bind: Vec<String>,
        /// Seconds, for the built-in input `time`.
        #[arg(long, default_value_t = 0.0)]
        time: f32,
        /// Image format; default: from the output's extension.
        #[arg(long, value_enum)]
        format: Option<ImageFormat>,
        #[command(flatten)]
        scene: SceneOptions,
        /// Output image.
        #[arg(short, long)]
        output: PathBuf,
        /// Say which backend ran.
        #[arg(long)]
        verbose: bool,
    },
    /// Render with both backends and compare: max and mean absolute error, PSNR,
    /// 8-bit differences, the worst pixel. Exits 1 above the tolerance.
    Diff {
        /// Source file (`.ptn`).
        file: PathBuf,
        /// The entry point; default: the only one.
        #[arg(long)]
        entry: Option<String>,
        /// N, WxH, or WxHxD for a volume.
        #[arg(long, default_value = "256")]
        size: String,
        /// Set a parameter: NAME=VALUE (repeatable).
        #[arg(long = "set", value_name = "NAME=VALUE")]
        set: Vec<String>,
        /// Bind an image to a texture parameter: NAME=FILE (repeatable).
        #[arg(long = "bind", value_name = "NAME=FILE")]
        bind: Vec<String>,
        /// Seconds, for the built-in input `time`.
        #[arg(long, default_value_t = 0.0)]
        time: f32,
        #[command(flatten)]
        scene: SceneOptions,
        /// Write the error as an image (PNG).
        #[arg(long, value_name = "OUT.png")]
        heatmap: Option<PathBuf>,
        /// Print JSON.
        #[arg(long)]
        json: bool,
    },
    /// Bake an entry point (or a material's channel) into a texture file: a
    /// mip chain, uncompressed or BC1-BC7, as DDS, KTX2, PNG or EXR.
    Bake {
        /// Source file (`.ptn`).
        file: PathBuf,
        /// The entry point; default: the only one (or the material).
        #[arg(long)]
        entry: Option<String>,
        /// Bake this channel of a material: base_color, roughness, normal, ...
        #[arg(long)]
        channel: Option<String>,
        /// N, WxH, or WxHxD for a volume.
        #[arg(long, default_value = "512")]
        size: String,
        /// Build and store the full mip chain (in linear light).
        #[arg(long)]
        mips: bool,
        /// rgba8, rgba8-srgb, rgba16f, rgba32f, bc1, bc1-srgb, bc3, bc3-srgb, bc4, bc5, bc6h, bc7, bc7-srgb;
        /// default: from the output and the content (colour bc7-srgb, one channel bc4, normals bc5).
        #[arg(long)]
        format: Option<String>,
        /// Store colour as YCoCg in BC3, luma in alpha (decode with `tex::decode_ycocg`).
        #[arg(long)]
        ycocg: bool,
        /// Alpha-tested content: every mip level keeps level 0's coverage at alpha 0.5.
        #[arg(long)]
        cutout: bool,
        /// Print PSNR, size and bits per texel of every level.
        #[arg(long)]
        report: bool,
        /// Where to render.
        #[arg(long, value_enum, default_value_t = RenderBackend::Cpu)]
        backend: RenderBackend,
        /// Set a parameter: NAME=VALUE (repeatable).
        #[arg(long = "set", value_name = "NAME=VALUE")]
        set: Vec<String>,
        /// Bind an image to a texture parameter: NAME=FILE (repeatable).
        #[arg(long = "bind", value_name = "NAME=FILE")]
        bind: Vec<String>,
        /// Output: .dds or .ktx2 (every level), .png or .exr (level 0, decoded).
        #[arg(short, long)]
        output: PathBuf,
    },
    /// List the GPU adapters wgpu can see, best first.
    Adapters,
    /// Render every example in a directory to `DIR/ref/NAME.png` (256x256; a volume
    /// as a sheet of 16 slices) and write `DIR/README.md` with the thumbnails.
    Gallery {
        /// The directory of `.ptn` examples.
        dir: PathBuf,
        /// Only print the README (no rendering).
        #[arg(long)]
        markdown: bool,
    },
    /// Write the standard library's reference (Markdown) from its doc comments.
    Doc {
        /// Output file; stdout without it.
        #[arg(short, long)]
        output: Option<PathBuf>,
    },
    /// Evaluate an entry point at points, or an expression.
    Eval {
        /// Source file (`.ptn`); not needed with -e.
        file: Option<PathBuf>,
        /// The entry point; default: the only one.
        #[arg(long)]
        entry: Option<String>,
        /// Points: U,V for a texture, U,V,W for a volume (repeatable).
        #[arg(long = "at", value_name = "U,V[,W]")]
        at: Vec<String>,
        /// Set a parameter: NAME=VALUE (repeatable).
        #[arg(long = "set", value_name = "NAME=VALUE")]
        set: Vec<String>,
        /// Bind an image to a texture parameter: NAME=FILE (repeatable).
        #[arg(long = "bind", value_name = "NAME=FILE")]
        bind: Vec<String>,
        /// Evaluate this expression, with the standard library in scope.
        #[arg(short = 'e', long = "expr")]
        expr: Option<String>,
        /// Print JSON.
        #[arg(long)]
        json: bool,
    },
}

#[derive(Clone, Copy, ValueEnum, PartialEq, Eq, Debug)]
enum RenderBackend {
    /// The CPU interpreter, the reference.
    Cpu,
    /// The GPU through wgpu.
    Gpu,
    /// The GPU when an adapter exists, else the CPU.
    Auto,
}

#[derive(Clone, Copy, ValueEnum, PartialEq, Eq, Debug)]
enum ImageFormat {
    /// 8-bit PNG; colour output is sRGB-encoded.
    Png,
    /// 16-bit PNG; colour output is sRGB-encoded.
    Png16,
    /// OpenEXR, 32-bit float, linear: values are written as computed, unclamped.
    Exr,
    /// KTX2 texture, 32-bit float RGBA, linear; a volume is a 3D texture.
    Ktx2,
    /// Bare little-endian f32 RGBA texels, x fastest, then y, then z.
    Raw,
}

#[derive(Clone, Copy, ValueEnum, PartialEq, Eq, Debug)]
enum CompileEmit {
    /// WGSL text.
    Wgsl,
    /// SPIR-V binary (needs -o).
    Spirv,
    /// GLSL 4.50 core, fragment stage of one entry point.
    Glsl,
    /// Metal Shading Language.
    Msl,
    /// HLSL (shader model 5.1).
    Hlsl,
    /// The naga IR, debug-printed.
    Naga,
    /// JSON: entry points, parameter block layout, textures and bindings.
    Reflect,
}

#[derive(Clone, Copy, ValueEnum, PartialEq, Eq)]
enum Format {
    Text,
    Json,
}

#[derive(Clone, Copy, ValueEnum, PartialEq, Eq)]
enum Emit {
    /// The typed IR, as text.
    Tir,
}

#[derive(Clone, Copy, ValueEnum, PartialEq, Eq)]
enum ColorChoice {
    Auto,
    Always,
    Never,
}

/// Finds user modules next to the file that imports them: `use foo;` reads `foo.ptn`.
struct FileLoader {
    dir: PathBuf,
}

impl ModuleLoader for FileLoader {
    fn load(&mut self, name: &str) -> Result<Option<(String, String)>, String> {
        let path = self.dir.join(format!("{name}.ptn"));
        if !path.exists() {
            return Ok(None);
        }
        match read_source(&path) {
            Ok(text) => Ok(Some((path.display().to_string(), text))),
            Err(e) => Err(e),
        }
    }
}

/// Reads a source file: UTF-8, at most `MAX_SOURCE_LEN` bytes.
fn read_source(path: &Path) -> Result<String, String> {
    let file = std::fs::File::open(path).map_err(|e| format!("cannot read {}: {e}", path.display()))?;
    let mut bytes = Vec::new();
    file.take(MAX_SOURCE_LEN as u64 + 1)
        .read_to_end(&mut bytes)
        .map_err(|e| format!("cannot read {}: {e}", path.display()))?;
    if bytes.len() > MAX_SOURCE_LEN {
        return Err(format!("{} is larger than the limit of {MAX_SOURCE_LEN} bytes", path.display()));
    }
    String::from_utf8(bytes).map_err(|e| {
        format!("{} is not valid UTF-8 (first bad byte at offset {})", path.display(), e.utf8_error().valid_up_to())
    })
}

fn compile_file(path: &Path) -> Result<Compilation, String> {
    let len = std::fs::metadata(path).map_err(|e| format!("cannot read {}: {e}", path.display()))?.len();
    if path.is_dir() {
        return Err(format!("{} is a directory, not a source file", path.display()));
    }
    if len > MAX_SOURCE_LEN as u64 {
        return Ok(Compilation::source_too_large(&path.display().to_string(), len));
    }
    let text = read_source(path)?;
    let dir = path.parent().map(Path::to_path_buf).unwrap_or_default();
    let mut loader = FileLoader { dir };
    Ok(patina_compiler::check(&path.display().to_string(), &text, &mut loader))
}

fn check(files: &[PathBuf], format: Format, emit: Option<Emit>, color: ColorChoice) -> ExitCode {
    use patina_compiler::diagnostic::Severity;
    let mut any_error = false;
    let mut io_failed = false;
    let mut json_items: Vec<serde_json::Value> = Vec::new();
    for path in files {
        let compilation = match compile_file(path) {
            Ok(c) => c,
            Err(msg) => {
                // Report the other files too, then exit 2.
                say_err!("error: {msg}");
                io_failed = true;
                continue;
            }
        };
        any_error |= compilation.has_errors();
        match format {
            Format::Json => {
                let text = diagnostic::render_json(&compilation.sources, &compilation.diagnostics);
                if let Ok(serde_json::Value::Array(items)) = serde_json::from_str::<serde_json::Value>(&text) {
                    json_items.extend(items);
                }
            }
            Format::Text => {
                use patina_compiler::diagnostic::termcolor;
                let choice = match color {
                    ColorChoice::Always => termcolor::ColorChoice::Always,
                    ColorChoice::Never => termcolor::ColorChoice::Never,
                    ColorChoice::Auto if std::io::IsTerminal::is_terminal(&std::io::stderr()) => {
                        termcolor::ColorChoice::Auto
                    }
                    ColorChoice::Auto => termcolor::ColorChoice::Never,
                };
                let mut stderr = termcolor::StandardStream::stderr(choice);
                // A closed stderr is not worth failing over: the exit code still tells.
                let _ = diagnostic::emit(&mut stderr, &compilation.sources, &compilation.diagnostics);
                let errors = compilation.diagnostics.iter().filter(|d| d.severity() == Severity::Error).count();
                let warnings = compilation.diagnostics.len() - errors;
                if errors > 0 {
                    say_err!("{}: {errors} error(s), {warnings} warning(s)", path.display());
                } else if emit == Some(Emit::Tir) {
                    say_out!("{}", patina_compiler::print::module_to_string(&compilation.module, Some("main")));
                }
            }
        }
    }
    if format == Format::Json {
        say_out!("{}\n", serde_json::Value::Array(json_items));
    }
    if io_failed {
        ExitCode::from(2)
    } else if any_error {
        ExitCode::from(1)
    } else {
        ExitCode::SUCCESS
    }
}

fn print_diagnostics(c: &Compilation, diags: &[patina_compiler::Diagnostic], color: ColorChoice) {
    use patina_compiler::diagnostic::termcolor;
    let choice = match color {
        ColorChoice::Always => termcolor::ColorChoice::Always,
        ColorChoice::Never => termcolor::ColorChoice::Never,
        ColorChoice::Auto if std::io::IsTerminal::is_terminal(&std::io::stderr()) => termcolor::ColorChoice::Auto,
        ColorChoice::Auto => termcolor::ColorChoice::Never,
    };
    let mut stderr = termcolor::StandardStream::stderr(choice);
    let _ = diagnostic::emit(&mut stderr, &c.sources, diags);
}

fn compile(path: &Path, entry: Option<&str>, emit: CompileEmit, output: Option<&Path>, color: ColorChoice) -> ExitCode {
    use patina_compiler::back::{self, Output, Target};
    let compilation = match compile_file(path) {
        Ok(c) => c,
        Err(msg) => {
            say_err!("error: {msg}");
            return ExitCode::from(2);
        }
    };
    print_diagnostics(&compilation, &compilation.diagnostics, color);
    if compilation.has_errors() {
        return ExitCode::from(1);
    }
    let entries = match back::select_entries(&compilation.module, entry) {
        Ok(e) => e,
        Err(msg) => {
            say_err!("error: {msg}");
            return ExitCode::from(2);
        }
    };
    let root = patina_compiler::span::FileId(0);
    let built = match back::build(&compilation.module, &entries, root) {
        Ok(b) => b,
        Err(d) => {
            print_diagnostics(&compilation, &[d], color);
            return ExitCode::from(1);
        }
    };
    if emit == CompileEmit::Glsl && entry.is_none() && entries.len() > 1 {
        say_err!("error: GLSL holds one entry point per file; choose one with --entry");
        return ExitCode::from(2);
    }
    let target = match emit {
        CompileEmit::Wgsl => Some(Target::Wgsl),
        CompileEmit::Spirv => Some(Target::Spirv),
        CompileEmit::Glsl => Some(Target::Glsl),
        CompileEmit::Msl => Some(Target::Msl),
        CompileEmit::Hlsl => Some(Target::Hlsl),
        CompileEmit::Naga | CompileEmit::Reflect => None,
    };
    let out = match target {
        Some(t) => match back::write(&built, t, entry, root) {
            Ok(o) => o,
            Err(d) => {
                print_diagnostics(&compilation, &[d], color);
                return ExitCode::from(1);
            }
        },
        None if emit == CompileEmit::Naga => Output::Text(format!("{:#?}\n", built.module)),
        None => Output::Text(format!(
            "{}\n",
            serde_json::to_string_pretty(&back::reflect::reflect(&compilation.module, &built)).unwrap_or_default()
        )),
    };
    let bytes: Vec<u8> = match out {
        Output::Text(t) => t.into_bytes(),
        Output::Binary(words) => {
            if output.is_none() {
                say_err!("error: SPIR-V is binary; write it to a file with -o FILE");
                return ExitCode::from(2);
            }
            words.iter().flat_map(|w| w.to_le_bytes()).collect()
        }
    };
    match output {
        Some(p) => {
            if let Err(e) = std::fs::write(p, &bytes) {
                say_err!("error: cannot write {}: {e}", p.display());
                return ExitCode::from(2);
            }
        }
        None => {
            use std::io::Write;
            if std::io::stdout().write_all(&bytes).is_err() {
                return ExitCode::from(2);
            }
        }
    }
    ExitCode::SUCCESS
}

/// Checks a file and picks one entry point, printing diagnostics on failure.
fn load_entry(path: &Path, entry: Option<&str>) -> Result<(Compilation, usize), ExitCode> {
    let compilation = match compile_file(path) {
        Ok(c) => c,
        Err(msg) => {
            say_err!("error: {msg}");
            return Err(ExitCode::from(2));
        }
    };
    print_diagnostics(&compilation, &compilation.diagnostics, ColorChoice::Auto);
    if compilation.has_errors() {
        return Err(ExitCode::from(1));
    }
    let eps = &compilation.module.entry_points;
    let index = match entry {
        Some(name) => eps.iter().position(|e| e.name == name),
        None if eps.len() == 1 => Some(0),
        // A material with the entry points that filter its lights.
        None if eps.iter().filter(|e| e.kind == patina_compiler::ast::EntryKind::Material).count() == 1 => {
            eps.iter().position(|e| e.kind == patina_compiler::ast::EntryKind::Material)
        }
        None => None,
    };
    match index {
        Some(i) => Ok((compilation, i)),
        None => {
            let names: Vec<&str> = eps.iter().map(|e| e.name.as_str()).collect();
            match entry {
                Some(name) => say_err!("error: no entry point `{name}`; the file has: {}", names.join(", ")),
                None if names.is_empty() => say_err!("error: the file has no `texture` or `volume` entry point"),
                None => {
                    say_err!("error: the file has several entry points ({}); choose one with --entry", names.join(", "))
                }
            }
            Err(ExitCode::from(2))
        }
    }
}

/// Wraps a material in the scene or channel bake its source's `// scene:`
/// lines and the command line ask for; other entry points stay as they are.
fn apply_scene(
    compilation: &mut Compilation,
    index: &mut usize,
    args: &SceneOptions,
    (width, height): (u32, u32),
) -> Result<(), String> {
    use patina_runtime::scene::prepare;
    let source = compilation.sources.get(patina_compiler::span::FileId(0)).map(|s| s.text.as_str()).unwrap_or("");
    let given = args;
    let is_material = compilation.module.entry_points[*index].kind == patina_compiler::ast::EntryKind::Material;
    // Declared options belong to the file's material; given ones are checked whatever the entry.
    let options = if is_material { SceneOptions::declared(source).overridden_by(given) } else { given.clone() };
    let lit = options.channel.is_none() && options.scene.as_deref().is_some_and(|s| s != "flat");
    if given.has_scene_details() && !lit {
        return Err("--camera, --light, --ambient and --background need a --scene".into());
    }
    if let Some((module, i)) = prepare(&compilation.module, *index, &options, width, height)? {
        compilation.module = module;
        *index = i;
    }
    Ok(())
}

/// Loads the images for the texture parameters of entry point `entry`: those
/// the source's `// bind: NAME=PATH` lines name (relative to the source file),
/// replaced by `--bind NAME=FILE`, each decoded in the colour space its
/// parameter declares.
fn parse_binds(
    compilation: &patina_compiler::Compilation,
    source_path: &Path,
    entry: usize,
    binds: &[String],
) -> Result<Vec<(usize, std::sync::Arc<patina_runtime::texture::Texture>)>, String> {
    let module = &compilation.module;
    let ep = &module.entry_points[entry];
    let source = compilation.sources.get(patina_compiler::span::FileId(0)).map(|s| s.text.clone()).unwrap_or_default();
    let dir = source_path.parent().unwrap_or(Path::new("."));
    let named: Vec<&str> = binds.iter().filter_map(|b| b.split_once('=')).map(|(n, _)| n.trim()).collect();
    let mut out = patina_runtime::render::bind_declared(module, entry, &source, dir, false, &named)?;
    for b in binds {
        let Some((name, file)) = b.split_once('=') else {
            return Err(format!("--bind takes NAME=FILE, got `{b}`"));
        };
        let Some(i) = ep.params.iter().position(|p| p.name == name.trim()) else {
            let names: Vec<&str> = ep
                .params
                .iter()
                .filter(|p| matches!(module.ty(p.ty), patina_compiler::tir::Type::Texture(_)))
                .map(|p| p.name.as_str())
                .collect();
            return Err(format!(
                "--bind: `{}` has no texture parameter `{name}` (its texture parameters: {})",
                ep.name,
                if names.is_empty() { "none".to_string() } else { names.join(", ") }
            ));
        };
        let p = &ep.params[i];
        if !matches!(module.ty(p.ty), patina_compiler::tir::Type::Texture(_)) {
            return Err(format!("--bind: parameter `{name}` is not a texture; give its value with --set"));
        }
        let t = patina_runtime::texture::Texture::load(Path::new(file), p.color_space)
            .map_err(|e| format!("--bind {name}: {e}"))?;
        out.retain(|(k, _)| *k != i);
        out.push((i, std::sync::Arc::new(t)));
    }
    Ok(out)
}

/// Parses `--set NAME=VALUE` against the entry point's parameters.
fn parse_sets(
    module: &patina_compiler::tir::Module,
    entry: usize,
    sets: &[String],
) -> Result<Vec<(usize, patina_compiler::tir::ConstValue)>, String> {
    let mut out = Vec::new();
    for s in sets {
        let Some((name, value)) = s.split_once('=') else {
            return Err(format!("--set takes NAME=VALUE, got `{s}`"));
        };
        let v = patina_runtime::render::param_value(module, entry, name, value).map_err(|e| format!("--set {e}"))?;
        out.push(v);
    }
    Ok(out)
}

fn parse_size(text: &str, volume: bool) -> Result<(u32, u32, u32), String> {
    let parts: Vec<&str> = text.split('x').collect();
    let num = |t: &str| t.trim().parse::<u32>().map_err(|_| format!("`{text}` is not a size: write N, WxH or WxHxD"));
    let (w, h, d) = match parts.as_slice() {
        [n] => {
            let n = num(n)?;
            (n, n, if volume { n } else { 1 })
        }
        [w, h] => (num(w)?, num(h)?, if volume { num(h)? } else { 1 }),
        [w, h, d] => (num(w)?, num(h)?, num(d)?),
        _ => return Err(format!("`{text}` is not a size: write N, WxH or WxHxD")),
    };
    if !volume && d != 1 {
        return Err("a texture has no depth; give WxH".into());
    }
    let max = patina_runtime::render::MAX_SIDE;
    if [w, h, d].iter().any(|&v| v == 0 || v > max) {
        return Err(format!("each side must be between 1 and {max} pixels, got {text}"));
    }
    Ok((w, h, d))
}

/// Opens the GPU a backend choice asks for: `None` means the CPU. `auto` falls
/// back to the CPU with a note; `gpu` without an adapter is an error (exit 2).
fn open_gpu(backend: RenderBackend, verbose: bool) -> Result<Option<patina_runtime::gpu::Gpu>, ExitCode> {
    let gpu = match backend {
        RenderBackend::Cpu => return Ok(None),
        RenderBackend::Gpu => match patina_runtime::gpu::Gpu::new() {
            Ok(g) => g,
            Err(e) => {
                say_err!("error: {e}");
                return Err(ExitCode::from(2));
            }
        },
        RenderBackend::Auto => match patina_runtime::gpu::Gpu::new() {
            Ok(g) => g,
            Err(e) => {
                say_err!("note: rendering on the CPU: {e}");
                return Ok(None);
            }
        },
    };
    if verbose {
        if let Some(i) = gpu.adapter_info() {
            say_err!("using GPU adapter {} ({:?}, {:?}, driver {})", i.name, i.device_type, i.backend, i.driver_info);
        }
    }
    Ok(Some(gpu))
}

fn render_gpu(
    gpu: &patina_runtime::gpu::Gpu,
    module: &patina_compiler::tir::Module,
    request: &patina_runtime::render::Request,
    verbose: bool,
) -> Result<patina_runtime::render::Image, String> {
    let pipeline = patina_runtime::gpu::pipeline(gpu, module, request.entry)?;
    if verbose {
        say_err!("pipeline created in {:.1} ms", pipeline.creation_seconds * 1e3);
    }
    patina_runtime::gpu::render(gpu, module, &pipeline, request).map(|(image, t)| {
        if verbose {
            say_err!("{} submissions, longest {:.1} ms", t.submissions, t.longest_submission * 1e3);
        }
        image
    })
}

/// Renders `request` where `backend` says: the image and whether the GPU made
/// it. An error has been printed; its exit code is returned (2 when no GPU
/// opens for `--backend gpu`, 1 when the render fails).
fn render_on(
    backend: RenderBackend,
    verbose: bool,
    module: &patina_compiler::tir::Module,
    request: &patina_runtime::render::Request,
) -> Result<(patina_runtime::render::Image, bool), ExitCode> {
    let gpu = open_gpu(backend, verbose)?;
    let result = match &gpu {
        Some(gpu) => render_gpu(gpu, module, request, verbose),
        None => render_cpu_progress(module, request),
    };
    result.map(|image| (image, gpu.is_some())).map_err(|e| {
        say_err!("error: {e}");
        ExitCode::from(1)
    })
}

/// Renders on the CPU with a progress line on a terminal, once a render has taken more than half a second.
fn render_cpu_progress(
    module: &patina_compiler::tir::Module,
    request: &patina_runtime::render::Request,
) -> Result<patina_runtime::render::Image, String> {
    let started = std::time::Instant::now();
    let show = std::io::IsTerminal::is_terminal(&std::io::stderr());
    let last = std::sync::Mutex::new(std::time::Instant::now());
    let progress = |done: usize, total: usize| {
        if !show || started.elapsed().as_millis() < 500 {
            return;
        }
        if let Ok(mut t) = last.lock() {
            if t.elapsed().as_millis() >= 100 || done == total {
                *t = std::time::Instant::now();
                let _ = write!(std::io::stderr(), "\rrendering {:3}%", done * 100 / total.max(1));
            }
        }
    };
    let result = patina_runtime::render::render_cpu_with_progress(module, request, &progress);
    if show && started.elapsed().as_millis() >= 500 {
        say_err!("");
    }
    result
}

#[allow(clippy::too_many_arguments)]
fn render(
    path: &Path,
    entry: Option<&str>,
    size: &str,
    backend: RenderBackend,
    (sets, binds, scene): (&[String], &[String], &SceneOptions),
    time: f32,
    format: Option<ImageFormat>,
    output: &Path,
    verbose: bool,
) -> ExitCode {
    let (mut compilation, mut index) = match load_entry(path, entry) {
        Ok(x) => x,
        Err(code) => return code,
    };
    let volume = compilation.module.entry_points[index].kind == patina_compiler::ast::EntryKind::Volume;
    let (width, height, depth) = match parse_size(size, volume) {
        Ok(s) => s,
        Err(e) => {
            say_err!("error: {e}");
            return ExitCode::from(2);
        }
    };
    if let Err(e) = apply_scene(&mut compilation, &mut index, scene, (width, height)) {
        say_err!("error: {e}");
        return ExitCode::from(2);
    }
    let module = &compilation.module;
    let overrides = match parse_sets(module, index, sets) {
        Ok(o) => o,
        Err(e) => {
            say_err!("error: {e}");
            return ExitCode::from(2);
        }
    };
    let format = match format {
        Some(f) => f,
        None => match output.extension().and_then(|e| e.to_str()) {
            Some("png") => ImageFormat::Png,
            Some("exr") => ImageFormat::Exr,
            Some("ktx2") => ImageFormat::Ktx2,
            Some("raw") => ImageFormat::Raw,
            _ => {
                say_err!(
                    "error: cannot tell the image format from {}; use a .png, .exr, .ktx2 or .raw name, or --format",
                    output.display()
                );
                return ExitCode::from(2);
            }
        },
    };
    let textures = match parse_binds(&compilation, path, index, binds) {
        Ok(t) => t,
        Err(e) => {
            say_err!("error: {e}");
            return ExitCode::from(2);
        }
    };
    let request = patina_runtime::render::Request {
        depth,
        time,
        overrides,
        textures,
        ..patina_runtime::render::Request::new(index, width, height)
    };
    let started = std::time::Instant::now();
    let (image, on_gpu) = match render_on(backend, verbose, module, &request) {
        Ok(x) => x,
        Err(code) => return code,
    };
    if verbose {
        let on = if on_gpu { "the GPU" } else { "the CPU" };
        say_err!("rendered {width}x{height}x{depth} on {on} in {:.1} ms", started.elapsed().as_secs_f64() * 1e3);
    }
    write_image(&image, output, format)
}

/// The options of `patina bake` beyond those it shares with `render`.
struct BakeArgs {
    channel: Option<String>,
    mips: bool,
    format: Option<String>,
    ycocg: bool,
    cutout: bool,
    report: bool,
    backend: RenderBackend,
}

fn bake(
    path: &Path,
    entry: Option<&str>,
    size: &str,
    (sets, binds): (&[String], &[String]),
    args: &BakeArgs,
    output: &Path,
) -> ExitCode {
    use patina_runtime::bake::{Format, Options};
    let (mut compilation, mut index) = match load_entry(path, entry) {
        Ok(x) => x,
        Err(code) => return code,
    };
    let volume = compilation.module.entry_points[index].kind == patina_compiler::ast::EntryKind::Volume;
    let ext = output.extension().and_then(|e| e.to_str()).unwrap_or("").to_ascii_lowercase();
    let result = (|| -> Result<(patina_runtime::render::Request, Format), String> {
        if !["dds", "ktx2", "png", "exr"].contains(&ext.as_str()) {
            return Err(format!("cannot tell the file type from {}; use .dds, .ktx2, .png or .exr", output.display()));
        }
        let (w, h, d) = parse_size(size, volume)?;
        // Refused before rendering: a texture holds at most this many texels.
        let texels = u64::from(w) * u64::from(h) * u64::from(d);
        if texels > patina_runtime::texture::MAX_TEXELS {
            return Err(format!(
                "{w}x{h}x{d} is {texels} texels; a baked texture holds at most {} (8192 x 8192)",
                patina_runtime::texture::MAX_TEXELS
            ));
        }
        // Only the channel: a bake is flat, whatever scene the source declares.
        let scene =
            SceneOptions { channel: args.channel.clone(), scene: Some("flat".into()), ..SceneOptions::default() };
        apply_scene(&mut compilation, &mut index, &scene, (w, h))?;
        // Only the command line's channel counts: a bake ignores a source's declared preview.
        let normal_map = args.channel.as_deref() == Some("normal");
        let module = &compilation.module;
        let ep = &module.entry_points[index];
        let format = match &args.format {
            Some(f) => Format::from_name(f)?,
            None if args.ycocg => Format::Bc3,
            None => match ext.as_str() {
                "exr" => Format::Rgba32f,
                "png" if ep.output_is_color => Format::Rgba8Srgb,
                "png" => Format::Rgba8,
                _ if normal_map => Format::Bc5,
                _ if patina_runtime::interp::words(module, ep.output) == 1 => Format::Bc4,
                _ if ep.output_is_color => Format::Bc7Srgb,
                _ => Format::Bc7,
            },
        };
        if ext == "png" && !matches!(format, Format::Rgba8 | Format::Rgba8Srgb) && format.block().is_none() {
            return Err(format!("a PNG holds 8-bit texels, not {}", format.name()));
        }
        let overrides = parse_sets(module, index, sets)?;
        let textures = parse_binds(&compilation, path, index, binds)?;
        let request = patina_runtime::render::Request {
            depth: d,
            overrides,
            textures,
            ..patina_runtime::render::Request::new(index, w, h)
        };
        Ok((request, format))
    })();
    let (request, format) = match result {
        Ok(x) => x,
        Err(e) => {
            say_err!("error: {e}");
            return ExitCode::from(2);
        }
    };
    let (image, _) = match render_on(args.backend, false, &compilation.module, &request) {
        Ok(x) => x,
        Err(code) => return code,
    };
    let show = std::io::IsTerminal::is_terminal(&std::io::stderr());
    let progress = |done: usize, total: usize| {
        if show {
            let _ = write!(std::io::stderr(), "\rencoding level {done}/{total}");
            if done == total {
                say_err!("");
            }
        }
    };
    let options = Options { format, mips: args.mips, ycocg: args.ycocg, cutout: args.cutout };
    let baked = match patina_runtime::bake::bake(&image, &options, &progress) {
        Ok(b) => b,
        Err(e) => {
            say_err!("error: {e}");
            return ExitCode::from(2);
        }
    };
    if args.report {
        match patina_runtime::bake::report(&baked) {
            Ok(rows) => {
                let mut out = std::io::stdout().lock();
                let what = if args.ycocg { "YCoCg in bc3, PSNR of the RGB it decodes to" } else { format.name() };
                let _ = writeln!(out, "level  size            bytes  bits/texel  PSNR dB    SSIM  ({what})");
                for r in rows {
                    let size = if r.depth > 1 {
                        format!("{}x{}x{}", r.width, r.height, r.depth)
                    } else {
                        format!("{}x{}", r.width, r.height)
                    };
                    let psnr = if r.psnr.is_finite() { format!("{:.2}", r.psnr) } else { "exact".into() };
                    let ssim = r.ssim.map_or("-".to_string(), |s| format!("{s:.4}"));
                    let _ = writeln!(
                        out,
                        "{:>5}  {size:<12} {:>8}  {:>10.2}  {psnr:>7}  {ssim:>6}",
                        r.level, r.bytes, r.bits_per_texel
                    );
                }
            }
            Err(e) => {
                say_err!("error: {e}");
                return ExitCode::from(1);
            }
        }
    }
    let bytes = match ext.as_str() {
        "dds" => patina_runtime::bake::to_dds(&baked),
        "ktx2" => patina_runtime::bake::to_ktx2(&baked),
        _ => {
            // Level 0 as a texture bound from the baked file would read it.
            let pixels = match patina_runtime::bake::level0_linear(&baked) {
                Ok(p) => p,
                Err(e) => {
                    say_err!("error: {e}");
                    return ExitCode::from(1);
                }
            };
            let img = patina_runtime::render::Image { pixels, ..image };
            let f = if ext == "png" { ImageFormat::Png } else { ImageFormat::Exr };
            return write_image(&img, output, f);
        }
    };
    match bytes.and_then(|b| std::fs::write(output, b).map_err(|e| format!("cannot write {}: {e}", output.display()))) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            say_err!("error: {e}");
            ExitCode::from(2)
        }
    }
}

/// Writes an image: a volume as a grid of slices, row by row from the top-left.
fn write_image(image: &patina_runtime::render::Image, output: &Path, format: ImageFormat) -> ExitCode {
    use patina_runtime::render::FileFormat;
    let f = match format {
        ImageFormat::Png => FileFormat::Png,
        ImageFormat::Png16 => FileFormat::Png16,
        ImageFormat::Exr => FileFormat::Exr,
        ImageFormat::Ktx2 => FileFormat::Ktx2,
        ImageFormat::Raw => FileFormat::Raw,
    };
    match image.save(output, f) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            say_err!("error: {e}");
            ExitCode::from(2)
        }
    }
}

/// The examples of a directory, sorted by file name.
fn example_files(dir: &Path) -> Result<Vec<PathBuf>, String> {
    let mut files: Vec<PathBuf> = std::fs::read_dir(dir)
        .map_err(|e| format!("cannot read {}: {e}", dir.display()))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "ptn"))
        .collect();
    files.sort();
    Ok(files)
}

/// The gallery's README: one row per example with its thumbnail, what it shows and its source.
fn gallery_markdown(files: &[(PathBuf, String)]) -> String {
    let mut out = String::from(
        "# The Patina gallery

Every program here is checked, compiled to WGSL and SPIR-V, rendered on the CPU and the GPU \
         (which must agree) and compared with its reference image in `ref/` by the test suite. This page is \
         generated by `patina gallery examples`.\n\n| | example | what it shows |\n| --- | --- | --- |\n",
    );
    for (path, source) in files {
        let name = path.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default();
        let about: Vec<&str> = source
            .lines()
            .take_while(|l| l.trim_start().starts_with("///"))
            .map(|l| l.trim_start().trim_start_matches("///").trim())
            .collect();
        out.push_str(&format!(
            "| ![{name}](ref/{name}.png) | [`{name}.ptn`]({name}.ptn) | {} |\n",
            about.join(" ").replace('|', "\\|")
        ));
    }
    out
}

fn gallery(dir: &Path, markdown_only: bool) -> ExitCode {
    let files = match example_files(dir) {
        Ok(f) => f,
        Err(e) => {
            say_err!("error: {e}");
            return ExitCode::from(2);
        }
    };
    let mut sources = Vec::new();
    for path in &files {
        let (compilation, entry) = match load_entry(path, None) {
            Ok(x) => x,
            Err(code) => return code,
        };
        let source =
            compilation.sources.get(patina_compiler::span::FileId(0)).map(|s| s.text.clone()).unwrap_or_default();
        if !markdown_only {
            // A material is shown in the scene its `// scene:` lines declare.
            let prepared = match patina_runtime::scene::prepare_declared(&compilation.module, entry, &source, 256, 256)
            {
                Ok(p) => p,
                Err(e) => {
                    say_err!("error: {}: {e}", path.display());
                    return ExitCode::from(2);
                }
            };
            let (module, entry) = match &prepared {
                Some((m, i)) => (m, *i),
                None => (&compilation.module, entry),
            };
            let volume = module.entry_points[entry].kind == patina_compiler::ast::EntryKind::Volume;
            // Examples that read images name them with `// bind:` lines.
            let textures = match patina_runtime::render::bind_declared(module, entry, &source, dir, false, &[]) {
                Ok(t) => t,
                Err(e) => {
                    say_err!("error: {}: {e}", path.display());
                    return ExitCode::from(2);
                }
            };
            let r = if volume {
                patina_runtime::render::Request {
                    depth: 16,
                    textures,
                    ..patina_runtime::render::Request::new(entry, 64, 64)
                }
            } else {
                patina_runtime::render::Request { textures, ..patina_runtime::render::Request::new(entry, 256, 256) }
            };
            let image = match render_cpu_progress(module, &r) {
                Ok(i) => i,
                Err(e) => {
                    say_err!("error: {}: {e}", path.display());
                    return ExitCode::from(1);
                }
            };
            let name = path.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default();
            let refs = dir.join("ref");
            if let Err(e) = std::fs::create_dir_all(&refs) {
                say_err!("error: cannot create {}: {e}", refs.display());
                return ExitCode::from(2);
            }
            let code = write_image(&image, &refs.join(format!("{name}.png")), ImageFormat::Png);
            if code != ExitCode::SUCCESS {
                return code;
            }
        }
        sources.push((path.clone(), source));
    }
    let text = gallery_markdown(&sources);
    if markdown_only {
        say_out!("{text}");
        return ExitCode::SUCCESS;
    }
    match std::fs::write(dir.join("README.md"), text) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            say_err!("error: cannot write the README: {e}");
            ExitCode::from(2)
        }
    }
}

/// The standard library reference, as `docs/STDLIB.md` holds it.
pub fn stdlib_reference() -> String {
    patina_compiler::doc::markdown(
        "The Patina standard library",
        "Modules written in Patina itself (`stdlib/*.ptn`), embedded in the compiler. Import them with `use`, for \
         example `use noise::{fbm};`. Every function states its range and sign convention. This file is generated \
         by `patina doc -o docs/STDLIB.md` from the doc comments; a test keeps it current.",
        patina_stdlib::MODULES,
    )
}

fn doc(output: Option<&Path>) -> ExitCode {
    let text = stdlib_reference();
    match output {
        Some(path) => {
            if let Err(e) = std::fs::write(path, text) {
                say_err!("error: cannot write {}: {e}", path.display());
                return ExitCode::from(2);
            }
        }
        None => say_out!("{text}"),
    }
    ExitCode::SUCCESS
}

fn adapters() -> ExitCode {
    let found = patina_runtime::gpu::adapters();
    if found.is_empty() {
        say_err!("no GPU adapter found (on Linux without a GPU, install Mesa's lavapipe: mesa-vulkan-drivers)");
        return ExitCode::from(1);
    }
    for i in found {
        say_out!("{} ({:?}, {:?}): {} {}\n", i.name, i.device_type, i.backend, i.driver, i.driver_info);
    }
    ExitCode::SUCCESS
}

fn diff(
    path: &Path,
    entry: Option<&str>,
    size: &str,
    (sets, binds, scene): (&[String], &[String], &SceneOptions),
    time: f32,
    heatmap: Option<&Path>,
    json: bool,
) -> ExitCode {
    let (mut compilation, mut index) = match load_entry(path, entry) {
        Ok(x) => x,
        Err(code) => return code,
    };
    let source = compilation.sources.get(patina_compiler::span::FileId(0)).map(|s| s.text.clone()).unwrap_or_default();
    let tolerance = match patina_runtime::compare::declared_tolerance(&source) {
        Ok(t) => t,
        Err(e) => {
            say_err!("error: {}: {e}", path.display());
            return ExitCode::from(2);
        }
    };
    let volume = compilation.module.entry_points[index].kind == patina_compiler::ast::EntryKind::Volume;
    let request = match parse_size(size, volume).and_then(|(w, h, d)| {
        apply_scene(&mut compilation, &mut index, scene, (w, h))?;
        let module = &compilation.module;
        let overrides = parse_sets(module, index, sets)?;
        let textures = parse_binds(&compilation, path, index, binds)?;
        Ok(patina_runtime::render::Request {
            depth: d,
            time,
            overrides,
            textures,
            ..patina_runtime::render::Request::new(index, w, h)
        })
    }) {
        Ok(r) => r,
        Err(e) => {
            say_err!("error: {e}");
            return ExitCode::from(2);
        }
    };
    let gpu = match open_gpu(RenderBackend::Gpu, false) {
        Ok(Some(g)) => g,
        Ok(None) | Err(_) => return ExitCode::from(2),
    };
    let module = &compilation.module;
    let (cpu, gpu_image) = match (render_cpu_progress(module, &request), render_gpu(&gpu, module, &request, false)) {
        (Ok(c), Ok(g)) => (c, g),
        (Err(e), _) | (_, Err(e)) => {
            say_err!("error: {e}");
            return ExitCode::from(1);
        }
    };
    let c = patina_runtime::compare::compare(&cpu, &gpu_image);
    let pass = c.passes(&tolerance);
    if json {
        let worst = c.worst.as_ref().map(|w| {
            serde_json::json!({"x": w.x, "y": w.y, "slice": w.slice, "channel": w.channel, "cpu": w.cpu, "gpu": w.gpu})
        });
        let v = serde_json::json!({
            "max_abs_error": c.max_abs,
            "mean_abs_error": c.mean_abs,
            "psnr_db": if c.psnr.is_finite() { serde_json::json!(c.psnr) } else { serde_json::Value::Null },
            "share_8bit_off_by_more_than_one": c.share_8bit_off,
            "nan_mismatches": c.nan_mismatches,
            "worst": worst,
            "tolerance": tolerance.max_abs,
            "tolerance_reason": tolerance.reason,
            "pass": pass,
        });
        say_out!("{}\n", serde_json::to_string_pretty(&v).unwrap_or_default());
    } else {
        let psnr = if c.psnr.is_finite() { format!("{:.1} dB", c.psnr) } else { "infinite (identical)".into() };
        say_out!("max abs error:  {:.3e}\n", c.max_abs);
        say_out!("mean abs error: {:.3e}\n", c.mean_abs);
        say_out!("PSNR:           {psnr}\n");
        say_out!("8-bit pixels off by more than 1/255: {:.4}%\n", c.share_8bit_off * 100.0);
        if c.nan_mismatches > 0 {
            say_out!("NaN on one side only: {} channels\n", c.nan_mismatches);
        }
        if let Some(w) = &c.worst {
            let at = if request.depth > 1 {
                format!("({}, {}, slice {})", w.x, w.y, w.slice)
            } else {
                format!("({}, {})", w.x, w.y)
            };
            say_out!("worst pixel:    {at} channel {}: cpu {} gpu {}\n", w.channel, w.cpu, w.gpu);
        }
        let why = if tolerance.reason.is_empty() { "default".to_string() } else { tolerance.reason.clone() };
        say_out!("tolerance:      {:.1e} ({why}): {}\n", tolerance.max_abs, if pass { "pass" } else { "FAIL" });
    }
    if let Some(out) = heatmap {
        let map = patina_runtime::compare::heatmap(&cpu, &gpu_image, &tolerance);
        let code = write_image(&map, out, ImageFormat::Png);
        if code != ExitCode::SUCCESS {
            return code;
        }
    }
    if pass {
        ExitCode::SUCCESS
    } else {
        ExitCode::from(1)
    }
}

fn eval(
    path: Option<&Path>,
    entry: Option<&str>,
    at: &[String],
    (sets, binds): (&[String], &[String]),
    expr: Option<&str>,
    json: bool,
) -> ExitCode {
    use patina_runtime::interp;
    if let Some(expr) = expr {
        return eval_expression(expr, json);
    }
    let Some(path) = path else {
        say_err!("error: give a FILE to evaluate, or an expression with -e");
        return ExitCode::from(2);
    };
    let (compilation, index) = match load_entry(path, entry) {
        Ok(x) => x,
        Err(code) => return code,
    };
    let module = &compilation.module;
    let overrides = match parse_sets(module, index, sets) {
        Ok(o) => o,
        Err(e) => {
            say_err!("error: {e}");
            return ExitCode::from(2);
        }
    };
    if at.is_empty() {
        say_err!("error: give at least one point with --at U,V (or U,V,W for a volume)");
        return ExitCode::from(2);
    }
    let mut points = Vec::new();
    for a in at {
        let parts: Result<Vec<f32>, _> = a.split(',').map(|p| p.trim().parse::<f32>()).collect();
        match parts.as_deref() {
            Ok([u, v]) => points.push([*u, *v, 0.0]),
            Ok([u, v, w]) => points.push([*u, *v, *w]),
            _ => {
                say_err!("error: `{a}` is not a point: write U,V or U,V,W");
                return ExitCode::from(2);
            }
        }
    }
    let textures = match parse_binds(&compilation, path, index, binds) {
        Ok(t) => t,
        Err(e) => {
            say_err!("error: {e}");
            return ExitCode::from(2);
        }
    };
    let results = match patina_runtime::render::eval_points_with(module, index, &points, &overrides, &textures) {
        Ok(r) => r,
        Err(e) => {
            say_err!("error: {e}");
            return ExitCode::from(1);
        }
    };
    let out_ty = module.entry_points[index].output;
    for (p, r) in points.iter().zip(&results) {
        let mut words = vec![0u32; r.len() * interp::LANES];
        for (k, v) in r.iter().enumerate() {
            words[k * interp::LANES] = v.to_bits();
        }
        if json {
            say_out!("{}\n", serde_json::json!({ "at": p, "value": r }));
        } else {
            say_out!("at({}, {}, {}) = {}\n", p[0], p[1], p[2], interp::format_value(module, out_ty, &words, 0));
        }
    }
    ExitCode::SUCCESS
}

/// `patina eval -e EXPR`.
fn eval_expression(expr: &str, json: bool) -> ExitCode {
    match patina_runtime::render::eval_expression(expr) {
        Ok((ty, text)) => {
            if json {
                say_out!("{}\n", serde_json::json!({ "type": ty, "value": text }));
            } else {
                say_out!("{text}\n");
            }
            ExitCode::SUCCESS
        }
        Err(rendered) => {
            say_err!("{rendered}");
            ExitCode::from(1)
        }
    }
}

fn main() -> ExitCode {
    let cli = match Cli::try_parse() {
        Ok(c) => c,
        Err(e) => {
            let code = if e.use_stderr() { 2 } else { 0 };
            let _ = e.print();
            return ExitCode::from(code);
        }
    };
    match cli.command {
        Command::Check { files, format, emit, color } => check(&files, format, emit, color),
        Command::Compile { file, entry, emit, output, color } => {
            compile(&file, entry.as_deref(), emit, output.as_deref(), color)
        }
        Command::Render { file, entry, size, backend, set, bind, time, format, scene, output, verbose } => {
            render(&file, entry.as_deref(), &size, backend, (&set, &bind, &scene), time, format, &output, verbose)
        }
        Command::Diff { file, entry, size, set, bind, time, scene, heatmap, json } => {
            diff(&file, entry.as_deref(), &size, (&set, &bind, &scene), time, heatmap.as_deref(), json)
        }
        Command::Bake {
            file,
            entry,
            channel,
            size,
            mips,
            format,
            ycocg,
            cutout,
            report,
            backend,
            set,
            bind,
            output,
        } => {
            let options = BakeArgs { channel, mips, format, ycocg, cutout, report, backend };
            bake(&file, entry.as_deref(), &size, (&set, &bind), &options, &output)
        }
        Command::Adapters => adapters(),
        Command::Gallery { dir, markdown } => gallery(&dir, markdown),
        Command::Doc { output } => doc(output.as_deref()),
        Command::Eval { file, entry, at, set, bind, expr, json } => {
            eval(file.as_deref(), entry.as_deref(), &at, (&set, &bind), expr.as_deref(), json)
        }
    }
}
