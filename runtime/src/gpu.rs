//! The GPU executor: renders an entry point with wgpu.
//!
//! The naga module the compiler built is handed to wgpu as naga IR (no WGSL
//! round trip). A render pipeline draws `vs_fullscreen`'s one triangle with
//! `fs_<name>` into an `Rgba32Float` target, so derivatives are the hardware's
//! own fine derivatives within 2x2 quads. The image is rendered in bands of
//! full rows: each band is one submission whose height adapts so that it
//! takes about [`BAND_SECONDS`] (real drivers reset a device whose work runs
//! for about two seconds, and lavapipe is slow). Band origins are even, so
//! the GPU's quads are the interpreter's.
//!
//! Errors never panic: wgpu's default handler for uncaptured errors is
//! replaced, pipeline creation and every submission run inside validation and
//! out-of-memory error scopes, and a lost device is recorded by its callback
//! and reported by the next operation.

use crate::blocks::Block;
use crate::interp;
use crate::render::{self, check_size, Image, Request};
use crate::texture::{Shape, Texture};
use patina_compiler::back::layout::{ParamBlock, Stored};
use patina_compiler::back::{self, Built};
use patina_compiler::tir::{Module, TextureKind, Type};
use std::borrow::Cow;
use std::sync::{Arc, Mutex};
use std::time::Instant;

/// The time one submission should take.
pub const BAND_SECONDS: f64 = 0.1;
/// The longest one submission may take before the render fails (E1202) instead of
/// waiting on: real drivers reset a device after about two seconds, and lavapipe,
/// which does not, must not hang `patina` on a program it cannot run.
pub const SUBMISSION_TIMEOUT: std::time::Duration = std::time::Duration::from_secs(30);
/// Most pixels in one band, which bounds the target and readback buffers (64 MiB each).
const MAX_BAND_PIXELS: u64 = 1 << 22;
const BYTES_PER_PIXEL: u32 = 16;

/// A wgpu device and queue, with the error state this runtime tracks. A clone
/// shares all of it (wgpu's handles are reference-counted).
#[derive(Clone)]
pub struct Gpu {
    device: wgpu::Device,
    queue: wgpu::Queue,
    info: Option<wgpu::AdapterInfo>,
    uncaptured: Arc<Mutex<Vec<String>>>,
    lost: Arc<Mutex<Option<String>>>,
    /// Textures already on the GPU, by the bound texture they hold: an entry
    /// lives while its texture does, so renders that bind the same `Arc`
    /// again upload nothing.
    uploads: Arc<Mutex<Vec<Upload>>>,
}

/// A texture uploaded for a bound [`Texture`].
struct Upload {
    texture: std::sync::Weak<Texture>,
    view: wgpu::TextureView,
    sampler: wgpu::Sampler,
    native: bool,
}

impl std::fmt::Debug for Gpu {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Gpu").field("adapter", &self.info.as_ref().map(|i| &i.name)).finish_non_exhaustive()
    }
}

/// Every adapter wgpu finds: Vulkan, Metal and DirectX 12 first, OpenGL only when
/// none of those has one (probing OpenGL without a display prints noise).
/// `WGPU_BACKEND` (for example `gl`) overrides the choice.
fn find_adapters() -> Vec<wgpu::Adapter> {
    let on = |backends: wgpu::Backends| {
        let desc =
            wgpu::InstanceDescriptor { backends, ..wgpu::InstanceDescriptor::new_without_display_handle_from_env() };
        pollster::block_on(wgpu::Instance::new(desc).enumerate_adapters(backends))
    };
    if let Some(b) = wgpu::Backends::from_env() {
        return on(b);
    }
    let primary = on(wgpu::Backends::PRIMARY);
    if !primary.is_empty() {
        return primary;
    }
    on(wgpu::Backends::SECONDARY)
}

/// Every adapter [`Gpu::new`] chooses from, best first.
pub fn adapters() -> Vec<wgpu::AdapterInfo> {
    let mut found: Vec<wgpu::AdapterInfo> = find_adapters().iter().map(wgpu::Adapter::get_info).collect();
    found.sort_by_key(|i| rank(i.device_type));
    found
}

/// Preference among adapter kinds: real GPUs first, CPU implementations (lavapipe, WARP) last.
fn rank(t: wgpu::DeviceType) -> u8 {
    match t {
        wgpu::DeviceType::DiscreteGpu => 0,
        wgpu::DeviceType::IntegratedGpu => 1,
        wgpu::DeviceType::VirtualGpu => 2,
        wgpu::DeviceType::Cpu => 3,
        wgpu::DeviceType::Other => 4,
    }
}

impl Gpu {
    /// Opens the best adapter wgpu finds (a CPU implementation such as lavapipe
    /// included) that can render to `Rgba32Float`. No such adapter, or a
    /// failure to open it, is an error value.
    pub fn new() -> Result<Gpu, String> {
        let mut found = find_adapters();
        found.sort_by_key(|a| rank(a.get_info().device_type));
        // Renders go into an `Rgba32Float` target, which downlevel adapters (OpenGL ES, some OpenGL) cannot render to.
        let renders_f32 = |a: &wgpu::Adapter| {
            let features = a.get_texture_format_features(wgpu::TextureFormat::Rgba32Float);
            features.allowed_usages.contains(wgpu::TextureUsages::RENDER_ATTACHMENT)
        };
        let unusable: Vec<String> = found.iter().filter(|a| !renders_f32(a)).map(|a| a.get_info().name).collect();
        let adapter = found.into_iter().find(renders_f32).ok_or_else(|| {
            let lavapipe = "on Linux without a GPU, install Mesa's lavapipe: apt-get install mesa-vulkan-drivers";
            if unusable.is_empty() {
                format!("no GPU adapter found: wgpu sees no Vulkan, Metal, DirectX 12 or OpenGL device ({lavapipe})")
            } else {
                format!(
                    "no usable GPU adapter: {} cannot render to Rgba32Float textures, which patina renders into ({lavapipe})",
                    unusable.iter().map(|n| format!("`{n}`")).collect::<Vec<_>>().join(", ")
                )
            }
        })?;
        let info = adapter.get_info();
        let desc = wgpu::DeviceDescriptor {
            label: Some("patina"),
            // BC textures are uploaded as they are where the adapter decodes them.
            required_features: adapter.features() & wgpu::Features::TEXTURE_COMPRESSION_BC,
            required_limits: adapter.limits(),
            ..Default::default()
        };
        let (device, queue) = pollster::block_on(adapter.request_device(&desc))
            .map_err(|e| format!("cannot open the GPU adapter `{}`: {e}", info.name))?;
        Ok(Gpu::from_parts(device, queue, Some(info)))
    }

    /// Uses a device the host application opened. Its uncaptured-error handler
    /// and device-lost callback are replaced by this runtime's.
    pub fn with_device(device: wgpu::Device, queue: wgpu::Queue) -> Gpu {
        Gpu::from_parts(device, queue, None)
    }

    fn from_parts(device: wgpu::Device, queue: wgpu::Queue, info: Option<wgpu::AdapterInfo>) -> Gpu {
        let uncaptured = Arc::new(Mutex::new(Vec::new()));
        let lost = Arc::new(Mutex::new(None));
        let sink = Arc::clone(&uncaptured);
        device.on_uncaptured_error(Arc::new(move |e: wgpu::Error| {
            if let Ok(mut v) = sink.lock() {
                v.push(e.to_string());
            }
        }));
        let flag = Arc::clone(&lost);
        device.set_device_lost_callback(move |reason, message| {
            if let Ok(mut l) = flag.lock() {
                *l = Some(format!("{reason:?}: {message}"));
            }
        });
        Gpu { device, queue, info, uncaptured, lost, uploads: Arc::new(Mutex::new(Vec::new())) }
    }

    /// Whether the device decodes BC1-BC7 textures itself (then files with their
    /// own full mip chains are uploaded block-compressed).
    pub fn decodes_bc(&self) -> bool {
        self.device.features().contains(wgpu::Features::TEXTURE_COMPRESSION_BC)
    }

    /// The adapter, when this runtime opened it.
    pub fn adapter_info(&self) -> Option<&wgpu::AdapterInfo> {
        self.info.as_ref()
    }

    /// Fails if the device was lost or reported an error outside any scope.
    fn health(&self, doing: &str) -> Result<(), String> {
        if let Some(l) = self.lost.lock().ok().and_then(|l| l.clone()) {
            return Err(format!("the GPU device was lost while {doing} ({l})"));
        }
        if let Some(e) = self.uncaptured.lock().ok().and_then(|mut v| v.drain(..).next()) {
            return Err(format!("GPU error while {doing}: {e}"));
        }
        Ok(())
    }

    /// Runs `f` inside validation and out-of-memory error scopes.
    fn scoped<T>(&self, doing: &str, f: impl FnOnce() -> T) -> Result<T, String> {
        let oom = self.device.push_error_scope(wgpu::ErrorFilter::OutOfMemory);
        let validation = self.device.push_error_scope(wgpu::ErrorFilter::Validation);
        let value = f();
        let v = pollster::block_on(validation.pop());
        let o = pollster::block_on(oom.pop());
        if let Some(e) = v.or(o) {
            return Err(format!("GPU error while {doing}: {e}"));
        }
        self.health(doing)?;
        Ok(value)
    }
}

/// One entry point ready to render: the pipeline and the layout of its bindings.
pub struct Pipeline {
    pipeline: wgpu::RenderPipeline,
    layout: wgpu::BindGroupLayout,
    params: ParamBlock,
    params_binding: Option<u32>,
    /// Texture parameters: parameter index, texture binding, sampler binding.
    textures: Vec<(usize, u32, u32)>,
    /// Seconds the shader module and pipeline took to create.
    pub creation_seconds: f64,
}

impl std::fmt::Debug for Pipeline {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Pipeline").field("creation_seconds", &self.creation_seconds).finish_non_exhaustive()
    }
}

/// The longest the driver may take to compile one entry point's pipeline before
/// the render fails (E1202) instead of waiting on: the program's size limits keep
/// real programs far below it (a lit scene takes seconds on lavapipe).
pub const PIPELINE_TIMEOUT: std::time::Duration = std::time::Duration::from_secs(120);

/// Makes the render pipeline of entry point `entry` from its built naga module,
/// on a thread of its own so that a driver that takes too long cannot hang the
/// caller: after [`PIPELINE_TIMEOUT`] the answer is an error, and the thread is
/// left to finish on its own.
pub fn pipeline(gpu: &Gpu, module: &Module, entry: usize, built: &Built) -> Result<Pipeline, String> {
    let (gpu, module, built) = (gpu.clone(), module.clone(), built.clone());
    let (tx, rx) = std::sync::mpsc::channel();
    std::thread::Builder::new()
        .name("patina-pipeline".into())
        .spawn(move || {
            let _ = tx.send(create_pipeline(&gpu, &module, entry, &built));
        })
        .map_err(|e| format!("cannot start a thread for the pipeline: {e}"))?;
    match rx.recv_timeout(PIPELINE_TIMEOUT) {
        Ok(result) => result,
        Err(std::sync::mpsc::RecvTimeoutError::Timeout) => Err(format!(
            "the GPU driver took longer than the limit of {} s to compile the pipeline",
            PIPELINE_TIMEOUT.as_secs()
        )),
        Err(std::sync::mpsc::RecvTimeoutError::Disconnected) => Err("the pipeline thread stopped".into()),
    }
}

/// Builds entry point `entry`'s render pipeline (on the calling thread, whose
/// error scopes catch its errors).
fn create_pipeline(gpu: &Gpu, module: &Module, entry: usize, built: &Built) -> Result<Pipeline, String> {
    let res = built.resources.first().ok_or("the GPU module has no entry point")?.clone();
    let started = Instant::now();
    let uniform = |binding: u32| wgpu::BindGroupLayoutEntry {
        binding,
        visibility: wgpu::ShaderStages::FRAGMENT,
        ty: wgpu::BindingType::Buffer {
            ty: wgpu::BufferBindingType::Uniform,
            has_dynamic_offset: false,
            min_binding_size: None,
        },
        count: None,
    };
    let mut entries = vec![uniform(back::lower::GLOBALS_BINDING)];
    entries.extend(res.params_binding.map(uniform));
    // Textures are read with `textureLoad` only: unfilterable float views, non-filtering samplers.
    for &(param, binding, sampler) in &res.textures {
        let view_dimension = match module.ty(module.entry_points[entry].params[param].ty) {
            Type::Texture(TextureKind::Texture3d) => wgpu::TextureViewDimension::D3,
            Type::Texture(TextureKind::Texture2dArray | TextureKind::TextureCube) => {
                wgpu::TextureViewDimension::D2Array
            }
            _ => wgpu::TextureViewDimension::D2,
        };
        entries.push(wgpu::BindGroupLayoutEntry {
            binding,
            visibility: wgpu::ShaderStages::FRAGMENT,
            ty: wgpu::BindingType::Texture {
                sample_type: wgpu::TextureSampleType::Float { filterable: false },
                view_dimension,
                multisampled: false,
            },
            count: None,
        });
        entries.push(wgpu::BindGroupLayoutEntry {
            binding: sampler,
            visibility: wgpu::ShaderStages::FRAGMENT,
            ty: wgpu::BindingType::Sampler(wgpu::SamplerBindingType::NonFiltering),
            count: None,
        });
    }
    let fragment = res.fragment.clone();
    let (pipeline, layout) = gpu.scoped("creating the render pipeline", || {
        let shader = gpu.device.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some(&fragment),
            source: wgpu::ShaderSource::Naga(Cow::Owned(built.module.clone())),
        });
        let layout = gpu
            .device
            .create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor { label: Some("patina"), entries: &entries });
        let pl = gpu.device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("patina"),
            bind_group_layouts: &[Some(&layout)],
            immediate_size: 0,
        });
        let pipeline = gpu.device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
            label: Some(&fragment),
            layout: Some(&pl),
            vertex: wgpu::VertexState {
                module: &shader,
                entry_point: Some("vs_fullscreen"),
                compilation_options: Default::default(),
                buffers: &[],
            },
            primitive: wgpu::PrimitiveState::default(),
            depth_stencil: None,
            multisample: wgpu::MultisampleState::default(),
            fragment: Some(wgpu::FragmentState {
                module: &shader,
                entry_point: Some(&fragment),
                compilation_options: Default::default(),
                targets: &[Some(wgpu::ColorTargetState {
                    format: wgpu::TextureFormat::Rgba32Float,
                    blend: None,
                    write_mask: wgpu::ColorWrites::ALL,
                })],
            }),
            multiview_mask: None,
            cache: None,
        });
        (pipeline, layout)
    })?;
    Ok(Pipeline {
        pipeline,
        layout,
        params: res.params,
        params_binding: res.params_binding,
        textures: res.textures,
        creation_seconds: started.elapsed().as_secs_f64(),
    })
}

/// The bytes of the parameter block: each parameter's default or override,
/// stored as `docs/EMBEDDING.md` describes.
pub fn param_bytes(module: &Module, r: &Request, block: &ParamBlock) -> Vec<u8> {
    let words = interp::uniform_words(module, r.entry, &r.overrides);
    let mut out = vec![0u8; block.size.max(16) as usize];
    let ep = &module.entry_points[r.entry];
    for slot in &block.slots {
        let ws = &words[slot.param];
        let mut put = |k: usize, w: u32| {
            let at = slot.offset as usize + 4 * k;
            if let Some(b) = out.get_mut(at..at + 4) {
                b.copy_from_slice(&w.to_le_bytes());
            }
        };
        match (slot.stored, module.ty(ep.params[slot.param].ty)) {
            // Each column of a mat3 takes 16 bytes.
            (Stored::Plain, Type::Matrix { size: 3 }) => {
                for (i, w) in ws.iter().enumerate() {
                    put(i / 3 * 4 + i % 3, *w);
                }
            }
            _ => ws.iter().enumerate().for_each(|(i, w)| put(i, *w)),
        }
    }
    out
}

/// The 32 bytes of `PatinaGlobals`.
fn globals_bytes(width: u32, height: u32, y0: u32, time: f32, slice: u32, depth: u32) -> [u8; 32] {
    let vals = [width as f32, height as f32, 0.0, y0 as f32, time, slice as f32, depth as f32, 0.0];
    let mut out = [0u8; 32];
    for (chunk, v) in out.chunks_exact_mut(4).zip(vals) {
        chunk.copy_from_slice(&v.to_le_bytes());
    }
    out
}

/// What a GPU render measured.
#[derive(Clone, Debug, Default)]
pub struct Timing {
    /// Seconds the shader module and pipeline took to create (once per entry
    /// point and program: later renders reuse the pipeline).
    pub pipeline_seconds: f64,
    /// Submissions the render took: one per band of rows.
    pub submissions: u32,
    /// Seconds of the longest submission, readback included.
    pub longest_submission: f64,
    /// Textures uploaded in their own block-compressed format.
    pub native_textures: u32,
    /// Textures uploaded by this render; those bound before (the same `Arc`) are reused.
    pub uploaded_textures: u32,
}

/// Renders request `r` with a pipeline made for its entry point.
pub fn render(gpu: &Gpu, module: &Module, p: &Pipeline, r: &Request) -> Result<(Image, Timing), String> {
    check_size(r)?;
    let ep = module.entry_points.get(r.entry).ok_or("no such entry point")?;
    let (w, h, d) = (r.width, r.height, r.depth);
    let max_side = gpu.device.limits().max_texture_dimension_2d;
    if w > max_side {
        return Err(format!("width {w} is more than the GPU's largest texture side, {max_side}"));
    }
    // Checks the bindings (kinds and shapes) before anything is uploaded.
    render::bound_textures(module, r.entry, &r.textures)?;
    let (mut native_textures, mut uploaded_textures) = (0, 0);
    let uploaded: Vec<(u32, u32, wgpu::TextureView, wgpu::Sampler)> = p
        .textures
        .iter()
        .map(|&(param, binding, sampler)| {
            let tex = r
                .textures
                .iter()
                .find(|(i, _)| *i == param)
                .map(|(_, t)| t)
                .ok_or("a texture parameter has no image bound")?;
            let (view, s, native, fresh) = upload_cached(gpu, tex)?;
            native_textures += u32::from(native);
            uploaded_textures += u32::from(fresh);
            Ok((binding, sampler, view, s))
        })
        .collect::<Result<_, String>>()?;
    let even = |n: u32| n.max(2) & !1;
    let cap_rows = even(((MAX_BAND_PIXELS / u64::from(w)) as u32).min(h.next_multiple_of(2)).min(max_side));
    let dev = &gpu.device;
    let (target, globals, params, readback, bind) = gpu.scoped("allocating render buffers", || {
        let target = dev.create_texture(&wgpu::TextureDescriptor {
            label: Some("patina target"),
            size: wgpu::Extent3d { width: w, height: cap_rows, depth_or_array_layers: 1 },
            mip_level_count: 1,
            sample_count: 1,
            dimension: wgpu::TextureDimension::D2,
            format: wgpu::TextureFormat::Rgba32Float,
            usage: wgpu::TextureUsages::RENDER_ATTACHMENT | wgpu::TextureUsages::COPY_SRC,
            view_formats: &[],
        });
        let buffer = |label: &str, size: u64, usage: wgpu::BufferUsages| {
            dev.create_buffer(&wgpu::BufferDescriptor { label: Some(label), size, usage, mapped_at_creation: false })
        };
        let uniform = wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST;
        let globals = buffer("patina globals", 32, uniform);
        let params = p.params_binding.map(|_| buffer("patina params", u64::from(p.params.size.max(16)), uniform));
        let row_bytes = padded_row_bytes(w);
        let readback = buffer(
            "patina readback",
            u64::from(row_bytes) * u64::from(cap_rows),
            wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
        );
        let mut entries =
            vec![wgpu::BindGroupEntry { binding: back::lower::GLOBALS_BINDING, resource: globals.as_entire_binding() }];
        if let (Some(b), Some(buf)) = (p.params_binding, &params) {
            entries.push(wgpu::BindGroupEntry { binding: b, resource: buf.as_entire_binding() });
        }
        for (binding, sampler, view, s) in &uploaded {
            entries
                .push(wgpu::BindGroupEntry { binding: *binding, resource: wgpu::BindingResource::TextureView(view) });
            entries.push(wgpu::BindGroupEntry { binding: *sampler, resource: wgpu::BindingResource::Sampler(s) });
        }
        let bind = dev.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("patina"),
            layout: &p.layout,
            entries: &entries,
        });
        (target, globals, params, readback, bind)
    })?;
    if let Some(buf) = &params {
        gpu.queue.write_buffer(buf, 0, &param_bytes(module, r, &p.params));
    }
    let view = target.create_view(&wgpu::TextureViewDescriptor::default());
    let range = r.slice_range();
    let mut pixels = vec![[0.0f32; 4]; w as usize * h as usize * range.len()];
    let mut timing = Timing { native_textures, uploaded_textures, ..Timing::default() };
    // The first band is small; later ones are sized from the time the last one took.
    let mut rows = even((16_384 / w).min(cap_rows));
    for (k, z) in range.clone().enumerate() {
        let mut y0 = 0;
        while y0 < h {
            let band = rows.min(cap_rows).min(even(h - y0));
            let started = Instant::now();
            gpu.queue.write_buffer(&globals, 0, &globals_bytes(w, h, y0, r.time, z, d));
            gpu.scoped("rendering", || {
                let mut enc = dev.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("patina") });
                {
                    let mut pass = enc.begin_render_pass(&wgpu::RenderPassDescriptor {
                        label: Some("patina"),
                        color_attachments: &[Some(wgpu::RenderPassColorAttachment {
                            view: &view,
                            depth_slice: None,
                            resolve_target: None,
                            ops: wgpu::Operations {
                                load: wgpu::LoadOp::Clear(wgpu::Color::BLACK),
                                store: wgpu::StoreOp::Store,
                            },
                        })],
                        depth_stencil_attachment: None,
                        timestamp_writes: None,
                        occlusion_query_set: None,
                        multiview_mask: None,
                    });
                    pass.set_pipeline(&p.pipeline);
                    pass.set_bind_group(0, &bind, &[]);
                    pass.set_viewport(0.0, 0.0, w as f32, band as f32, 0.0, 1.0);
                    pass.draw(0..3, 0..1);
                }
                enc.copy_texture_to_buffer(
                    wgpu::TexelCopyTextureInfo {
                        texture: &target,
                        mip_level: 0,
                        origin: wgpu::Origin3d::ZERO,
                        aspect: wgpu::TextureAspect::All,
                    },
                    wgpu::TexelCopyBufferInfo {
                        buffer: &readback,
                        layout: wgpu::TexelCopyBufferLayout {
                            offset: 0,
                            bytes_per_row: Some(padded_row_bytes(w)),
                            rows_per_image: Some(band),
                        },
                    },
                    wgpu::Extent3d { width: w, height: band, depth_or_array_layers: 1 },
                );
                gpu.queue.submit([enc.finish()]);
            })?;
            let rows_here = band.min(h - y0);
            let at = (k * h as usize + y0 as usize) * w as usize;
            read_band(gpu, &readback, w, rows_here, &mut pixels[at..])?;
            let secs = started.elapsed().as_secs_f64();
            timing.submissions += 1;
            timing.longest_submission = timing.longest_submission.max(secs);
            y0 += band;
            // Aim the next band at the target time, growing at most fourfold.
            let scale = (BAND_SECONDS / secs.max(1e-6)).clamp(0.25, 4.0);
            rows = even(((f64::from(band) * scale) as u32).min(cap_rows));
        }
    }
    let components = interp::words(module, ep.output);
    let image =
        Image { width: w, height: h, depth: range.len() as u32, pixels, is_color: ep.output_is_color, components };
    Ok((image, timing))
}

/// The GPU texture for bound texture `t`: the one uploaded before while `t`
/// lives, else a new upload (the last flag says which).
fn upload_cached(gpu: &Gpu, t: &Arc<Texture>) -> Result<(wgpu::TextureView, wgpu::Sampler, bool, bool), String> {
    if let Ok(mut cache) = gpu.uploads.lock() {
        // Entries whose texture is gone free their GPU memory here.
        cache.retain(|u| u.texture.strong_count() > 0);
        if let Some(u) = cache.iter().find(|u| std::ptr::eq(u.texture.as_ptr(), Arc::as_ptr(t))) {
            return Ok((u.view.clone(), u.sampler.clone(), u.native, false));
        }
    }
    let (view, sampler, native) = upload_texture(gpu, t)?;
    if let Ok(mut cache) = gpu.uploads.lock() {
        let texture = Arc::downgrade(t);
        cache.push(Upload { texture, view: view.clone(), sampler: sampler.clone(), native });
    }
    Ok((view, sampler, native, true))
}

/// Creates a texture with every mip level of `t`, and a view and sampler for
/// it: the file's own blocks where `t` keeps them and the adapter decodes BC
/// (the flag says so), else `Rgba32Float`.
fn upload_texture(gpu: &Gpu, t: &Texture) -> Result<(wgpu::TextureView, wgpu::Sampler, bool), String> {
    let limits = gpu.device.limits();
    let (dimension, view_dimension, max) = match t.shape {
        Shape::D2 => (wgpu::TextureDimension::D2, wgpu::TextureViewDimension::D2, limits.max_texture_dimension_2d),
        Shape::D2Array | Shape::Cube => {
            if t.depth() > limits.max_texture_array_layers {
                return Err(format!(
                    "{} layers are more than the GPU's limit of {}",
                    t.depth(),
                    limits.max_texture_array_layers
                ));
            }
            (wgpu::TextureDimension::D2, wgpu::TextureViewDimension::D2Array, limits.max_texture_dimension_2d)
        }
        Shape::D3 => (wgpu::TextureDimension::D3, wgpu::TextureViewDimension::D3, limits.max_texture_dimension_3d),
    };
    let side = t.width().max(t.height()).max(if t.shape == Shape::D3 { t.depth() } else { 1 });
    if side > max {
        return Err(format!("a texture side of {side} is more than the GPU's limit of {max}"));
    }
    let size = wgpu::Extent3d { width: t.width(), height: t.height(), depth_or_array_layers: t.depth() };
    if let Some(blocks) = t.blocks.as_ref().filter(|_| gpu.decodes_bc()) {
        // The file's own levels; an sRGB format makes the GPU's loads decode to linear, as the CPU's decoding does.
        let levels = blocks.levels.iter().enumerate().map(|(k, data)| {
            let (bw, bh) = ((t.width() >> k).max(1).div_ceil(4), (t.height() >> k).max(1).div_ceil(4));
            // The physical size: whole blocks, even where the level is smaller.
            let extent = wgpu::Extent3d { width: bw * 4, height: bh * 4, depth_or_array_layers: t.depth() };
            (Cow::Borrowed(&data[..]), bw * blocks.block.bytes() as u32, bh, extent)
        });
        let format = block_format(blocks.block, blocks.srgb);
        let (view, sampler) = create_filled(gpu, size, dimension, view_dimension, format, levels.collect())?;
        return Ok((view, sampler, true));
    }
    let levels = t.levels.iter().map(|level| {
        let bytes: Vec<u8> = level.texels.iter().flatten().flat_map(|v| v.to_le_bytes()).collect();
        let extent = wgpu::Extent3d { width: level.width, height: level.height, depth_or_array_layers: level.depth };
        (Cow::Owned(bytes), level.width * BYTES_PER_PIXEL, level.height, extent)
    });
    let (view, sampler) =
        create_filled(gpu, size, dimension, view_dimension, wgpu::TextureFormat::Rgba32Float, levels.collect())?;
    Ok((view, sampler, false))
}

/// One mip level to upload: its bytes, bytes per row (of texels or blocks),
/// rows per image, and the extent copied.
type LevelBytes<'a> = (Cow<'a, [u8]>, u32, u32, wgpu::Extent3d);

/// Creates a texture of `format` with `levels`, and a view and a sampler for it.
fn create_filled(
    gpu: &Gpu,
    size: wgpu::Extent3d,
    dimension: wgpu::TextureDimension,
    view_dimension: wgpu::TextureViewDimension,
    format: wgpu::TextureFormat,
    levels: Vec<LevelBytes<'_>>,
) -> Result<(wgpu::TextureView, wgpu::Sampler), String> {
    gpu.scoped("uploading a texture", || {
        let texture = gpu.device.create_texture(&wgpu::TextureDescriptor {
            label: Some("patina texture"),
            size,
            mip_level_count: levels.len() as u32,
            sample_count: 1,
            dimension,
            format,
            usage: wgpu::TextureUsages::TEXTURE_BINDING | wgpu::TextureUsages::COPY_DST,
            view_formats: &[],
        });
        for (k, (bytes, bytes_per_row, rows, extent)) in levels.iter().enumerate() {
            gpu.queue.write_texture(
                wgpu::TexelCopyTextureInfo {
                    texture: &texture,
                    mip_level: k as u32,
                    origin: wgpu::Origin3d::ZERO,
                    aspect: wgpu::TextureAspect::All,
                },
                bytes,
                wgpu::TexelCopyBufferLayout {
                    offset: 0,
                    bytes_per_row: Some(*bytes_per_row),
                    rows_per_image: Some(*rows),
                },
                *extent,
            );
        }
        let view =
            texture.create_view(&wgpu::TextureViewDescriptor { dimension: Some(view_dimension), ..Default::default() });
        let sampler = gpu.device.create_sampler(&wgpu::SamplerDescriptor::default());
        (view, sampler)
    })
}

/// The wgpu format of a block format.
fn block_format(block: Block, srgb: bool) -> wgpu::TextureFormat {
    use wgpu::TextureFormat as F;
    match block {
        Block::Bc1 if srgb => F::Bc1RgbaUnormSrgb,
        Block::Bc1 => F::Bc1RgbaUnorm,
        Block::Bc2 if srgb => F::Bc2RgbaUnormSrgb,
        Block::Bc2 => F::Bc2RgbaUnorm,
        Block::Bc3 if srgb => F::Bc3RgbaUnormSrgb,
        Block::Bc3 => F::Bc3RgbaUnorm,
        Block::Bc4 { signed: true } => F::Bc4RSnorm,
        Block::Bc4 { signed: false } => F::Bc4RUnorm,
        Block::Bc5 { signed: true } => F::Bc5RgSnorm,
        Block::Bc5 { signed: false } => F::Bc5RgUnorm,
        Block::Bc6h { signed: true } => F::Bc6hRgbFloat,
        Block::Bc6h { signed: false } => F::Bc6hRgbUfloat,
        Block::Bc7 if srgb => F::Bc7RgbaUnormSrgb,
        Block::Bc7 => F::Bc7RgbaUnorm,
    }
}

/// Bytes per row of the readback buffer: a row of pixels padded to wgpu's copy alignment.
fn padded_row_bytes(width: u32) -> u32 {
    (width * BYTES_PER_PIXEL).next_multiple_of(wgpu::COPY_BYTES_PER_ROW_ALIGNMENT)
}

/// Maps the readback buffer and copies `rows` rows of `width` pixels into `out`.
fn read_band(gpu: &Gpu, readback: &wgpu::Buffer, width: u32, rows: u32, out: &mut [[f32; 4]]) -> Result<(), String> {
    let row_bytes = padded_row_bytes(width) as usize;
    let len = (row_bytes * rows as usize) as u64;
    let (tx, rx) = std::sync::mpsc::channel();
    readback.slice(..len).map_async(wgpu::MapMode::Read, move |r| {
        let _ = tx.send(r);
    });
    // A band takes about BAND_SECONDS; one that takes far longer is a program this GPU
    // cannot run in reasonable time, which must not hang the caller.
    let wait = wgpu::PollType::Wait { submission_index: None, timeout: Some(SUBMISSION_TIMEOUT) };
    gpu.device.poll(wait).map_err(|e| match e {
        wgpu::PollError::Timeout => format!(
            "the GPU did not finish a band of {rows} rows within the limit of {} s: the program is too slow \
             for this GPU (render a smaller image, or simplify the program)",
            SUBMISSION_TIMEOUT.as_secs()
        ),
        e => format!("waiting for the GPU: {e}"),
    })?;
    gpu.health("rendering")?;
    match rx.recv() {
        Ok(Ok(())) => {}
        Ok(Err(e)) => return Err(format!("reading the image back from the GPU: {e}")),
        Err(_) => return Err("reading the image back from the GPU: the map request was dropped".into()),
    }
    {
        let data = readback.slice(..len).get_mapped_range().map_err(|e| format!("reading the image back: {e}"))?;
        for (y, row) in data.chunks_exact(row_bytes).take(rows as usize).enumerate() {
            let dst = &mut out[y * width as usize..(y + 1) * width as usize];
            for (px, bytes) in dst.iter_mut().zip(row.chunks_exact(BYTES_PER_PIXEL as usize)) {
                for (k, c) in bytes.chunks_exact(4).enumerate() {
                    px[k] = f32::from_le_bytes([c[0], c[1], c[2], c[3]]);
                }
            }
        }
    }
    readback.unmap();
    Ok(())
}
