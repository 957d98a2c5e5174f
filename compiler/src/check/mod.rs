//! Name resolution and type checking: AST to typed IR.
//!
//! [`check`] loads the root file and every module it uses (user modules
//! through a [`ModuleLoader`], the standard library from `patina-stdlib`),
//! declares every item, resolves signatures, then checks each function body
//! into a [`tir::Function`]. Passes over the finished IR follow: recursion
//! ([`post`]) and derivative uniformity ([`crate::uniformity`]).
//!
//! Errors never stop the checker: an expression that fails to check yields
//! `None`, and whatever used it stays silent, so one mistake gives one
//! diagnostic rather than a cascade.

mod expr;
mod post;
mod stmt;

use crate::arena::Handle;
use crate::ast::{self, Item, TypeExpr, TypeExprKind};
use crate::consteval::{self, ConstError};
use crate::diagnostic::{Code, Diagnostic};
use crate::intrinsics::Intrinsic;
use crate::parser;
use crate::span::{FileId, SourceMap, Span};
use crate::tir::{self, BuiltinInput, ConstValue, FunctionId, LocalId, Scalar, StructId, TextureKind, Type, TypeId};
use indexmap::IndexMap;
use rustc_hash::FxHashMap as HashMap;

/// Most parameters a function or entry point may have.
pub const MAX_PARAMS: usize = 64;
/// Most iterations a single loop may declare, as a constant bound or a `max` cap.
pub const MAX_LOOP_ITERATIONS: u32 = 1 << 16;
/// Largest array length.
pub const MAX_ARRAY_LEN: u32 = 1 << 16;
/// Largest size of any array type in bytes (arrays of arrays included).
pub const MAX_TYPE_BYTES: u64 = 1 << 20;
/// How deeply constants may be defined through other constants.
pub const MAX_CONST_DEPTH: u32 = 64;

/// Supplies the source of user modules named in `use` declarations.
pub trait ModuleLoader {
    /// Returns the display name and text of user module `name`, `Ok(None)` if
    /// there is none, or `Err` with a message if it exists but cannot be read.
    fn load(&mut self, name: &str) -> Result<Option<(String, String)>, String>;
}

/// A loader for programs that consist of one file and the standard library.
#[derive(Debug, Default)]
pub struct NoModules;

impl ModuleLoader for NoModules {
    fn load(&mut self, _name: &str) -> Result<Option<(String, String)>, String> {
        Ok(None)
    }
}

/// A loader over an in-memory map from module name to source.
#[derive(Debug, Default)]
pub struct MemoryModules(pub HashMap<String, String>);

impl ModuleLoader for MemoryModules {
    fn load(&mut self, name: &str) -> Result<Option<(String, String)>, String> {
        Ok(self.0.get(name).map(|text| (format!("{name}.ptn"), text.clone())))
    }
}

/// The result of checking a program.
#[derive(Debug)]
pub struct Compilation {
    pub sources: SourceMap,
    pub module: tir::Module,
    pub diagnostics: Vec<Diagnostic>,
}

impl Compilation {
    pub fn has_errors(&self) -> bool {
        self.diagnostics.iter().any(Diagnostic::is_error)
    }

    /// The result for a root file too large to read: one E0005 diagnostic.
    pub fn source_too_large(name: &str, len: u64) -> Compilation {
        let mut sources = SourceMap::new();
        let file = sources.add(name, "");
        let d = Diagnostic::new(
            Code::SourceTooLarge,
            file,
            Span::default(),
            format!("source file is {len} bytes, the limit is {}", parser::MAX_SOURCE_LEN),
        );
        Compilation { sources, module: tir::Module::default(), diagnostics: vec![d] }
    }

    /// One more diagnostic (such as a backend's internal error), rendered against these sources.
    pub fn render_one(&self, d: &Diagnostic) -> String {
        crate::diagnostic::render_plain(&self.sources, std::slice::from_ref(d))
    }

    /// The diagnostics as a user sees them in a terminal, without colour.
    pub fn render(&self) -> String {
        crate::diagnostic::render_plain(&self.sources, &self.diagnostics)
    }
}

/// Checks a program whose root file is `root_name` with text `root_text`.
pub fn check(root_name: &str, root_text: &str, loader: &mut dyn ModuleLoader) -> Compilation {
    checked(root_name, root_text, loader, false)
}

/// [`check`], checking the body of every standard-library function the
/// program imports, called or not ([`check`] checks those it calls: the
/// library is known to check cleanly, and a program calls few of its
/// functions). For tests of the library itself.
pub fn check_all_bodies(root_name: &str, root_text: &str, loader: &mut dyn ModuleLoader) -> Compilation {
    checked(root_name, root_text, loader, true)
}

fn checked(root_name: &str, root_text: &str, loader: &mut dyn ModuleLoader, all_bodies: bool) -> Compilation {
    let mut c = Checker::new();
    c.all_std_bodies = all_bodies;
    c.run(root_name, root_text, loader);
    c.diags.sort_by_key(|d| (d.primary.file, d.primary.span.start, d.code));
    c.diags.dedup();
    Compilation { sources: c.sources, module: c.tir, diagnostics: c.diags }
}

/// [`check`] of a file's bytes: text that is not UTF-8 is one E0009
/// diagnostic at the first bad byte (shown against the text with each bad
/// sequence replaced), and nothing is checked.
pub fn check_bytes(root_name: &str, bytes: &[u8], loader: &mut dyn ModuleLoader) -> Compilation {
    match std::str::from_utf8(bytes) {
        Ok(text) => check(root_name, text, loader),
        Err(e) => {
            let at = e.valid_up_to();
            let bad = e.error_len().unwrap_or(bytes.len() - at).max(1);
            let mut sources = SourceMap::new();
            let text = String::from_utf8_lossy(bytes).into_owned();
            // The replacement character is three bytes where the bad sequence was `bad`.
            let file = sources.add(root_name, text);
            let d = Diagnostic::new(
                Code::InvalidEncoding,
                file,
                Span::new(at, at + 3),
                format!("the file is not valid UTF-8: byte {at} starts a bad sequence of {bad} byte(s)"),
            )
            .with_label("not UTF-8")
            .with_note("save the file as UTF-8");
            Compilation { sources, module: tir::Module::default(), diagnostics: vec![d] }
        }
    }
}

pub(crate) type ModIdx = usize;

/// What a name in module scope refers to.
#[derive(Clone, Debug, PartialEq)]
pub(crate) enum Def {
    Functions(Vec<FunctionId>),
    Struct(StructId),
    Const(usize),
    Module(ModIdx),
    /// Two glob imports bring this name from different places.
    Ambiguous(Vec<String>),
    /// An import that failed and was reported; uses of it stay silent.
    Unresolved,
}

#[derive(Clone, Debug)]
pub(crate) struct Binding {
    pub def: Def,
    pub span: Span,
    /// The module an imported name comes from.
    pub imported_from: Option<String>,
    pub from_glob: bool,
}

pub(crate) struct ModuleInfo {
    pub name: String,
    pub file: FileId,
    /// Shared: the standard library's trees are parsed once per process.
    pub ast: std::sync::Arc<ast::SourceFile>,
    /// Names defined in this module (what other modules can import).
    pub items: IndexMap<String, (Def, Span, bool)>,
    /// Names visible inside this module: its items and its imports.
    pub scope: IndexMap<String, Binding>,
    /// Where the lexer or parser reported errors; items containing one are not body-checked.
    pub syntax_errors: Vec<Span>,
    /// A standard-library module: its function bodies are checked when called ([`Checker::check_called`]).
    pub is_std: bool,
}

/// A parameter after its type, default and range are resolved.
pub(crate) struct ResolvedParam {
    pub name: String,
    pub ty: Option<TypeId>,
    pub default: Option<ConstValue>,
    /// A default was written but could not be evaluated (and was reported).
    pub default_failed: bool,
    pub range: Option<(f64, f64)>,
    pub color_space: tir::ColorSpace,
}

/// A function's signature, known before any body is checked.
#[derive(Clone, Debug)]
pub(crate) struct Sig {
    pub name: String,
    pub params: Vec<(String, TypeId)>,
    pub defaults: Vec<Option<ConstValue>>,
    /// Parameters whose default failed to evaluate: calls may leave them out silently.
    pub failed_defaults: Vec<bool>,
    pub ret: TypeId,
    pub span: Span,
    /// The span of the function's name, for labels that point at a definition.
    pub name_span: Span,
    pub file: FileId,
    pub is_pub: bool,
}

pub(crate) enum ConstState {
    Pending { module: ModIdx, decl: ast::ConstDecl },
    InProgress,
    Done { id: Option<tir::ConstId>, value: Option<(ConstValue, TypeId)>, abstract_value: Option<Abstract> },
}

/// A literal whose type is not fixed yet: `1` may become an int, a uint or a
/// float, `1.0` a float, according to where it is used.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) enum Abstract {
    Int(i64),
    Float(f64),
}

/// A checked expression.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Typed {
    pub id: tir::ExprId,
    pub ty: TypeId,
    pub abs: Option<Abstract>,
    pub span: Span,
}

/// Names a function body sees besides module scope.
#[derive(Clone, Copy, Debug)]
pub(crate) enum LocalRef {
    Local(LocalId),
    Uniform(u32, TypeId),
}

/// The function being checked.
pub(crate) struct FnState {
    pub module: ModIdx,
    pub func: tir::Function,
    pub scopes: Vec<Vec<(String, LocalRef, Span)>>,
    pub blocks: Vec<Vec<tir::Statement>>,
    pub loop_depth: u32,
    pub local_spans: Vec<Span>,
    pub reads: Vec<u32>,
    pub stores: Vec<u32>,
    /// Locals whose declaration failed; errors about them are not repeated.
    pub poisoned: Vec<LocalId>,
    /// Array literals made only of untyped literals, with their values: like
    /// a literal, `[1, 2]` becomes a `[float; 2]` where one is needed.
    pub abstract_arrays: HashMap<tir::ExprId, Vec<Abstract>>,
    /// Set while checking a constant expression, where calls are not allowed.
    pub is_const: bool,
}

pub(crate) struct Checker {
    pub sources: SourceMap,
    pub tir: tir::Module,
    pub diags: Vec<Diagnostic>,
    pub modules: Vec<ModuleInfo>,
    pub module_keys: HashMap<String, ModIdx>,
    pub sigs: Vec<Sig>,
    pub consts: Vec<ConstState>,
    pub cur: FnState,
    pub t: CommonTypes,
    /// The span of each struct's name, indexed like `tir.structs`.
    pub struct_name_spans: Vec<Span>,
    /// Functions by module and declaration span, to find an item's function quickly.
    pub fn_by_span: HashMap<(ModIdx, Span), FunctionId>,
    /// How deeply constant definitions are being resolved through each other.
    pub const_depth: u32,
    /// The type name as the user wrote it in the constructor being checked (`color`, not `vec3`).
    pub written_name: Option<String>,
    /// Check every standard-library function body, not only those called.
    pub all_std_bodies: bool,
    /// Standard-library functions whose bodies are not checked yet, by
    /// function index: their module and item index.
    pub deferred: Vec<Option<(ModIdx, usize)>>,
}

/// Handles of the types the checker uses all the time.
#[derive(Clone, Copy, Debug)]
pub(crate) struct CommonTypes {
    pub bool_: TypeId,
    pub int: TypeId,
    pub uint: TypeId,
    pub float: TypeId,
}

pub(crate) const BUILTIN_TYPES: &[&str] = &[
    "bool",
    "int",
    "uint",
    "float",
    "vec2",
    "vec3",
    "vec4",
    "ivec2",
    "ivec3",
    "ivec4",
    "uvec2",
    "uvec3",
    "uvec4",
    "bvec2",
    "bvec3",
    "bvec4",
    "mat2",
    "mat3",
    "mat4",
    "color",
    "texture2d",
    "texture3d",
    "texture2d_array",
    "texturecube",
];

pub(crate) fn builtin_type(name: &str) -> Option<Type> {
    let v = |size, scalar| Some(Type::Vector { size, scalar });
    match name {
        "bool" => Some(Type::Scalar(Scalar::Bool)),
        "int" => Some(Type::Scalar(Scalar::Int)),
        "uint" => Some(Type::Scalar(Scalar::Uint)),
        "float" => Some(Type::Scalar(Scalar::Float)),
        "vec2" => v(2, Scalar::Float),
        "vec3" | "color" => v(3, Scalar::Float),
        "vec4" => v(4, Scalar::Float),
        "ivec2" => v(2, Scalar::Int),
        "ivec3" => v(3, Scalar::Int),
        "ivec4" => v(4, Scalar::Int),
        "uvec2" => v(2, Scalar::Uint),
        "uvec3" => v(3, Scalar::Uint),
        "uvec4" => v(4, Scalar::Uint),
        "bvec2" => v(2, Scalar::Bool),
        "bvec3" => v(3, Scalar::Bool),
        "bvec4" => v(4, Scalar::Bool),
        "mat2" => Some(Type::Matrix { size: 2 }),
        "mat3" => Some(Type::Matrix { size: 3 }),
        "mat4" => Some(Type::Matrix { size: 4 }),
        "texture2d" => Some(Type::Texture(TextureKind::Texture2d)),
        "texture3d" => Some(Type::Texture(TextureKind::Texture3d)),
        "texture2d_array" => Some(Type::Texture(TextureKind::Texture2dArray)),
        "texturecube" => Some(Type::Texture(TextureKind::TextureCube)),
        _ => None,
    }
}

/// Whether `name` is reserved by the language: a built-in type, function or input.
pub(crate) fn is_builtin_name(name: &str) -> bool {
    builtin_type(name).is_some() || Intrinsic::from_name(name).is_some() || BuiltinInput::from_name(name).is_some()
}

impl FnState {
    fn empty(t: &CommonTypes) -> FnState {
        FnState::new(0, tir::Function::new("", "", t.float, FileId(0), Span::default()))
    }

    fn new(module: ModIdx, func: tir::Function) -> FnState {
        FnState {
            module,
            func,
            scopes: vec![Vec::new()],
            blocks: vec![Vec::new()],
            loop_depth: 0,
            local_spans: Vec::new(),
            reads: Vec::new(),
            stores: Vec::new(),
            poisoned: Vec::new(),
            abstract_arrays: HashMap::default(),
            is_const: false,
        }
    }
}

/// The parsed tree of a standard-library module, parsed once per process,
/// its function bodies when first checked ([`parser::parse_deferring_bodies`]).
/// The library parses cleanly (a test checks it), so no diagnostics are kept;
/// if it ever did not, it is parsed afresh so the diagnostics are reported
/// (a body's, when it is checked: [`Checker::check_function`]).
fn std_ast(name: &str, text: &str, file: FileId, diags: &mut Vec<Diagnostic>) -> std::sync::Arc<ast::SourceFile> {
    use std::sync::{Arc, Mutex, OnceLock};
    static CACHE: OnceLock<Mutex<HashMap<String, Arc<ast::SourceFile>>>> = OnceLock::new();
    let cache = CACHE.get_or_init(|| Mutex::new(HashMap::default()));
    if let Some(ast) = cache.lock().ok().and_then(|c| c.get(name).cloned()) {
        return ast;
    }
    let mut own = Vec::new();
    let ast = Arc::new(parser::parse_deferring_bodies(file, text, &mut own));
    if own.is_empty() {
        if let Ok(mut c) = cache.lock() {
            c.insert(name.to_string(), Arc::clone(&ast));
        }
    }
    diags.extend(own);
    ast
}

/// Levenshtein suggestions for a misspelt name.
pub(crate) fn suggest<'a>(name: &str, candidates: impl Iterator<Item = &'a str>) -> Option<String> {
    let mut best: Option<(usize, &str)> = None;
    for c in candidates {
        if c == name {
            continue;
        }
        let d = strsim::osa_distance(name, c);
        let limit = (name.chars().count() / 3).max(1);
        if d <= limit && best.is_none_or(|(bd, _)| d < bd) {
            best = Some((d, c));
        }
    }
    best.map(|(_, c)| c.to_string())
}

impl Checker {
    fn new() -> Checker {
        let mut tir = tir::Module::default();
        let t = CommonTypes {
            bool_: tir.types.insert(Type::Scalar(Scalar::Bool)),
            int: tir.types.insert(Type::Scalar(Scalar::Int)),
            uint: tir.types.insert(Type::Scalar(Scalar::Uint)),
            float: tir.types.insert(Type::Scalar(Scalar::Float)),
        };
        for size in 2..=4 {
            tir.types.insert(Type::Vector { size, scalar: Scalar::Float });
        }
        Checker {
            sources: SourceMap::new(),
            tir,
            diags: Vec::new(),
            modules: Vec::new(),
            module_keys: HashMap::default(),
            sigs: Vec::new(),
            consts: Vec::new(),
            cur: FnState::empty(&t),
            t,
            struct_name_spans: Vec::new(),
            fn_by_span: HashMap::default(),
            const_depth: 0,
            written_name: None,
            all_std_bodies: false,
            deferred: Vec::new(),
        }
    }

    pub(crate) fn intern(&mut self, t: Type) -> TypeId {
        self.tir.types.insert(t)
    }

    pub(crate) fn type_name(&self, t: TypeId) -> String {
        self.tir.type_name(t)
    }

    pub(crate) fn error(&mut self, d: Diagnostic) {
        self.diags.push(d);
    }

    pub(crate) fn file_of(&self, m: ModIdx) -> FileId {
        self.modules[m].file
    }

    fn run(&mut self, root_name: &str, root_text: &str, loader: &mut dyn ModuleLoader) {
        let root = self.add_module("main".to_string(), root_name, root_text, false);
        self.module_keys.insert("local::main".to_string(), root);
        // The scene renderer (`crate::scene`) wraps a material in calls to `std::scene`.
        let has_material = self.modules[root]
            .ast
            .items
            .iter()
            .any(|i| matches!(i, Item::Entry(e) if e.kind == ast::EntryKind::Material));
        if has_material {
            let seg = |name: &str| ast::Ident { name: name.to_string(), span: Span::default() };
            self.ensure_module(&[seg("std"), seg("scene")], loader);
            // The scene renderer finds the functions it calls by their checked parameters.
            self.all_std_bodies = true;
        }
        self.load_imports(loader);
        for m in 0..self.modules.len() {
            self.declare_items(m);
        }
        for m in 0..self.modules.len() {
            self.resolve_imports(m);
        }
        self.check_struct_recursion();
        for m in 0..self.modules.len() {
            self.resolve_signatures(m);
        }
        for i in 0..self.consts.len() {
            self.resolve_const(i);
        }
        for m in 0..self.modules.len() {
            self.check_bodies(m, m == root);
        }
        self.check_called();
        self.check_recursion();
        crate::uniformity::check(&self.tir, &mut self.diags);
        // The validator guards the backends against checker bugs; it only runs on
        // programs the checker accepted, since failed checks leave partial IR.
        if !self.diags.iter().any(Diagnostic::is_error) {
            let internal = crate::valid::validate(&self.tir);
            self.diags.extend(internal);
        }
        // After a syntax error, names from the lost code look undefined: those reports are follow-on errors.
        let broken_files: Vec<FileId> =
            self.modules.iter().filter(|m| !m.syntax_errors.is_empty()).map(|m| m.file).collect();
        self.diags.retain(|d| {
            !(broken_files.contains(&d.primary.file)
                && matches!(d.code, Code::UnknownName | Code::UnknownType | Code::MissingReturn | Code::UnusedVariable))
        });
    }

    fn add_module(&mut self, name: String, file_name: &str, text: &str, is_std: bool) -> ModIdx {
        // An oversized file is only reported, so its text is not kept for rendering.
        let kept = if text.len() > parser::MAX_SOURCE_LEN { "" } else { text };
        let file = self.sources.add(file_name, kept);
        let before = self.diags.len();
        let ast = if is_std {
            std_ast(&name, text, file, &mut self.diags)
        } else {
            std::sync::Arc::new(parser::parse(file, text, &mut self.diags))
        };
        let syntax_errors = self.diags[before..].iter().filter(|d| d.is_error()).map(|d| d.primary.span).collect();
        self.modules.push(ModuleInfo {
            name,
            file,
            ast,
            items: IndexMap::new(),
            scope: IndexMap::new(),
            syntax_errors,
            is_std,
        });
        self.modules.len() - 1
    }

    /// Where a `use` path's module lives: `std::m`, `local::m`, or a bare `m`
    /// (the standard library's if it has one, else a user module).
    fn module_key(segments: &[ast::Ident]) -> Option<(String, String)> {
        match segments {
            [root, m] if root.name == "std" => Some(("std".into(), m.name.clone())),
            [root, m] if root.name == "local" => Some(("local".into(), m.name.clone())),
            [m] if patina_stdlib::source(&m.name).is_some() => Some(("std".into(), m.name.clone())),
            [m] => Some(("local".into(), m.name.clone())),
            _ => None,
        }
    }

    /// Finds or loads the module a path names. Returns `None` if there is none.
    fn ensure_module(
        &mut self,
        segments: &[ast::Ident],
        loader: &mut dyn ModuleLoader,
    ) -> Option<Result<ModIdx, String>> {
        let (root, name) = Self::module_key(segments)?;
        let key = format!("{root}::{name}");
        if let Some(&m) = self.module_keys.get(&key) {
            return Some(Ok(m));
        }
        let loaded = if root == "std" {
            patina_stdlib::source(&name).map(|text| (format!("<std>/{name}.ptn"), text.to_string()))
        } else {
            match loader.load(&name) {
                Ok(l) => l,
                Err(e) => return Some(Err(e)),
            }
        };
        let (file_name, text) = loaded?;
        let display = if root == "std" { key.clone() } else { name.clone() };
        let m = self.add_module(display, &file_name, &text, root == "std");
        self.module_keys.insert(key, m);
        Some(Ok(m))
    }

    /// Loads every module reachable through `use`, breadth first.
    fn load_imports(&mut self, loader: &mut dyn ModuleLoader) {
        let mut next = 0;
        while next < self.modules.len() {
            let uses: Vec<ast::UseDecl> = self.modules[next]
                .ast
                .items
                .iter()
                .filter_map(|i| if let Item::Use(u) = i { Some((**u).clone()) } else { None })
                .collect();
            let file = self.modules[next].file;
            for u in uses {
                // `use a::b;` may name module `a::b` or item `b` of module `a`.
                let segs = &u.path.segments;
                let as_module = match u.tree {
                    ast::UseTree::Single { .. } => self.peek_module(segs),
                    _ => true,
                };
                let module_segs = if as_module { &segs[..] } else { &segs[..segs.len() - 1] };
                if module_segs.is_empty() {
                    continue;
                }
                match self.ensure_module(module_segs, loader) {
                    Some(Ok(_)) => {}
                    Some(Err(msg)) => {
                        let span = module_segs[0].span.to(module_segs[module_segs.len() - 1].span);
                        self.error(
                            Diagnostic::new(Code::UnknownModule, file, span, "module could not be read")
                                .with_label("imported here")
                                .with_note(msg),
                        );
                    }
                    None => {
                        let span = module_segs[0].span.to(module_segs[module_segs.len() - 1].span);
                        let text: Vec<&str> = module_segs.iter().map(|s| s.name.as_str()).collect();
                        let mut d = Diagnostic::new(
                            Code::UnknownModule,
                            file,
                            span,
                            format!("no module named `{}`", text.join("::")),
                        )
                        .with_label("not found");
                        let last = &module_segs[module_segs.len() - 1].name;
                        if let Some(s) = suggest(last, patina_stdlib::MODULES.iter().map(|(n, _)| *n)) {
                            d = d.with_note(format!("the standard library has a module `{s}`"));
                        }
                        self.error(d);
                    }
                }
            }
            next += 1;
        }
    }

    /// Whether `segs` as a whole names a module that exists or can be loaded.
    fn peek_module(&self, segs: &[ast::Ident]) -> bool {
        match segs {
            // A one-segment `use x;` always names a module.
            [_] => true,
            [root, _] if root.name == "std" || root.name == "local" => true,
            // `use noise::fbm;` where `noise` is a module: an item import.
            _ => false,
        }
    }

    pub(crate) fn module_by_path(&self, segs: &[ast::Ident]) -> Option<ModIdx> {
        let (root, name) = Self::module_key(segs)?;
        self.module_keys.get(&format!("{root}::{name}")).copied()
    }

    fn define(&mut self, m: ModIdx, name: &ast::Ident, def: Def, is_pub: bool) {
        let file = self.file_of(m);
        if is_builtin_name(&name.name) {
            self.error(
                Diagnostic::new(
                    Code::BuiltinRedefined,
                    file,
                    name.span,
                    format!("`{}` is a built-in name and cannot be redefined", name.name),
                )
                .with_label("defined here"),
            );
            return;
        }
        let module = &mut self.modules[m];
        match (module.items.get_mut(&name.name), def) {
            (Some((Def::Functions(set), _, _)), Def::Functions(more)) => {
                set.extend(more.iter().copied());
                if let Some(Binding { def: Def::Functions(visible), .. }) = module.scope.get_mut(&name.name) {
                    visible.extend(more);
                }
            }
            (Some((_, prev, _)), _) => {
                let prev = *prev;
                self.error(
                    Diagnostic::new(
                        Code::DuplicateDefinition,
                        file,
                        name.span,
                        format!("`{}` is defined more than once", name.name),
                    )
                    .with_label("defined again here")
                    .with_secondary(file, prev, "first defined here"),
                );
            }
            (None, def) => {
                module.items.insert(name.name.clone(), (def.clone(), name.span, is_pub));
                module
                    .scope
                    .insert(name.name.clone(), Binding { def, span: name.span, imported_from: None, from_glob: false });
            }
        }
    }

    fn declare_items(&mut self, m: ModIdx) {
        let ast = std::sync::Arc::clone(&self.modules[m].ast);
        let items = &ast.items;
        let file = self.file_of(m);
        let module_name = self.modules[m].name.clone();
        for item in items {
            match item {
                Item::Struct(s) => {
                    let id = self.tir.structs.append(
                        tir::StructDef {
                            name: s.name.name.clone(),
                            module: module_name.clone(),
                            fields: Vec::new(),
                            doc: s.doc.clone(),
                            file,
                        },
                        s.span,
                    );
                    self.struct_name_spans.push(s.name.span);
                    self.define(m, &s.name, Def::Struct(id), s.is_pub);
                }
                Item::Fn(f) => {
                    let mut func = tir::Function::new(&f.name.name, &module_name, self.t.float, file, f.span);
                    func.is_pub = f.is_pub;
                    func.doc = f.doc.clone();
                    let id = self.tir.functions.append(func, f.span);
                    self.fn_by_span.insert((m, f.span), id);
                    self.sigs.push(Sig {
                        name: f.name.name.clone(),
                        params: Vec::new(),
                        defaults: Vec::new(),
                        failed_defaults: Vec::new(),
                        ret: self.t.float,
                        span: f.span,
                        name_span: f.name.span,
                        file,
                        is_pub: f.is_pub,
                    });
                    self.define(m, &f.name, Def::Functions(vec![id]), f.is_pub);
                }
                Item::Const(c) => {
                    self.consts.push(ConstState::Pending { module: m, decl: (**c).clone() });
                    let idx = self.consts.len() - 1;
                    self.define(m, &c.name, Def::Const(idx), c.is_pub);
                }
                Item::Entry(_) | Item::Use(_) | Item::Error => {}
            }
        }
    }

    fn resolve_imports(&mut self, m: ModIdx) {
        let uses: Vec<ast::UseDecl> = self.modules[m]
            .ast
            .items
            .iter()
            .filter_map(|i| if let Item::Use(u) = i { Some((**u).clone()) } else { None })
            .collect();
        for u in uses {
            let segs = &u.path.segments;
            match &u.tree {
                ast::UseTree::Single { alias } => {
                    if self.peek_module(segs) {
                        let name = alias.clone().unwrap_or_else(|| segs[segs.len() - 1].clone());
                        match self.module_by_path(segs) {
                            Some(target) => {
                                let from = self.modules[target].name.clone();
                                self.bind_import(m, &name, Def::Module(target), from, false);
                            }
                            None => self.bind_import(m, &name, Def::Unresolved, String::new(), false),
                        }
                    } else if segs.len() >= 2 {
                        let Some(target) = self.module_by_path(&segs[..segs.len() - 1]) else {
                            let name = alias.clone().unwrap_or_else(|| segs[segs.len() - 1].clone());
                            self.bind_import(m, &name, Def::Unresolved, String::new(), false);
                            continue;
                        };
                        let item = &segs[segs.len() - 1];
                        self.import_item(m, target, item, alias.as_ref());
                    }
                }
                ast::UseTree::List(names) => {
                    let Some(target) = self.module_by_path(segs) else {
                        for n in names {
                            let name = n.alias.clone().unwrap_or_else(|| n.name.clone());
                            self.bind_import(m, &name, Def::Unresolved, String::new(), false);
                        }
                        continue;
                    };
                    let mut listed: HashMap<String, Span> = HashMap::default();
                    for n in names {
                        let bound = n.alias.as_ref().unwrap_or(&n.name);
                        if let Some(prev) = listed.insert(bound.name.clone(), bound.span) {
                            let file = self.file_of(m);
                            self.error(
                                Diagnostic::new(
                                    Code::DuplicateDefinition,
                                    file,
                                    bound.span,
                                    format!("`{}` is imported twice", bound.name),
                                )
                                .with_label("imported again here")
                                .with_secondary(file, prev, "first imported here"),
                            );
                            continue;
                        }
                        self.import_item(m, target, &n.name, n.alias.as_ref());
                    }
                }
                ast::UseTree::Glob => {
                    let Some(target) = self.module_by_path(segs) else { continue };
                    let from = self.modules[target].name.clone();
                    let items: Vec<(String, Def)> = self.modules[target]
                        .items
                        .iter()
                        .filter(|(_, (_, _, is_pub))| *is_pub)
                        .map(|(n, (d, _, _))| (n.clone(), d.clone()))
                        .collect();
                    for (name, def) in items {
                        let ident = ast::Ident { name, span: u.span };
                        self.bind_import(m, &ident, def, from.clone(), true);
                    }
                }
            }
        }
    }

    fn import_item(&mut self, m: ModIdx, target: ModIdx, item: &ast::Ident, alias: Option<&ast::Ident>) {
        let file = self.file_of(m);
        let from = self.modules[target].name.clone();
        let found = self.modules[target].items.get(&item.name).cloned();
        match found {
            None => {
                let mut d = Diagnostic::new(
                    Code::UnknownImport,
                    file,
                    item.span,
                    format!("module `{from}` has no item `{}`", item.name),
                )
                .with_label("not found");
                let names: Vec<String> = self.modules[target].items.keys().cloned().collect();
                if let Some(s) = suggest(&item.name, names.iter().map(String::as_str)) {
                    d = d.with_note(format!("did you mean `{s}`?"));
                }
                self.error(d);
                let name = alias.cloned().unwrap_or_else(|| item.clone());
                self.bind_import(m, &name, Def::Unresolved, String::new(), false);
            }
            Some((_, def_span, false)) => {
                let name = alias.cloned().unwrap_or_else(|| item.clone());
                self.bind_import(m, &name, Def::Unresolved, String::new(), false);
                let tfile = self.file_of(target);
                self.error(
                    Diagnostic::new(
                        Code::PrivateItem,
                        file,
                        item.span,
                        format!("`{}` is private to module `{from}`", item.name),
                    )
                    .with_label("not public")
                    .with_secondary(tfile, def_span, "defined here without `pub`"),
                );
            }
            Some((def, _, true)) => {
                let name = alias.cloned().unwrap_or_else(|| item.clone());
                self.bind_import(m, &name, def, from, false);
            }
        }
    }

    fn bind_import(&mut self, m: ModIdx, name: &ast::Ident, def: Def, from: String, glob: bool) {
        let file = self.file_of(m);
        if def == Def::Unresolved {
            let scope = &mut self.modules[m].scope;
            if !scope.contains_key(&name.name) {
                scope.insert(
                    name.name.clone(),
                    Binding { def, span: name.span, imported_from: Some(from), from_glob: false },
                );
            }
            return;
        }
        if is_builtin_name(&name.name) {
            if !glob {
                self.error(
                    Diagnostic::new(
                        Code::BuiltinRedefined,
                        file,
                        name.span,
                        format!("`{}` is a built-in name and cannot be imported", name.name),
                    )
                    .with_label("imported here")
                    .with_note("import it under another name with `as`"),
                );
            }
            return;
        }
        let module = &mut self.modules[m];
        match module.scope.get_mut(&name.name) {
            None => {
                module.scope.insert(
                    name.name.clone(),
                    Binding { def, span: name.span, imported_from: Some(from), from_glob: glob },
                );
            }
            Some(existing) => {
                if existing.def == def {
                    return;
                }
                if glob {
                    // A glob never overrides an explicit name; two globs make the name ambiguous.
                    if existing.from_glob {
                        let prev = existing.imported_from.clone().unwrap_or_default();
                        existing.def = Def::Ambiguous(vec![prev, from]);
                    }
                    return;
                }
                if existing.from_glob {
                    *existing = Binding { def, span: name.span, imported_from: Some(from), from_glob: false };
                    return;
                }
                let prev_span = existing.span;
                let d = match &existing.imported_from {
                    None => Diagnostic::new(
                        Code::ImportConflict,
                        file,
                        name.span,
                        format!("`{}` is imported from `{from}` and also defined in this module", name.name),
                    )
                    .with_label("imported here")
                    .with_secondary(file, prev_span, "defined here")
                    .with_note(format!(
                        "shadowing must be explicit: import it under another name, such as `{} as {}_{}`",
                        name.name,
                        from.rsplit("::").next().unwrap_or("m"),
                        name.name
                    )),
                    Some(prev) => Diagnostic::new(
                        Code::DuplicateDefinition,
                        file,
                        name.span,
                        format!("`{}` is imported from both `{prev}` and `{from}`", name.name),
                    )
                    .with_label("imported again here")
                    .with_secondary(file, prev_span, "first imported here"),
                };
                // Which one was meant is unclear, so uses of the name stay silent.
                if let Some(b) = self.modules[m].scope.get_mut(&name.name) {
                    b.def = Def::Unresolved;
                }
                self.error(d);
            }
        }
    }

    /// Resolves a type written in the source, reporting errors.
    pub(crate) fn resolve_type(&mut self, m: ModIdx, te: &TypeExpr) -> Option<TypeId> {
        let file = self.file_of(m);
        match &te.kind {
            TypeExprKind::Error => None,
            TypeExprKind::Named(path) => {
                if path.segments.len() == 1 {
                    let name = &path.segments[0].name;
                    if let Some(t) = builtin_type(name) {
                        return Some(self.intern(t));
                    }
                    match self.modules[m].scope.get(name) {
                        Some(Binding { def: Def::Struct(s), .. }) => {
                            let s = *s;
                            return Some(self.intern(Type::Struct(s)));
                        }
                        Some(Binding { def: Def::Unresolved, .. }) => return None,
                        _ => {}
                    }
                } else if let Some(Binding { def: Def::Unresolved, .. }) =
                    self.modules[m].scope.get(&path.segments[0].name)
                {
                    return None;
                } else if let Some(Binding { def: Def::Module(target), .. }) =
                    self.modules[m].scope.get(&path.segments[0].name)
                {
                    let target = *target;
                    if path.segments.len() == 2 {
                        if let Some((Def::Struct(s), _, true)) = self.modules[target].items.get(&path.segments[1].name)
                        {
                            let s = *s;
                            return Some(self.intern(Type::Struct(s)));
                        }
                    }
                }
                let name = path.to_text();
                let mut d = Diagnostic::new(Code::UnknownType, file, path.span, format!("unknown type `{name}`"))
                    .with_label("not a type");
                let structs: Vec<String> = self.modules[m]
                    .scope
                    .iter()
                    .filter(|(_, b)| matches!(b.def, Def::Struct(_)))
                    .map(|(n, _)| n.clone())
                    .collect();
                let candidates = BUILTIN_TYPES.iter().copied().chain(structs.iter().map(String::as_str));
                if let Some(s) = suggest(&name, candidates) {
                    d = d.with_note(format!("did you mean `{s}`?"));
                }
                self.error(d);
                None
            }
            TypeExprKind::Array(base, len) => {
                let base_ty = self.resolve_type(m, base);
                let len = self.const_u32(m, len, Code::InvalidArraySize, "array size");
                let (base_ty, len) = (base_ty?, len?);
                if matches!(self.tir.ty(base_ty), Type::Texture(_)) {
                    self.error(
                        Diagnostic::new(Code::InvalidTypeUse, file, base.span, "arrays of textures are not allowed")
                            .with_label("texture type"),
                    );
                    return None;
                }
                if len == 0 || len > MAX_ARRAY_LEN {
                    self.error(
                        Diagnostic::new(
                            Code::InvalidArraySize,
                            file,
                            te.span,
                            format!("array size must be between 1 and {MAX_ARRAY_LEN}, found {len}"),
                        )
                        .with_label("invalid size"),
                    );
                    return None;
                }
                let (_, elem_size) = crate::back::layout::align_size(&self.tir, base_ty);
                let stride = u64::from(crate::back::layout::round_up(elem_size, 4));
                let bytes = stride.saturating_mul(u64::from(len));
                if bytes > MAX_TYPE_BYTES {
                    self.error(
                        Diagnostic::new(
                            Code::InvalidArraySize,
                            file,
                            te.span,
                            format!("array takes {bytes} bytes, the limit is {MAX_TYPE_BYTES}"),
                        )
                        .with_label("too large"),
                    );
                    return None;
                }
                Some(self.intern(Type::Array { base: base_ty, len }))
            }
        }
    }

    /// Evaluates a constant non-negative integer, such as an array size or loop cap.
    pub(crate) fn const_u32(&mut self, m: ModIdx, e: &ast::Expr, code: Code, what: &str) -> Option<u32> {
        let file = self.file_of(m);
        let (value, ty) = self.const_expr(m, e, None, code)?;
        let v = match value {
            ConstValue::Int(i) if i >= 0 => i as u32,
            ConstValue::Uint(u) => u,
            ConstValue::Int(i) => {
                self.error(
                    Diagnostic::new(code, file, e.span, format!("{what} must not be negative, found {i}"))
                        .with_label("negative"),
                );
                return None;
            }
            _ => {
                let tn = self.type_name(ty);
                self.error(
                    Diagnostic::new(code, file, e.span, format!("{what} must be an integer, found `{tn}`"))
                        .with_label("not an integer"),
                );
                return None;
            }
        };
        Some(v)
    }

    /// Checks and evaluates a constant expression in module `m`, coercing to `want` if given.
    pub(crate) fn const_expr(
        &mut self,
        m: ModIdx,
        e: &ast::Expr,
        want: Option<TypeId>,
        code: Code,
    ) -> Option<(ConstValue, TypeId)> {
        let file = self.file_of(m);
        let scratch = tir::Function::new("<const>", "", self.t.float, file, e.span);
        let mut state = FnState::new(m, scratch);
        state.is_const = true;
        let saved = std::mem::replace(&mut self.cur, state);
        let result = (|| {
            let typed = self.expr(e)?;
            let id = match want {
                Some(t) if self.fit_cost(&typed, t).is_none() && code != Code::NotConstant => {
                    let (want, found) = (self.type_name(t), self.type_name(typed.ty));
                    self.error(
                        Diagnostic::new(
                            code,
                            file,
                            typed.span,
                            format!("expected a constant `{want}`, found `{found}`"),
                        )
                        .with_label(format!("this is `{found}`")),
                    );
                    return None;
                }
                Some(t) => self.coerce(typed, t, "")?,
                None => self.concretize(typed).id,
            };
            let ty = self.cur.func.expr_type(id);
            if !self.cur.blocks.iter().all(Vec::is_empty) {
                return Err::<_, ()>(()).ok().or_else(|| {
                    self.error(
                        Diagnostic::new(Code::NotConstant, file, e.span, "expression is not a compile-time constant")
                            .with_label("needs control flow at run time"),
                    );
                    None
                });
            }
            match consteval::eval(&self.tir, &self.cur.func, id) {
                Ok(v) => Some((v, ty)),
                Err(ConstError::NotConstant(at)) => {
                    let span = self.cur.func.exprs.span(at);
                    let span = if span == Span::default() { e.span } else { span };
                    self.error(
                        Diagnostic::new(Code::NotConstant, file, span, "expression is not a compile-time constant")
                            .with_label("only known at run time")
                            .with_note("constants may use literals, other constants, operators, constructors, swizzles and indexing"),
                    );
                    None
                }
                Err(ConstError::NotFinite(at)) => {
                    let span = self.cur.func.exprs.span(at);
                    self.error(
                        Diagnostic::new(Code::ConstEvalError, file, span, "constant expression is not a finite float")
                            .with_label("gives infinity or NaN"),
                    );
                    None
                }
                Err(ConstError::DivisionByZero(at)) => {
                    let span = self.cur.func.exprs.span(at);
                    self.error(
                        Diagnostic::new(Code::ConstEvalError, file, span, "division by zero in a constant expression")
                            .with_label("divides by zero"),
                    );
                    None
                }
            }
        })();
        self.cur = saved;
        result
    }

    fn check_struct_recursion(&mut self) {
        // Field types are resolved here too, in module order.
        for m in 0..self.modules.len() {
            let structs: Vec<ast::StructDecl> = self.modules[m]
                .ast
                .items
                .iter()
                .filter_map(|i| if let Item::Struct(s) = i { Some((**s).clone()) } else { None })
                .collect();
            for s in structs {
                let Some(Binding { def: Def::Struct(id), .. }) = self.modules[m]
                    .items
                    .get(&s.name.name)
                    .map(|(d, sp, _)| Binding { def: d.clone(), span: *sp, imported_from: None, from_glob: false })
                else {
                    continue;
                };
                if self.tir.structs.span(id) != s.span {
                    continue;
                }
                let mut seen: HashMap<String, Span> = HashMap::default();
                let mut fields = Vec::new();
                let file = self.file_of(m);
                if s.fields.is_empty() {
                    self.error(
                        Diagnostic::new(
                            Code::EmptyStruct,
                            file,
                            s.name.span,
                            format!("struct `{}` has no fields", s.name.name),
                        )
                        .with_label("empty struct")
                        .with_note("shader languages need at least one field"),
                    );
                }
                for f in &s.fields {
                    if let Some(prev) = seen.insert(f.name.name.clone(), f.name.span) {
                        self.error(
                            Diagnostic::new(
                                Code::DuplicateDefinition,
                                file,
                                f.name.span,
                                format!("field `{}` is declared twice", f.name.name),
                            )
                            .with_label("declared again here")
                            .with_secondary(file, prev, "first declared here"),
                        );
                        continue;
                    }
                    let Some(ty) = self.resolve_type(m, &f.ty) else { continue };
                    if matches!(self.tir.ty(ty), Type::Texture(_)) {
                        self.error(
                            Diagnostic::new(Code::InvalidTypeUse, file, f.ty.span, "struct fields cannot be textures")
                                .with_label("texture type"),
                        );
                        continue;
                    }
                    fields.push(tir::StructField { name: f.name.name.clone(), ty, doc: f.doc.clone() });
                }
                self.tir.structs[id].fields = fields;
            }
        }
        // A struct may not contain itself, directly or through arrays and other
        // structs: one depth-first search over the containment graph finds every cycle.
        let n = self.tir.structs.len();
        let contained = |tir: &tir::Module, s: StructId| -> Vec<StructId> {
            tir.structs[s]
                .fields
                .iter()
                .filter_map(|f| {
                    let mut t = f.ty;
                    while let Type::Array { base, .. } = tir.ty(t) {
                        t = base;
                    }
                    if let Type::Struct(inner) = tir.ty(t) {
                        Some(inner)
                    } else {
                        None
                    }
                })
                .collect()
        };
        // 0: not visited, 1: on the current path, 2: finished.
        let mut state = vec![0u8; n];
        for root in 0..n {
            if state[root] != 0 {
                continue;
            }
            let root_id: StructId = Handle::from_index(root);
            let mut stack = vec![(root_id, contained(&self.tir, root_id))];
            state[root] = 1;
            while let Some((s, pending)) = stack.last_mut() {
                let s = *s;
                match pending.pop() {
                    Some(inner) if state[inner.index()] == 1 => {
                        let def = &self.tir.structs[inner];
                        let span = self.struct_name_spans.get(inner.index()).copied().unwrap_or_default();
                        let (name, file) = (def.name.clone(), def.file);
                        self.error(
                            Diagnostic::new(
                                Code::RecursiveStruct,
                                file,
                                span,
                                format!("struct `{name}` contains itself"),
                            )
                            .with_label("recursive struct")
                            .with_note("a struct cannot contain itself, not even through an array or another struct"),
                        );
                        // Break the cycle so later passes terminate.
                        self.tir.structs[inner].fields.clear();
                    }
                    Some(inner) if state[inner.index()] == 0 => {
                        state[inner.index()] = 1;
                        let next = contained(&self.tir, inner);
                        stack.push((inner, next));
                    }
                    Some(_) => {}
                    None => {
                        state[s.index()] = 2;
                        stack.pop();
                    }
                }
            }
        }
    }

    /// Checks a parameter list, used by functions and entry points alike.
    fn resolve_params(&mut self, m: ModIdx, params: &[ast::Param], is_entry: bool) -> Vec<ResolvedParam> {
        let file = self.file_of(m);
        if params.len() > MAX_PARAMS {
            let span = params[MAX_PARAMS].span.to(params[params.len() - 1].span);
            self.error(
                Diagnostic::new(
                    Code::TooManyParameters,
                    file,
                    span,
                    format!("{} parameters, the limit is {MAX_PARAMS}", params.len()),
                )
                .with_label("too many parameters"),
            );
        }
        let mut out = Vec::new();
        let mut seen: HashMap<String, Span> = HashMap::default();
        let mut first_default: Option<Span> = None;
        for p in params {
            if let Some(prev) = seen.insert(p.name.name.clone(), p.name.span) {
                self.error(
                    Diagnostic::new(
                        Code::DuplicateDefinition,
                        file,
                        p.name.span,
                        format!("parameter `{}` is declared twice", p.name.name),
                    )
                    .with_label("declared again here")
                    .with_secondary(file, prev, "first declared here"),
                );
            }
            let ty = self.resolve_type(m, &p.ty);
            let mut default = None;
            if let Some(d) = &p.default {
                first_default.get_or_insert(p.span);
                if let Some(t) = ty {
                    if matches!(self.tir.ty(t), Type::Texture(_)) {
                        self.error(
                            Diagnostic::new(
                                Code::InvalidDefault,
                                file,
                                d.span,
                                "texture parameters cannot have a default",
                            )
                            .with_label("default here"),
                        );
                    } else {
                        default = self.const_expr(m, d, Some(t), Code::InvalidDefault).map(|(v, _)| v);
                    }
                }
            } else if !is_entry {
                if let Some(first) = first_default {
                    self.error(
                        Diagnostic::new(
                            Code::DefaultOrder,
                            file,
                            p.span,
                            format!("parameter `{}` has no default but follows one that has", p.name.name),
                        )
                        .with_label("needs a default")
                        .with_secondary(file, first, "first parameter with a default"),
                    );
                }
            }
            let mut range = None;
            if let Some((lo, hi)) = p.range.as_deref() {
                if !is_entry {
                    self.error(
                        Diagnostic::new(
                            Code::InvalidDefault,
                            file,
                            lo.span.to(hi.span),
                            "only entry point parameters can have a range",
                        )
                        .with_label("range here"),
                    );
                } else if let Some(t) = ty {
                    if !matches!(self.tir.ty(t), Type::Scalar(Scalar::Int | Scalar::Uint | Scalar::Float)) {
                        let tn = self.type_name(t);
                        self.error(
                            Diagnostic::new(
                                Code::InvalidDefault,
                                file,
                                lo.span.to(hi.span),
                                format!("a range needs a numeric scalar parameter, not `{tn}`"),
                            )
                            .with_label("range here"),
                        );
                    } else {
                        let l = self.const_expr(m, lo, Some(t), Code::InvalidDefault).and_then(|(v, _)| v.as_f64());
                        let h = self.const_expr(m, hi, Some(t), Code::InvalidDefault).and_then(|(v, _)| v.as_f64());
                        if let (Some(l), Some(h)) = (l, h) {
                            if l > h {
                                self.error(
                                    Diagnostic::new(
                                        Code::InvalidDefault,
                                        file,
                                        lo.span.to(hi.span),
                                        format!("range is empty: {} is above {}", l as f32, h as f32),
                                    )
                                    .with_label("empty range"),
                                );
                            } else {
                                range = Some((l, h));
                                if let Some(dv) = default.as_ref().and_then(ConstValue::as_f64) {
                                    if dv < l || dv > h {
                                        let span = p.default.as_ref().map_or(p.span, |d| d.span);
                                        self.error(
                                            Diagnostic::new(
                                                Code::InvalidDefault,
                                                file,
                                                span,
                                                format!(
                                                    "default {} is outside the range {}..{}",
                                                    dv as f32, l as f32, h as f32
                                                ),
                                            )
                                            .with_label("outside the range"),
                                        );
                                    }
                                }
                            }
                        }
                    }
                }
            }
            // A ranged entry parameter without a default starts at the low end of its range.
            if is_entry && p.default.is_none() {
                if let (Some((lo, _)), Some(t)) = (range, ty) {
                    default = match self.tir.ty(t) {
                        Type::Scalar(Scalar::Int) => Some(ConstValue::Int(lo as i32)),
                        Type::Scalar(Scalar::Uint) => Some(ConstValue::Uint(lo as u32)),
                        _ => Some(ConstValue::Float(lo as f32)),
                    };
                }
            }
            let mut color_space = tir::ColorSpace::Linear;
            if let Some(space) = &p.space {
                let is_texture = ty.is_some_and(|t| matches!(self.tir.ty(t), Type::Texture(_)));
                if !is_entry || !is_texture {
                    self.error(
                        Diagnostic::new(
                            Code::InvalidDefault,
                            file,
                            space.span,
                            "only texture parameters of an entry point have a colour space",
                        )
                        .with_label("colour space here")
                        .with_note(if is_texture {
                            "the image's colour space is declared once, on the entry point's texture parameter"
                        } else {
                            "a numeric parameter of an entry point takes a range instead: `in 0.0..1.0`"
                        }),
                    );
                } else {
                    match tir::ColorSpace::from_name(&space.name) {
                        Some(c) => color_space = c,
                        None => self.error(
                            Diagnostic::new(
                                Code::InvalidDefault,
                                file,
                                space.span,
                                format!("unknown colour space `{}`", space.name),
                            )
                            .with_label("not a colour space")
                            .with_note(
                                "a texture is `in srgb` (8-bit colour images) or `in linear` (data, the default); \
                                 `in sat` and `in srgb_sat` bind a summed-area table instead of mip levels, \
                                 `in cutout` and `in srgb_cutout` keep alpha coverage in every mip level",
                            ),
                        ),
                    }
                }
            }
            let default_failed = p.default.is_some() && default.is_none();
            out.push(ResolvedParam { name: p.name.name.clone(), ty, default, default_failed, range, color_space });
        }
        out
    }

    fn resolve_signatures(&mut self, m: ModIdx) {
        let ast = std::sync::Arc::clone(&self.modules[m].ast);
        let fns: Vec<&ast::FnDecl> =
            ast.items.iter().filter_map(|i| if let Item::Fn(f) = i { Some(&**f) } else { None }).collect();
        let file = self.file_of(m);
        // Functions were appended to the arena in item order; find each by its span.
        for f in fns {
            let Some(id) = self.function_by_span(m, f.span) else { continue };
            let params = self.resolve_params(m, &f.params, false);
            let ret = self.resolve_type(m, &f.ret);
            if let Some(r) = ret {
                if matches!(self.tir.ty(r), Type::Texture(_)) {
                    self.error(
                        Diagnostic::new(Code::InvalidTypeUse, file, f.ret.span, "functions cannot return textures")
                            .with_label("texture type"),
                    );
                }
            }
            let sig = &mut self.sigs[id.index()];
            sig.params = params.iter().map(|p| (p.name.clone(), p.ty.unwrap_or(self.t.float))).collect();
            sig.defaults = params.iter().map(|p| p.default.clone()).collect();
            sig.failed_defaults = params.iter().map(|p| p.default_failed).collect();
            sig.ret = ret.unwrap_or(self.t.float);
            let all_ok = params.iter().all(|p| p.ty.is_some()) && ret.is_some();
            if !all_ok {
                // Mark the signature unusable so calls to it stay silent.
                sig.params.clear();
                sig.name = String::new();
            }
        }
        // Two overloads with the same parameter types conflict.
        let sets: Vec<(String, Vec<FunctionId>)> = self.modules[m]
            .items
            .iter()
            .filter_map(|(n, (d, _, _))| if let Def::Functions(f) = d { Some((n.clone(), f.clone())) } else { None })
            .collect();
        let mut dropped: Vec<(String, FunctionId)> = Vec::new();
        for (name, set) in sets {
            for (i, &a) in set.iter().enumerate() {
                for &b in &set[..i] {
                    let (sa, sb) = (&self.sigs[a.index()], &self.sigs[b.index()]);
                    if sa.name.is_empty() || sb.name.is_empty() {
                        continue;
                    }
                    let ta: Vec<TypeId> = sa.params.iter().map(|p| p.1).collect();
                    let tb: Vec<TypeId> = sb.params.iter().map(|p| p.1).collect();
                    if ta == tb {
                        let (span_a, span_b) = (sa.name_span, sb.name_span);
                        let names: Vec<String> = ta.iter().map(|t| self.type_name(*t)).collect();
                        self.error(
                            Diagnostic::new(
                                Code::ConflictingOverload,
                                file,
                                span_a,
                                format!("`{name}({})` is defined twice", names.join(", ")),
                            )
                            .with_label("defined again here")
                            .with_secondary(file, span_b, "first defined here")
                            .with_note("overloads must differ in their parameter types"),
                        );
                        dropped.push((name.clone(), a));
                    }
                }
            }
        }
        // Calls see only the first of two conflicting overloads, so they are not also ambiguous.
        for (name, f) in dropped {
            if let Some((Def::Functions(set), _, _)) = self.modules[m].items.get_mut(&name) {
                set.retain(|g| *g != f);
            }
            if let Some(Binding { def: Def::Functions(set), .. }) = self.modules[m].scope.get_mut(&name) {
                set.retain(|g| *g != f);
            }
        }
    }

    fn function_by_span(&self, m: ModIdx, span: Span) -> Option<FunctionId> {
        self.fn_by_span.get(&(m, span)).copied()
    }

    /// Evaluates a module constant (once), checking for cycles.
    pub(crate) fn resolve_const(&mut self, idx: usize) {
        if self.const_depth >= MAX_CONST_DEPTH {
            if let ConstState::Pending { module, decl } = &self.consts[idx] {
                let file = self.file_of(*module);
                let span = decl.name.span;
                self.error(
                    Diagnostic::new(
                        Code::ConstEvalError,
                        file,
                        span,
                        format!("constants refer to each other more than {MAX_CONST_DEPTH} levels deep"),
                    )
                    .with_label("too deep")
                    .with_note("define this constant from a literal, or shorten the chain"),
                );
            }
            self.consts[idx] = ConstState::Done { id: None, value: None, abstract_value: None };
            return;
        }
        self.const_depth += 1;
        self.resolve_const_inner(idx);
        self.const_depth -= 1;
    }

    fn resolve_const_inner(&mut self, idx: usize) {
        let state = std::mem::replace(&mut self.consts[idx], ConstState::InProgress);
        let (m, decl) = match state {
            ConstState::Pending { module, decl } => (module, decl),
            ConstState::InProgress => {
                self.consts[idx] = ConstState::InProgress;
                return;
            }
            done @ ConstState::Done { .. } => {
                self.consts[idx] = done;
                return;
            }
        };
        let file = self.file_of(m);
        let want = decl.ty.as_ref().and_then(|t| self.resolve_type(m, t));
        // An untyped constant holding a plain number literal stays abstract, like a literal.
        let scratch = tir::Function::new("<const>", "", self.t.float, file, decl.span);
        let mut state = FnState::new(m, scratch);
        state.is_const = true;
        let saved = std::mem::replace(&mut self.cur, state);
        let typed = self.expr(&decl.value);
        self.cur = saved;
        let abstract_value = if decl.ty.is_none() { typed.and_then(|t| t.abs) } else { None };
        if abstract_value.is_some() {
            self.consts[idx] = ConstState::Done { id: None, value: None, abstract_value };
            return;
        }
        let value = if decl.ty.is_some() && want.is_none() || typed.is_none() {
            None
        } else {
            self.const_expr(m, &decl.value, want, Code::NotConstant)
        };
        let mut id = None;
        if let Some((v, ty)) = &value {
            if matches!(self.tir.ty(*ty), Type::Texture(_)) {
                self.error(Diagnostic::new(Code::InvalidTypeUse, file, decl.span, "constants cannot be textures"));
            } else {
                id = Some(self.tir.consts.append(
                    tir::ConstDef {
                        name: decl.name.name.clone(),
                        module: self.modules[m].name.clone(),
                        ty: *ty,
                        value: v.clone(),
                        file,
                    },
                    decl.span,
                ));
            }
        }
        self.consts[idx] = ConstState::Done { id, value, abstract_value };
    }

    fn check_bodies(&mut self, m: ModIdx, is_root: bool) {
        let ast = std::sync::Arc::clone(&self.modules[m].ast);
        let items = &ast.items;
        let errors = self.modules[m].syntax_errors.clone();
        // A body with a syntax error in it would only produce follow-on errors.
        let broken = |span: Span| errors.iter().any(|e| span.start <= e.start && e.start <= span.end);
        for (k, item) in items.iter().enumerate() {
            match item {
                Item::Fn(f) if broken(f.span) => {}
                Item::Entry(e) if broken(e.span) => {}
                Item::Fn(f) => {
                    let Some(id) = self.function_by_span(m, f.span) else { continue };
                    if !self.sigs[id.index()].name.is_empty() {
                        if self.modules[m].is_std && !self.all_std_bodies {
                            let i = id.index();
                            if self.deferred.len() <= i {
                                self.deferred.resize(i + 1, None);
                            }
                            self.deferred[i] = Some((m, k));
                        } else {
                            self.check_function(m, id, f);
                        }
                    }
                }
                Item::Entry(e) if is_root => self.check_entry(m, e),
                _ => {}
            }
        }
    }

    /// Checks the bodies of the deferred standard-library functions that the
    /// checked functions call, and those they call, until none is left
    /// uncalled. The others keep an empty body and no parameters: no backend
    /// or interpreter reaches them, since nothing calls them.
    fn check_called(&mut self) {
        let mut work: Vec<FunctionId> = self
            .tir
            .functions
            .iter()
            .map(|(id, _)| id)
            .filter(|id| self.deferred.get(id.index()).is_none_or(Option::is_none))
            .collect();
        while let Some(id) = work.pop() {
            let callees: Vec<FunctionId> = self.tir.functions[id].calls().map(|(callee, _)| callee).collect();
            for callee in callees {
                let Some((m, k)) = self.deferred.get_mut(callee.index()).and_then(Option::take) else { continue };
                let ast = std::sync::Arc::clone(&self.modules[m].ast);
                if let Item::Fn(f) = &ast.items[k] {
                    self.check_function(m, callee, f);
                }
                work.push(callee);
            }
        }
    }

    fn check_function(&mut self, m: ModIdx, id: FunctionId, f: &ast::FnDecl) {
        let sig = self.sigs[id.index()].clone();
        let placeholder = tir::Function::new("", "", self.t.float, sig.file, sig.span);
        let mut func = std::mem::replace(&mut self.tir.functions[id], placeholder);
        func.ret = sig.ret;
        func.defaults = sig.defaults.clone();
        self.cur = FnState::new(m, func);
        for ((name, ty), p) in sig.params.iter().zip(&f.params) {
            let l = self.new_local(name, *ty, tir::LocalKind::Param, p.name.span);
            self.cur.func.params.push(l);
            self.bind_local(name, LocalRef::Local(l), p.name.span);
        }
        let (body, errors) = f.body.block();
        if errors {
            // A deferred body that does not parse: its diagnostics, for this program's file.
            if let ast::Body::Deferred(d) = &f.body {
                let file = self.file_of(m);
                crate::parser::parse_deferred_body(file, &d.text, d.span, &mut self.diags);
            }
        }
        self.check_body(body, sig.ret);
        let state = std::mem::replace(&mut self.cur, FnState::empty(&self.t));
        let func = self.finish_function(state);
        self.tir.functions[id] = func;
    }

    fn check_entry(&mut self, m: ModIdx, e: &ast::EntryDecl) {
        let file = self.file_of(m);
        if is_builtin_name(&e.name.name) {
            self.error(
                Diagnostic::new(
                    Code::BuiltinRedefined,
                    file,
                    e.name.span,
                    format!("`{}` is a built-in name and cannot be redefined", e.name.name),
                )
                .with_label("defined here"),
            );
        }
        if let Some(prev) = self.tir.entry_points.iter().find(|p| p.name == e.name.name) {
            let prev_span = self.tir.functions.span(prev.function);
            self.error(
                Diagnostic::new(
                    Code::DuplicateDefinition,
                    file,
                    e.name.span,
                    format!("entry point `{}` is defined more than once", e.name.name),
                )
                .with_label("defined again here")
                .with_secondary(file, prev_span, "first defined here"),
            );
        }
        let params = self.resolve_params(m, &e.params, true);
        let mut entry_params = Vec::new();
        let mut invalid_params = Vec::new();
        for (ResolvedParam { name, ty, default, range, color_space, .. }, p) in params.into_iter().zip(&e.params) {
            let Some(ty) = ty else {
                invalid_params.push(p.name.clone());
                continue;
            };
            if let Some(input) = tir::BuiltinInput::ALL.iter().find(|b| b.name() == name) {
                self.error(
                    Diagnostic::new(
                        Code::ParamHidesInput,
                        file,
                        p.name.span,
                        format!("parameter `{name}` hides the built-in input `{}`", input.name()),
                    )
                    .with_label("a uniform, the same for every pixel")
                    .with_note(format!(
                        "built-in inputs are in scope without being declared; remove this parameter to use the pixel's `{}`, or rename it",
                        input.name()
                    )),
                );
            }
            let ok = matches!(
                self.tir.ty(ty),
                Type::Scalar(_) | Type::Vector { .. } | Type::Matrix { .. } | Type::Texture(_)
            );
            if !ok {
                let tn = self.type_name(ty);
                self.error(
                    Diagnostic::new(
                        Code::InvalidEntryPoint,
                        file,
                        p.ty.span,
                        format!("entry point parameter cannot have type `{tn}`"),
                    )
                    .with_label("not a uniform type")
                    .with_note("parameters are uniforms: scalars, vectors, matrices or textures"),
                );
                invalid_params.push(p.name.clone());
                continue;
            }
            let is_color = matches!(&p.ty.kind, TypeExprKind::Named(path) if path.segments.len() == 1 && path.segments[0].name == "color");
            entry_params.push(tir::EntryParam {
                name,
                ty,
                default,
                range,
                color_space,
                is_color,
                doc: p.doc.clone(),
                span: p.span,
            });
        }
        let ret = self.resolve_type(m, &e.ret);
        let is_color =
            matches!(&e.ret.kind, TypeExprKind::Named(p) if p.segments.len() == 1 && p.segments[0].name == "color");
        let is_color = is_color || e.kind == ast::EntryKind::Material;
        let ret = ret.filter(|&r| {
            // What each kind of entry point may return, and what the diagnostic says otherwise.
            let (ok, what, label, note) = if e.kind == ast::EntryKind::Material {
                let ok = matches!(self.tir.ty(r), Type::Struct(s)
                    if self.tir.structs[s].name == "Surface" && self.tir.structs[s].module == "std::surface");
                let note = "a material returns the standard library's `Surface`: `use surface::Surface;`";
                (ok, "a material", "not `surface::Surface`", note)
            } else {
                let ok =
                    matches!(self.tir.ty(r), Type::Scalar(Scalar::Float) | Type::Vector { scalar: Scalar::Float, .. });
                let note = "an entry point returns `float`, `vec2`, `vec3`, `vec4` or `color`";
                (ok, "entry point", "invalid output type", note)
            };
            if !ok {
                let tn = self.type_name(r);
                self.error(
                    Diagnostic::new(Code::InvalidEntryPoint, file, e.ret.span, format!("{what} cannot return `{tn}`"))
                        .with_label(label)
                        .with_note(note),
                );
            }
            ok
        });
        let Some(ret) = ret else { return };
        let index = self.tir.entry_points.len();
        let mut func = tir::Function::new(&e.name.name, &self.modules[m].name, ret, file, e.span);
        func.entry_point = Some(index);
        func.doc = e.doc.clone();
        self.cur = FnState::new(m, func);
        for (i, p) in entry_params.iter().enumerate() {
            self.bind_local(&p.name, LocalRef::Uniform(i as u32, p.ty), p.span);
        }
        for name in invalid_params {
            // Uses of a parameter that was already reported stay silent.
            let l = self.new_local(&name.name, self.t.float, tir::LocalKind::Temp, name.span);
            self.bind_local(&name.name, LocalRef::Local(l), name.span);
            self.cur.poisoned.push(l);
        }
        self.check_body(&e.body, ret);
        let state = std::mem::replace(&mut self.cur, FnState::empty(&self.t));
        let func = self.finish_function(state);
        let function = self.tir.functions.append(func, e.span);
        self.sigs.push(Sig {
            name: String::new(),
            params: Vec::new(),
            defaults: Vec::new(),
            failed_defaults: Vec::new(),
            ret,
            span: e.span,
            name_span: e.name.span,
            file,
            is_pub: false,
        });
        self.tir.entry_points.push(tir::EntryPoint {
            name: e.name.name.clone(),
            kind: e.kind,
            function,
            params: entry_params,
            output: ret,
            output_is_color: is_color,
            doc: e.doc.clone(),
        });
    }

    /// Closes a function: the unused-variable warnings, then the function itself.
    fn finish_function(&mut self, state: FnState) -> tir::Function {
        let mut state = state;
        let body = state.blocks.pop().unwrap_or_default();
        state.func.body = tir::Block { stmts: body };
        let file = state.func.file;
        for (l, local) in state.func.locals.iter() {
            let span = state.local_spans.get(l.index()).copied().unwrap_or_default();
            let reads = state.reads.get(l.index()).copied().unwrap_or(0);
            if local.name.starts_with('_') || local.kind == tir::LocalKind::Temp {
                continue;
            }
            if reads == 0 && matches!(local.kind, tir::LocalKind::Let | tir::LocalKind::Var) {
                self.error(
                    Diagnostic::new(Code::UnusedVariable, file, span, format!("`{}` is never read", local.name))
                        .with_label("unused")
                        .with_note("prefix the name with `_` to silence this warning"),
                );
            } else if local.kind == tir::LocalKind::Var && state.stores.get(l.index()).copied().unwrap_or(0) == 0 {
                self.error(
                    Diagnostic::new(
                        Code::VarNeverAssigned,
                        file,
                        span,
                        format!("`{}` is declared `var` but never assigned", local.name),
                    )
                    .with_label("never assigned after its declaration")
                    .with_note("declare it with `let` if it keeps its first value"),
                );
            }
        }
        state.func
    }

    /// The 32-bit values a value of type `ty` is made of.
    pub(crate) fn words_of(&self, ty: TypeId) -> u64 {
        match self.tir.ty(ty) {
            Type::Scalar(_) => 1,
            Type::Vector { size, .. } => u64::from(size),
            Type::Matrix { size } => u64::from(size) * u64::from(size),
            Type::Array { base, len } => u64::from(len).saturating_mul(self.words_of(base)),
            Type::Struct(s) => self.tir.structs[s].fields.iter().map(|f| self.words_of(f.ty)).sum(),
            _ => 1,
        }
    }

    /// Whether a value of type `ty` holds an array.
    pub(crate) fn has_array(&self, ty: TypeId) -> bool {
        match self.tir.ty(ty) {
            Type::Array { .. } => true,
            Type::Struct(s) => self.tir.structs[s].fields.iter().any(|f| self.has_array(f.ty)),
            _ => false,
        }
    }

    pub(crate) fn new_local(&mut self, name: &str, ty: TypeId, kind: tir::LocalKind, span: Span) -> LocalId {
        let l = self.cur.func.locals.append(tir::Local { name: name.to_string(), ty, kind }, span);
        self.cur.local_spans.push(span);
        self.cur.reads.push(0);
        self.cur.stores.push(0);
        l
    }

    pub(crate) fn bind_local(&mut self, name: &str, r: LocalRef, span: Span) {
        if let Some(scope) = self.cur.scopes.last_mut() {
            scope.push((name.to_string(), r, span));
        }
    }

    pub(crate) fn lookup_local(&self, name: &str) -> Option<(LocalRef, Span)> {
        self.cur.scopes.iter().rev().flat_map(|s| s.iter().rev()).find(|(n, _, _)| n == name).map(|(_, r, s)| (*r, *s))
    }

    pub(crate) fn emit(&mut self, kind: tir::Stmt, span: Span) {
        if let Some(b) = self.cur.blocks.last_mut() {
            b.push(tir::Statement { kind, span });
        }
    }

    pub(crate) fn push_expr(&mut self, e: tir::Expr, ty: TypeId, span: Span) -> tir::ExprId {
        let id = self.cur.func.exprs.append(e, span);
        self.cur.func.expr_types.push(ty);
        id
    }

    pub(crate) fn cur_file(&self) -> FileId {
        self.file_of(self.cur.module)
    }
}
