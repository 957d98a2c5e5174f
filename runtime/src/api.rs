//! The embedding API: compile once, set parameters by name, render on the CPU
//! interpreter or the GPU with the same request.
//!
//! ```
//! use patina_runtime::{Backend, Program, Runtime};
//!
//! let runtime = Runtime::auto(); // the GPU when an adapter opens, else the CPU
//! let mut program = Program::compile("rings.ptn", "
//!     texture rings(scale: float = 4.0) -> float { fract(length(uv - 0.5) * scale) }
//! ").expect("compiles");
//! program.set("scale", 8.0).expect("a float parameter");
//! let request = program.request("rings", 64, 64).expect("an entry point");
//! let image = program.render(&runtime, Backend::Cpu, &request).expect("renders");
//! assert_eq!(image.pixels.len(), 64 * 64);
//! ```

use crate::bounded::{BoundedImage, Profile};
use crate::error::{Diagnostics, Error};
use crate::gpu::{self, Gpu, Pipeline, Timing};
use crate::render::{self, FileFormat, Image, Request};
use crate::scene::SceneOptions;
use crate::texture::{Shape, Texture};
use patina_compiler::ast::EntryKind;
use patina_compiler::directives::Directives;
use patina_compiler::span::{FileId, SourceMap};
use patina_compiler::tir::{ConstValue, Module, Scalar, Type, TypeId};
use patina_compiler::{Compilation, Diagnostic};
use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};

/// Where to render.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Backend {
    /// The CPU interpreter, the reference semantics.
    Cpu,
    /// The GPU; an error when the runtime has no GPU.
    Gpu,
    /// The GPU when the runtime has one, else the CPU.
    Auto,
}

/// The devices a program can render on: always the CPU, and a GPU when one was opened.
#[derive(Debug)]
pub struct Runtime {
    gpu: Option<Gpu>,
    /// Why there is no GPU, for [`Runtime::auto`].
    no_gpu: Option<String>,
}

impl Runtime {
    /// Opens the best GPU adapter wgpu finds; no adapter is [`Error::NoAdapter`].
    pub fn new() -> Result<Runtime, Error> {
        Gpu::new().map(|g| Runtime { gpu: Some(g), no_gpu: None }).map_err(Error::NoAdapter)
    }

    /// A GPU when an adapter opens, else only the CPU; [`Runtime::note`] says why.
    pub fn auto() -> Runtime {
        match Gpu::new() {
            Ok(g) => Runtime { gpu: Some(g), no_gpu: None },
            Err(e) => Runtime { gpu: None, no_gpu: Some(e) },
        }
    }

    /// Only the CPU interpreter.
    pub fn cpu() -> Runtime {
        Runtime { gpu: None, no_gpu: Some("the runtime was created for the CPU only".into()) }
    }

    /// Renders on the host application's device. Its uncaptured-error handler
    /// and device-lost callback are replaced by this runtime's.
    pub fn with_device(device: wgpu::Device, queue: wgpu::Queue) -> Runtime {
        Runtime { gpu: Some(Gpu::with_device(device, queue)), no_gpu: None }
    }

    pub(crate) fn gpu(&self) -> Option<&Gpu> {
        self.gpu.as_ref()
    }

    /// Whether this runtime has a GPU.
    pub fn has_gpu(&self) -> bool {
        self.gpu.is_some()
    }

    /// The GPU adapter, when this runtime opened one itself.
    pub fn adapter(&self) -> Option<&wgpu::AdapterInfo> {
        self.gpu.as_ref().and_then(Gpu::adapter_info)
    }

    /// Whether the GPU decodes BC1-BC7 textures itself (then files with their
    /// own full mip chains are uploaded block-compressed).
    pub fn decodes_bc(&self) -> bool {
        self.gpu.as_ref().is_some_and(Gpu::decodes_bc)
    }

    /// Why this runtime has no GPU, when it has none.
    pub fn note(&self) -> Option<&str> {
        self.no_gpu.as_deref()
    }

    /// The backend `b` resolves to on this runtime: [`Backend::Cpu`] or [`Backend::Gpu`].
    pub fn resolve(&self, b: Backend) -> Result<Backend, Error> {
        match (b, &self.gpu) {
            (Backend::Cpu, _) | (Backend::Auto, None) => Ok(Backend::Cpu),
            (Backend::Gpu | Backend::Auto, Some(_)) => Ok(Backend::Gpu),
            (Backend::Gpu, None) => {
                Err(Error::NoAdapter(self.no_gpu.clone().unwrap_or_else(|| "no GPU adapter".into())))
            }
        }
    }
}

impl Runtime {
    /// The GPU runtime test suites share, opened once per process. Without
    /// an adapter it prints one line and returns `None`, so a test can skip,
    /// unless the environment sets `PATINA_REQUIRE_GPU=1` (as CI does): then
    /// a missing adapter panics, failing the test.
    pub fn shared_for_tests() -> Option<&'static Runtime> {
        static GPU: std::sync::OnceLock<Result<Runtime, Error>> = std::sync::OnceLock::new();
        match GPU.get_or_init(Runtime::new) {
            Ok(r) => Some(r),
            Err(e) if std::env::var("PATINA_REQUIRE_GPU").as_deref() == Ok("1") => {
                panic!("PATINA_REQUIRE_GPU=1 but no GPU adapter: {e}")
            }
            Err(e) => {
                eprintln!("skipping GPU tests: {e}");
                None
            }
        }
    }
}

/// Every GPU adapter [`Runtime::new`] chooses from, best first.
pub fn adapters() -> Vec<wgpu::AdapterInfo> {
    gpu::adapters()
}

/// A parameter value for [`Program::set`].
#[derive(Clone, Debug, PartialEq)]
pub enum Value {
    /// A `float` (or an `int`/`uint` written as a whole number).
    Float(f64),
    /// An `int` or `uint` (or a `float`).
    Int(i64),
    /// A `bool`.
    Bool(bool),
    /// Components of a float vector (or colour, in linear RGB).
    Floats(Vec<f64>),
    /// Components of an integer vector.
    Ints(Vec<i64>),
    /// Components of a bool vector.
    Bools(Vec<bool>),
}

macro_rules! value_from {
    ($($t:ty => $v:ident($conv:expr)),* $(,)?) => {
        $(impl From<$t> for Value {
            fn from(v: $t) -> Value {
                Value::$v($conv(v))
            }
        })*
    };
}
value_from!(f32 => Float(f64::from), f64 => Float(|v| v), i32 => Int(i64::from), u32 => Int(i64::from), bool => Bool(|v| v));

macro_rules! value_from_array {
    ($($t:ty => $v:ident($conv:expr)),* $(,)?) => {
        $(impl<const N: usize> From<[$t; N]> for Value {
            fn from(v: [$t; N]) -> Value {
                Value::$v(v.iter().map(|x| $conv(*x)).collect())
            }
        })*
    };
}
value_from_array!(
    f32 => Floats(f64::from), f64 => Floats(|v| v), i32 => Ints(i64::from), u32 => Ints(i64::from), bool => Bools(|v| v),
);

/// A value for a parameter of type `ty`: the IR constant, or why the value does not fit.
fn const_of(module: &Module, ty: TypeId, value: &Value) -> Result<ConstValue, String> {
    let scalar = |s: Scalar, v: &Value| -> Result<ConstValue, String> {
        match (s, v) {
            (Scalar::Float, Value::Float(x)) => {
                let f = *x as f32;
                if f.is_finite() {
                    Ok(ConstValue::Float(f))
                } else {
                    Err(format!("{x} is not a finite float"))
                }
            }
            (Scalar::Float, Value::Int(i)) => Ok(ConstValue::Float(*i as f32)),
            (Scalar::Int, Value::Int(i)) => {
                i32::try_from(*i).map(ConstValue::Int).map_err(|_| format!("{i} does not fit an int"))
            }
            (Scalar::Uint, Value::Int(i)) => {
                u32::try_from(*i).map(ConstValue::Uint).map_err(|_| format!("{i} does not fit a uint"))
            }
            (Scalar::Int | Scalar::Uint, Value::Float(x)) if x.fract() == 0.0 => {
                scalar_int(s, *x as i64).ok_or_else(|| format!("{x} does not fit {}", s.name()))
            }
            (Scalar::Bool, Value::Bool(b)) => Ok(ConstValue::Bool(*b)),
            (s, v) => Err(format!("{} is not a value of type `{}`", describe(v), s.name())),
        }
    };
    match module.ty(ty) {
        Type::Scalar(s) => scalar(s, value),
        Type::Vector { size, scalar: s } => {
            let parts: Vec<Value> = match value {
                Value::Floats(v) => v.iter().map(|x| Value::Float(*x)).collect(),
                Value::Ints(v) => v.iter().map(|x| Value::Int(*x)).collect(),
                Value::Bools(v) => v.iter().map(|x| Value::Bool(*x)).collect(),
                other => return Err(format!("{} is not a value of type `{}`", describe(other), module.type_name(ty))),
            };
            if parts.len() != usize::from(size) {
                return Err(format!("`{}` has {size} components, the value {}", module.type_name(ty), parts.len()));
            }
            Ok(ConstValue::Composite(ty, parts.iter().map(|p| scalar(s, p)).collect::<Result<_, _>>()?))
        }
        _ => Err(format!("parameters of type `{}` cannot be set", module.type_name(ty))),
    }
}

fn scalar_int(s: Scalar, i: i64) -> Option<ConstValue> {
    match s {
        Scalar::Int => i32::try_from(i).ok().map(ConstValue::Int),
        _ => u32::try_from(i).ok().map(ConstValue::Uint),
    }
}

fn describe(v: &Value) -> String {
    match v {
        Value::Float(x) => format!("the float {x}"),
        Value::Int(i) => format!("the integer {i}"),
        Value::Bool(b) => format!("the bool {b}"),
        Value::Floats(v) => format!("{} floats", v.len()),
        Value::Ints(v) => format!("{} integers", v.len()),
        Value::Bools(v) => format!("{} bools", v.len()),
    }
}

/// A finished render: the image, where it ran, and what the GPU measured.
#[derive(Clone, Debug)]
pub struct Rendered {
    /// The image.
    pub image: Image,
    /// [`Backend::Cpu`] or [`Backend::Gpu`].
    pub backend: Backend,
    /// The GPU's timings; `None` on the CPU.
    pub timing: Option<Timing>,
}

/// A finished render as a file's bytes ([`Program::render_encoded`]).
#[derive(Clone, Debug)]
pub struct Encoded {
    /// The file, as [`Image::save`] writes it in the format asked for.
    pub bytes: Vec<u8>,
    /// [`Backend::Cpu`] or [`Backend::Gpu`].
    pub backend: Backend,
    /// The GPU's timings; `None` on the CPU.
    pub timing: Option<Timing>,
}

impl Encoded {
    /// Writes the file.
    pub fn save(&self, path: &std::path::Path) -> Result<(), Error> {
        render::write_file(path, &self.bytes)
    }
}

/// What [`Program::emit`] wrote.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Emitted {
    /// Shader text (WGSL, GLSL, MSL, HLSL) or naga's IR, debug-printed.
    Text(String),
    /// A SPIR-V module, as words.
    Spirv(Vec<u32>),
}

/// What [`Program::emit`] writes.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Emit {
    /// A shader language through naga's writers.
    Shader(patina_compiler::back::Target),
    /// naga's IR, debug-printed.
    Naga,
}

/// A checked program: parameter values set by name, textures bound, GPU
/// pipelines made on first use and kept per entry point.
#[derive(Debug)]
pub struct Program {
    module: Module,
    sources: SourceMap,
    warnings: Vec<Diagnostic>,
    directives: Directives,
    /// The directory `// bind:` paths are relative to.
    dir: Option<PathBuf>,
    /// Values set with [`Program::set`]: entry point, parameter, value.
    values: Vec<(usize, usize, ConstValue)>,
    /// Textures bound with [`Program::bind`]: entry point, parameter, texture.
    textures: Vec<(usize, usize, Arc<Texture>)>,
    pipelines: Mutex<HashMap<usize, Arc<Pipeline>>>,
    /// The colour a missing image file is replaced by, if one is set.
    missing: Option<[f32; 4]>,
    /// Files' own mip levels are replaced by chains built from level 0.
    rebuild_mips: bool,
    /// What was replaced so: one message per missing file (also for request-only bindings).
    substitutions: Mutex<Vec<String>>,
}

impl Program {
    /// Checks a source file with the standard library available (user modules are not).
    pub fn compile(name: &str, source: &str) -> Result<Program, Error> {
        let c = patina_compiler::check(name, source, &mut patina_compiler::NoModules);
        Program::from_compilation(c, None)
    }

    /// Reads and checks the source file at `path`, with user modules from its
    /// directory (see [`crate::check_file`]); `// bind:` paths are relative to it.
    pub fn load(path: &Path) -> Result<Program, Error> {
        let c = crate::source::check_file(path)?;
        Program::from_compilation(c, Some(path.parent().map(Path::to_path_buf).unwrap_or_default()))
    }

    /// A program from a compilation; its errors are [`Error::Compile`]. The
    /// root file's directives are read; `dir` is where its `// bind:` paths
    /// are relative to.
    pub fn from_compilation(c: Compilation, dir: Option<PathBuf>) -> Result<Program, Error> {
        if c.has_errors() {
            return Err(Error::Compile(Box::new(Diagnostics { sources: c.sources, list: c.diagnostics })));
        }
        let text = c.sources.get(FileId(0)).map(|s| s.text.as_str()).unwrap_or("");
        let directives = Directives::parse(text)?;
        let mut p = Program::new(c.module);
        p.sources = c.sources;
        p.warnings = c.diagnostics;
        p.directives = directives;
        p.dir = dir;
        Ok(p)
    }

    /// A program from a module the host checked itself (for example with its own module loader).
    pub fn new(module: Module) -> Program {
        Program {
            module,
            sources: SourceMap::new(),
            warnings: Vec::new(),
            directives: Directives::default(),
            dir: None,
            values: Vec::new(),
            textures: Vec::new(),
            pipelines: Mutex::new(HashMap::new()),
            missing: None,
            rebuild_mips: false,
            substitutions: Mutex::new(Vec::new()),
        }
    }

    /// Whether image files bound from now on have their own mip levels (KTX2,
    /// DDS, mip-mapped OpenEXR, multi-directory TIFF) replaced by a chain
    /// built from level 0, as for any other image (`--rebuild-mips`). Off by
    /// default: a file's whole chain is sampled as the file gives it.
    pub fn set_rebuild_mips(&mut self, rebuild: bool) {
        self.rebuild_mips = rebuild;
    }

    /// What a missing image file becomes (OSL's and OIIO's `missingcolor`):
    /// with `Some(rgba)` (linear), binding a file that does not exist binds a
    /// 1 x 1 texture of that colour instead and records a message in
    /// [`Program::substitutions`]; with `None`, the default, a missing file
    /// is an error. A file that exists but cannot be decoded is always an error.
    ///
    /// ```
    /// let mut p = patina_runtime::Program::compile("t.ptn", "texture t(img: texture2d) -> vec4 { vec4(0.0) }").unwrap();
    /// assert!(p.bind("img", "no/such/file.png").is_err());
    /// p.set_missing_texture(Some([1.0, 0.0, 1.0, 1.0]));
    /// p.bind("img", "no/such/file.png").unwrap();
    /// assert_eq!(p.substitutions().len(), 1);
    /// ```
    pub fn set_missing_texture(&mut self, color: Option<[f32; 4]>) {
        self.missing = color;
    }

    /// The missing files replaced by [`Program::set_missing_texture`]'s colour, as messages.
    pub fn substitutions(&self) -> Vec<String> {
        self.substitutions.lock().map(|s| s.clone()).unwrap_or_default()
    }

    /// Records a missing file replaced by the colour `rgba` for parameter `name`.
    fn substituted(&self, path: &Path, name: &str, rgba: [f32; 4]) {
        let message = format!(
            "{} does not exist: `{name}` reads the missing-texture colour ({}, {}, {}, {})",
            path.display(),
            rgba[0],
            rgba[1],
            rgba[2],
            rgba[3]
        );
        if let Ok(mut s) = self.substitutions.lock() {
            if !s.contains(&message) {
                s.push(message);
            }
        }
    }

    /// The texture of `path` for parameter `p` of entry point `e` (see
    /// [`Program::open`]), read once per colour space for every entry point
    /// that binds it.
    fn load_or_missing(&self, loaded: &mut Loaded, path: &Path, e: usize, p: usize) -> Result<Arc<Texture>, Error> {
        let space = self.module.entry_points[e].params[p].color_space;
        if let Some((_, t)) = loaded.0.iter().find(|(s, _)| *s == space) {
            return Ok(Arc::clone(t));
        }
        let t = Arc::new(self.open(path, &self.module.entry_points[e].params[p])?);
        loaded.0.push((space, Arc::clone(&t)));
        Ok(t)
    }

    /// Reads the image file `path` for texture parameter `param`, in its
    /// colour space: a UDIM tile set where the file name holds `<UDIM>` (for
    /// a `texture2d_array`), six face images where it holds `<FACE>` (for a
    /// `texturecube`), a cube map from a latitude-longitude image or a file's
    /// cube map for a `texturecube`, and the missing-texture colour's 1 x 1
    /// texture where the file (or every tile) does not exist and a colour is set.
    fn open(&self, path: &Path, param: &patina_compiler::tir::EntryParam) -> Result<Texture, Error> {
        use patina_compiler::tir::{ColorSpace, TextureKind};
        let name = &param.name;
        let Type::Texture(kind) = self.module.ty(param.ty) else {
            return Err(Error::Parameter(format!("parameter `{name}` is not a texture")));
        };
        let found = if crate::udim::is_pattern(path) {
            if kind != TextureKind::Texture2dArray {
                return Err(Error::Image(format!(
                    "{}: a UDIM tile set binds to a `texture2d_array` parameter, and `{name}` is a {}",
                    path.display(),
                    kind.name()
                )));
            }
            crate::udim::load(path, param.color_space, self.missing)
                .map_err(|e| Error::Image(format!("{}: {e}", path.display())))?
        } else if crate::cube::is_pattern(path) {
            if !matches!(kind, TextureKind::TextureCube | TextureKind::Texture2dArray) {
                return Err(Error::Image(format!(
                    "{}: six face images bind to a `texturecube` parameter, and `{name}` is a {}",
                    path.display(),
                    kind.name()
                )));
            }
            let faces = crate::cube::face_paths(path);
            if self.missing.is_some() && faces.iter().any(|f| !f.exists()) {
                None
            } else {
                let t = crate::cube::load_faces(path, param.color_space)
                    .map_err(|e| Error::Image(format!("{}: {e}", path.display())))?;
                Some(t.into_shape(Shape::of(kind), param.color_space).map_err(Error::Image)?)
            }
        } else if self.missing.is_some() && !path.exists() {
            None
        } else {
            let t = Texture::load_with(path, param.color_space, self.rebuild_mips)?;
            Some(
                t.into_shape(Shape::of(kind), param.color_space)
                    .map_err(|e| Error::Image(format!("{}: {e}", path.display())))?,
            )
        };
        match (found, self.missing) {
            (Some(t), _) => Ok(t),
            (None, Some(rgba)) => {
                self.substituted(path, name, rgba);
                let faces = if kind == TextureKind::TextureCube { 6 } else { 1 };
                Texture::new(Shape::of(kind), 1, 1, faces, vec![rgba; faces as usize], ColorSpace::Linear)
            }
            (None, None) => Err(Error::Image(format!("{}: no tile of the set exists", path.display()))),
        }
    }

    /// The typed IR.
    pub fn module(&self) -> &Module {
        &self.module
    }

    /// The program's source files, by which spans (of diagnostics, of
    /// [`crate::Cause`]s) are placed.
    pub fn sources(&self) -> &patina_compiler::span::SourceMap {
        &self.sources
    }

    /// The warnings the compiler reported, with their sources.
    pub fn warnings(&self) -> Diagnostics {
        Diagnostics { sources: self.sources.clone(), list: self.warnings.clone() }
    }

    /// The root source file's `// KEY: value` directives (see [`Directives`]).
    pub fn directives(&self) -> &Directives {
        &self.directives
    }

    /// Names of the entry points, in source order.
    pub fn entry_points(&self) -> Vec<&str> {
        self.module.entry_points.iter().map(|e| e.name.as_str()).collect()
    }

    /// The index of entry point `name` (as [`Request::entry`] holds it).
    pub fn entry_index(&self, name: &str) -> Result<usize, Error> {
        self.module.entry_points.iter().position(|e| e.name == name).ok_or_else(|| {
            Error::Request(format!("no entry point `{name}`; the file has: {}", self.entry_points().join(", ")))
        })
    }

    /// The entry point a tool runs when none is named: the only one, else the
    /// only material (a material's other entry points filter its lights).
    /// Anything else must be named.
    pub fn default_entry(&self) -> Result<usize, Error> {
        let eps = &self.module.entry_points;
        let materials: Vec<usize> = (0..eps.len()).filter(|i| eps[*i].kind == EntryKind::Material).collect();
        match (eps.len(), materials.as_slice()) {
            (1, _) => Ok(0),
            (_, [m]) => Ok(*m),
            (0, _) => Err(Error::Request("the file has no `texture`, `volume` or `material` entry point".into())),
            _ => Err(Error::Request(format!(
                "the file has several entry points ({}); choose one with --entry",
                self.entry_points().join(", ")
            ))),
        }
    }

    /// Whether entry point `entry` is a volume (rendered slice by slice).
    pub fn is_volume(&self, entry: usize) -> bool {
        self.module.entry_points.get(entry).is_some_and(|e| e.kind == EntryKind::Volume)
    }

    /// Whether entry point `entry` is a material.
    pub fn is_material(&self, entry: usize) -> bool {
        self.module.entry_points.get(entry).is_some_and(|e| e.kind == EntryKind::Material)
    }

    /// Whether entry point `entry` returns colour (linear RGB) rather than data.
    pub fn output_is_color(&self, entry: usize) -> bool {
        self.module.entry_points.get(entry).is_some_and(|e| e.output_is_color)
    }

    /// The number of components entry point `entry` returns (1 to 4).
    pub fn output_components(&self, entry: usize) -> u32 {
        self.module.entry_points.get(entry).map_or(0, |e| crate::interp::words(&self.module, e.output))
    }

    /// The interface of every entry point as `patina compile --emit reflect`
    /// prints it: bindings, the parameter block's layout, defaults, ranges, docs.
    ///
    /// ```
    /// let p = patina_runtime::Program::compile("t.ptn", "texture t(k: float = 2.0) -> float { k }").unwrap();
    /// let r = p.reflection().unwrap();
    /// assert_eq!(r["entry_points"][0]["name"], "t");
    /// ```
    pub fn reflection(&self) -> Result<serde_json::Value, Error> {
        self.reflection_for(None)
    }

    /// The interface of entry point `entry` only, or of all of them.
    pub fn reflection_for(&self, entry: Option<&str>) -> Result<serde_json::Value, Error> {
        let entries = patina_compiler::back::select_entries(&self.module, entry).map_err(Error::Request)?;
        let built = self.build(&entries)?;
        Ok(patina_compiler::back::reflect::reflect(&self.module, &built))
    }

    fn compile_error(&self, d: Diagnostic) -> Error {
        Error::Compile(Box::new(Diagnostics { sources: self.sources.clone(), list: vec![d] }))
    }

    fn build(&self, entries: &[usize]) -> Result<patina_compiler::back::Built, Error> {
        patina_compiler::back::build(&self.module, entries, FileId(0)).map_err(|d| self.compile_error(d))
    }

    /// The GPU code of entry point `entry`, or of all of them: a shader
    /// language or naga's IR. GLSL holds one entry point, so it needs one.
    ///
    /// ```
    /// use patina_runtime::{compiler::back::Target, Emit, Emitted, Program};
    /// let program = Program::compile("t.ptn", "texture t() -> float { uv.x }").unwrap();
    /// let Emitted::Text(wgsl) = program.emit(Emit::Shader(Target::Wgsl), None).unwrap() else { panic!() };
    /// assert!(wgsl.contains("fn fs_t("));
    /// let Emitted::Spirv(words) = program.emit(Emit::Shader(Target::Spirv), Some("t")).unwrap() else { panic!() };
    /// assert_eq!(words[0], 0x0723_0203); // the SPIR-V magic number
    /// ```
    pub fn emit(&self, what: Emit, entry: Option<&str>) -> Result<Emitted, Error> {
        use patina_compiler::back::{self, Output, Target};
        let entries = back::select_entries(&self.module, entry).map_err(Error::Request)?;
        if what == Emit::Shader(Target::Glsl) && entries.len() > 1 {
            return Err(Error::Request("GLSL holds one entry point per file; choose one with --entry".into()));
        }
        let built = self.build(&entries)?;
        match what {
            Emit::Naga => Ok(Emitted::Text(format!("{:#?}\n", built.module))),
            Emit::Shader(t) => match back::write(&built, t, entry, FileId(0)).map_err(|d| self.compile_error(d))? {
                Output::Text(t) => Ok(Emitted::Text(t)),
                Output::Binary(words) => Ok(Emitted::Spirv(words)),
            },
        }
    }

    /// The entry points that have parameter `name`, with its index.
    fn parameter(&self, name: &str) -> Vec<(usize, usize)> {
        let eps = &self.module.entry_points;
        (0..eps.len()).filter_map(|e| eps[e].params.iter().position(|p| p.name == name).map(|p| (e, p))).collect()
    }

    /// Checks `v` against parameter `p` of entry point `e`: its type and declared range.
    fn value_for(&self, e: usize, p: usize, v: &Value) -> Result<ConstValue, Error> {
        let param = &self.module.entry_points[e].params[p];
        let c = const_of(&self.module, param.ty, v).map_err(|m| Error::Parameter(format!("{}: {m}", param.name)))?;
        check_range(param, &c)?;
        Ok(c)
    }

    /// Sets parameter `name` of every entry point that has one by that name.
    /// The value must suit the parameter's type and declared range.
    pub fn set(&mut self, name: &str, value: impl Into<Value>) -> Result<(), Error> {
        let value = value.into();
        let found = self.parameter(name);
        if found.is_empty() {
            return Err(Error::Parameter(format!("no entry point has a parameter `{name}`")));
        }
        for (e, p) in found {
            let c = self.value_for(e, p, &value)?;
            self.value_at(e, p, c);
        }
        Ok(())
    }

    fn value_at(&mut self, e: usize, p: usize, c: ConstValue) {
        self.values.retain(|(ve, vp, _)| (*ve, *vp) != (e, p));
        self.values.push((e, p, c));
    }

    /// Sets parameter `name` from its command-line form (`8`, `0.5`, `true`,
    /// `#e8e0d0`, `0.1,0.2`; see docs/CLI.md), for every entry point that has it.
    ///
    /// ```
    /// let mut p = patina_runtime::Program::compile("t.ptn", "texture t(c: color = #000000) -> color { c }").unwrap();
    /// p.set_text("c", "#ff8000").unwrap(); // sRGB digits, decoded to linear
    /// assert!(p.set_text("c", "1,2").is_err());
    /// ```
    pub fn set_text(&mut self, name: &str, text: &str) -> Result<(), Error> {
        let found = self.parameter(name);
        if found.is_empty() {
            return Err(Error::Parameter(format!("no entry point has a parameter `{name}`")));
        }
        for (e, _) in found {
            let (p, c) = render::param_value(&self.module, e, name, text).map_err(Error::Parameter)?;
            self.value_at(e, p, c);
        }
        Ok(())
    }

    /// Sets parameter `name` for `request` only, from its command-line form;
    /// an error names the request's entry point's parameters when it has no
    /// parameter `name`.
    pub fn set_text_for(&self, request: &mut Request, name: &str, text: &str) -> Result<(), Error> {
        let (p, c) = render::param_value(&self.module, request.entry, name, text).map_err(Error::Parameter)?;
        request.overrides.retain(|(q, _)| *q != p);
        request.overrides.push((p, c));
        Ok(())
    }

    /// Binds an image file to texture parameter `name` of every entry point
    /// that has one: PNG, JPEG, OpenEXR, Radiance HDR, KTX2 or DDS (BC1-BC7),
    /// decoded in the colour space the parameter declares (`in srgb`,
    /// `in sat`, ...), with mip levels or a summed-area table built now.
    pub fn bind(&mut self, name: &str, path: impl AsRef<Path>) -> Result<(), Error> {
        let found = self.parameter(name);
        if found.is_empty() {
            return Err(Error::Parameter(format!("no entry point has a texture parameter `{name}`")));
        }
        let mut loaded = Loaded::default();
        for (e, p) in found {
            let param = &self.module.entry_points[e].params[p];
            if !matches!(self.module.ty(param.ty), Type::Texture(_)) {
                return Err(Error::Parameter(format!("parameter `{name}` is not a texture; set it with `set`")));
            }
            let t = self.load_or_missing(&mut loaded, path.as_ref(), e, p)?;
            self.bind_at(e, p, t);
        }
        Ok(())
    }

    /// Binds an image file to texture parameter `name` for `request` only;
    /// an error names the request's entry point's texture parameters when it
    /// has no texture parameter `name`.
    pub fn bind_for(&self, request: &mut Request, name: &str, path: &Path) -> Result<(), Error> {
        let ep = &self.module.entry_points[request.entry];
        let is_texture = |ty| matches!(self.module.ty(ty), Type::Texture(_));
        let Some(i) = ep.params.iter().position(|p| p.name == name) else {
            let names: Vec<&str> = ep.params.iter().filter(|p| is_texture(p.ty)).map(|p| p.name.as_str()).collect();
            return Err(Error::Parameter(format!(
                "`{}` has no texture parameter `{name}` (its texture parameters: {})",
                ep.name,
                if names.is_empty() { "none".to_string() } else { names.join(", ") }
            )));
        };
        let p = &ep.params[i];
        if !is_texture(p.ty) {
            return Err(Error::Parameter(format!("parameter `{name}` is not a texture; give its value with --set")));
        }
        let t = self.open(path, p).map_err(|e| match e {
            Error::Image(m) => Error::Image(format!("{name}: {m}")),
            other => other,
        })?;
        request.textures.retain(|(k, _)| *k != i);
        request.textures.push((i, Arc::new(t)));
        Ok(())
    }

    /// Binds a texture made in memory (see [`Texture::from_texels`]) to texture parameter `name`.
    pub fn bind_texture(&mut self, name: &str, texture: Texture) -> Result<(), Error> {
        let texture = Arc::new(texture);
        let found = self.parameter(name);
        if found.is_empty() {
            return Err(Error::Parameter(format!("no entry point has a texture parameter `{name}`")));
        }
        for (e, p) in found {
            let param = &self.module.entry_points[e].params[p];
            if !matches!(self.module.ty(param.ty), Type::Texture(_)) {
                return Err(Error::Parameter(format!("parameter `{name}` is not a texture; set it with `set`")));
            }
            self.bind_at(e, p, Arc::clone(&texture));
        }
        Ok(())
    }

    /// Binds the images the source's `// bind: NAME=PATH` lines name (paths
    /// relative to the source file) to the texture parameters of every
    /// entry point, each in its parameter's colour space.
    pub fn bind_declared(&mut self) -> Result<(), Error> {
        self.bind_declared_except(&[])
    }

    /// [`Program::bind_declared`], except for the parameters named in
    /// `except` (bound some other way, so their files are not read).
    pub fn bind_declared_except(&mut self, except: &[String]) -> Result<(), Error> {
        let dir = self.dir.clone().unwrap_or_default();
        let bindings = self.directives.bindings.clone();
        for b in bindings.into_iter().filter(|b| !except.contains(&b.parameter)) {
            let mut loaded = Loaded::default();
            for (e, p) in self.parameter(&b.parameter) {
                let param = &self.module.entry_points[e].params[p];
                if !matches!(self.module.ty(param.ty), Type::Texture(_)) {
                    return Err(Error::Directive {
                        line: b.line,
                        message: format!("`{}` is not a texture parameter", b.parameter),
                    });
                }
                let t = self
                    .load_or_missing(&mut loaded, &dir.join(&b.path), e, p)
                    .map_err(|e| Error::Image(format!("// bind: {}: {e}", b.parameter)))?;
                self.bind_at(e, p, t);
            }
        }
        Ok(())
    }

    /// Binds [`Texture::test_pattern`] to every texture parameter that has
    /// nothing bound, as the test suites render programs that read images.
    pub fn bind_test_patterns(&mut self) {
        for (e, ep) in self.module.entry_points.iter().enumerate() {
            for (p, param) in ep.params.iter().enumerate() {
                let Type::Texture(kind) = self.module.ty(param.ty) else { continue };
                if self.textures.iter().any(|(te, tp, _)| (*te, *tp) == (e, p)) {
                    continue;
                }
                self.textures.push((e, p, Arc::new(Texture::test_pattern(Shape::of(kind)))));
            }
        }
    }

    fn bind_at(&mut self, e: usize, p: usize, t: Arc<Texture>) {
        self.textures.retain(|(te, tp, _)| (*te, *tp) != (e, p));
        self.textures.push((e, p, t));
    }

    /// Adds an entry point that renders material `material` in `scene` (see
    /// [`patina_compiler::scene::compose_scene`]) and returns its name,
    /// `<material>_scene`. Values and textures set for the material so far
    /// carry over; the scene's own values are parameters too (`camera_eye`,
    /// `light0_color`, ...), so `set` changes them.
    pub fn add_scene(&mut self, material: &str, scene: &patina_compiler::scene::Scene) -> Result<String, Error> {
        let (module, entry) = patina_compiler::scene::compose_scene(&self.module, material, scene)?;
        self.adopt(module, material, entry)
    }

    /// Adds an entry point that bakes channel `channel` of material `material`
    /// flat (see [`patina_compiler::scene::compose_channel`]) and returns its name.
    pub fn add_channel(&mut self, material: &str, channel: &str) -> Result<String, Error> {
        let (module, entry) = patina_compiler::scene::compose_channel(&self.module, material, channel)?;
        self.adopt(module, material, entry)
    }

    /// The entry point that shows entry point `entry` at `width` x `height`
    /// as the source's scene directives and then `given` say (the given
    /// options replace the declared ones of the same kind; see
    /// [`SceneOptions`]): the entry itself, or a scene or channel bake of a
    /// material added with [`Program::add_scene`] or [`Program::add_channel`].
    /// Returns its index. A non-material with scene options is an error.
    ///
    /// ```
    /// use patina_runtime::{Program, SceneOptions};
    /// let mut p = Program::compile("m.ptn", "use surface::*;\nmaterial m() -> Surface { surface(color(0.5)) }").unwrap();
    /// let options = SceneOptions { scene: Some("sphere".into()), ..SceneOptions::default() };
    /// let shown = p.prepare(0, &options, 32, 32).unwrap();
    /// assert_eq!(p.entry_points()[shown], "m_scene");
    /// ```
    pub fn prepare(&mut self, entry: usize, given: &SceneOptions, width: u32, height: u32) -> Result<usize, Error> {
        let Some(ep) = self.module.entry_points.get(entry) else {
            return Err(Error::Request(format!("no entry point number {entry}")));
        };
        // Declared options belong to the file's material; given ones are checked whatever the entry.
        let options =
            if ep.kind == EntryKind::Material { self.directives.scene.overridden_by(given) } else { given.clone() };
        let lit = options.channel.is_none() && options.scene.as_deref().is_some_and(|s| s != "flat");
        if given.has_scene_details() && !lit {
            return Err(Error::Request("--camera, --light, --ambient and --background need a --scene".into()));
        }
        let material = ep.name.clone();
        match crate::scene::prepare(&self.module, entry, &options, width, height)? {
            None => Ok(entry),
            Some((module, index)) => {
                let name = self.adopt(module, &material, index)?;
                self.entry_index(&name)
            }
        }
    }

    /// Takes a module that extends this one by entry point `entry`, built
    /// around `material` (and, for a scene, the entry points filtering its
    /// lights): values and textures set on those carry over by parameter name.
    fn adopt(&mut self, module: Module, material: &str, entry: usize) -> Result<String, Error> {
        let new = &module.entry_points[entry];
        let m = self.module.entry_points.iter().position(|e| e.name == material).ok_or_else(|| {
            Error::Internal(format!("the composed entry point's material `{material}` is not in the program"))
        })?;
        // The material's own parameters first: they lead the new entry point's, in order.
        let target = |e: usize, p: usize| -> Option<usize> {
            if e == m {
                return Some(p);
            }
            let param = &self.module.entry_points[e].params[p];
            new.params.iter().position(|q| q.name == param.name && q.ty == param.ty)
        };
        let values: Vec<_> =
            self.values.iter().filter_map(|(e, p, v)| target(*e, *p).map(|q| (entry, q, v.clone()))).collect();
        let textures: Vec<_> =
            self.textures.iter().filter_map(|(e, p, t)| target(*e, *p).map(|q| (entry, q, Arc::clone(t)))).collect();
        self.module = module;
        self.values.extend(values);
        self.textures.extend(textures);
        Ok(self.module.entry_points[entry].name.clone())
    }

    /// A request for entry point `entry` at `width` x `height`, with the
    /// values set and textures bound so far.
    pub fn request(&self, entry: &str, width: u32, height: u32) -> Result<Request, Error> {
        let e = self.entry_index(entry)?;
        Ok(self.request_at(e, width, height))
    }

    /// [`Program::request`] by entry point index.
    pub fn request_at(&self, entry: usize, width: u32, height: u32) -> Request {
        let mut r = Request::new(entry, width, height);
        r.overrides = self.values.iter().filter(|(ve, ..)| *ve == entry).map(|(_, p, v)| (*p, v.clone())).collect();
        r.textures =
            self.textures.iter().filter(|(te, ..)| *te == entry).map(|(_, p, t)| (*p, Arc::clone(t))).collect();
        r
    }

    /// The GPU pipeline of entry point `entry`, made on first use.
    fn pipeline(&self, gpu: &Gpu, entry: usize) -> Result<Arc<Pipeline>, Error> {
        let mut cache = self.pipelines.lock().map_err(|_| Error::Internal("the pipeline cache was poisoned".into()))?;
        if let Some(p) = cache.get(&entry) {
            return Ok(Arc::clone(p));
        }
        let built = self.build(&[entry])?;
        let p = Arc::new(gpu::pipeline(gpu, &self.module, entry, &built).map_err(Error::Gpu)?);
        cache.insert(entry, Arc::clone(&p));
        Ok(p)
    }

    /// Checks `request` before either backend runs it: its entry point, size
    /// and textures.
    fn check_request(&self, request: &Request) -> Result<(), Error> {
        let Some(ep) = self.module.entry_points.get(request.entry) else {
            return Err(Error::Request(format!("no entry point number {}", request.entry)));
        };
        render::check_size(request).map_err(Error::Request)?;
        for (i, p) in ep.params.iter().enumerate() {
            if matches!(self.module.ty(p.ty), Type::Texture(_)) && !request.textures.iter().any(|(k, _)| *k == i) {
                return Err(Error::UnboundTexture { entry: ep.name.clone(), parameter: p.name.clone() });
            }
        }
        render::bound_textures(&self.module, request.entry, &request.textures).map_err(Error::Parameter)?;
        Ok(())
    }

    /// Renders `request` on `backend`. Both backends take the same request and
    /// give the same image layout, so their results can be compared.
    pub fn render(&self, runtime: &Runtime, backend: Backend, request: &Request) -> Result<Image, Error> {
        self.render_with(runtime, backend, request, &|_, _| {}).map(|r| r.image)
    }

    /// [`Program::render`], calling `progress(done, total)` as strips of
    /// pixels finish on the CPU (from worker threads, in no particular order),
    /// and saying where it ran and what the GPU measured.
    ///
    /// ```
    /// use patina_runtime::{Backend, Program, Runtime};
    /// let program = Program::compile("t.ptn", "texture t() -> float { uv.x }").unwrap();
    /// let done = std::sync::atomic::AtomicUsize::new(0);
    /// let request = program.request("t", 16, 8).unwrap();
    /// let rendered = program
    ///     .render_with(&Runtime::cpu(), Backend::Cpu, &request, &|_, _| {
    ///         done.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
    ///     })
    ///     .unwrap();
    /// assert_eq!(rendered.backend, Backend::Cpu);
    /// assert_eq!(done.into_inner(), 4); // eight rows are four strips of two
    /// ```
    pub fn render_with(
        &self,
        runtime: &Runtime,
        backend: Backend,
        request: &Request,
        progress: &(dyn Fn(usize, usize) + Sync),
    ) -> Result<Rendered, Error> {
        self.check_request(request)?;
        match runtime.resolve(backend)? {
            Backend::Gpu => {
                let gpu = runtime.gpu().ok_or_else(|| Error::NoAdapter("no GPU adapter".into()))?;
                let p = self.pipeline(gpu, request.entry)?;
                let (image, mut timing) = gpu::render(gpu, &self.module, &p, request).map_err(Error::Gpu)?;
                timing.pipeline_seconds = p.creation_seconds;
                Ok(Rendered { image, backend: Backend::Gpu, timing: Some(timing) })
            }
            _ => {
                let image = render::render_cpu_with_progress(&self.module, request, progress)?;
                Ok(Rendered { image, backend: Backend::Cpu, timing: None })
            }
        }
    }

    /// [`Program::render_with`], encoded as a `format` file: the bytes
    /// [`Image::encode`] gives for the rendered image. On the CPU an 8- or
    /// 16-bit PNG is quantized as the pixels are computed, without the float
    /// image (16 bytes a pixel) between them, which is what `patina render`
    /// writes files with.
    ///
    /// ```
    /// use patina_runtime::{Backend, FileFormat, Program, Runtime};
    /// let program = Program::compile("t.ptn", "texture t() -> float { uv.x }").unwrap();
    /// let request = program.request("t", 16, 8).unwrap();
    /// let file = program.render_encoded(&Runtime::cpu(), Backend::Cpu, &request, &|_, _| {}, FileFormat::Png).unwrap();
    /// let image = program.render(&Runtime::cpu(), Backend::Cpu, &request).unwrap();
    /// assert_eq!(file.bytes, image.encode(FileFormat::Png).unwrap());
    /// ```
    pub fn render_encoded(
        &self,
        runtime: &Runtime,
        backend: Backend,
        request: &Request,
        progress: &(dyn Fn(usize, usize) + Sync),
        format: FileFormat,
    ) -> Result<Encoded, Error> {
        self.check_request(request)?;
        match runtime.resolve(backend)? {
            Backend::Gpu => {
                let r = self.render_with(runtime, Backend::Gpu, request, progress)?;
                Ok(Encoded { bytes: r.image.encode(format)?, backend: r.backend, timing: r.timing })
            }
            _ => {
                let bytes = render::render_cpu_encoded(&self.module, request, progress, format)?;
                Ok(Encoded { bytes, backend: Backend::Cpu, timing: None })
            }
        }
    }

    /// Renders `request` on the CPU with a bound for every pixel and channel on
    /// how far a conforming GPU may be from it, and each pixel's state (stable,
    /// unstable, unspecified) with the operations that caused them
    /// (docs/ACCURACY.md). [`BoundedImage::judge`] checks another render against it.
    ///
    /// ```
    /// use patina_runtime::{Backend, Profile, Program, Runtime};
    /// let p = Program::compile("t.ptn", "texture t() -> float { sqrt(uv.x - 0.5) }").unwrap();
    /// let r = p.request("t", 8, 8).unwrap();
    /// let b = p.render_bounded(&r, Profile::Practical).unwrap();
    /// // sqrt of a negative is NaN: WGSL leaves those pixels' values indeterminate.
    /// assert!(b.causes[0].unspecified);
    /// assert_eq!(b.unbounded_pixels(), 32);
    /// let cpu = p.render(&Runtime::cpu(), Backend::Cpu, &r).unwrap();
    /// assert!(b.judge(&cpu).unwrap().passes());
    /// ```
    pub fn render_bounded(&self, request: &Request, profile: Profile) -> Result<BoundedImage, Error> {
        self.check_request(request)?;
        crate::bounded::render_bounded(&self.module, request, profile)
    }

    /// Evaluates `request`'s entry point on the CPU at `points`: `(u, v, 0)`
    /// for a texture, `(u, v, w)` positions for a volume, with the request's
    /// values and textures. Each point fills a quad of its own, so
    /// derivatives at an isolated point are zero; render an image to see them.
    /// Each result holds the output's components.
    ///
    /// ```
    /// use patina_runtime::Program;
    /// let program = Program::compile("t.ptn", "texture t(k: float = 2.0) -> vec2 { uv * k }").unwrap();
    /// let values = program.eval_points(&program.request("t", 1, 1).unwrap(), &[[0.25, 0.5, 0.0]]).unwrap();
    /// assert_eq!(values, vec![vec![0.5, 1.0]]);
    /// assert_eq!(program.format_output(0, &values[0]).unwrap(), "vec2(0.5, 1.0)");
    /// ```
    pub fn eval_points(&self, request: &Request, points: &[[f32; 3]]) -> Result<Vec<Vec<f32>>, Error> {
        self.check_request(&Request { width: 1, height: 1, depth: 1, slices: None, ..request.clone() })?;
        render::eval_points_with(&self.module, request.entry, points, &request.overrides, &request.textures)
    }

    /// Writes what a foreign host needs to render `request`'s entry point into
    /// directory `dir` (created if needed): `program.wgsl` (that entry point's
    /// WGSL), `reflect.json` (its reflection) and, for each texture bound in the
    /// request, its levels as the runtime prepared them, one file of
    /// little-endian f32 RGBA texels per level (`<param>.<level>.raw`: x
    /// fastest, then y from the top, then z or the layer), listed with their
    /// sizes in `bundle.json` (`patina compile --emit bundle`; see
    /// docs/EMBEDDING.md).
    pub fn write_bundle(&self, request: &Request, dir: &Path) -> Result<(), Error> {
        let io = |path: &Path, e: std::io::Error| Error::Io {
            path: path.to_path_buf(),
            message: format!("cannot write {}: {e}", path.display()),
        };
        let write = |name: &str, bytes: &[u8]| -> Result<(), Error> {
            let path = dir.join(name);
            std::fs::write(&path, bytes).map_err(|e| io(&path, e))
        };
        std::fs::create_dir_all(dir).map_err(|e| io(dir, e))?;
        self.check_request(request)?;
        let ep = &self.module.entry_points[request.entry];
        let wgsl = match self.emit(Emit::Shader(patina_compiler::back::Target::Wgsl), Some(&ep.name))? {
            Emitted::Text(t) => t,
            Emitted::Spirv(_) => return Err(Error::Internal("the WGSL writer wrote binary".into())),
        };
        write("program.wgsl", wgsl.as_bytes())?;
        let reflection = self.reflection_for(Some(&ep.name))?;
        write("reflect.json", serde_json::to_string_pretty(&reflection).unwrap_or_default().as_bytes())?;
        let mut textures = Vec::new();
        for (p, t) in &request.textures {
            let param = &ep.params[*p];
            let mut levels = Vec::new();
            for (k, l) in t.levels.iter().enumerate() {
                let file = format!("{}.{k}.raw", param.name);
                let bytes: Vec<u8> = l.texels.iter().flatten().flat_map(|v| v.to_le_bytes()).collect();
                write(&file, &bytes)?;
                levels
                    .push(serde_json::json!({ "width": l.width, "height": l.height, "depth": l.depth, "file": file }));
            }
            let ty = self.module.type_name(param.ty);
            textures.push(serde_json::json!({ "name": param.name, "type": ty, "levels": levels }));
        }
        let bundle = serde_json::json!({
            "entry": ep.name,
            "wgsl": "program.wgsl",
            "reflection": "reflect.json",
            "textures": textures,
        });
        write("bundle.json", serde_json::to_string_pretty(&bundle).unwrap_or_default().as_bytes())
    }

    /// An output value of entry point `entry`, as its type prints (`vec3(0.5, 0.25, 1.0)`).
    pub fn format_output(&self, entry: usize, value: &[f32]) -> Result<String, Error> {
        let Some(ep) = self.module.entry_points.get(entry) else {
            return Err(Error::Request(format!("no entry point number {entry}")));
        };
        let lanes = crate::interp::LANES;
        let mut words = vec![0u32; value.len() * lanes];
        for (k, v) in value.iter().enumerate() {
            words[k * lanes] = v.to_bits();
        }
        Ok(crate::interp::format_value(&self.module, ep.output, &words, 0))
    }
}

/// One image file read once for every entry point that binds it, once per
/// colour space its parameters declare (each decodes it its own way).
#[derive(Default)]
struct Loaded(Vec<(patina_compiler::tir::ColorSpace, Arc<Texture>)>);

/// Refuses a value outside parameter `p`'s declared range.
fn check_range(p: &patina_compiler::tir::EntryParam, c: &ConstValue) -> Result<(), Error> {
    if let (Some((lo, hi)), Some(x)) = (p.range, c.as_f64()) {
        if x < lo || x > hi {
            return Err(Error::Parameter(format!(
                "{}: {x} is outside the parameter's range {}..{}",
                p.name, lo as f32, hi as f32
            )));
        }
    }
    Ok(())
}

/// The value of an expression with the standard library in scope, as
/// `(type, text)`: `eval_expression("mix(1.0, 3.0, 0.25)")` is
/// `("float", "1.5")`.
///
/// ```
/// let (ty, value) = patina_runtime::eval_expression("mix(1.0, 3.0, 0.25)").unwrap();
/// assert_eq!((ty.as_str(), value.as_str()), ("float", "1.5"));
/// let err = patina_runtime::eval_expression("1.0 + true").unwrap_err();
/// assert!(matches!(err, patina_runtime::Error::Compile(_)));
/// ```
pub fn eval_expression(expr: &str) -> Result<(String, String), Error> {
    render::eval_expression(expr)
}

/// The standard library's reference (Markdown), as `docs/STDLIB.md` holds it.
pub fn stdlib_reference() -> String {
    patina_compiler::doc::markdown(
        "The Patina standard library",
        "Modules written in Patina itself (`stdlib/*.ptn`), embedded in the compiler. Import them with `use`, for \
         example `use noise::{fbm};`. Every function states its range and sign convention. Every function stays \
         inside WGSL's defined domains for all finite arguments: degenerate ones (equal edges, zero-length vectors, \
         points on an axis or at a centre) give the stand-in value its description names, and where a domain is \
         narrower the description says so. Arguments so large that a result or an intermediate value overflows \
         f32 are outside every domain (WGSL makes an overflow, an infinity or a NaN an indeterminate value). This \
         file is generated by `patina doc -o docs/STDLIB.md` from the doc comments; a test keeps it current.",
        patina_stdlib::MODULES,
    )
}
