//! The runtime's one error type.
//!
//! Each variant is a different kind of failure, so a host can tell them
//! apart: the program is wrong ([`Error::Compile`], [`Error::Directive`]),
//! an input the host gave is refused ([`Error::Parameter`],
//! [`Error::UnboundTexture`], [`Error::Image`], [`Error::Request`],
//! [`Error::Io`]), the program stopped on the interpreter
//! ([`Error::Eval`]), the machine failed ([`Error::NoAdapter`],
//! [`Error::Gpu`]), or Patina has a bug ([`Error::Internal`]). A compile
//! error carries the diagnostics themselves, with their codes and spans.

use patina_compiler::span::SourceMap;
use patina_compiler::{Code, Diagnostic};
use std::path::PathBuf;

/// Diagnostics with the sources their spans point into.
#[derive(Clone, Debug)]
pub struct Diagnostics {
    /// The files the diagnostics' spans refer to.
    pub sources: SourceMap,
    /// Errors and warnings, in the order the compiler reported them.
    pub list: Vec<Diagnostic>,
}

impl Diagnostics {
    /// The diagnostics as a user reads them, without colour.
    pub fn render(&self) -> String {
        patina_compiler::diagnostic::render_plain(&self.sources, &self.list)
    }

    /// The diagnostics as JSON: an array of objects with code, severity,
    /// message and labelled spans (as `patina check --format json` prints).
    pub fn to_json(&self) -> String {
        patina_compiler::diagnostic::render_json(&self.sources, &self.list)
    }

    /// The stable codes, in order (`E0200`, `W0001`, ...).
    pub fn codes(&self) -> Vec<Code> {
        self.list.iter().map(|d| d.code).collect()
    }

    /// Whether any of them is an error.
    pub fn has_errors(&self) -> bool {
        self.list.iter().any(Diagnostic::is_error)
    }
}

/// What went wrong, with the whole message a user needs.
#[derive(Clone, Debug)]
pub enum Error {
    /// The source has errors; the diagnostics say which and where.
    Compile(Box<Diagnostics>),
    /// A `// KEY: value` directive of the source has the wrong form.
    Directive {
        /// The line, counted from 1.
        line: usize,
        /// What is wrong with it.
        message: String,
    },
    /// A file could not be read or written.
    Io {
        /// The file.
        path: PathBuf,
        /// The whole message, naming the file and what the system said.
        message: String,
    },
    /// An image could not be decoded, or breaks the image limits.
    Image(String),
    /// A texture parameter of the entry point being run has no image bound.
    UnboundTexture {
        /// The entry point.
        entry: String,
        /// The texture parameter.
        parameter: String,
    },
    /// A parameter name, type or value was refused (including a texture of
    /// the wrong shape for its parameter).
    Parameter(String),
    /// A request the backends cannot serve: a size, an entry point, a scene.
    Request(String),
    /// No GPU adapter could be opened.
    NoAdapter(String),
    /// The GPU reported an error (validation, out of memory, device lost).
    Gpu(String),
    /// The interpreter stopped the program: it ran past its step budget.
    Eval(String),
    /// Baking a texture failed (a format that cannot hold the image, an encoder error).
    Bake(String),
    /// A bug in Patina: an invariant did not hold. Please report it.
    Internal(String),
}

impl std::fmt::Display for Error {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Error::Compile(d) => f.write_str(d.render().trim_end()),
            Error::Directive { line, message } => write!(f, "line {line}: {message}"),
            Error::Io { message, .. } => f.write_str(message),
            Error::UnboundTexture { entry, parameter } => {
                write!(f, "texture parameter `{parameter}` of `{entry}` has no image bound")
            }
            Error::Internal(m) => write!(f, "internal error (a bug in Patina, please report it): {m}"),
            Error::Image(m)
            | Error::Parameter(m)
            | Error::Request(m)
            | Error::NoAdapter(m)
            | Error::Gpu(m)
            | Error::Eval(m)
            | Error::Bake(m) => f.write_str(m),
        }
    }
}

impl std::error::Error for Error {}

/// A stable code of the runtime's and the command line's errors: what it
/// means and the exit status `patina` gives it. Compiler diagnostics have
/// their own codes (`E0001`... and `W0001`..., in `patina_compiler::Code`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ErrorCode {
    /// `E1001` and so on; never reused for another meaning.
    pub code: &'static str,
    /// What kind of failure it is.
    pub summary: &'static str,
    /// 1: the program is wrong or disagrees; 2: a usage or input error;
    /// 3: the GPU failed or is missing; 4: a bug in Patina.
    pub exit_status: u8,
}

const fn code(code: &'static str, summary: &'static str, exit_status: u8) -> ErrorCode {
    ErrorCode { code, summary, exit_status }
}

/// Every code, in order.
pub const ERROR_CODES: &[ErrorCode] = &[
    code("E1001", "a `// KEY: value` directive whose value has the wrong form", 2),
    code("E1002", "a file that cannot be read or written", 2),
    code("E1003", "an image that cannot be decoded or breaks the image limits", 2),
    code("E1004", "a texture parameter with no image bound", 2),
    code("E1005", "a parameter name, type or value that is refused", 2),
    code("E1006", "a request the backends cannot serve: an entry point, a size, a scene", 2),
    code("E1007", "a texture that cannot be baked in the format asked for", 2),
    code("E1008", "a command line that `patina` does not accept", 2),
    code("E1101", "the interpreter stopped the program: it ran past its step budget", 1),
    code(
        "E1102",
        "an image differs from the interpreter's beyond the bounds a conforming GPU keeps (or a declared tolerance)",
        1,
    ),
    code("E1103", "the sanitizer found operations whose values WGSL leaves indeterminate", 1),
    code("E1201", "no GPU adapter could be opened", 3),
    code("E1202", "the GPU reported an error (validation, out of memory, a lost device, a time limit)", 3),
    code("E9999", "a bug in Patina: an invariant did not hold", 4),
];

/// The entry of [`ERROR_CODES`] for `code`.
pub fn error_code(code: &str) -> Option<&'static ErrorCode> {
    ERROR_CODES.iter().find(|c| c.code == code)
}

impl Error {
    /// The stable code of this error; for [`Error::Compile`], the code of its
    /// first error diagnostic.
    pub fn code(&self) -> &'static str {
        match self {
            Error::Compile(d) => d.list.iter().find(|x| x.is_error()).map_or("E9999", |x| x.code.as_str()),
            Error::Directive { .. } => "E1001",
            Error::Io { .. } => "E1002",
            Error::Image(_) => "E1003",
            Error::UnboundTexture { .. } => "E1004",
            Error::Parameter(_) => "E1005",
            Error::Request(_) => "E1006",
            Error::Bake(_) => "E1007",
            Error::Eval(_) => "E1101",
            Error::NoAdapter(_) => "E1201",
            Error::Gpu(_) => "E1202",
            Error::Internal(_) => "E9999",
        }
    }

    /// The exit status `patina` gives this error (see [`ErrorCode::exit_status`]).
    pub fn exit_status(&self) -> u8 {
        match self {
            Error::Compile(_) => 1,
            e => error_code(e.code()).map_or(4, |c| c.exit_status),
        }
    }
}

impl From<patina_compiler::directives::DirectiveError> for Error {
    fn from(e: patina_compiler::directives::DirectiveError) -> Error {
        Error::Directive { line: e.line, message: e.message }
    }
}

impl From<patina_compiler::scene::ComposeError> for Error {
    fn from(e: patina_compiler::scene::ComposeError) -> Error {
        match e {
            patina_compiler::scene::ComposeError::Refused(m) => Error::Request(m),
            patina_compiler::scene::ComposeError::Internal(m) => Error::Internal(m),
        }
    }
}
