//! The lexer: source text to tokens, with logos.
//!
//! Whitespace and comments are skipped. Doc comments (`///`) are not tokens:
//! they are collected into a side table keyed by the byte offset of the next
//! token, and the parser's caller attaches them to the item or parameter that
//! starts there. Invalid characters become diagnostics and are dropped, so the
//! parser only ever sees valid tokens.

use crate::diagnostic::{Code, Diagnostic};
use crate::span::{FileId, Span};
use logos::Logos;
use std::collections::HashMap;
use std::fmt;

/// Longest identifier accepted, in bytes.
pub const MAX_IDENT_LEN: usize = 256;

#[derive(Logos, Debug, Clone, Copy, PartialEq, Eq)]
#[logos(skip r"[ \t\r\n\f]+")]
#[logos(skip r"//([^/\n][^\n]*)?")]
#[logos(skip r"////[^\n]*")]
#[logos(skip r"/\*([^*]|\*+[^*/])*\*+/")]
pub enum Tok<'a> {
    #[regex(r"///([^/\n][^\n]*)?")]
    DocComment(&'a str),
    #[regex(r"/\*([^*]|\*+[^*/])*\**")]
    UnclosedComment,

    #[token("fn")]
    Fn,
    #[token("pub")]
    Pub,
    #[token("use")]
    Use,
    #[token("as")]
    As,
    #[token("struct")]
    Struct,
    #[token("const")]
    Const,
    #[token("let")]
    Let,
    #[token("var")]
    Var,
    #[token("if")]
    If,
    #[token("else")]
    Else,
    #[token("for")]
    For,
    #[token("in")]
    In,
    /// `max` in a loop header (`for i in 0..n max 16`); elsewhere `max` is a name.
    Max,
    #[token("break")]
    Break,
    #[token("continue")]
    Continue,
    #[token("return")]
    Return,
    /// A function body the parser skips, standing for its tokens (standard-library
    /// modules only, see [`crate::parser::parse_deferring_bodies`]); no text lexes to it.
    DeferredBody,
    /// Reserved so that `while` and `loop` get a helpful error: Patina has no unbounded loops.
    #[token("while")]
    While,
    #[token("loop")]
    Loop,
    #[token("texture")]
    Texture,
    #[token("volume")]
    Volume,
    #[token("material")]
    Material,
    #[token("true")]
    True,
    #[token("false")]
    False,

    #[regex(r"[A-Za-z_][A-Za-z0-9_]*")]
    Ident(&'a str),
    #[regex(r"[0-9]+u?")]
    #[regex(r"0[xX][0-9a-fA-F]+u?")]
    Int(&'a str),
    #[regex(r"[0-9]+\.[0-9]+([eE][+-]?[0-9]+)?")]
    #[regex(r"[0-9]+[eE][+-]?[0-9]+")]
    Float(&'a str),
    #[regex(r"#[0-9a-zA-Z]+")]
    Color(&'a str),
    /// Something that starts like a number but is not one, such as `0x`, `1e` or `1.5u`.
    #[regex(r"[0-9][0-9A-Za-z_]*", priority = 1)]
    #[regex(r"[0-9]+\.[0-9]+[A-Za-z_][0-9A-Za-z_]*", priority = 1)]
    BadNumber(&'a str),

    #[token("(")]
    LParen,
    #[token(")")]
    RParen,
    #[token("{")]
    LBrace,
    #[token("}")]
    RBrace,
    #[token("[")]
    LBracket,
    #[token("]")]
    RBracket,
    #[token(",")]
    Comma,
    #[token(";")]
    Semi,
    #[token(":")]
    Colon,
    #[token("::")]
    PathSep,
    #[token(".")]
    Dot,
    #[token("..")]
    DotDot,
    #[token("->")]
    Arrow,
    #[token("=")]
    Eq,
    #[token("==")]
    EqEq,
    #[token("!=")]
    NotEq,
    #[token("<")]
    Lt,
    #[token("<=")]
    Le,
    #[token(">")]
    Gt,
    #[token(">=")]
    Ge,
    #[token("+")]
    Plus,
    #[token("-")]
    Minus,
    #[token("*")]
    Star,
    #[token("/")]
    Slash,
    #[token("%")]
    Percent,
    #[token("!")]
    Bang,
    #[token("~")]
    Tilde,
    #[token("&")]
    Amp,
    #[token("|")]
    Pipe,
    #[token("^")]
    Caret,
    #[token("&&")]
    AndAnd,
    #[token("||")]
    OrOr,
    #[token("<<")]
    Shl,
    #[token(">>")]
    Shr,
    #[token("+=")]
    PlusEq,
    #[token("-=")]
    MinusEq,
    #[token("*=")]
    StarEq,
    #[token("/=")]
    SlashEq,
    #[token("%=")]
    PercentEq,
    #[token("&=")]
    AmpEq,
    #[token("|=")]
    PipeEq,
    #[token("^=")]
    CaretEq,
    #[token("<<=")]
    ShlEq,
    #[token(">>=")]
    ShrEq,
}

impl fmt::Display for Tok<'_> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Tok::Ident(s) => write!(f, "identifier `{s}`"),
            Tok::Int(s) | Tok::Float(s) => write!(f, "number `{s}`"),
            Tok::Color(s) => write!(f, "colour `{s}`"),
            Tok::BadNumber(s) => write!(f, "malformed number `{s}`"),
            Tok::DocComment(_) => write!(f, "doc comment"),
            other => write!(f, "`{}`", other.text()),
        }
    }
}

impl Tok<'_> {
    /// The fixed spelling of a keyword or punctuation token.
    pub fn text(&self) -> &'static str {
        match self {
            Tok::Fn => "fn",
            Tok::Pub => "pub",
            Tok::Use => "use",
            Tok::As => "as",
            Tok::Struct => "struct",
            Tok::Const => "const",
            Tok::Let => "let",
            Tok::Var => "var",
            Tok::If => "if",
            Tok::Else => "else",
            Tok::For => "for",
            Tok::In => "in",
            Tok::Max => "max",
            Tok::DeferredBody => "{ ... }",
            Tok::Break => "break",
            Tok::Continue => "continue",
            Tok::Return => "return",
            Tok::While => "while",
            Tok::Loop => "loop",
            Tok::Texture => "texture",
            Tok::Volume => "volume",
            Tok::Material => "material",
            Tok::True => "true",
            Tok::False => "false",
            Tok::LParen => "(",
            Tok::RParen => ")",
            Tok::LBrace => "{",
            Tok::RBrace => "}",
            Tok::LBracket => "[",
            Tok::RBracket => "]",
            Tok::Comma => ",",
            Tok::Semi => ";",
            Tok::Colon => ":",
            Tok::PathSep => "::",
            Tok::Dot => ".",
            Tok::DotDot => "..",
            Tok::Arrow => "->",
            Tok::Eq => "=",
            Tok::EqEq => "==",
            Tok::NotEq => "!=",
            Tok::Lt => "<",
            Tok::Le => "<=",
            Tok::Gt => ">",
            Tok::Ge => ">=",
            Tok::Plus => "+",
            Tok::Minus => "-",
            Tok::Star => "*",
            Tok::Slash => "/",
            Tok::Percent => "%",
            Tok::Bang => "!",
            Tok::Tilde => "~",
            Tok::Amp => "&",
            Tok::Pipe => "|",
            Tok::Caret => "^",
            Tok::AndAnd => "&&",
            Tok::OrOr => "||",
            Tok::Shl => "<<",
            Tok::Shr => ">>",
            Tok::PlusEq => "+=",
            Tok::MinusEq => "-=",
            Tok::StarEq => "*=",
            Tok::SlashEq => "/=",
            Tok::PercentEq => "%=",
            Tok::AmpEq => "&=",
            Tok::PipeEq => "|=",
            Tok::CaretEq => "^=",
            Tok::ShlEq => "<<=",
            Tok::ShrEq => ">>=",
            Tok::Ident(_) => "identifier",
            Tok::Int(_) | Tok::Float(_) => "number",
            Tok::Color(_) => "colour",
            Tok::BadNumber(_) => "number",
            Tok::DocComment(_) => "///",
            Tok::UnclosedComment => "/*",
        }
    }
}

/// The lexer's output: tokens with byte offsets, and doc comments by the
/// offset of the token that follows them.
#[derive(Debug, Default)]
pub struct Lexed<'a> {
    pub tokens: Vec<(usize, Tok<'a>, usize)>,
    pub docs: HashMap<usize, String>,
}

/// Splits `source` into tokens, reporting invalid input into `diags`.
pub fn lex<'a>(file: FileId, source: &'a str, diags: &mut Vec<Diagnostic>) -> Lexed<'a> {
    lex_range(file, source, 0, source.len(), diags)
}

/// [`lex`] for the bytes `start..end` of `source` (at a token's boundary),
/// with offsets into the whole of `source`.
pub fn lex_range<'a>(
    file: FileId,
    source: &'a str,
    start: usize,
    end: usize,
    diags: &mut Vec<Diagnostic>,
) -> Lexed<'a> {
    lex_with(file, source, start, end, false, diags)
}

/// [`lex`], with each top-level function's body (from the `{` after its `fn`
/// to the matching `}`) as one [`Tok::DeferredBody`] token: its bytes are
/// only scanned for braces and comments. A body whose braces do not close is
/// lexed as usual, for the parser to report.
pub fn lex_deferring_bodies<'a>(file: FileId, source: &'a str, diags: &mut Vec<Diagnostic>) -> Lexed<'a> {
    lex_with(file, source, 0, source.len(), true, diags)
}

/// The offset just past the `}` that closes the `{` at `open`, skipping
/// comments as the lexer does (line comments to the newline, block comments
/// to the first `*/`).
fn matching_brace(src: &[u8], open: usize) -> Option<usize> {
    let mut depth = 0usize;
    let mut i = open;
    while i < src.len() {
        match (src[i], src.get(i + 1)) {
            (b'{', _) => depth += 1,
            (b'}', _) => {
                depth = depth.checked_sub(1)?;
                if depth == 0 {
                    return Some(i + 1);
                }
            }
            (b'/', Some(b'/')) => {
                i = src[i..].iter().position(|&b| b == b'\n').map_or(src.len(), |n| i + n);
                continue;
            }
            (b'/', Some(b'*')) => {
                i = i + 2 + src.get(i + 2..)?.windows(2).position(|w| w == b"*/")? + 2;
                continue;
            }
            _ => {}
        }
        i += 1;
    }
    None
}

fn lex_with<'a>(
    file: FileId,
    source: &'a str,
    start: usize,
    end: usize,
    defer_bodies: bool,
    diags: &mut Vec<Diagnostic>,
) -> Lexed<'a> {
    let mut out = Lexed::default();
    // For deferred bodies: the nesting of all brackets, and whether a top-level `fn` awaits its body.
    let mut nesting = 0u32;
    let mut after_fn = false;
    let mut pending_doc: Option<String> = None;
    // `max` is a keyword only inside a `for` header, outside any parentheses
    // of it, and when it is not called like the `max` function.
    let mut for_header: Option<u32> = None;
    let mut depth = 0u32;
    // Bounds that are not character boundaries lex the whole text.
    let text = source.get(..end).unwrap_or(source);
    let mut lexer = Tok::lexer(text);
    lexer.bump(if text.is_char_boundary(start) { start } else { 0 });
    while let Some(result) = lexer.next() {
        let range = lexer.span();
        let span = Span::new(range.start, range.end);
        match result {
            Ok(Tok::DocComment(text)) => {
                let line = text.trim_start_matches("///");
                let line = line.strip_prefix(' ').unwrap_or(line);
                let doc = pending_doc.get_or_insert_with(String::new);
                if !doc.is_empty() {
                    doc.push('\n');
                }
                doc.push_str(line.trim_end());
            }
            Ok(Tok::BadNumber(text)) => {
                let whole = text.strip_suffix('.').filter(|d| !d.is_empty() && d.bytes().all(|b| b.is_ascii_digit()));
                let note = if text.contains('_') {
                    "digit separators such as `1_000` are not supported".to_string()
                } else if let Some(digits) = whole {
                    format!("write `{digits}.0`: a float literal has digits on both sides of the point")
                } else if text.contains('.') {
                    "a float literal has digits on both sides of the point and no suffix, such as `1.5` or `2.5e-3`"
                        .to_string()
                } else {
                    "write integers as `42`, `0xff` or `7u`, and floats as `1.5` or `1e3`".to_string()
                };
                diags.push(
                    Diagnostic::new(Code::InvalidLiteral, file, span, format!("malformed number `{text}`"))
                        .with_label("not a number")
                        .with_note(note),
                );
                // Stand in a valid number, so the parser does not report the same place again.
                out.tokens.push((range.start, Tok::Int("0"), range.end));
            }
            Ok(Tok::UnclosedComment) => {
                diags.push(
                    Diagnostic::new(
                        Code::InvalidToken,
                        file,
                        Span::new(range.start, range.start + 2),
                        "block comment is not closed",
                    )
                    .with_label("comment starts here"),
                );
            }
            Ok(mut tok) => {
                if defer_bodies {
                    match tok {
                        Tok::Fn if nesting == 0 => after_fn = true,
                        Tok::LBrace if nesting == 0 && after_fn => {
                            after_fn = false;
                            if let Some(close) = matching_brace(text.as_bytes(), range.start) {
                                if let Some(doc) = pending_doc.take() {
                                    out.docs.insert(range.start, doc);
                                }
                                out.tokens.push((range.start, Tok::DeferredBody, close));
                                lexer.bump(close - range.end);
                                continue;
                            }
                            nesting += 1;
                        }
                        Tok::LParen | Tok::LBracket | Tok::LBrace => nesting += 1,
                        Tok::RParen | Tok::RBracket | Tok::RBrace => nesting = nesting.saturating_sub(1),
                        _ => {}
                    }
                }
                match tok {
                    Tok::For => for_header = Some(depth),
                    Tok::LParen | Tok::LBracket => depth += 1,
                    Tok::RParen | Tok::RBracket => depth = depth.saturating_sub(1),
                    Tok::LBrace if for_header == Some(depth) => for_header = None,
                    Tok::Ident("max")
                        if for_header == Some(depth) && !lexer.remainder().trim_start().starts_with('(') =>
                    {
                        tok = Tok::Max
                    }
                    _ => {}
                }
                if let Tok::Ident(name) = tok {
                    if name.len() > MAX_IDENT_LEN {
                        diags.push(
                            Diagnostic::new(
                                Code::IdentifierTooLong,
                                file,
                                span,
                                format!("identifier is {} bytes long, the limit is {MAX_IDENT_LEN}", name.len()),
                            )
                            .with_label("identifier too long"),
                        );
                    }
                }
                if let Some(doc) = pending_doc.take() {
                    out.docs.insert(range.start, doc);
                }
                out.tokens.push((range.start, tok, range.end));
            }
            Err(()) => {
                let text = &source[range.clone()];
                let c = text.chars().next().unwrap_or('?');
                let message = format!("unexpected character `{}`", c.escape_debug());
                let d = Diagnostic::new(Code::InvalidToken, file, span, message).with_label("not a token");
                // Merge runs of adjacent bad characters into one diagnostic.
                match diags.last_mut() {
                    Some(last)
                        if last.code == Code::InvalidToken
                            && last.primary.span.end == span.start
                            && last.primary.file == file =>
                    {
                        last.primary.span.end = span.end;
                        last.message = "unexpected characters".to_string();
                    }
                    _ => diags.push(d),
                }
            }
        }
    }
    merge_trailing_points(file, &mut out.tokens, diags);
    out
}

/// `2.` written for `2.0`: an integer, then a point right after it, then
/// neither a second point (`0..8`) nor a name (`v.x`). Logos has no
/// lookahead, so the pair is found here; it becomes one malformed number.
fn merge_trailing_points(file: FileId, tokens: &mut Vec<(usize, Tok<'_>, usize)>, diags: &mut Vec<Diagnostic>) {
    let mut i = 0;
    while i + 1 < tokens.len() {
        let (start, end) = (tokens[i].0, tokens[i + 1].2);
        let next_glued = |k: usize| tokens.get(k).is_some_and(|t| t.0 == tokens[k - 1].2);
        let trailing = matches!(tokens[i].1, Tok::Int(d) if d.bytes().all(|b| b.is_ascii_digit()))
            && matches!(tokens[i + 1].1, Tok::Dot)
            && tokens[i + 1].0 == tokens[i].2
            && !(next_glued(i + 2) && matches!(tokens[i + 2].1, Tok::Ident(_) | Tok::Dot | Tok::DotDot));
        if trailing {
            let Tok::Int(digits) = tokens[i].1 else { unreachable!("matched above") };
            diags.push(
                Diagnostic::new(
                    Code::InvalidLiteral,
                    file,
                    Span::new(start, end),
                    format!("malformed number `{digits}.`"),
                )
                .with_label("not a number")
                .with_note(format!("write `{digits}.0`: a float literal has digits on both sides of the point")),
            );
            // A valid number stands in, so the parser does not report the same place again.
            tokens[i].2 = end;
            tokens.remove(i + 1);
        }
        i += 1;
    }
}
