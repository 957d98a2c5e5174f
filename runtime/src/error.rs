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
