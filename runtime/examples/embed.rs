//! Embedding Patina output in a wgpu program of its own.
//!
//! This program does not use the runtime's renderer. It compiles the marble
//! example to WGSL, takes the generated *function* `marble(uv, position,
//! normal, time, tangent, bitangent, view, light)`, and calls it from a compute shader it writes itself, which
//! maps the texture twice across a rotated square. The uniform block the
//! function reads is filled from the JSON `reflect` output alone: offsets,
//! types and storage forms, as `docs/EMBEDDING.md` describes.
//!
//! Run with `cargo run -p patina-runtime --example embed -- marble-embedded.png`.

#![allow(clippy::expect_used, clippy::unwrap_used, dead_code)]

use patina_compiler::back::{self, Output, Target};
use patina_compiler::span::FileId;
use serde_json::Value;
use std::borrow::Cow;

/// The host's own shader: appended to the generated module, it calls `marble`.
const HOST_WGSL: &str = r"
@group(1) @binding(0) var<storage, read_write> host_out: array<vec4<f32>>;
@group(1) @binding(1) var<uniform> host_size: vec4<u32>;

@compute @workgroup_size(8, 8)
fn host_main(@builtin(global_invocation_id) id: vec3<u32>) {
    let n = host_size.x;
    if (id.x >= n || id.y >= n) { return; }
    let uv = host_uv(vec2<f32>(f32(id.x), f32(id.y)), f32(n));
    let z = vec3<f32>(0.0, 0.0, 1.0);
    // uv, position, normal, time, then the frame: tangent, bitangent, view, light.
    let c = marble(uv, vec3<f32>(uv, 0.0), z, 0.0, vec3<f32>(1.0, 0.0, 0.0), vec3<f32>(0.0, -1.0, 0.0), z, z);
    host_out[id.y * n + id.x] = vec4<f32>(c, 1.0);
}

// Two repeats of the texture across a square turned by 30 degrees.
fn host_uv(pixel: vec2<f32>, n: f32) -> vec2<f32> {
    let p = (pixel + 0.5) / n - 0.5;
    let r = mat2x2<f32>(0.8660254, 0.5, -0.5, 0.8660254);
    return fract(r * p * 2.0);
}
";

/// The same mapping on the CPU, for checking.
pub fn host_uv(x: u32, y: u32, n: u32) -> [f32; 2] {
    let (px, py) = ((x as f32 + 0.5) / n as f32 - 0.5, (y as f32 + 0.5) / n as f32 - 0.5);
    let (c, s) = (0.866_025_4f32, 0.5f32);
    let (u, v) = ((c * px - s * py) * 2.0, (s * px + c * py) * 2.0);
    [u - u.floor(), v - v.floor()]
}

/// The parameter values this host chooses, by name.
pub fn host_params() -> Vec<(&'static str, Vec<f32>)> {
    vec![
        ("scale", vec![6.0]),
        ("warp", vec![3.0]),
        ("octaves", vec![4.0]),
        ("base", vec![0.9, 0.85, 0.75]),
        ("vein", vec![0.05, 0.1, 0.2]),
    ]
}

/// Fills a uniform block from the entry point's `params` object in the reflection JSON.
fn fill_params(params: &Value, values: &[(&str, Vec<f32>)]) -> Result<Vec<u8>, String> {
    let size = params["size"].as_u64().ok_or("reflection without a size")? as usize;
    let mut bytes = vec![0u8; size.max(16)];
    for m in params["members"].as_array().ok_or("reflection without members")? {
        let name = m["name"].as_str().unwrap_or_default();
        let offset = m["offset"].as_u64().ok_or("member without offset")? as usize;
        let Some((_, v)) = values.iter().find(|(n, _)| *n == name) else { continue };
        for (k, x) in v.iter().enumerate() {
            // Integers and booleans are stored as 32-bit integers, floats as f32.
            let word = match m["stored_as"].as_str().unwrap_or_default() {
                "int" => (*x as i32).to_le_bytes(),
                "uint" | "bool" => (*x as u32).to_le_bytes(),
                _ => x.to_le_bytes(),
            };
            bytes[offset + 4 * k..offset + 4 * k + 4].copy_from_slice(&word);
        }
    }
    Ok(bytes)
}

/// Renders `n` x `n` pixels with the host's shader on `device`; returns linear RGBA.
pub fn run(device: &wgpu::Device, queue: &wgpu::Queue, n: u32) -> Result<Vec<[f32; 4]>, String> {
    let source = include_str!("../../examples/marble.ptn");
    let c = patina_compiler::check("marble.ptn", source, &mut patina_compiler::NoModules);
    if c.has_errors() {
        return Err(c.render());
    }
    let built = back::build(&c.module, &[0], FileId(0)).map_err(|d| d.message)?;
    let Output::Text(generated) = back::write(&built, Target::Wgsl, None, FileId(0)).map_err(|d| d.message)? else {
        return Err("WGSL is text".into());
    };
    let reflection = back::reflect::reflect(&c.module, &built);
    let params = &reflection["entry_points"][0]["params"];
    let param_bytes = fill_params(params, &host_params())?;
    let binding = params["binding"].as_u64().ok_or("no parameter binding")? as u32;

    let shader = device.create_shader_module(wgpu::ShaderModuleDescriptor {
        label: Some("host"),
        source: wgpu::ShaderSource::Wgsl(Cow::Owned(format!("{generated}\n{HOST_WGSL}"))),
    });
    let pipeline = device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
        label: Some("host"),
        layout: None,
        module: &shader,
        entry_point: Some("host_main"),
        compilation_options: Default::default(),
        cache: None,
    });
    let buffer = |size: u64, usage: wgpu::BufferUsages| {
        device.create_buffer(&wgpu::BufferDescriptor { label: None, size, usage, mapped_at_creation: false })
    };
    let uniform = wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST;
    let params_buf = buffer(param_bytes.len() as u64, uniform);
    queue.write_buffer(&params_buf, 0, &param_bytes);
    let size_buf = buffer(16, uniform);
    queue.write_buffer(&size_buf, 0, &[n.to_le_bytes(), [0; 4], [0; 4], [0; 4]].concat());
    let out_bytes = u64::from(n) * u64::from(n) * 16;
    let out = buffer(out_bytes, wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_SRC);
    let readback = buffer(out_bytes, wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST);
    let patina_group = device.create_bind_group(&wgpu::BindGroupDescriptor {
        label: Some("patina parameters"),
        layout: &pipeline.get_bind_group_layout(0),
        entries: &[wgpu::BindGroupEntry { binding, resource: params_buf.as_entire_binding() }],
    });
    let host_group = device.create_bind_group(&wgpu::BindGroupDescriptor {
        label: Some("host"),
        layout: &pipeline.get_bind_group_layout(1),
        entries: &[
            wgpu::BindGroupEntry { binding: 0, resource: out.as_entire_binding() },
            wgpu::BindGroupEntry { binding: 1, resource: size_buf.as_entire_binding() },
        ],
    });
    let mut enc = device.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: None });
    {
        let mut pass = enc.begin_compute_pass(&wgpu::ComputePassDescriptor { label: None, timestamp_writes: None });
        pass.set_pipeline(&pipeline);
        pass.set_bind_group(0, &patina_group, &[]);
        pass.set_bind_group(1, &host_group, &[]);
        pass.dispatch_workgroups(n.div_ceil(8), n.div_ceil(8), 1);
    }
    enc.copy_buffer_to_buffer(&out, 0, &readback, 0, out_bytes);
    queue.submit([enc.finish()]);
    let (tx, rx) = std::sync::mpsc::channel();
    readback.slice(..).map_async(wgpu::MapMode::Read, move |r| {
        let _ = tx.send(r);
    });
    device.poll(wgpu::PollType::wait_indefinitely()).map_err(|e| e.to_string())?;
    rx.recv().map_err(|e| e.to_string())?.map_err(|e| e.to_string())?;
    let data = readback.slice(..).get_mapped_range().map_err(|e| e.to_string())?;
    let floats: Vec<f32> = data.chunks_exact(4).map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]])).collect();
    Ok(floats.chunks_exact(4).map(|p| [p[0], p[1], p[2], p[3]]).collect())
}

/// The host opens its own device; the Patina runtime is not involved.
pub fn open_device() -> Result<(wgpu::Device, wgpu::Queue), String> {
    let instance = wgpu::Instance::new(wgpu::InstanceDescriptor::new_without_display_handle_from_env());
    let adapter = pollster::block_on(instance.request_adapter(&wgpu::RequestAdapterOptions::default()))
        .map_err(|e| format!("no GPU adapter (lavapipe will do): {e}"))?;
    pollster::block_on(adapter.request_device(&wgpu::DeviceDescriptor::default())).map_err(|e| e.to_string())
}

#[allow(dead_code)]
fn main() {
    let out = std::env::args().nth(1).unwrap_or_else(|| "marble-embedded.png".into());
    let (device, queue) = open_device().unwrap_or_else(|e| panic!("{e}"));
    let n = 256;
    let pixels = run(&device, &queue, n).unwrap_or_else(|e| panic!("{e}"));
    let img = image::RgbaImage::from_fn(n, n, |x, y| {
        let p = pixels[(y * n + x) as usize];
        let enc = |v: f32| (patina_runtime::color::linear_to_srgb(v) * 255.0).round() as u8;
        image::Rgba([enc(p[0]), enc(p[1]), enc(p[2]), 255])
    });
    img.save(&out).expect("writes the PNG");
    println!("wrote {out}");
}
