//! Diagnostics: every error or warning a user can cause.
//!
//! Each diagnostic has a stable [`Code`], declared once in the table below
//! together with its severity and a one-line summary; `docs/DIAGNOSTICS.md` is
//! generated from this table and the example cases under `tests/cases/err`.
//! Messages follow Tint's style: lower case, no full stop, no quoting of the
//! source back at the user. Rendering (text with carets, or JSON for editors)
//! lives here too, since it writes to strings and does no IO.

use crate::span::{FileId, SourceMap, Span};
use codespan_reporting::diagnostic as cs;
use codespan_reporting::files as csfiles;
use codespan_reporting::term;
pub use codespan_reporting::term::termcolor;
use serde::Serialize;
use std::ops::Range;

#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Severity {
    Warning,
    Error,
}

macro_rules! codes {
    ($($name:ident = $code:literal, $sev:ident, $summary:literal;)*) => {
        /// A stable diagnostic code. The numbers never change meaning.
        #[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
        pub enum Code { $($name,)* }

        impl Code {
            /// Every code, in table order.
            pub const ALL: &'static [Code] = &[$(Code::$name,)*];

            /// The code as users see it, such as `E0200`.
            pub fn as_str(self) -> &'static str {
                match self { $(Code::$name => $code,)* }
            }

            pub fn severity(self) -> Severity {
                match self { $(Code::$name => Severity::$sev,)* }
            }

            /// One line saying what the code means, for the reference.
            pub fn summary(self) -> &'static str {
                match self { $(Code::$name => $summary,)* }
            }
        }
    };
}

codes! {
    InvalidToken = "E0001", Error, "a character sequence that is not a token";
    SyntaxError = "E0002", Error, "a token where the grammar does not allow it";
    UnexpectedEof = "E0003", Error, "the file ends in the middle of a construct";
    NestingTooDeep = "E0004", Error, "expressions or blocks nest deeper than the limit of 128";
    SourceTooLarge = "E0005", Error, "a source file is larger than the limit of 1 MiB";
    IdentifierTooLong = "E0006", Error, "an identifier is longer than the limit of 256 bytes";
    InvalidLiteral = "E0007", Error, "a number or colour literal that is malformed or out of range";
    TooManyParameters = "E0008", Error, "a function or entry point has more than 64 parameters";
    InvalidEncoding = "E0009", Error, "a source file that is not valid UTF-8";
    UnknownName = "E0100", Error, "a name that is not defined in scope";
    UnknownType = "E0101", Error, "a type name that is not defined";
    UnknownModule = "E0102", Error, "a `use` of a module that neither the user nor the standard library has";
    UnknownImport = "E0103", Error, "a `use` of a name that the module does not define";
    DuplicateDefinition = "E0104", Error, "two definitions of one name in one scope";
    ImportConflict = "E0105", Error, "a definition with the same name as an import (shadowing must be explicit)";
    PrivateItem = "E0106", Error, "a `use` of an item that its module does not mark `pub`";
    BuiltinRedefined = "E0107", Error, "a definition that reuses the name of a built-in function or type";
    Recursion = "E0108", Error, "a function that calls itself, directly or through others";
    NotAValue = "E0109", Error, "a module, type or function name used where a value is expected";
    TypeMismatch = "E0200", Error, "a value of one type where another is required";
    NoMatchingOverload = "E0201", Error, "no overload of a function accepts the argument types";
    WrongArgumentCount = "E0202", Error, "a call with too many or too few arguments";
    BadNamedArgument = "E0203", Error, "a named argument that is unknown, repeated or out of order";
    InvalidBinaryOperands = "E0204", Error, "a binary operator applied to types it does not accept";
    InvalidUnaryOperand = "E0205", Error, "a unary operator applied to a type it does not accept";
    NoSuchField = "E0206", Error, "a field or swizzle that the value's type does not have";
    NotIndexable = "E0207", Error, "indexing a value that is not an array, vector or matrix";
    AssignToImmutable = "E0208", Error, "assignment to a `let`, a parameter, a uniform or a built-in input";
    InvalidAssignTarget = "E0209", Error, "assignment to something that is not a place";
    ConditionNotBool = "E0210", Error, "an `if` condition that is not a `bool`";
    MissingValue = "E0211", Error, "a block or `if` without `else` used where a value is needed";
    MissingReturn = "E0212", Error, "a function body that can end without returning a value";
    NotConstant = "E0213", Error, "a runtime value where a compile-time constant is required";
    InvalidLoopBound = "E0214", Error, "a loop whose bound is neither constant nor capped, or whose cap is invalid";
    BreakOutsideLoop = "E0215", Error, "`break` or `continue` outside a loop";
    InvalidEntryPoint = "E0216", Error, "an entry point with a return type or parameter it may not have";
    InvalidDefault = "E0217", Error, "a parameter default or range that is not a constant of the parameter's type";
    InvalidTypeUse = "E0218", Error, "a type used where it is not allowed, such as a texture in a `var`";
    InvalidArraySize = "E0219", Error, "an array size that is not a positive integer constant";
    AmbiguousCall = "E0220", Error, "a call that more than one overload matches equally well";
    DerivativeNonUniform = "E0222", Error, "a derivative taken in non-uniform control flow";
    InvalidConstructor = "E0223", Error, "a type constructor with arguments that do not build the type";
    ConflictingOverload = "E0224", Error, "two overloads of one function with the same parameter types";
    RecursiveStruct = "E0225", Error, "a struct that contains itself";
    DefaultOrder = "E0226", Error, "a parameter without a default after one with a default";
    ConstEvalError = "E0227", Error, "a constant expression that cannot be evaluated, such as a division by zero";
    EmptyStruct = "E0228", Error, "a struct with no fields";
    IndexOutOfBounds = "E0229", Error, "a constant index outside the array, vector or matrix it indexes";
    LocalArrayTooLarge = "E0230", Error, "a local array of more than 256 values (GPUs spill them to slow memory)";
    UnusedVariable = "W0001", Warning, "a local that is never read";
    UnreachableCode = "W0002", Warning, "a statement after `return`, `break` or `continue`";
    VarNeverAssigned = "W0003", Warning, "a `var` that is never assigned after its declaration";
    ParamHidesInput = "W0004", Warning, "an entry point parameter named like a built-in input (`uv`, `position`, ...), which it hides";
    Internal = "E9999", Error, "a compiler bug: please report it with the source that caused it";
}

/// A source location with a message, drawn under the source line.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Label {
    pub file: FileId,
    pub span: Span,
    pub message: String,
}

#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Diagnostic {
    pub code: Code,
    pub message: String,
    pub primary: Label,
    pub secondary: Vec<Label>,
    pub notes: Vec<String>,
}

impl Diagnostic {
    pub fn new(code: Code, file: FileId, span: Span, message: impl Into<String>) -> Diagnostic {
        Diagnostic {
            code,
            message: message.into(),
            primary: Label { file, span, message: String::new() },
            secondary: Vec::new(),
            notes: Vec::new(),
        }
    }

    /// Sets the text drawn beside the primary caret.
    pub fn with_label(mut self, message: impl Into<String>) -> Diagnostic {
        self.primary.message = message.into();
        self
    }

    pub fn with_secondary(mut self, file: FileId, span: Span, message: impl Into<String>) -> Diagnostic {
        self.secondary.push(Label { file, span, message: message.into() });
        self
    }

    pub fn with_note(mut self, note: impl Into<String>) -> Diagnostic {
        self.notes.push(note.into());
        self
    }

    pub fn severity(&self) -> Severity {
        self.code.severity()
    }

    pub fn is_error(&self) -> bool {
        self.severity() == Severity::Error
    }
}

/// Adapts a [`SourceMap`] to codespan-reporting.
struct Files<'a>(&'a SourceMap);

impl<'a> csfiles::Files<'a> for Files<'a> {
    type FileId = FileId;
    type Name = &'a str;
    type Source = &'a str;

    fn name(&'a self, id: FileId) -> Result<&'a str, csfiles::Error> {
        Ok(&self.0.get(id).ok_or(csfiles::Error::FileMissing)?.name)
    }

    fn source(&'a self, id: FileId) -> Result<&'a str, csfiles::Error> {
        Ok(&self.0.get(id).ok_or(csfiles::Error::FileMissing)?.text)
    }

    fn line_index(&'a self, id: FileId, byte_index: usize) -> Result<usize, csfiles::Error> {
        Ok(self.0.get(id).ok_or(csfiles::Error::FileMissing)?.line_index(byte_index))
    }

    fn line_range(&'a self, id: FileId, line_index: usize) -> Result<Range<usize>, csfiles::Error> {
        let file = self.0.get(id).ok_or(csfiles::Error::FileMissing)?;
        file.line_range(line_index)
            .ok_or(csfiles::Error::LineTooLarge { given: line_index, max: file.line_index(file.text.len()) })
    }
}

fn to_codespan(d: &Diagnostic, sources: &SourceMap) -> cs::Diagnostic<FileId> {
    let severity = match d.severity() {
        Severity::Error => cs::Severity::Error,
        Severity::Warning => cs::Severity::Warning,
    };
    let clamp = |label: &Label| -> Range<usize> {
        let len = sources.get(label.file).map_or(0, |f| f.text.len());
        let range = label.span.range();
        range.start.min(len)..range.end.min(len)
    };
    let mut labels = vec![cs::Label::primary(d.primary.file, clamp(&d.primary)).with_message(&d.primary.message)];
    labels.extend(d.secondary.iter().map(|l| cs::Label::secondary(l.file, clamp(l)).with_message(&l.message)));
    cs::Diagnostic::new(severity)
        .with_code(d.code.as_str())
        .with_message(&d.message)
        .with_labels(labels)
        .with_notes(d.notes.clone())
}

/// Renders diagnostics as a user sees them in a terminal, into `writer`.
pub fn emit(
    writer: &mut dyn term::termcolor::WriteColor,
    sources: &SourceMap,
    diagnostics: &[Diagnostic],
) -> std::io::Result<()> {
    let config = term::Config::default();
    for d in diagnostics {
        term::emit(writer, &config, &Files(sources), &to_codespan(d, sources))
            .map_err(|e| std::io::Error::other(e.to_string()))?;
    }
    Ok(())
}

/// Renders diagnostics as plain text without colour.
pub fn render_plain(sources: &SourceMap, diagnostics: &[Diagnostic]) -> String {
    let mut out = term::termcolor::NoColor::new(Vec::new());
    if let Err(e) = emit(&mut out, sources, diagnostics) {
        return format!("<diagnostics could not be rendered: {e}>");
    }
    String::from_utf8_lossy(&out.into_inner()).into_owned()
}

#[derive(Serialize)]
struct JsonLabel<'a> {
    file: &'a str,
    start: u32,
    end: u32,
    line: usize,
    column: usize,
    message: &'a str,
}

#[derive(Serialize)]
struct JsonDiagnostic<'a> {
    code: &'static str,
    severity: Severity,
    message: &'a str,
    file: &'a str,
    start: u32,
    end: u32,
    line: usize,
    column: usize,
    /// The text drawn beside the primary caret.
    label: &'a str,
    labels: Vec<JsonLabel<'a>>,
    notes: &'a [String],
}

/// Renders diagnostics as a JSON array for editors: one object each with
/// `code`, `severity`, `message`, `file`, byte `start`/`end`, one-based
/// `line`/`column`, secondary `labels` and `notes`.
pub fn render_json(sources: &SourceMap, diagnostics: &[Diagnostic]) -> String {
    let label = |l: &'_ Label| -> (&str, usize, usize) {
        match sources.get(l.file) {
            Some(f) => {
                let (line, column) = f.line_column(l.span.start as usize);
                (f.name.as_str(), line, column)
            }
            None => ("<unknown>", 0, 0),
        }
    };
    let items: Vec<JsonDiagnostic<'_>> = diagnostics
        .iter()
        .map(|d| {
            let (file, line, column) = label(&d.primary);
            JsonDiagnostic {
                code: d.code.as_str(),
                severity: d.severity(),
                message: &d.message,
                file,
                start: d.primary.span.start,
                end: d.primary.span.end,
                line,
                column,
                label: &d.primary.message,
                labels: d
                    .secondary
                    .iter()
                    .map(|l| {
                        let (file, line, column) = label(l);
                        JsonLabel { file, start: l.span.start, end: l.span.end, line, column, message: &l.message }
                    })
                    .collect(),
                notes: &d.notes,
            }
        })
        .collect();
    serde_json::to_string_pretty(&items).unwrap_or_else(|e| format!("[{{\"error\": \"{e}\"}}]"))
}
