//! The Patina runtime: the CPU interpreter (the reference semantics) and
//! rendering of entry points to images. The `patina` command line is built on it.

pub mod inline;
pub mod interp;
pub mod render;
