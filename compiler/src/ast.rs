//! The abstract syntax tree that the parser builds.
//!
//! The AST mirrors the source closely and is only a stepping stone: name
//! resolution and type checking turn it into the typed IR ([`crate::tir`]).
//! Every node carries its byte [`Span`]. Expressions, statements and blocks
//! also carry their nesting `depth`, which the parser's actions compute as they
//! build the tree; a node deeper than [`MAX_DEPTH`] is replaced by an error node
//! at once, so no later recursive pass can overflow the stack.

use crate::span::Span;

/// Deepest nesting of expressions, statements and blocks accepted.
pub const MAX_DEPTH: u32 = 128;

#[derive(Debug, Clone, PartialEq)]
pub struct Ident {
    pub name: String,
    pub span: Span,
}

/// `a::b::c`: a name, possibly qualified by module names.
#[derive(Debug, Clone, PartialEq)]
pub struct Path {
    pub segments: Vec<Ident>,
    pub span: Span,
}

impl Path {
    pub fn last(&self) -> &Ident {
        // A path always has at least one segment; the grammar guarantees it.
        &self.segments[self.segments.len() - 1]
    }

    pub fn to_text(&self) -> String {
        self.segments.iter().map(|s| s.name.as_str()).collect::<Vec<_>>().join("::")
    }
}

#[derive(Debug, Clone, PartialEq)]
pub struct SourceFile {
    pub items: Vec<Item>,
}

#[derive(Debug, Clone, PartialEq)]
pub enum Item {
    Use(Box<UseDecl>),
    Fn(Box<FnDecl>),
    Struct(Box<StructDecl>),
    Const(Box<ConstDecl>),
    Entry(Box<EntryDecl>),
    /// An item the parser could not make sense of; already reported.
    Error,
}

#[derive(Debug, Clone, PartialEq)]
pub struct UseDecl {
    pub path: Path,
    pub tree: UseTree,
    pub span: Span,
}

#[derive(Debug, Clone, PartialEq)]
pub enum UseTree {
    /// `use noise;` or `use noise::fbm;`: the last segment is a module or an item.
    Single { alias: Option<Ident> },
    /// `use noise::{fbm, turbulence as turb};`
    List(Vec<UseName>),
    /// `use noise::*;`
    Glob,
}

#[derive(Debug, Clone, PartialEq)]
pub struct UseName {
    pub name: Ident,
    pub alias: Option<Ident>,
}

#[derive(Debug, Clone, PartialEq)]
pub struct Param {
    pub name: Ident,
    pub ty: TypeExpr,
    pub default: Option<Box<Expr>>,
    pub range: Option<Box<(Expr, Expr)>>,
    /// `in srgb` or `in linear`: a texture parameter's colour space.
    pub space: Option<Ident>,
    pub doc: Option<String>,
    pub span: Span,
}

#[derive(Debug, Clone, PartialEq)]
pub struct FnDecl {
    pub is_pub: bool,
    pub name: Ident,
    pub params: Vec<Param>,
    pub ret: TypeExpr,
    pub body: Body,
    pub doc: Option<String>,
    pub span: Span,
}

/// A function's body: parsed with its file, or, in a standard-library
/// module, deferred: kept as the span of its tokens and parsed the first time
/// it is asked for (a program that imports `noise` checks the few functions it
/// calls, so most bodies of a module are never parsed in a process).
#[derive(Debug, Clone)]
pub enum Body {
    Parsed(Block),
    Deferred(DeferredBody),
}

/// A body the parser skipped: the module's text, the body's span in it, and
/// the body once parsed (shared by every clone of the module's tree).
#[derive(Debug, Clone)]
pub struct DeferredBody {
    pub(crate) text: std::sync::Arc<str>,
    pub(crate) span: Span,
    pub(crate) parsed: std::sync::Arc<std::sync::OnceLock<(Block, bool)>>,
}

impl Body {
    /// The body's span, braces included.
    pub fn span(&self) -> Span {
        match self {
            Body::Parsed(b) => b.span,
            Body::Deferred(d) => d.span,
        }
    }

    /// The parsed block, parsing a deferred body now (once per process); the
    /// flag says whether that parse reported errors, which
    /// [`crate::parser::parse_deferred_body`] reports again for a file.
    pub fn block(&self) -> (&Block, bool) {
        match self {
            Body::Parsed(b) => (b, false),
            Body::Deferred(d) => {
                let (b, errors) = d.parsed.get_or_init(|| {
                    let mut diags = Vec::new();
                    let b = crate::parser::parse_deferred_body(crate::span::FileId(0), &d.text, d.span, &mut diags);
                    (b, diags.iter().any(crate::diagnostic::Diagnostic::is_error))
                });
                (b, *errors)
            }
        }
    }
}

/// Bodies are equal when their blocks are (a deferred one is parsed to compare).
impl PartialEq for Body {
    fn eq(&self, other: &Body) -> bool {
        self.block().0 == other.block().0
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum EntryKind {
    Texture,
    Volume,
    /// Returns `surface::Surface`: the channels a renderer shades with.
    Material,
}

#[derive(Debug, Clone, PartialEq)]
pub struct EntryDecl {
    pub kind: EntryKind,
    pub name: Ident,
    pub params: Vec<Param>,
    pub ret: TypeExpr,
    pub body: Block,
    pub doc: Option<String>,
    pub span: Span,
}

#[derive(Debug, Clone, PartialEq)]
pub struct FieldDecl {
    pub name: Ident,
    pub ty: TypeExpr,
    pub doc: Option<String>,
    pub span: Span,
}

#[derive(Debug, Clone, PartialEq)]
pub struct StructDecl {
    pub is_pub: bool,
    pub name: Ident,
    pub fields: Vec<FieldDecl>,
    pub doc: Option<String>,
    pub span: Span,
}

#[derive(Debug, Clone, PartialEq)]
pub struct ConstDecl {
    pub is_pub: bool,
    pub name: Ident,
    pub ty: Option<TypeExpr>,
    pub value: Expr,
    pub doc: Option<String>,
    pub span: Span,
}

#[derive(Debug, Clone, PartialEq)]
pub enum TypeExprKind {
    Named(Path),
    /// `[T; N]`
    Array(Box<TypeExpr>, Box<Expr>),
    Error,
}

#[derive(Debug, Clone, PartialEq)]
pub struct TypeExpr {
    pub kind: TypeExprKind,
    pub span: Span,
}

#[derive(Debug, Clone, PartialEq)]
pub struct Block {
    pub stmts: Vec<Stmt>,
    pub tail: Option<Box<Expr>>,
    pub span: Span,
    pub depth: u32,
}

#[derive(Debug, Clone, PartialEq)]
pub struct Stmt {
    pub kind: StmtKind,
    pub span: Span,
    pub depth: u32,
}

#[derive(Debug, Clone, PartialEq)]
pub enum StmtKind {
    /// `let x: T = e;` (`mutable == false`) or `var x: T = e;`.
    Let {
        mutable: bool,
        name: Ident,
        ty: Option<Box<TypeExpr>>,
        value: Option<Box<Expr>>,
    },
    /// `target = value;` or `target op= value;`
    Assign {
        target: Box<Expr>,
        op: Option<BinaryOp>,
        op_span: Span,
        value: Box<Expr>,
    },
    /// An `if` or a block in statement position.
    Expr(Box<Expr>),
    For {
        var: Ident,
        start: Box<Expr>,
        end: Box<Expr>,
        cap: Option<Box<Expr>>,
        body: Box<Block>,
    },
    Break,
    Continue,
    Return(Option<Box<Expr>>),
    /// A statement the parser could not make sense of; already reported.
    Error,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum BinaryOp {
    Add,
    Sub,
    Mul,
    Div,
    Rem,
    Eq,
    Ne,
    Lt,
    Le,
    Gt,
    Ge,
    And,
    Or,
    BitAnd,
    BitOr,
    BitXor,
    Shl,
    Shr,
}

impl BinaryOp {
    pub fn symbol(self) -> &'static str {
        match self {
            BinaryOp::Add => "+",
            BinaryOp::Sub => "-",
            BinaryOp::Mul => "*",
            BinaryOp::Div => "/",
            BinaryOp::Rem => "%",
            BinaryOp::Eq => "==",
            BinaryOp::Ne => "!=",
            BinaryOp::Lt => "<",
            BinaryOp::Le => "<=",
            BinaryOp::Gt => ">",
            BinaryOp::Ge => ">=",
            BinaryOp::And => "&&",
            BinaryOp::Or => "||",
            BinaryOp::BitAnd => "&",
            BinaryOp::BitOr => "|",
            BinaryOp::BitXor => "^",
            BinaryOp::Shl => "<<",
            BinaryOp::Shr => ">>",
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum UnaryOp {
    Neg,
    Not,
    BitNot,
}

impl UnaryOp {
    pub fn symbol(self) -> &'static str {
        match self {
            UnaryOp::Neg => "-",
            UnaryOp::Not => "!",
            UnaryOp::BitNot => "~",
        }
    }
}

#[derive(Debug, Clone, PartialEq)]
pub struct Arg {
    pub name: Option<Ident>,
    pub value: Expr,
}

#[derive(Debug, Clone, PartialEq)]
pub struct Expr {
    pub kind: ExprKind,
    pub span: Span,
    pub depth: u32,
}

#[derive(Debug, Clone, PartialEq)]
pub enum ExprKind {
    /// Integer literal text, such as `42`, `0xff` or `7u`.
    Int(String),
    /// Float literal text, such as `1.5` or `2e-3`.
    Float(String),
    Bool(bool),
    /// Colour literal text, such as `#e8e0d0`.
    Color(String),
    Path(Path),
    Unary(UnaryOp, Box<Expr>),
    Binary(BinaryOp, Box<Expr>, Box<Expr>),
    Call {
        callee: Path,
        args: Vec<Arg>,
    },
    Field(Box<Expr>, Ident),
    Index(Box<Expr>, Box<Expr>),
    /// `[a, b, c]`
    Array(Vec<Expr>),
    Paren(Box<Expr>),
    /// `if c { a } else { b }`; `else_` is a block or another `if`.
    If {
        cond: Box<Expr>,
        then: Box<Block>,
        else_: Option<Box<Expr>>,
    },
    Block(Box<Block>),
    /// An expression the parser could not make sense of, or one nested too deeply; already reported.
    Error,
}

impl Expr {
    pub fn new(kind: ExprKind, span: Span) -> Expr {
        let depth = 1 + match &kind {
            ExprKind::Int(_)
            | ExprKind::Float(_)
            | ExprKind::Bool(_)
            | ExprKind::Color(_)
            | ExprKind::Path(_)
            | ExprKind::Error => 0,
            ExprKind::Unary(_, e) | ExprKind::Field(e, _) | ExprKind::Paren(e) => e.depth,
            ExprKind::Binary(_, a, b) | ExprKind::Index(a, b) => a.depth.max(b.depth),
            ExprKind::Call { args, .. } => args.iter().map(|a| a.value.depth).max().unwrap_or(0),
            ExprKind::Array(items) => items.iter().map(|e| e.depth).max().unwrap_or(0),
            ExprKind::If { cond, then, else_ } => cond.depth.max(then.depth).max(else_.as_ref().map_or(0, |e| e.depth)),
            ExprKind::Block(b) => b.depth,
        };
        Expr { kind, span, depth }
    }

    pub fn error(span: Span) -> Expr {
        Expr { kind: ExprKind::Error, span, depth: 1 }
    }

    /// Whether this node was replaced because it nested too deeply.
    pub fn is_depth_error(&self) -> bool {
        matches!(self.kind, ExprKind::Error) && self.depth > MAX_DEPTH
    }
}

impl Stmt {
    pub fn new(kind: StmtKind, span: Span) -> Stmt {
        #[allow(clippy::borrowed_box)]
        let e = |e: &Box<Expr>| -> u32 { e.depth };
        let depth = 1 + match &kind {
            StmtKind::Let { value, .. } => value.as_ref().map_or(0, e),
            StmtKind::Assign { target, value, .. } => target.depth.max(value.depth),
            StmtKind::Expr(x) => x.depth,
            StmtKind::For { start, end, cap, body, .. } => {
                start.depth.max(end.depth).max(cap.as_ref().map_or(0, e)).max(body.depth)
            }
            StmtKind::Return(v) => v.as_ref().map_or(0, e),
            StmtKind::Break | StmtKind::Continue | StmtKind::Error => 0,
        };
        Stmt { kind, span, depth }
    }
}

impl Block {
    pub fn new(stmts: Vec<Stmt>, tail: Option<Box<Expr>>, span: Span) -> Block {
        let depth = 1 + stmts.iter().map(|s| s.depth).chain(tail.as_ref().map(|t| t.depth)).max().unwrap_or(0);
        Block { stmts, tail, span, depth }
    }
}
