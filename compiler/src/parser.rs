//! The parser: tokens to AST, with error recovery.
//!
//! Parsing never fails: [`parse`] always returns a [`SourceFile`] (possibly
//! with `Error` nodes where the source made no sense) plus the diagnostics it
//! found, so one run reports several syntax errors. Before parsing, the token
//! stream is checked for the nesting limit, so that neither the parser's stack
//! nor any later recursive pass can grow without bound.

use crate::ast::{BinaryOp, Block, Body, DeferredBody, Expr, ExprKind, Item, SourceFile, Stmt, StmtKind, MAX_DEPTH};
use crate::diagnostic::{Code, Diagnostic};
use crate::lexer::{self, Tok};
use crate::span::{FileId, Span};
use lalrpop_util::{ErrorRecovery, ParseError};
use std::collections::HashMap;
use std::sync::Arc;

lalrpop_util::lalrpop_mod!(
    #[allow(
        clippy::all,
        clippy::pedantic,
        unused,
        missing_debug_implementations,
        clippy::unwrap_used,
        clippy::expect_used
    )]
    grammar,
    "/patina.rs"
);

/// Largest source file accepted, in bytes.
pub const MAX_SOURCE_LEN: usize = 1 << 20;

/// State shared by the grammar's actions.
#[derive(Debug)]
pub struct ParseCtx {
    file: FileId,
    diags: Vec<Diagnostic>,
    docs: HashMap<usize, String>,
    /// The module's text where function bodies are deferred ([`parse_deferring_bodies`]).
    deferred_text: Option<Arc<str>>,
}

impl ParseCtx {
    /// A function body the lexer's output left as one token, to be parsed when first asked for.
    pub fn deferred_body(&mut self, span: Span) -> Body {
        let text = self.deferred_text.clone().unwrap_or_else(|| Arc::from(""));
        Body::Deferred(DeferredBody { text, span, parsed: Arc::default() })
    }

    /// Takes the doc comment that ends right before byte offset `start`.
    pub fn doc(&mut self, start: usize) -> Option<String> {
        self.docs.remove(&start)
    }

    pub fn recover(&mut self, e: ErrorRecovery<usize, Tok<'_>, ()>) {
        let d = syntax_error(self.file, e.error);
        self.diags.push(d);
    }

    /// A `while` or `loop` statement: parsed for recovery, reported as an error.
    pub fn unbounded_loop(&mut self, keyword: Span, word: &str, span: Span) -> Stmt {
        self.diags.push(
            Diagnostic::new(Code::SyntaxError, self.file, keyword, format!("patina has no `{word}` loop"))
                .with_label("unbounded loop")
                .with_note(
                    "every loop is bounded so programs terminate on the GPU: write `for i in 0..n max 64 { ... }`",
                ),
        );
        Stmt { kind: StmtKind::Error, span, depth: 1 }
    }

    fn too_deep(&mut self, span: Span) {
        self.diags.push(
            Diagnostic::new(
                Code::NestingTooDeep,
                self.file,
                span,
                format!("nesting is deeper than the limit of {MAX_DEPTH}"),
            )
            .with_label("too deeply nested")
            .with_note("each operator, call, block and statement adds one level; split the expression with `let`"),
        );
    }

    pub fn expr(&mut self, kind: ExprKind, span: Span) -> Expr {
        let e = Expr::new(kind, span);
        if e.depth <= MAX_DEPTH {
            return e;
        }
        if e.depth == MAX_DEPTH + 1 {
            self.too_deep(span);
        }
        Expr { kind: ExprKind::Error, span, depth: MAX_DEPTH + 1 }
    }

    /// A chain of binary operations, `first` then `(op start, op, op end,
    /// operand)` for each operator, grouped by precedence and left to right
    /// within a level, as the nodes one nonterminal per level would give
    /// (the same spans and depths). Comparisons do not chain: `a < b < c` is a
    /// syntax error at the second comparison.
    pub fn binary(&mut self, first: Expr, rest: Vec<(usize, BinaryOp, usize, Expr)>) -> Expr {
        if rest.is_empty() {
            return first;
        }
        let mut operands = Vec::with_capacity(rest.len() + 1);
        let mut ops: Vec<BinaryOp> = Vec::with_capacity(rest.len());
        operands.push(first);
        for (lo, op, hi, operand) in rest {
            while let Some(&top) = ops.last() {
                if precedence(top) < precedence(op) {
                    break;
                }
                if precedence(top) == COMPARISON && precedence(op) == COMPARISON {
                    self.diags.push(
                        Diagnostic::new(Code::SyntaxError, self.file, Span::new(lo, hi), "comparisons do not chain")
                            .with_label("a second comparison")
                            .with_note("compare twice and join the results with `&&`, or add parentheses"),
                    );
                }
                ops.pop();
                self.reduce_binary(&mut operands, top);
            }
            ops.push(op);
            operands.push(operand);
        }
        while let Some(op) = ops.pop() {
            self.reduce_binary(&mut operands, op);
        }
        operands.pop().unwrap_or_else(|| Expr::error(Span::default()))
    }

    /// Replaces the last two operands by their operation `op`.
    fn reduce_binary(&mut self, operands: &mut Vec<Expr>, op: BinaryOp) {
        let (Some(r), Some(l)) = (operands.pop(), operands.pop()) else { return };
        let span = Span::new(l.span.start as usize, r.span.end as usize);
        let e = self.expr(ExprKind::Binary(op, Box::new(l), Box::new(r)), span);
        operands.push(e);
    }

    pub fn stmt(&mut self, kind: StmtKind, span: Span) -> Stmt {
        let s = Stmt::new(kind, span);
        if s.depth <= MAX_DEPTH {
            return s;
        }
        if s.depth == MAX_DEPTH + 1 {
            self.too_deep(span);
        }
        Stmt { kind: StmtKind::Error, span, depth: MAX_DEPTH + 1 }
    }

    pub fn block(&mut self, stmts: Vec<Stmt>, tail: Option<Expr>, span: Span) -> Block {
        let b = Block::new(stmts, tail.map(Box::new), span);
        if b.depth <= MAX_DEPTH {
            return b;
        }
        if b.depth == MAX_DEPTH + 1 {
            self.too_deep(span);
        }
        Block { stmts: vec![Stmt { kind: StmtKind::Error, span, depth: 1 }], tail: None, span, depth: MAX_DEPTH + 1 }
    }
}

fn describe_expected(expected: &[String]) -> Option<String> {
    if expected.is_empty() || expected.len() > 8 {
        return None;
    }
    let names: Vec<String> = expected
        .iter()
        .map(|e| {
            let e = e.trim_matches('"');
            match e {
                "Ident" => "identifier".to_string(),
                "Int" | "Float" => "number".to_string(),
                "Color" => "colour".to_string(),
                other => format!("`{}`", other.replace("\\\"", "\"")),
            }
        })
        .collect();
    let mut unique: Vec<String> = Vec::new();
    for n in names {
        if !unique.contains(&n) {
            unique.push(n);
        }
    }
    Some(if unique.len() == 1 {
        format!("expected {}", unique[0])
    } else {
        format!("expected one of {}", unique.join(", "))
    })
}

fn syntax_error(file: FileId, e: ParseError<usize, Tok<'_>, ()>) -> Diagnostic {
    match e {
        ParseError::UnrecognizedEof { location, expected } => {
            let d = Diagnostic::new(Code::UnexpectedEof, file, Span::new(location, location), "unexpected end of file")
                .with_label("the file ends here");
            match describe_expected(&expected) {
                Some(n) => d.with_note(n),
                None => d,
            }
        }
        ParseError::UnrecognizedToken { token: (lo, tok @ (Tok::While | Tok::Loop), hi), .. } => {
            Diagnostic::new(Code::SyntaxError, file, Span::new(lo, hi), format!("patina has no `{}` loop", tok.text()))
                .with_label("unbounded loop")
                .with_note(
                    "every loop is bounded so programs terminate on the GPU: write `for i in 0..n max 64 { ... }`",
                )
        }
        ParseError::UnrecognizedToken { token: (lo, Tok::Semi, hi), expected }
            if expected.iter().any(|e| e == "\"}\"") =>
        {
            Diagnostic::new(Code::SyntaxError, file, Span::new(lo, hi), "unexpected `;`".to_string())
                .with_label("expected `}`")
                .with_note("an expression followed by `;` does nothing; drop the `;` to make it the block's value")
        }
        ParseError::UnrecognizedToken { token: (lo, tok, hi), expected } => {
            let d = Diagnostic::new(Code::SyntaxError, file, Span::new(lo, hi), format!("unexpected {tok}"));
            match describe_expected(&expected) {
                Some(n) => d.with_label(n),
                None => d.with_label("not allowed here"),
            }
        }
        ParseError::ExtraToken { token: (lo, tok, hi) } => {
            Diagnostic::new(Code::SyntaxError, file, Span::new(lo, hi), format!("unexpected {tok}"))
                .with_label("not allowed here")
        }
        ParseError::InvalidToken { location } => {
            Diagnostic::new(Code::InvalidToken, file, Span::new(location, location + 1), "invalid token")
        }
        ParseError::User { error: () } => {
            Diagnostic::new(Code::Internal, file, Span::default(), "the lexer reported an error to the parser")
        }
    }
}

/// Finds the first place where brackets or prefix operators nest too deeply.
fn check_token_nesting(tokens: &[(usize, Tok<'_>, usize)]) -> Option<Span> {
    let mut depth = 0u32;
    let mut prefix_run = 0u32;
    for &(lo, tok, hi) in tokens {
        match tok {
            Tok::LParen | Tok::LBracket | Tok::LBrace => depth += 1,
            Tok::RParen | Tok::RBracket | Tok::RBrace => depth = depth.saturating_sub(1),
            _ => {}
        }
        if matches!(tok, Tok::Minus | Tok::Bang | Tok::Tilde) {
            prefix_run += 1;
        } else {
            prefix_run = 0;
        }
        if depth > MAX_DEPTH || prefix_run > MAX_DEPTH {
            return Some(Span::new(lo, hi));
        }
    }
    None
}

/// Parses one source file. Diagnostics are appended to `diags`.
pub fn parse(file: FileId, source: &str, diags: &mut Vec<Diagnostic>) -> SourceFile {
    parse_with(file, source, diags, None)
}

/// [`parse`] for a standard-library module, whose text parses cleanly (a test
/// checks it): each function's body becomes one token and the tree holds it
/// as [`Body::Deferred`], parsed when first asked for. Most of a module's
/// text is function bodies, and a program calls few of them.
pub fn parse_deferring_bodies(file: FileId, source: &str, diags: &mut Vec<Diagnostic>) -> SourceFile {
    parse_with(file, source, diags, Some(Arc::from(source)))
}

fn parse_with(file: FileId, source: &str, diags: &mut Vec<Diagnostic>, deferred: Option<Arc<str>>) -> SourceFile {
    let empty = SourceFile { items: Vec::new() };
    if source.len() > MAX_SOURCE_LEN {
        diags.push(
            Diagnostic::new(
                Code::SourceTooLarge,
                file,
                Span::new(0, 0),
                format!("source file is {} bytes, the limit is {MAX_SOURCE_LEN}", source.len()),
            )
            .with_label("file starts here"),
        );
        return empty;
    }
    let before = diags.len();
    let lexed = if deferred.is_some() {
        lexer::lex_deferring_bodies(file, source, diags)
    } else {
        lexer::lex(file, source, diags)
    };
    parse_tokens(file, lexed, before, diags, deferred).unwrap_or(empty)
}

/// Parses a body that [`parse_deferring_bodies`] skipped: `span` is its place
/// in `source`, the module's whole text, so spans and diagnostics are the
/// module's. The tokens are parsed as the body of a function with no
/// parameters.
pub fn parse_deferred_body(file: FileId, source: &str, span: Span, diags: &mut Vec<Diagnostic>) -> Block {
    let (start, end) = (span.start as usize, span.end as usize);
    let error = Block { stmts: vec![Stmt { kind: StmtKind::Error, span, depth: 1 }], tail: None, span, depth: 1 };
    if end > source.len() || start > end || !source.is_char_boundary(start) || !source.is_char_boundary(end) {
        return error;
    }
    let before = diags.len();
    let mut lexed = lexer::lex_range(file, source, start, end, diags);
    let head = [Tok::Fn, Tok::Ident("body"), Tok::LParen, Tok::RParen, Tok::Arrow, Tok::Ident("float")];
    let body = std::mem::take(&mut lexed.tokens);
    lexed.tokens = head.into_iter().map(|t| (start, t, start)).chain(body).collect();
    let file_ast = parse_tokens(file, lexed, before, diags, None);
    match file_ast.and_then(|f| f.items.into_iter().next()) {
        Some(Item::Fn(f)) => match f.body {
            Body::Parsed(b) => b,
            Body::Deferred(_) => error,
        },
        _ => error,
    }
}

/// Parses lexed tokens; `before` is where the lexer's diagnostics start in
/// `diags`. `None` when the nesting limit is exceeded (reported).
fn parse_tokens(
    file: FileId,
    lexed: lexer::Lexed<'_>,
    before: usize,
    diags: &mut Vec<Diagnostic>,
    deferred: Option<Arc<str>>,
) -> Option<SourceFile> {
    // The token right after an invalid character is where the parser would
    // complain about the gap; that report only repeats the lexer's.
    let after_bad: Vec<usize> = diags[before..]
        .iter()
        .filter_map(|d| lexed.tokens.iter().find(|t| t.0 >= d.primary.span.end as usize).map(|t| t.0))
        .collect();
    if let Some(span) = check_token_nesting(&lexed.tokens) {
        diags.push(
            Diagnostic::new(
                Code::NestingTooDeep,
                file,
                span,
                format!("nesting is deeper than the limit of {MAX_DEPTH}"),
            )
            .with_label("too deeply nested"),
        );
        return None;
    }
    let mut ctx = ParseCtx { file, diags: Vec::new(), docs: lexed.docs, deferred_text: deferred };
    let result = grammar::FileParser::new().parse(&mut ctx, lexed.tokens.into_iter().map(Ok::<_, ()>));
    let mut parse_diags = ctx.diags;
    let ast = match result {
        Ok(ast) => ast,
        Err(e) => {
            parse_diags.push(syntax_error(file, e));
            SourceFile { items: Vec::new() }
        }
    };
    parse_diags.retain(|d| !(d.code == Code::SyntaxError && after_bad.contains(&(d.primary.span.start as usize))));
    diags.append(&mut parse_diags);
    Some(ast)
}

/// The precedence level of the comparisons, which do not associate.
const COMPARISON: u8 = 4;

/// How tightly a binary operator binds: higher binds tighter.
fn precedence(op: BinaryOp) -> u8 {
    match op {
        BinaryOp::Mul | BinaryOp::Div | BinaryOp::Rem => 10,
        BinaryOp::Add | BinaryOp::Sub => 9,
        BinaryOp::Shl | BinaryOp::Shr => 8,
        BinaryOp::BitAnd => 7,
        BinaryOp::BitXor => 6,
        BinaryOp::BitOr => 5,
        BinaryOp::Eq | BinaryOp::Ne | BinaryOp::Lt | BinaryOp::Le | BinaryOp::Gt | BinaryOp::Ge => COMPARISON,
        BinaryOp::And => 3,
        BinaryOp::Or => 2,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Parses `text` at once and with deferred bodies (each then parsed): the same trees and diagnostics.
    /// Returns how many bodies were deferred and how many diagnostics there were.
    fn same_both_ways(what: &str, text: &str) -> (usize, usize) {
        let (mut eager_diags, mut deferred_diags) = (Vec::new(), Vec::new());
        let eager = parse(FileId(3), text, &mut eager_diags);
        let deferred = parse_deferring_bodies(FileId(3), text, &mut deferred_diags);
        let mut count = 0;
        for item in &deferred.items {
            if let Item::Fn(f) = item {
                if let Body::Deferred(d) = &f.body {
                    count += 1;
                    parse_deferred_body(FileId(3), &d.text, d.span, &mut deferred_diags);
                }
            }
        }
        assert_eq!(eager, deferred, "{what}");
        let show = |d: &[Diagnostic]| {
            d.iter().map(|d| format!("{:?} {:?} {}", d.code, d.primary.span, d.message)).collect::<Vec<_>>()
        };
        assert_eq!(show(&eager_diags), show(&deferred_diags), "{what}");
        (count, eager_diags.len())
    }

    #[test]
    fn deferred_bodies_parse_as_the_whole_file_does() {
        for (name, text) in patina_stdlib::MODULES {
            assert!(same_both_ways(name, text).0 > 0, "{name} defers no body");
        }
        // Braces in comments, nested blocks, `max` in a loop header, doc comments inside a body.
        let tricky = "/// f\nfn f(a: float) -> float { // }\n /* { */ var s = 0.0; \
                      for i in 0..4 max 8 { if a > 1.0 { s += max(a, 1.0); } }\n /// x\n let x = s; x }\n\
                      const C: float = 1.0;\nfn g() -> vec2 { vec2(f(C), { 2.0 }) }";
        assert_eq!(same_both_ways("tricky", tricky), (2, 0));
        // A bad character and a syntax error inside a body: reported where they are, either way.
        let (deferred, errors) =
            same_both_ways("errors", "fn f() -> float { let x = 1.0 @ 2.0; x }\nfn g() -> float { let = ; }");
        assert_eq!(deferred, 2);
        assert!(errors >= 2, "{errors} diagnostics");
        // A body that does not close is not deferred.
        let (deferred, errors) = same_both_ways("unclosed", "fn f() -> float { 1.0 \nfn g() -> float { /* } */ 2.0");
        assert_eq!(deferred, 0);
        assert!(errors >= 1, "{errors} diagnostics");
    }
}
