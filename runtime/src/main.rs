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
use std::io::Read;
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
    }
}
