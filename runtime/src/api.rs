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

use crate::gpu::{self, Gpu, Pipeline};
use crate::render::{self, Image, Request};
pub use crate::texture::Texture;
use patina_compiler::tir::{ConstValue, Module};
use std::collections::HashMap;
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

/// What went wrong, with the whole message a user needs.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Error {
    /// The source has errors: the diagnostics, rendered.
    Compile(String),
    /// No GPU adapter could be opened.
    NoAdapter(String),
    /// A parameter name, type or value was refused.
    Parameter(String),
    /// A request the backends cannot serve (size, entry point).
    Request(String),
    /// The GPU reported an error (validation, out of memory, device lost).
    Gpu(String),
    /// The interpreter stopped (step budget).
    Eval(String),
}

impl std::fmt::Display for Error {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Error::Compile(s)
            | Error::NoAdapter(s)
            | Error::Parameter(s)
            | Error::Request(s)
            | Error::Gpu(s)
            | Error::Eval(s) => f.write_str(s),
        }
    }
}

impl std::error::Error for Error {}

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

    /// Renders on the host application's device.
    pub fn with_device(device: wgpu::Device, queue: wgpu::Queue) -> Runtime {
        Runtime { gpu: Some(Gpu::with_device(device, queue)), no_gpu: None }
    }

    pub fn gpu(&self) -> Option<&Gpu> {
        self.gpu.as_ref()
    }

    /// Why this runtime has no GPU, when it has none.
    pub fn note(&self) -> Option<&str> {
        self.no_gpu.as_deref()
    }

    /// The backend `b` resolves to on this runtime.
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

/// A checked program: parameter values set by name, GPU pipelines made on
/// first use and kept per entry point.
#[derive(Debug)]
pub struct Program {
    module: Module,
    /// Values set with [`Program::set`]: entry point, parameter, value.
    values: Vec<(usize, usize, ConstValue)>,
    /// Textures bound with [`Program::bind`]: entry point, parameter, texture.
    textures: Vec<(usize, usize, Arc<Texture>)>,
    pipelines: Mutex<HashMap<usize, Arc<Pipeline>>>,
}

/// A parameter value for [`Program::set`].
#[derive(Clone, Debug, PartialEq)]
pub enum Value {
    Float(f64),
    Int(i64),
    Bool(bool),
    /// Components of a vector (or colour).
    Floats(Vec<f64>),
    Ints(Vec<i64>),
    Bools(Vec<bool>),
    /// Written as on the command line: `8`, `#e8e0d0`, `0.1,0.2`.
    Text(String),
}

impl From<f32> for Value {
    fn from(v: f32) -> Value {
        Value::Float(f64::from(v))
    }
}
impl From<f64> for Value {
    fn from(v: f64) -> Value {
        Value::Float(v)
    }
}
impl From<i32> for Value {
    fn from(v: i32) -> Value {
        Value::Int(i64::from(v))
    }
}
impl From<u32> for Value {
    fn from(v: u32) -> Value {
        Value::Int(i64::from(v))
    }
}
impl From<bool> for Value {
    fn from(v: bool) -> Value {
        Value::Bool(v)
    }
}
impl<const N: usize> From<[f32; N]> for Value {
    fn from(v: [f32; N]) -> Value {
        Value::Floats(v.iter().map(|x| f64::from(*x)).collect())
    }
}
impl<const N: usize> From<[f64; N]> for Value {
    fn from(v: [f64; N]) -> Value {
        Value::Floats(v.to_vec())
    }
}
impl<const N: usize> From<[i32; N]> for Value {
    fn from(v: [i32; N]) -> Value {
        Value::Ints(v.iter().map(|x| i64::from(*x)).collect())
    }
}
impl<const N: usize> From<[u32; N]> for Value {
    fn from(v: [u32; N]) -> Value {
        Value::Ints(v.iter().map(|x| i64::from(*x)).collect())
    }
}
impl<const N: usize> From<[bool; N]> for Value {
    fn from(v: [bool; N]) -> Value {
        Value::Bools(v.to_vec())
    }
}
impl From<&str> for Value {
    fn from(v: &str) -> Value {
        Value::Text(v.to_string())
    }
}

impl Value {
    /// The value as the command line writes it; parsing that text applies the
    /// parameter's type and range, so the API and `--set` accept the same values.
    fn text(&self) -> String {
        let join = |v: Vec<String>| v.join(",");
        match self {
            // f32's display form reads back to the same f32.
            Value::Float(x) => format!("{}", *x as f32),
            Value::Int(i) => i.to_string(),
            Value::Bool(b) => b.to_string(),
            Value::Floats(v) => join(v.iter().map(|x| format!("{}", *x as f32)).collect()),
            Value::Ints(v) => join(v.iter().map(i64::to_string).collect()),
            Value::Bools(v) => join(v.iter().map(bool::to_string).collect()),
            Value::Text(t) => t.clone(),
        }
    }
}

impl Program {
    /// Checks a source file with the standard library available (user modules are not).
    pub fn compile(name: &str, source: &str) -> Result<Program, Error> {
        let c = patina_compiler::check(name, source, &mut patina_compiler::NoModules);
        if c.has_errors() {
            return Err(Error::Compile(c.render()));
        }
        Ok(Program::new(c.module))
    }

    /// A program from a module the host checked itself (for example with its own module loader).
    pub fn new(module: Module) -> Program {
        Program { module, values: Vec::new(), textures: Vec::new(), pipelines: Mutex::new(HashMap::new()) }
    }

    pub fn module(&self) -> &Module {
        &self.module
    }

    /// The interface of every entry point as `patina compile --emit reflect`
    /// prints it: bindings, the parameter block's layout, defaults, ranges, docs.
    pub fn reflection(&self) -> Result<serde_json::Value, Error> {
        let all: Vec<usize> = (0..self.module.entry_points.len()).collect();
        let built = patina_compiler::back::build(&self.module, &all, patina_compiler::span::FileId(0))
            .map_err(|d| Error::Gpu(format!("the compiler could not build the GPU module: {}", d.message)))?;
        Ok(patina_compiler::back::reflect::reflect(&self.module, &built))
    }

    /// Names of the entry points, in source order.
    pub fn entry_points(&self) -> Vec<&str> {
        self.module.entry_points.iter().map(|e| e.name.as_str()).collect()
    }

    /// Sets parameter `name` of every entry point that has one by that name.
    /// The value must suit the parameter's type and declared range.
    pub fn set(&mut self, name: &str, value: impl Into<Value>) -> Result<(), Error> {
        let text = value.into().text();
        let mut found = false;
        for e in 0..self.module.entry_points.len() {
            if !self.module.entry_points[e].params.iter().any(|p| p.name == name) {
                continue;
            }
            let (p, v) = render::param_value(&self.module, e, name, &text).map_err(Error::Parameter)?;
            self.values.retain(|(ve, vp, _)| (*ve, *vp) != (e, p));
            self.values.push((e, p, v));
            found = true;
        }
        if !found {
            return Err(Error::Parameter(format!("no entry point has a parameter `{name}`")));
        }
        Ok(())
    }

    /// Binds an image file to texture parameter `name` of every entry point
    /// that has one: PNG, JPEG, OpenEXR, Radiance HDR, KTX2 or DDS (BC1-BC7),
    /// decoded in the colour space the parameter declares (`in srgb`,
    /// `in sat`, ...), with mip levels or a summed-area table built now.
    pub fn bind(&mut self, name: &str, path: impl AsRef<std::path::Path>) -> Result<(), Error> {
        let mut found = false;
        for e in 0..self.module.entry_points.len() {
            let Some(p) = self.module.entry_points[e].params.iter().position(|p| p.name == name) else { continue };
            let param = &self.module.entry_points[e].params[p];
            if !matches!(self.module.ty(param.ty), patina_compiler::tir::Type::Texture(_)) {
                return Err(Error::Parameter(format!("parameter `{name}` is not a texture; set it with `set`")));
            }
            let t = Texture::load(path.as_ref(), param.color_space).map_err(Error::Parameter)?;
            self.bind_texture_at(e, p, Arc::new(t));
            found = true;
        }
        if !found {
            return Err(Error::Parameter(format!("no entry point has a texture parameter `{name}`")));
        }
        Ok(())
    }

    /// Binds a texture made in memory (see [`Texture::from_texels`]) to texture parameter `name`.
    pub fn bind_texture(&mut self, name: &str, texture: Texture) -> Result<(), Error> {
        let texture = Arc::new(texture);
        let mut found = false;
        for e in 0..self.module.entry_points.len() {
            let Some(p) = self.module.entry_points[e].params.iter().position(|p| p.name == name) else { continue };
            self.bind_texture_at(e, p, Arc::clone(&texture));
            found = true;
        }
        if !found {
            return Err(Error::Parameter(format!("no entry point has a texture parameter `{name}`")));
        }
        Ok(())
    }

    fn bind_texture_at(&mut self, e: usize, p: usize, t: Arc<Texture>) {
        self.textures.retain(|(te, tp, _)| (*te, *tp) != (e, p));
        self.textures.push((e, p, t));
    }

    /// Adds an entry point that renders material `material` in `scene` (see
    /// [`patina_compiler::scene::compose_scene`]) and returns its name,
    /// `<material>_scene`. Values and textures set for the material so far
    /// carry over; the scene's own values are parameters too (`camera_eye`,
    /// `light0_color`, ...), so `set` changes them.
    pub fn add_scene(&mut self, material: &str, scene: &patina_compiler::scene::Scene) -> Result<String, Error> {
        let (module, entry) =
            patina_compiler::scene::compose_scene(&self.module, material, scene).map_err(Error::Request)?;
        Ok(self.adopt(module, material, entry))
    }

    /// Adds an entry point that bakes channel `channel` of material `material`
    /// flat (see [`patina_compiler::scene::compose_channel`]) and returns its name.
    pub fn add_channel(&mut self, material: &str, channel: &str) -> Result<String, Error> {
        let (module, entry) =
            patina_compiler::scene::compose_channel(&self.module, material, channel).map_err(Error::Request)?;
        Ok(self.adopt(module, material, entry))
    }

    /// Takes a module that extends this one by entry point `entry`, built
    /// around `material` (and, for a scene, the entry points filtering its
    /// lights): values and textures set on those carry over by parameter name.
    fn adopt(&mut self, module: Module, material: &str, entry: usize) -> String {
        let new = &module.entry_points[entry];
        let m = self.module.entry_points.iter().position(|e| e.name == material).unwrap_or(0);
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
        self.module.entry_points[entry].name.clone()
    }

    /// A request for entry point `entry` at `width` x `height`, with the values set so far.
    pub fn request(&self, entry: &str, width: u32, height: u32) -> Result<Request, Error> {
        let e = self
            .module
            .entry_points
            .iter()
            .position(|p| p.name == entry)
            .ok_or_else(|| Error::Request(format!("no entry point `{entry}`")))?;
        let mut r = Request::new(e, width, height);
        r.overrides = self.values.iter().filter(|(ve, ..)| *ve == e).map(|(_, p, v)| (*p, v.clone())).collect();
        r.textures = self.textures.iter().filter(|(te, ..)| *te == e).map(|(_, p, t)| (*p, Arc::clone(t))).collect();
        Ok(r)
    }

    /// The GPU pipeline of entry point `entry`, made on first use.
    pub fn pipeline(&self, gpu: &Gpu, entry: usize) -> Result<Arc<Pipeline>, Error> {
        let mut cache = self.pipelines.lock().map_err(|_| Error::Gpu("the pipeline cache was poisoned".into()))?;
        if let Some(p) = cache.get(&entry) {
            return Ok(Arc::clone(p));
        }
        let p = Arc::new(gpu::pipeline(gpu, &self.module, entry).map_err(Error::Gpu)?);
        cache.insert(entry, Arc::clone(&p));
        Ok(p)
    }

    /// Renders `request` on `backend`. Both backends take the same request and
    /// give the same image layout, so their results can be compared.
    pub fn render(&self, runtime: &Runtime, backend: Backend, request: &Request) -> Result<Image, Error> {
        if request.entry >= self.module.entry_points.len() {
            return Err(Error::Request(format!("no entry point number {}", request.entry)));
        }
        render::check_size(request).map_err(Error::Request)?;
        match runtime.resolve(backend)? {
            Backend::Gpu => {
                let gpu = runtime.gpu().ok_or_else(|| Error::NoAdapter("no GPU adapter".into()))?;
                let p = self.pipeline(gpu, request.entry)?;
                gpu::render(gpu, &self.module, &p, request).map(|(img, _)| img).map_err(Error::Gpu)
            }
            // The request was checked, so what the interpreter can still report is a stop.
            _ => render::render_cpu(&self.module, request).map_err(Error::Eval),
        }
    }
}
