//! The Patina runtime: the CPU interpreter (the reference semantics), the GPU
//! executor on wgpu, image textures, baking, and the embedding API over them.
//!
//! The API is what this crate root exports; its modules are private. A host
//! compiles a [`Program`], sets parameters and binds textures by name, and
//! renders a [`Request`] on a [`Runtime`]'s CPU or GPU into an [`Image`].
//! The same program's generated WGSL can instead be spliced into the host's
//! own pipeline ([`Program::emit`], [`Program::reflection`]; see
//! `docs/EMBEDDING.md`). The `patina` command line (crate `patina-cli`) is
//! built on this API alone. Every failure is an [`Error`].

#![warn(missing_docs)]

mod api;
mod bake;
mod blocks;
mod bounded;
mod compare;
mod cube;
mod error;
mod gpu;
mod inline;
mod interp;
mod ktx2_file;
mod render;
mod scene;
mod source;
mod texture;
mod udim;

pub use api::{
    adapters, eval_expression, stdlib_reference, Backend, Emit, Emitted, Encoded, Program, Rendered, Runtime, Value,
};
pub use bake::{Baked, Format as BakeFormat, LevelReport, Options as BakeOptions};
pub use bounded::{BoundedImage, Cause, Judged, PixelState, Profile, Verdict, SAFETY_FACTOR};
pub use compare::{compare, heatmap, Comparison, Tolerance, Worst, DEFAULT_TOLERANCE};
pub use error::{error_code, Diagnostics, Error, ErrorCode, ERROR_CODES};
pub use gpu::Timing;
pub use render::{FileFormat, Image, Request, MAX_PIXELS, MAX_SIDE};
pub use scene::SceneOptions;
pub use source::check_file;
pub use texture::{Level, Shape as TextureShape, Texture};

/// The compiler: the typed IR, diagnostics, the scene description and code generation.
pub use patina_compiler as compiler;
/// Colour spaces: the sRGB transfer function both ways.
pub use patina_compiler::color;
/// The `// KEY: value` directives of a source file.
pub use patina_compiler::directives::Directives;
/// wgpu, for hosts that hand the runtime their own device ([`Runtime::with_device`]).
pub use wgpu;

/// The most texels a bound or baked texture's top level may hold.
pub const MAX_TEXELS: u64 = blocks::MAX_TEXELS;

/// The DDS container crate, whose formats [`BakeFormat::dxgi`] names.
pub use ddsfile;
/// The KTX2 container crate, whose formats [`encode_ktx2`] and [`BakeFormat::ktx2`] name.
pub use ktx2;
pub use ktx2_file::Extent as Ktx2Extent;

/// A KTX2 file of `levels` (level 0 first, each holding its slices or
/// layers) in `format`, as `patina bake` writes them.
pub fn encode_ktx2(format: ktx2::Format, size: Ktx2Extent, levels: &[Vec<u8>]) -> Result<Vec<u8>, Error> {
    ktx2_file::encode(format, size, levels).map_err(Error::Bake)
}

/// WGSL's f32 accuracy for every operator and intrinsic, as the bounded
/// interpreter applies it: Markdown table rows (docs/ACCURACY.md prints them).
pub fn accuracy_table() -> String {
    interp::bounds::accuracy_table()
}

/// Turns the interpreter's AVX2 lane loops on or off (they are on where the
/// CPU has AVX2). Both give the same bits; benchmarks and tests compare them.
pub fn set_simd(enabled: bool) {
    interp::set_simd(enabled);
}

/// Turns the native kernels' AVX-512 loops (Perlin's hash, Worley) on or off
/// (they are on where the CPU has AVX-512; off, the kernels use AVX2). Both
/// give the same bits; tests compare them.
pub fn set_avx512(enabled: bool) {
    interp::set_avx512(enabled);
}

/// Turns the interpreter's native kernels on or off for programs prepared
/// from now on (on by default): with them, calls to the standard library's
/// hot functions (3D perlin, simplex, fbm and Euclidean worley, and `tex::sample_level`'s
/// nearest and bilinear taps on a `texture2d`) run as Rust loops that give the
/// interpreted function's bits. Tests and benchmarks compare the two.
pub fn set_native(enabled: bool) {
    interp::set_native(enabled);
}

/// Turns the bounded mode's lane loops on or off (on by default): off, every
/// bound goes through the general rules. Both give the same bounds and the same
/// causes; tests and benchmarks compare them.
pub fn set_bound_lanes(enabled: bool) {
    interp::set_bound_lanes(enabled);
}
