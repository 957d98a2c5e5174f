//! The Patina runtime: the CPU interpreter (the reference semantics), the GPU
//! executor on wgpu, and the embedding API over both ([`Runtime`], [`Program`]).
//! The `patina` command line is built on it.

pub mod api;
pub mod bake;
pub mod blocks;
pub mod compare;
pub mod gpu;
pub mod inline;
pub mod interp;
pub mod ktx2_file;
pub mod render;
pub mod scene;
pub mod texture;

pub use api::{Backend, Error, Program, Runtime, Value};
pub use render::{Image, Request};
