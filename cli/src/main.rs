//! `patina`: the command-line compiler and renderer.
//!
//! Every command runs on the runtime's public API (`patina_runtime`): this
//! crate holds only what is specific to a command line, the argument
//! structs, the printing and the exit statuses. `docs/CLI.md` is the
//! reference. Exit status: 0 on success; 1 when the program has errors, a
//! render or comparison fails; 2 for usage, input and IO errors and a
//! missing GPU.

mod serve;

use clap::{Parser, Subcommand, ValueEnum};
use patina_runtime::compiler::diagnostic::{self, termcolor, Severity};
use patina_runtime::{
    Backend, BakeFormat, BakeOptions, Baked, Diagnostics, Emit, Emitted, Encoded, Error, FileFormat, Image, Profile,
    Program, Rendered, Request, Runtime, SceneOptions, Timing, Tolerance,
};
use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

/// Writes to stderr, ignoring failures such as a closed pipe.
macro_rules! say_err {
    ($($t:tt)*) => {{
        let _ = writeln!(std::io::stderr(), $($t)*);
    }};
}

/// Writes to stdout, ignoring failures such as a closed pipe.
macro_rules! say_out {
    ($($t:tt)*) => {{
        let _ = write!(std::io::stdout(), $($t)*);
    }};
}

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
        emit: Option<CheckEmit>,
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
        /// With a scene or channel option, compile the material's entry point that shows it
        /// (`<material>_scene` or `<material>_<channel>`), as `render` would draw it.
        #[command(flatten)]
        scene: SceneArgs,
    },
    /// Render an entry point to an image.
    Render {
        /// Source file (`.ptn`).
        file: PathBuf,
        /// The entry point; default: the only one, else the file's only material.
        #[arg(long)]
        entry: Option<String>,
        /// N, WxH, or WxHxD for a volume.
        #[arg(long, default_value = "512")]
        size: String,
        /// Where to run.
        #[arg(long, value_enum, default_value_t = RenderBackend::Cpu)]
        backend: RenderBackend,
        #[command(flatten)]
        inputs: Inputs,
        /// Seconds, for the built-in input `time` (a finite number).
        #[arg(long, default_value_t = 0.0, value_parser = finite)]
        time: f32,
        /// Image format; default: from the output's extension.
        #[arg(long, value_enum)]
        format: Option<ImageFormat>,
        #[command(flatten)]
        scene: SceneArgs,
        /// Output image.
        #[arg(short, long)]
        output: PathBuf,
        /// Say which backend ran.
        #[arg(long)]
        verbose: bool,
        /// Also run the interpreter's sanitizer: report every operation that made a pixel's value
        /// one WGSL leaves indeterminate (a NaN or infinity, sqrt of a negative, ...); exit 1 if any.
        #[arg(long)]
        sanitize: bool,
    },
    /// Render on the GPU (or read an image rendered elsewhere) and judge it
    /// against the interpreter's bounded render: every stable pixel must be
    /// within its bound; unstable and unspecified pixels are counted with
    /// their causes. Exits 1 when a stable pixel is beyond its bound.
    Diff {
        /// Source file (`.ptn`).
        file: PathBuf,
        /// The entry point; default: the only one, else the file's only material.
        #[arg(long)]
        entry: Option<String>,
        /// N, WxH, or WxHxD for a volume.
        #[arg(long, default_value = "256")]
        size: String,
        #[command(flatten)]
        inputs: Inputs,
        /// Seconds, for the built-in input `time` (a finite number).
        #[arg(long, default_value_t = 0.0, value_parser = finite)]
        time: f32,
        #[command(flatten)]
        scene: SceneArgs,
        /// Write the error as an image (PNG): black to yellow up to the bound, white beyond,
        /// blue where unstable, magenta where unspecified.
        #[arg(long, value_name = "OUT.png")]
        heatmap: Option<PathBuf>,
        /// Judge this image instead of a GPU render: OpenEXR, or `.raw` (little-endian f32 RGBA)
        /// of the request's size, rendered by any other host.
        #[arg(long, value_name = "IMAGE")]
        against: Option<PathBuf>,
        /// `practical` (default): measured bounds where WGSL gives none; `strict`: WGSL's bounds only.
        #[arg(long, default_value = "practical", value_parser = ["practical", "strict"])]
        profile: String,
        /// Print JSON.
        #[arg(long)]
        json: bool,
    },
    /// Bake an entry point (or a material's channel) into a texture file: a
    /// mip chain, uncompressed or BC1-BC7, as DDS, KTX2, PNG or EXR.
    Bake {
        /// Source file (`.ptn`).
        file: PathBuf,
        /// The entry point; default: the only one, else the file's only material.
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
        #[command(flatten)]
        inputs: Inputs,
        /// Output: .dds or .ktx2 (every level), .png or .exr (level 0, decoded).
        #[arg(short, long)]
        output: PathBuf,
    },
    /// List the GPU adapters wgpu can see, best first.
    Adapters,
    /// Serve a directory of programs for live editing and checking in the browser.
    Serve {
        /// The directory to serve, or a program in it to open first.
        #[arg(default_value = ".")]
        target: PathBuf,
        /// The port (0 picks a free one; the address is printed).
        #[arg(long, default_value_t = 7878)]
        port: u16,
        /// The address to listen on; without it, 127.0.0.1 only.
        #[arg(long)]
        host: Option<String>,
        /// Open the page in the system's browser.
        #[arg(long)]
        open: bool,
    },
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
        /// The entry point; default: the only one, else the file's only material.
        #[arg(long)]
        entry: Option<String>,
        /// Points: U,V for a texture, U,V,W for a volume (repeatable).
        #[arg(long = "at", value_name = "U,V[,W]")]
        at: Vec<String>,
        #[command(flatten)]
        inputs: Inputs,
        /// Evaluate this expression, with the standard library in scope: `perlin(...)`, `noise::perlin(...)`,
        /// `colors::linear_to_srgb(...)` (every module by name, `color` as `colors`; math, noise and hash also unqualified).
        #[arg(short = 'e', long = "expr", allow_hyphen_values = true)]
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
    /// A directory (-o DIR) with one entry point's WGSL, reflection and prepared textures, for a foreign host.
    Bundle,
}

#[derive(Clone, Copy, ValueEnum, PartialEq, Eq)]
enum Format {
    Text,
    Json,
}

#[derive(Clone, Copy, ValueEnum, PartialEq, Eq)]
enum CheckEmit {
    /// The typed IR, as text.
    Tir,
}

#[derive(Clone, Copy, ValueEnum, PartialEq, Eq)]
enum ColorChoice {
    Auto,
    Always,
    Never,
}

/// A finite number, as `--set` takes them: `nan` and `inf` are refused.
fn finite(text: &str) -> Result<f32, String> {
    text.trim().parse::<f32>().ok().filter(|v| v.is_finite()).ok_or_else(|| format!("`{text}` is not a finite number"))
}

/// Parameter values and images for `render`, `diff`, `bake` and `eval`.
#[derive(clap::Args, Clone, Debug, Default)]
struct Inputs {
    /// Set a parameter: NAME=VALUE (repeatable).
    #[arg(long = "set", value_name = "NAME=VALUE")]
    set: Vec<String>,
    /// Bind an image to a texture parameter: NAME=FILE (repeatable).
    #[arg(long = "bind", value_name = "NAME=FILE")]
    bind: Vec<String>,
    /// A colour for image files that do not exist (#rrggbb in sRGB, or R,G,B[,A] linear), with a
    /// warning; without it a missing file is an error.
    #[arg(long = "missing-texture", value_name = "COLOR")]
    missing_texture: Option<String>,
    /// Build every bound image's mip levels from its level 0, even where the file
    /// carries its own chain (KTX2, DDS, mip-mapped OpenEXR, multi-directory TIFF).
    #[arg(long = "rebuild-mips")]
    rebuild_mips: bool,
}

/// The scene options of `render` and `diff` (see `SceneOptions`).
#[derive(clap::Args, Clone, Debug, Default)]
struct SceneArgs {
    /// Render a material on a shape: sphere, plane, cube, torus, quad (or flat).
    #[arg(long)]
    scene: Option<String>,
    /// The camera: EYE as X,Y,Z, or eye=X,Y,Z:target=X,Y,Z:fov=DEGREES.
    #[arg(long)]
    camera: Option<String>,
    /// A light (repeatable): KIND[:pos=X,Y,Z][:dir=X,Y,Z][:color=R,G,B][:intensity=I][:cone=IN,OUT][:filter=ENTRY],
    /// KIND directional, point or spot.
    #[arg(long = "light", value_name = "KIND:KEY=VALUE...")]
    lights: Vec<String>,
    /// Ambient light, R,G,B.
    #[arg(long)]
    ambient: Option<String>,
    /// Where rays miss the shape, R,G,B.
    #[arg(long)]
    background: Option<String>,
    /// Bake one channel of a material flat: base_color, alpha, metallic, roughness, normal, emission, occlusion, shadow.
    #[arg(long)]
    channel: Option<String>,
}

impl From<SceneArgs> for SceneOptions {
    fn from(a: SceneArgs) -> SceneOptions {
        let SceneArgs { scene, camera, lights, ambient, background, channel } = a;
        SceneOptions { scene, camera, lights, ambient, background, channel }
    }
}

/// Why a command stopped. Its exit status says which kind of failure it was.
#[derive(Debug)]
enum Failure {
    /// A runtime error, printed as it says.
    Runtime(Error),
    /// The command line or an input was refused (exit 2).
    Usage(String),
    /// A runtime error, with what the command line was doing first (`--set `, a file's name).
    In(String, Error),
    /// What went wrong has been printed (diagnostics, a comparison); the exit status.
    Reported(u8),
}

impl From<Error> for Failure {
    fn from(e: Error) -> Failure {
        Failure::Runtime(e)
    }
}

type Outcome = Result<(), Failure>;

/// The code and exit status of a usage error (see `ERROR_CODES`).
const USAGE: &str = "E1008";

/// Prints a failure with its stable code and returns its exit status.
fn report(f: Failure) -> ExitCode {
    match f {
        Failure::Runtime(Error::Compile(d)) => {
            print_diagnostics(&d, ColorChoice::Auto);
            ExitCode::from(1)
        }
        Failure::Runtime(e) => {
            say_err!("error[{}]: {e}", e.code());
            ExitCode::from(e.exit_status())
        }
        Failure::Usage(m) => {
            say_err!("error[{USAGE}]: {m}");
            ExitCode::from(2)
        }
        Failure::In(context, e) => {
            say_err!("error[{}]: {context}{e}", e.code());
            ExitCode::from(e.exit_status())
        }
        Failure::Reported(code) => ExitCode::from(code),
    }
}

fn color_choice(color: ColorChoice) -> termcolor::ColorChoice {
    match color {
        ColorChoice::Always => termcolor::ColorChoice::Always,
        ColorChoice::Never => termcolor::ColorChoice::Never,
        ColorChoice::Auto if std::io::IsTerminal::is_terminal(&std::io::stderr()) => termcolor::ColorChoice::Auto,
        ColorChoice::Auto => termcolor::ColorChoice::Never,
    }
}

fn print_diagnostics(d: &Diagnostics, color: ColorChoice) {
    let mut stderr = termcolor::StandardStream::stderr(color_choice(color));
    // A closed stderr is not worth failing over: the exit code still tells.
    let _ = diagnostic::emit(&mut stderr, &d.sources, &d.list);
}

fn check(files: &[PathBuf], format: Format, emit: Option<CheckEmit>, color: ColorChoice) -> Outcome {
    let mut any_error = false;
    let mut io_failed = false;
    let mut json_items: Vec<serde_json::Value> = Vec::new();
    for path in files {
        let compilation = match patina_runtime::check_file(path) {
            Ok(c) => c,
            Err(e) => {
                // Report the other files too, then exit 2.
                say_err!("error[{}]: {e}", e.code());
                io_failed = true;
                continue;
            }
        };
        any_error |= compilation.has_errors();
        let d = Diagnostics { sources: compilation.sources, list: compilation.diagnostics };
        match format {
            Format::Json => {
                if let Ok(serde_json::Value::Array(items)) = serde_json::from_str::<serde_json::Value>(&d.to_json()) {
                    json_items.extend(items);
                }
            }
            Format::Text => {
                print_diagnostics(&d, color);
                let errors = d.list.iter().filter(|x| x.severity() == Severity::Error).count();
                let warnings = d.list.len() - errors;
                if errors > 0 {
                    say_err!("{}: {errors} error(s), {warnings} warning(s)", path.display());
                } else if emit == Some(CheckEmit::Tir) {
                    let tir = patina_runtime::compiler::print::module_to_string(&compilation.module, Some("main"));
                    say_out!("{tir}");
                }
            }
        }
    }
    if format == Format::Json {
        say_out!("{}\n", serde_json::Value::Array(json_items));
    }
    if io_failed {
        Err(Failure::Reported(2))
    } else if any_error {
        Err(Failure::Reported(1))
    } else {
        Ok(())
    }
}

/// Reads and checks a program, printing its warnings.
fn load(path: &Path, color: ColorChoice) -> Result<Program, Failure> {
    match Program::load(path) {
        Ok(p) => {
            print_diagnostics(&p.warnings(), color);
            Ok(p)
        }
        Err(Error::Compile(d)) => {
            print_diagnostics(&d, color);
            Err(Failure::Reported(1))
        }
        Err(e) => Err(e.into()),
    }
}

/// Reads a program and picks the entry point `--entry` names, or the default one.
fn load_entry(path: &Path, entry: Option<&str>) -> Result<(Program, usize), Failure> {
    let program = load(path, ColorChoice::Auto)?;
    let index = match entry {
        Some(name) => program.entry_index(name),
        None if program.entry_points().is_empty() => {
            Err(Error::Request("the file has no `texture` or `volume` entry point".into()))
        }
        None => program.default_entry(),
    };
    let index = index?;
    Ok((program, index))
}

fn compile(
    path: &Path,
    entry: Option<&str>,
    emit: CompileEmit,
    output: Option<&Path>,
    color: ColorChoice,
    scene: &SceneOptions,
) -> Outcome {
    use patina_runtime::compiler::back::Target;
    let mut program = load(path, color)?;
    // A scene or channel: the entry point that shows the material so, added to the program.
    let shown;
    let entry = if scene.is_flat() && !scene.has_scene_details() {
        entry
    } else {
        let index = match entry {
            Some(name) => program.entry_index(name)?,
            None => program.default_entry()?,
        };
        let prepared = program.prepare(index, scene, 256, 256)?;
        shown = program.entry_points()[prepared].to_string();
        Some(shown.as_str())
    };
    if emit == CompileEmit::Bundle {
        let Some(dir) = output else {
            return Err(Failure::Usage("a bundle is a directory; give it with -o DIR".into()));
        };
        let index = match entry {
            Some(name) => program.entry_index(name)?,
            None => program.default_entry()?,
        };
        // The images the source's `// bind:` lines name, prepared as the runtime prepares them.
        program.bind_declared()?;
        return Ok(program.write_bundle(&program.request_at(index, 1, 1), dir)?);
    }
    let shader = |t| program.emit(Emit::Shader(t), entry);
    let emitted = match emit {
        CompileEmit::Wgsl => shader(Target::Wgsl),
        CompileEmit::Spirv => shader(Target::Spirv),
        CompileEmit::Glsl => shader(Target::Glsl),
        CompileEmit::Msl => shader(Target::Msl),
        CompileEmit::Hlsl => shader(Target::Hlsl),
        CompileEmit::Naga => program.emit(Emit::Naga, entry),
        CompileEmit::Bundle => unreachable!("written above"),
        CompileEmit::Reflect => program
            .reflection_for(entry)
            .map(|r| Emitted::Text(format!("{}\n", serde_json::to_string_pretty(&r).unwrap_or_default()))),
    };
    let bytes: Vec<u8> = match emitted.map_err(|e| match e {
        Error::Compile(d) => {
            print_diagnostics(&d, color);
            Failure::Reported(1)
        }
        e => Failure::Runtime(e),
    })? {
        Emitted::Text(t) => t.into_bytes(),
        Emitted::Spirv(words) => {
            if output.is_none() {
                return Err(Failure::Usage("SPIR-V is binary; write it to a file with -o FILE".into()));
            }
            words.iter().flat_map(|w| w.to_le_bytes()).collect()
        }
    };
    match output {
        Some(p) => write_file(p, &bytes),
        None => std::io::stdout().write_all(&bytes).map_err(|e| Failure::Usage(format!("cannot write: {e}"))),
    }
}

fn write_file(path: &Path, bytes: &[u8]) -> Outcome {
    std::fs::write(path, bytes).map_err(|e| Failure::Usage(format!("cannot write {}: {e}", path.display())))
}

/// Parses `N`, `WxH` or `WxHxD`.
fn parse_size(text: &str, volume: bool) -> Result<(u32, u32, u32), Failure> {
    let bad = || Failure::Usage(format!("`{text}` is not a size: write N, WxH or WxHxD"));
    let parts: Vec<&str> = text.split('x').collect();
    let num = |t: &str| t.trim().parse::<u32>().map_err(|_| bad());
    let (w, h, d) = match parts.as_slice() {
        [n] => {
            let n = num(n)?;
            (n, n, if volume { n } else { 1 })
        }
        [w, h] => (num(w)?, num(h)?, if volume { num(h)? } else { 1 }),
        [w, h, d] => (num(w)?, num(h)?, num(d)?),
        _ => return Err(bad()),
    };
    if !volume && d != 1 {
        return Err(Failure::Usage("a texture has no depth; give WxH".into()));
    }
    let max = patina_runtime::MAX_SIDE;
    if [w, h, d].iter().any(|&v| v == 0 || v > max) {
        return Err(Failure::Usage(format!("each side must be between 1 and {max} pixels, got {text}")));
    }
    Ok((w, h, d))
}

/// What `render`, `diff`, `bake` and `eval` share: the program, the entry
/// point to run (a material prepared in its scene) and its request.
struct Job {
    program: Program,
    request: Request,
}

/// The inputs of a job from the command line.
struct JobArgs<'a> {
    path: &'a Path,
    entry: Option<&'a str>,
    size: &'a str,
    sets: &'a [String],
    binds: &'a [String],
    missing_texture: Option<&'a str>,
    rebuild_mips: bool,
    scene: SceneOptions,
    time: f32,
    /// Show a material in its scene (or channel), as the options and the
    /// source's scene directives say; `eval` runs the entry point as it is.
    show: bool,
}

impl<'a> JobArgs<'a> {
    /// A job with no scene options at time 0, shown as the source declares.
    fn new(path: &'a Path, entry: Option<&'a str>, size: &'a str, inputs: &'a Inputs) -> JobArgs<'a> {
        let (sets, binds) = (&inputs.set[..], &inputs.bind[..]);
        let missing_texture = inputs.missing_texture.as_deref();
        JobArgs {
            path,
            entry,
            size,
            sets,
            binds,
            missing_texture,
            rebuild_mips: inputs.rebuild_mips,
            scene: SceneOptions::default(),
            time: 0.0,
            show: true,
        }
    }
}

/// Loads the program, prepares the entry point (a material in its scene or
/// channel), binds the source's `// bind:` images and then `--bind`, and
/// applies `--set`.
fn job(a: JobArgs<'_>) -> Result<Job, Failure> {
    let (mut program, entry) = load_entry(a.path, a.entry)?;
    let (w, h, d) = parse_size(a.size, program.is_volume(entry))?;
    if let Some(text) = a.missing_texture {
        program.set_missing_texture(Some(parse_color(text)?));
    }
    program.set_rebuild_mips(a.rebuild_mips);
    // Images named with `--bind` replace the declared ones and are not read twice.
    program.bind_declared_except(&bind_names(a.binds))?;
    let entry = if a.show { program.prepare(entry, &a.scene, w, h)? } else { entry };
    let mut request = program.request_at(entry, w, h);
    request.depth = d;
    request.time = a.time;
    for s in a.sets {
        let (name, value) =
            s.split_once('=').ok_or_else(|| Failure::Usage(format!("--set takes NAME=VALUE, got `{s}`")))?;
        program.set_text_for(&mut request, name.trim(), value).map_err(|e| Failure::In("--set ".into(), e))?;
    }
    for b in a.binds {
        let (name, file) =
            b.split_once('=').ok_or_else(|| Failure::Usage(format!("--bind takes NAME=FILE, got `{b}`")))?;
        program.bind_for(&mut request, name.trim(), Path::new(file)).map_err(|e| Failure::In("--bind ".into(), e))?;
    }
    for s in program.substitutions() {
        say_err!("warning: {s}");
    }
    Ok(Job { program, request })
}

/// `--missing-texture`'s colour: `#rrggbb` or `#rrggbbaa` in sRGB (alpha linear), or `R,G,B[,A]` linear.
fn parse_color(text: &str) -> Result<[f32; 4], Failure> {
    let bad = || Failure::Usage(format!("--missing-texture takes #rrggbb, #rrggbbaa or R,G,B[,A], got `{text}`"));
    if let Some(hex) = text.strip_prefix('#') {
        if !(hex.len() == 6 || hex.len() == 8) || !hex.chars().all(|c| c.is_ascii_hexdigit()) {
            return Err(bad());
        }
        let byte = |k: usize| u8::from_str_radix(&hex[2 * k..2 * k + 2], 16).map(|b| f32::from(b) / 255.0);
        let mut rgba = [0.0, 0.0, 0.0, 1.0];
        for (k, c) in rgba.iter_mut().enumerate().take(hex.len() / 2) {
            let v = byte(k).map_err(|_| bad())?;
            *c = if k < 3 { patina_runtime::color::srgb_to_linear(v) } else { v };
        }
        return Ok(rgba);
    }
    let parts: Vec<f32> =
        text.split(',').map(|p| p.trim().parse::<f32>()).collect::<Result<_, _>>().map_err(|_| bad())?;
    match parts[..] {
        [r, g, b] if parts.iter().all(|x| x.is_finite()) => Ok([r, g, b, 1.0]),
        [r, g, b, a] if parts.iter().all(|x| x.is_finite()) => Ok([r, g, b, a]),
        _ => Err(bad()),
    }
}

fn bind_names(binds: &[String]) -> Vec<String> {
    binds.iter().filter_map(|b| b.split_once('=')).map(|(n, _)| n.trim().to_string()).collect()
}

/// Opens the devices a backend choice asks for. `auto` falls back to the
/// CPU with a note; `gpu` without an adapter is an error.
fn runtime_for(backend: RenderBackend, verbose: bool) -> Result<(Runtime, Backend), Failure> {
    let (runtime, b) = match backend {
        RenderBackend::Cpu => (Runtime::cpu(), Backend::Cpu),
        RenderBackend::Gpu => (Runtime::new()?, Backend::Gpu),
        RenderBackend::Auto => {
            let r = Runtime::auto();
            if let Some(note) = r.note() {
                say_err!("note: rendering on the CPU: {note}");
            }
            (r, Backend::Auto)
        }
    };
    if verbose {
        if let Some(i) = runtime.adapter() {
            say_err!("using GPU adapter {} ({:?}, {:?}, driver {})", i.name, i.device_type, i.backend, i.driver_info);
        }
    }
    Ok((runtime, b))
}

/// Renders with a progress line on a terminal, once a CPU render has taken
/// more than half a second; with `verbose`, the GPU's timings.
fn render_job(runtime: &Runtime, backend: Backend, job: &Job, verbose: bool) -> Result<Image, Failure> {
    let rendered =
        render_timed(job, verbose, |progress| job.program.render_with(runtime, backend, &job.request, progress))?;
    Ok(rendered.image)
}

/// Where a render ran and what the GPU measured, for `--verbose`.
trait RanOn {
    fn ran_on(&self) -> (Backend, Option<&Timing>);
}

impl RanOn for Rendered {
    fn ran_on(&self) -> (Backend, Option<&Timing>) {
        (self.backend, self.timing.as_ref())
    }
}

impl RanOn for Encoded {
    fn ran_on(&self) -> (Backend, Option<&Timing>) {
        (self.backend, self.timing.as_ref())
    }
}

/// A render by `render(progress)` with the progress line and verbose report of [`render_job`].
fn render_timed<T: RanOn>(
    job: &Job,
    verbose: bool,
    render: impl FnOnce(&(dyn Fn(usize, usize) + Sync)) -> Result<T, Error>,
) -> Result<T, Failure> {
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
    let result = render(&progress);
    if show && started.elapsed().as_millis() >= 500 {
        say_err!("");
    }
    let rendered = result?;
    if verbose {
        let (backend, timing) = rendered.ran_on();
        if let Some(t) = timing {
            say_err!("pipeline created in {:.1} ms", t.pipeline_seconds * 1e3);
            say_err!("{} submissions, longest {:.1} ms", t.submissions, t.longest_submission * 1e3);
        }
        let r = &job.request;
        let on = if backend == Backend::Gpu { "the GPU" } else { "the CPU" };
        say_err!(
            "rendered {}x{}x{} on {on} in {:.1} ms",
            r.width,
            r.height,
            r.depth,
            started.elapsed().as_secs_f64() * 1e3
        );
    }
    Ok(rendered)
}

/// The file format `--format` names, or the output's extension implies.
fn image_format(format: Option<ImageFormat>, output: &Path) -> Result<FileFormat, Failure> {
    let format = match format {
        Some(f) => f,
        None => match output.extension().and_then(|e| e.to_str()) {
            Some("png") => ImageFormat::Png,
            Some("exr") => ImageFormat::Exr,
            Some("ktx2") => ImageFormat::Ktx2,
            Some("raw") => ImageFormat::Raw,
            _ => {
                return Err(Failure::Usage(format!(
                    "cannot tell the image format from {}; use a .png, .exr, .ktx2 or .raw name, or --format",
                    output.display()
                )))
            }
        },
    };
    Ok(match format {
        ImageFormat::Png => FileFormat::Png,
        ImageFormat::Png16 => FileFormat::Png16,
        ImageFormat::Exr => FileFormat::Exr,
        ImageFormat::Ktx2 => FileFormat::Ktx2,
        ImageFormat::Raw => FileFormat::Raw,
    })
}

fn save(image: &Image, output: &Path, format: FileFormat) -> Outcome {
    image.save(output, format).map_err(Failure::Runtime)
}

/// The options of `patina render`.
struct RenderArgs {
    /// Also report operations whose values WGSL leaves indeterminate (`--sanitize`).
    sanitize: bool,
    backend: RenderBackend,
    format: Option<ImageFormat>,
    output: PathBuf,
    verbose: bool,
}

fn render(job_args: JobArgs<'_>, args: &RenderArgs) -> Outcome {
    let job = job(job_args)?;
    let format = image_format(args.format, &args.output)?;
    let (runtime, backend) = runtime_for(args.backend, args.verbose)?;
    // Encoded as it renders: an 8-bit PNG on the CPU never holds the float image.
    let file = render_timed(&job, args.verbose, |progress| {
        job.program.render_encoded(&runtime, backend, &job.request, progress, format)
    })?;
    file.save(&args.output).map_err(Failure::Runtime)?;
    if args.sanitize {
        sanitize(&job)?;
    }
    Ok(())
}

/// `render --sanitize`: the operations whose values WGSL leaves indeterminate, by source position.
fn sanitize(job: &Job) -> Outcome {
    let bounded = job.program.render_bounded(&job.request, Profile::Practical)?;
    let sources = job.program.sources();
    let found: Vec<&patina_runtime::Cause> = bounded.causes.iter().filter(|c| c.unspecified).collect();
    let total: u64 = found.iter().map(|c| c.pixels).sum();
    for c in &found {
        let (x, y, z) = c.first_pixel;
        let at = if job.request.depth > 1 { format!("({x}, {y}, slice {z})") } else { format!("({x}, {y})") };
        say_err!(
            "sanitize: {} in {}: {}: {} pixels, first at {at} ({})",
            sources.locate(c.file, c.span),
            c.function,
            c.reason,
            c.pixels,
            c.operands_text()
        );
    }
    if found.is_empty() {
        say_err!("sanitize: clean: no operation's value is one WGSL leaves indeterminate");
        Ok(())
    } else {
        say_err!(
            "error[E1103]: {total} pixels depend on values WGSL leaves indeterminate ({} operations); their colours may differ on every GPU",
            found.len()
        );
        Err(Failure::Reported(1))
    }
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
    output: PathBuf,
}

fn bake(mut job_args: JobArgs<'_>, args: &BakeArgs) -> Outcome {
    let output = &args.output;
    let ext = output.extension().and_then(|e| e.to_str()).unwrap_or("").to_ascii_lowercase();
    if !["dds", "ktx2", "png", "exr"].contains(&ext.as_str()) {
        return Err(Failure::Usage(format!(
            "cannot tell the file type from {}; use .dds, .ktx2, .png or .exr",
            output.display()
        )));
    }
    // Only the channel: a bake is flat, whatever scene the source declares.
    job_args.scene =
        SceneOptions { channel: args.channel.clone(), scene: Some("flat".into()), ..SceneOptions::default() };
    let job = job(job_args)?;
    let (w, h, d) = (job.request.width, job.request.height, job.request.depth);
    // Refused before rendering: a texture holds at most this many texels.
    let texels = u64::from(w) * u64::from(h) * u64::from(d);
    if texels > patina_runtime::MAX_TEXELS {
        return Err(Failure::Usage(format!(
            "{w}x{h}x{d} is {texels} texels; a baked texture holds at most {} (8192 x 8192)",
            patina_runtime::MAX_TEXELS
        )));
    }
    let entry = job.request.entry;
    // Only the command line's channel counts: a bake ignores a source's declared preview.
    let normal_map = args.channel.as_deref() == Some("normal");
    let color = job.program.output_is_color(entry);
    let format = match &args.format {
        Some(f) => BakeFormat::from_name(f)?,
        None if args.ycocg => BakeFormat::Bc3,
        None => match ext.as_str() {
            "exr" => BakeFormat::Rgba32f,
            "png" if color => BakeFormat::Rgba8Srgb,
            "png" => BakeFormat::Rgba8,
            _ if normal_map => BakeFormat::Bc5,
            _ if job.program.output_components(entry) == 1 => BakeFormat::Bc4,
            _ if color => BakeFormat::Bc7Srgb,
            _ => BakeFormat::Bc7,
        },
    };
    if ext == "png" && !matches!(format, BakeFormat::Rgba8 | BakeFormat::Rgba8Srgb) && !format.is_compressed() {
        return Err(Failure::Usage(format!("a PNG holds 8-bit texels, not {}", format.name())));
    }
    let (runtime, backend) = runtime_for(args.backend, false)?;
    let image = render_job(&runtime, backend, &job, false)?;
    let show = std::io::IsTerminal::is_terminal(&std::io::stderr());
    let progress = |done: usize, total: usize| {
        if show {
            let _ = write!(std::io::stderr(), "\rencoding level {done}/{total}");
            if done == total {
                say_err!("");
            }
        }
    };
    let options = BakeOptions { format, mips: args.mips, ycocg: args.ycocg, cutout: args.cutout };
    let baked = Baked::new(&image, &options, &progress)?;
    if args.report {
        print_report(&baked, if args.ycocg { "YCoCg in bc3, PSNR of the RGB it decodes to" } else { format.name() })?;
    }
    let bytes = match ext.as_str() {
        "dds" => baked.to_dds()?,
        "ktx2" => baked.to_ktx2()?,
        _ => {
            // Level 0 as a texture bound from the baked file would read it.
            let pixels = baked.level0_linear()?;
            let img = Image { pixels, ..image };
            let f = if ext == "png" { FileFormat::Png } else { FileFormat::Exr };
            return save(&img, output, f);
        }
    };
    write_file(output, &bytes)
}

fn print_report(baked: &Baked, what: &str) -> Outcome {
    let rows = baked.report()?;
    let mut out = std::io::stdout().lock();
    let _ = writeln!(out, "level  size            bytes  bits/texel  PSNR dB    SSIM  ({what})");
    for r in rows {
        // A volume's levels keep three sides, down to 1x1x1.
        let size = if baked.depth > 1 {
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
    Ok(())
}

/// The examples of a directory, sorted by file name.
fn example_files(dir: &Path) -> Result<Vec<PathBuf>, Failure> {
    let mut files: Vec<PathBuf> = std::fs::read_dir(dir)
        .map_err(|e| Failure::Usage(format!("cannot read {}: {e}", dir.display())))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "ptn"))
        .collect();
    files.sort();
    Ok(files)
}

/// The gallery's README: one row per example with its thumbnail, what it shows and its source.
fn gallery_markdown(dir: &Path, files: &[(PathBuf, String)]) -> String {
    let mut out = format!(
        "# The Patina gallery\n\nEvery program here is checked, compiled to WGSL and SPIR-V, rendered on the CPU and the \
         GPU (which must agree) and compared with its reference image in `ref/` by the test suite. This page is \
         generated by `patina gallery {}`.\n\n| | example | what it shows |\n| --- | --- | --- |\n",
        dir.display()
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

/// The entry point an example shows: its material if it has one (its other
/// entry points filter the material's lights), else its first.
fn example_entry(program: &Program) -> usize {
    (0..program.entry_points().len()).find(|e| program.is_material(*e)).unwrap_or(0)
}

fn gallery(dir: &Path, markdown_only: bool) -> Outcome {
    let mut sources = Vec::new();
    for path in example_files(dir)? {
        let source = std::fs::read_to_string(&path)
            .map_err(|e| Failure::Usage(format!("cannot read {}: {e}", path.display())))?;
        if !markdown_only {
            // The error keeps its own code, with the example's name before it.
            let in_file = |e: Error| Failure::In(format!("{}: ", path.display()), e);
            let mut program = load(&path, ColorChoice::Auto)?;
            // Examples that read images name them with `// bind:` lines; a
            // material is shown in the scene its `// scene:` lines declare.
            program.bind_declared().map_err(in_file)?;
            let entry =
                program.prepare(example_entry(&program), &SceneOptions::default(), 256, 256).map_err(in_file)?;
            let request = if program.is_volume(entry) {
                Request { depth: 16, ..program.request_at(entry, 64, 64) }
            } else {
                program.request_at(entry, 256, 256)
            };
            let image = render_job(&Runtime::cpu(), Backend::Cpu, &Job { program, request }, false)?;
            let name = path.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default();
            let refs = dir.join("ref");
            std::fs::create_dir_all(&refs)
                .map_err(|e| Failure::Usage(format!("cannot create {}: {e}", refs.display())))?;
            save(&image, &refs.join(format!("{name}.png")), FileFormat::Png)?;
        }
        sources.push((path, source));
    }
    let text = gallery_markdown(dir, &sources);
    if markdown_only {
        say_out!("{text}");
        return Ok(());
    }
    write_file(&dir.join("README.md"), text.as_bytes())
}

fn doc(output: Option<&Path>) -> Outcome {
    let text = patina_runtime::stdlib_reference();
    match output {
        Some(path) => write_file(path, text.as_bytes()),
        None => {
            say_out!("{text}");
            Ok(())
        }
    }
}

fn adapters() -> Outcome {
    let found = patina_runtime::adapters();
    if found.is_empty() {
        let e = Error::NoAdapter(
            "no GPU adapter found (on Linux without a GPU, install Mesa's lavapipe: mesa-vulkan-drivers)".into(),
        );
        return Err(e.into());
    }
    for i in found {
        say_out!("{} ({:?}, {:?}): {} {}\n", i.name, i.device_type, i.backend, i.driver, i.driver_info);
    }
    Ok(())
}

/// How `patina diff` runs.
struct DiffOptions<'a> {
    heatmap: Option<&'a Path>,
    against: Option<&'a Path>,
    profile: Profile,
    json: bool,
}

fn diff(job_args: JobArgs<'_>, o: DiffOptions<'_>) -> Outcome {
    let job = job(job_args)?;
    let declared = job.program.directives().tolerance.is_some();
    let tolerance = Tolerance::declared(job.program.directives());
    let r = &job.request;
    let bounded = job.program.render_bounded(r, o.profile)?;
    let other = match o.against {
        Some(path) => Image::read_for(path, r.width, r.height, r.slice_range().len() as u32)?,
        None => render_job(&Runtime::new()?, Backend::Gpu, &job, false)?,
    };
    let verdict = bounded.judge(&other)?;
    let c = patina_runtime::compare(&bounded.image, &other);
    // A `// tolerance:` line overrides the bounds with a flat rule, as it says why.
    let pass = if declared { c.passes(&tolerance) } else { verdict.passes() };
    let sources = job.program.sources();
    let at_pixel = |x: u32, y: u32, z: u32| {
        if r.depth > 1 {
            format!("({x}, {y}, slice {z})")
        } else {
            format!("({x}, {y})")
        }
    };
    let place = |cause: &patina_runtime::Cause| sources.locate(cause.file, cause.span);
    if o.json {
        let worst = verdict.worst.as_ref().map(|w| {
            serde_json::json!({"x": w.x, "y": w.y, "slice": w.slice, "channel": w.channel, "cpu": w.cpu, "gpu": w.gpu,
                               "bound": w.bound, "error_over_bound": finite_or_null(w.ratio())})
        });
        let causes: Vec<serde_json::Value> = bounded
            .causes
            .iter()
            .map(|k| {
                serde_json::json!({"at": place(k), "function": k.function, "reason": k.reason, "operands": k.operands_text(),
                    "state": if k.unspecified { "unspecified" } else { "unstable" }, "pixels": k.pixels,
                    "first_pixel": [k.first_pixel.0, k.first_pixel.1, k.first_pixel.2]})
            })
            .collect();
        let v = serde_json::json!({
            "profile": if o.profile == Profile::Strict { "strict" } else { "practical" },
            "safety_factor": patina_runtime::SAFETY_FACTOR,
            "pixels": {"stable": verdict.stable, "unstable": verdict.unstable, "unspecified": verdict.unspecified},
            "stable_beyond_bound": verdict.failures,
            "bound_median": verdict.median_bound,
            "bound_p99": verdict.p99_bound,
            "worst": worst,
            "causes": causes,
            "max_abs_error": c.max_abs,
            "mean_abs_error": c.mean_abs,
            "psnr_db": finite_or_null(c.psnr as f32),
            "tolerance_override": if declared { serde_json::json!({"max_abs": tolerance.max_abs, "reason": tolerance.reason}) } else { serde_json::Value::Null },
            "pass": pass,
        });
        say_out!("{}\n", serde_json::to_string_pretty(&v).unwrap_or_default());
    } else {
        let psnr = if c.psnr.is_finite() { format!("{:.1} dB", c.psnr) } else { "infinite (identical)".into() };
        say_out!(
            "pixels:         {} stable, {} unstable, {} unspecified\n",
            verdict.stable,
            verdict.unstable,
            verdict.unspecified
        );
        say_out!(
            "bounds:         median {:.2e}, 99th percentile {:.2e} ({} profile)\n",
            verdict.median_bound,
            verdict.p99_bound,
            if o.profile == Profile::Strict { "strict" } else { "practical" }
        );
        say_out!("max abs error:  {:.3e}, mean {:.3e}, PSNR {psnr}\n", c.max_abs, c.mean_abs);
        match &verdict.worst {
            Some(w) => say_out!(
                "worst stable:   {} channel {}: cpu {} other {}: error {:.3e} = {:.2} x its bound {:.3e}\n",
                at_pixel(w.x, w.y, w.slice),
                w.channel,
                w.cpu,
                w.gpu,
                (w.gpu - w.cpu).abs(),
                w.ratio(),
                w.bound
            ),
            None => say_out!("worst stable:   none differs\n"),
        }
        for k in bounded.causes.iter().take(8) {
            let (x, y, z) = k.first_pixel;
            say_out!(
                "{:<15} {} px at {} in {}: {} (first at {}: {})\n",
                if k.unspecified { "unspecified:" } else { "unstable:" },
                k.pixels,
                place(k),
                k.function,
                k.reason,
                at_pixel(x, y, z),
                k.operands_text()
            );
        }
        if bounded.causes.len() > 8 {
            say_out!("                and {} more causes (--json lists them)\n", bounded.causes.len() - 8);
        }
        if declared {
            say_out!(
                "tolerance:      {:.1e} declared ({}), overriding the bounds: {}\n",
                tolerance.max_abs,
                tolerance.reason,
                if pass { "pass" } else { "FAIL" }
            );
        } else {
            say_out!(
                "verdict:        {}\n",
                if pass {
                    "pass: every stable pixel is within its bound".to_string()
                } else {
                    format!(
                        "FAIL: {} stable pixels beyond {} x their bound",
                        verdict.failures,
                        patina_runtime::SAFETY_FACTOR
                    )
                }
            );
        }
    }
    if let Some(out) = o.heatmap {
        let map = if declared {
            patina_runtime::heatmap(&bounded.image, &other, &tolerance)
        } else {
            bounded.heatmap(&other)
        };
        save(&map, out, FileFormat::Png)?;
    }
    if pass {
        Ok(())
    } else if declared {
        say_err!("error[E1102]: the image differs from the interpreter's beyond the declared tolerance");
        Err(Failure::Reported(1))
    } else {
        say_err!("error[E1102]: stable pixels of the image are beyond the bounds a conforming GPU keeps");
        Err(Failure::Reported(1))
    }
}

fn finite_or_null(v: f32) -> serde_json::Value {
    if v.is_finite() {
        serde_json::json!(v)
    } else {
        serde_json::Value::Null
    }
}

fn eval(job_args: Option<JobArgs<'_>>, at: &[String], expr: Option<&str>, json: bool) -> Outcome {
    if let Some(expr) = expr {
        return eval_expression(expr, json);
    }
    let Some(job_args) = job_args else {
        return Err(Failure::Usage("give a FILE to evaluate, or an expression with -e".into()));
    };
    let job = job(job_args)?;
    if at.is_empty() {
        return Err(Failure::Usage("give at least one point with --at U,V (or U,V,W for a volume)".into()));
    }
    let mut points = Vec::new();
    for a in at {
        let parts: Result<Vec<f32>, _> = a.split(',').map(|p| p.trim().parse::<f32>()).collect();
        match parts.as_deref() {
            Ok([u, v]) => points.push([*u, *v, 0.0]),
            Ok([u, v, w]) => points.push([*u, *v, *w]),
            _ => return Err(Failure::Usage(format!("`{a}` is not a point: write U,V or U,V,W"))),
        }
    }
    let results = job.program.eval_points(&job.request, &points)?;
    for (p, r) in points.iter().zip(&results) {
        if json {
            say_out!("{}\n", serde_json::json!({ "at": p, "value": r }));
        } else {
            let value = job.program.format_output(job.request.entry, r)?;
            say_out!("at({}, {}, {}) = {}\n", p[0], p[1], p[2], value);
        }
    }
    Ok(())
}

/// `patina eval -e EXPR`.
fn eval_expression(expr: &str, json: bool) -> Outcome {
    let (ty, text) = patina_runtime::eval_expression(expr).map_err(|e| match e {
        Error::Compile(d) => {
            say_err!("{}", d.render());
            Failure::Reported(1)
        }
        e => Failure::Runtime(e),
    })?;
    if json {
        say_out!("{}\n", serde_json::json!({ "type": ty, "value": text }));
    } else {
        say_out!("{text}\n");
    }
    Ok(())
}

fn run(command: Command) -> Outcome {
    match command {
        Command::Check { files, format, emit, color } => check(&files, format, emit, color),
        Command::Compile { file, entry, emit, output, color, scene } => {
            compile(&file, entry.as_deref(), emit, output.as_deref(), color, &scene.into())
        }
        Command::Render { file, entry, size, backend, inputs, time, format, scene, output, verbose, sanitize } => {
            let job = JobArgs { scene: scene.into(), time, ..JobArgs::new(&file, entry.as_deref(), &size, &inputs) };
            render(job, &RenderArgs { backend, format, output, verbose, sanitize })
        }
        Command::Diff { file, entry, size, inputs, time, scene, heatmap, against, profile, json } => {
            let job = JobArgs { scene: scene.into(), time, ..JobArgs::new(&file, entry.as_deref(), &size, &inputs) };
            let profile = if profile == "strict" { Profile::Strict } else { Profile::Practical };
            diff(job, DiffOptions { heatmap: heatmap.as_deref(), against: against.as_deref(), profile, json })
        }
        Command::Bake { file, entry, channel, size, mips, format, ycocg, cutout, report, backend, inputs, output } => {
            let job = JobArgs::new(&file, entry.as_deref(), &size, &inputs);
            bake(job, &BakeArgs { channel, mips, format, ycocg, cutout, report, backend, output })
        }
        Command::Adapters => adapters(),
        Command::Serve { target, port, host, open } => {
            serve::serve(serve::ServeOptions { target, port, host, open }).map_err(Failure::Usage)
        }
        Command::Gallery { dir, markdown } => gallery(&dir, markdown),
        Command::Doc { output } => doc(output.as_deref()),
        Command::Eval { file, entry, at, inputs, expr, json } => {
            let job = file
                .as_deref()
                .map(|path| JobArgs { show: false, ..JobArgs::new(path, entry.as_deref(), "1", &inputs) });
            eval(job, &at, expr.as_deref(), json)
        }
    }
}

fn main() -> ExitCode {
    let cli = match Cli::try_parse() {
        Ok(c) => c,
        Err(e) if !e.use_stderr() => {
            // `--help` and `--version`.
            let _ = e.print();
            return ExitCode::SUCCESS;
        }
        Err(e) => {
            let text = e.render().to_string();
            say_err!("error[{USAGE}]: {}", text.trim_start_matches("error: ").trim_end());
            return ExitCode::from(2);
        }
    };
    match run(cli.command) {
        Ok(()) => ExitCode::SUCCESS,
        Err(f) => report(f),
    }
}
