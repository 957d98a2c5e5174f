//! The Patina compiler: source text to a checked, typed IR.
//!
//! The pipeline is [`lexer`] -> [`parser`] (AST) -> [`check`] (name resolution
//! and type checking) -> [`tir`], the typed IR that every backend consumes,
//! followed by checks over the IR such as [`uniformity`], and
//! [`valid`], which re-verifies the IR's invariants for the backends. This crate does no
//! IO: user modules arrive through a [`check::ModuleLoader`], and the standard
//! library is embedded at build time by `patina-stdlib`.

pub mod arena;
pub mod ast;
pub mod back;
pub mod check;
pub mod color;
pub mod consteval;
pub mod diagnostic;
pub mod directives;
pub mod doc;
pub mod intrinsics;
pub mod lexer;
pub mod parser;
pub mod print;
pub mod scene;
pub mod span;
pub mod tir;
pub mod uniformity;
pub mod valid;

pub use check::{check, check_all_bodies, check_bytes, Compilation, MemoryModules, ModuleLoader, NoModules};
pub use diagnostic::{Code, Diagnostic, Severity};
pub use naga;
