// Patina's browser host: renders the WGSL that `patina compile --emit wgsl`
// writes, with the interface `patina compile --emit reflect` describes, on
// WebGPU. It is the browser counterpart of the Rust runtime crate's GPU path
// and follows the contract of docs/EMBEDDING.md: the fragment entry point
// `fs_<name>` drawn with `vs_fullscreen`'s one triangle into an rgba32float
// target, the globals block (size, offset, time, slice, depth) at group 0
// binding 0, and the parameter block filled from the reflection's layout.
//
// A plain ES module: no bundler, no framework, no network.
//
//   import { Program } from './patina.js';
//   const program = await Program.create(device, wgsl, reflection);
//   const marble = program.entry('marble');
//   marble.set('scale', 8);
//   const texels = await marble.render({ width: 256, height: 256 }); // Float32Array, RGBA, rows from the top

/** The byte size of the globals block. */
const GLOBALS_SIZE = 32;

/** Why a host call was refused: a name, a type or a value. */
export class PatinaError extends Error {
  constructor(message) {
    super(message);
    this.name = 'PatinaError';
  }
}

/** The words of one component type: 'f' (f32), 'i' (i32) or 'u' (u32). */
function scalarKind(type) {
  if (type === 'float' || type.startsWith('vec') || type.startsWith('mat') || type === 'color') return 'f';
  if (type === 'int' || type.startsWith('ivec')) return 'i';
  return 'u'; // uint, uvec, bool, bvec (stored as uint)
}

/** Components of a scalar or vector type, and columns of a matrix. */
function shape(type) {
  const n = (t) => Number(t[t.length - 1]);
  if (/^(vec|ivec|uvec|bvec)[234]$/.test(type)) return { components: n(type), columns: 1 };
  if (type === 'color') return { components: 3, columns: 1 };
  if (/^mat[234]$/.test(type)) return { components: n(type), columns: n(type) };
  return { components: 1, columns: 1 };
}

/** A value as a flat list of numbers, column after column for a matrix. */
function flatten(value) {
  if (typeof value === 'boolean') return [value ? 1 : 0];
  if (typeof value === 'number') return [value];
  if (Array.isArray(value)) return value.flatMap(flatten);
  throw new PatinaError(`${JSON.stringify(value)} is not a number, a bool or an array of them`);
}

/** Checks `value` against a parameter of the reflection and returns its numbers. */
function checkValue(member, value) {
  const { components, columns } = shape(member.type);
  const numbers = flatten(value);
  if (numbers.length !== components * columns) {
    throw new PatinaError(`${member.name}: a ${member.type} has ${components * columns} components, got ${numbers.length}`);
  }
  for (const x of numbers) {
    if (!Number.isFinite(x)) throw new PatinaError(`${member.name}: ${x} is not a finite number`);
  }
  const kind = scalarKind(member.type);
  if (member.type === 'bool' || member.type.startsWith('bvec')) {
    if (!numbers.every((x) => x === 0 || x === 1)) throw new PatinaError(`${member.name}: not a bool`);
  } else if (kind !== 'f' && !numbers.every(Number.isInteger)) {
    throw new PatinaError(`${member.name}: a ${member.type} takes whole numbers`);
  } else if (kind === 'i' && !numbers.every((x) => x >= -2147483648 && x <= 2147483647)) {
    throw new PatinaError(`${member.name}: does not fit an int`);
  } else if (kind === 'u' && !numbers.every((x) => x >= 0 && x <= 4294967295)) {
    throw new PatinaError(`${member.name}: does not fit a uint`);
  }
  if (member.range && components * columns === 1) {
    const [lo, hi] = member.range;
    if (numbers[0] < lo || numbers[0] > hi) {
      throw new PatinaError(`${member.name}: ${numbers[0]} is outside the parameter's range ${lo}..${hi}`);
    }
  }
  return numbers;
}

/** Writes a member's numbers into the parameter block, as the runtime's `param_bytes` does. */
function writeMember(view, member, numbers) {
  const kind = scalarKind(member.type);
  const put = (k, x) => {
    const at = member.offset + 4 * k;
    if (kind === 'f') view.setFloat32(at, x, true);
    else if (kind === 'i') view.setInt32(at, x, true);
    else view.setUint32(at, x >>> 0, true);
  };
  // A mat3's columns take 16 bytes each; a mat2 is stored as one vec4.
  if (member.type === 'mat3' && member.stored_as === 'mat3') {
    numbers.forEach((x, i) => put(Math.floor(i / 3) * 4 + (i % 3), x));
  } else {
    numbers.forEach((x, i) => put(i, x));
  }
}

/** One entry point: its parameter values and its pipeline, made on first render. */
export class Entry {
  constructor(program, reflection) {
    this.program = program;
    this.reflection = reflection;
    this.values = new Map();
    for (const m of reflection.params.members) {
      if (m.default !== null && m.default !== undefined) this.values.set(m.name, flatten(m.default));
    }
    this.textures = new Map();
    this.pipeline = null;
    /** Seconds the last pipeline creation took (on its first render). */
    this.pipelineSeconds = 0;
  }

  /** The parameter names, in block order. */
  parameters() {
    return this.reflection.params.members.map((m) => m.name);
  }

  /** Sets parameter `name`, checked against its type and declared range. */
  set(name, value) {
    const member = this.reflection.params.members.find((m) => m.name === name);
    if (!member) {
      const names = this.parameters();
      throw new PatinaError(`\`${this.reflection.name}\` has no parameter \`${name}\`; ${names.length ? 'its parameters are: ' + names.join(', ') : 'it has none'}`);
    }
    this.values.set(name, checkValue(member, value));
  }

  /**
   * Binds a GPUTextureView (and a non-filtering sampler, which the generated
   * code binds but does not use) to texture parameter `name`. The texture is
   * rgba32float with every mip level the runtime prepares (linear texels; see
   * `uploadTexture`).
   */
  bindTexture(name, view, sampler) {
    if (!this.reflection.textures.some((t) => t.name === name)) {
      throw new PatinaError(`\`${this.reflection.name}\` has no texture parameter \`${name}\``);
    }
    this.textures.set(name, { view, sampler });
  }

  /** The bind group layout, from the reflection (an explicit one: textures are read with textureLoad only). */
  makeLayout() {
    const fragment = GPUShaderStage.FRAGMENT;
    const entries = [{ binding: this.program.reflection.globals.binding, visibility: fragment, buffer: { type: 'uniform' } }];
    const block = this.reflection.params;
    if (block.binding !== null && block.binding !== undefined) {
      entries.push({ binding: block.binding, visibility: fragment, buffer: { type: 'uniform' } });
    }
    // A cube map's six faces are the layers of a 2D array (filtering across them is done in the shader).
    const dimension = { texture2d: '2d', texture3d: '3d', texture2d_array: '2d-array', texturecube: '2d-array' };
    for (const t of this.reflection.textures) {
      entries.push({
        binding: t.binding,
        visibility: fragment,
        texture: { sampleType: 'unfilterable-float', viewDimension: dimension[t.type] ?? '2d' },
      });
      entries.push({ binding: t.sampler_binding, visibility: fragment, sampler: { type: 'non-filtering' } });
    }
    return this.program.device.createBindGroupLayout({ entries });
  }

  async makePipeline() {
    const device = this.program.device;
    const started = performance.now();
    device.pushErrorScope('validation');
    this.layout = this.makeLayout();
    this.pipeline = await device.createRenderPipelineAsync({
      layout: device.createPipelineLayout({ bindGroupLayouts: [this.layout] }),
      vertex: { module: this.program.module, entryPoint: this.reflection.vertex_entry },
      fragment: {
        module: this.program.module,
        entryPoint: this.reflection.fragment_entry,
        targets: [{ format: 'rgba32float' }],
      },
      primitive: { topology: 'triangle-list' },
    });
    const error = await device.popErrorScope();
    if (error) throw new PatinaError(`creating the pipeline: ${error.message}`);
    this.pipelineSeconds = (performance.now() - started) / 1000;
  }

  /**
   * Renders `width` x `height` pixels (one slice of a volume: `slice` of
   * `depth`) and reads them back: a Float32Array of RGBA, rows from the top.
   */
  async render({ width, height, time = 0, slice = 0, depth = 1 }) {
    const device = this.program.device;
    if (!this.pipeline) await this.makePipeline();
    for (const t of this.reflection.textures) {
      if (!this.textures.has(t.name)) throw new PatinaError(`texture parameter \`${t.name}\` has no image bound`);
    }
    const globals = device.createBuffer({ size: GLOBALS_SIZE, usage: GPUBufferUsage.UNIFORM | GPUBufferUsage.COPY_DST });
    device.queue.writeBuffer(globals, 0, new Float32Array([width, height, 0, 0, time, slice, depth, 0]));
    const entries = [{ binding: this.program.reflection.globals.binding, resource: { buffer: globals } }];
    const block = this.reflection.params;
    let params = null;
    if (block.binding !== null && block.binding !== undefined) {
      const bytes = new ArrayBuffer(Math.max(16, block.size));
      const view = new DataView(bytes);
      for (const m of block.members) {
        const v = this.values.get(m.name);
        if (v === undefined) throw new PatinaError(`parameter \`${m.name}\` has no value and no default`);
        writeMember(view, m, v);
      }
      params = device.createBuffer({ size: bytes.byteLength, usage: GPUBufferUsage.UNIFORM | GPUBufferUsage.COPY_DST });
      device.queue.writeBuffer(params, 0, bytes);
      entries.push({ binding: block.binding, resource: { buffer: params } });
    }
    for (const t of this.reflection.textures) {
      const bound = this.textures.get(t.name);
      entries.push({ binding: t.binding, resource: bound.view });
      entries.push({ binding: t.sampler_binding, resource: bound.sampler });
    }
    const target = device.createTexture({
      size: [width, height],
      format: 'rgba32float',
      usage: GPUTextureUsage.RENDER_ATTACHMENT | GPUTextureUsage.COPY_SRC,
    });
    const rowBytes = Math.ceil((width * 16) / 256) * 256;
    const readback = device.createBuffer({ size: rowBytes * height, usage: GPUBufferUsage.COPY_DST | GPUBufferUsage.MAP_READ });
    device.pushErrorScope('validation');
    const bind = device.createBindGroup({ layout: this.layout, entries });
    const encoder = device.createCommandEncoder();
    const pass = encoder.beginRenderPass({
      colorAttachments: [{ view: target.createView(), loadOp: 'clear', storeOp: 'store', clearValue: [0, 0, 0, 0] }],
    });
    pass.setPipeline(this.pipeline);
    pass.setBindGroup(0, bind);
    pass.draw(3);
    pass.end();
    encoder.copyTextureToBuffer({ texture: target }, { buffer: readback, bytesPerRow: rowBytes }, [width, height]);
    device.queue.submit([encoder.finish()]);
    const error = await device.popErrorScope();
    if (error) throw new PatinaError(`rendering: ${error.message}`);
    await readback.mapAsync(GPUMapMode.READ);
    const mapped = new Uint8Array(readback.getMappedRange());
    const out = new Float32Array(width * height * 4);
    const bytes = new Uint8Array(out.buffer);
    for (let y = 0; y < height; y++) bytes.set(mapped.subarray(y * rowBytes, y * rowBytes + width * 16), y * width * 16);
    readback.unmap();
    for (const b of [globals, params, readback]) b?.destroy();
    target.destroy();
    return out;
  }
}

/** A compiled module: the WGSL of one or more entry points and their reflection. */
export class Program {
  constructor(device, module, reflection) {
    this.device = device;
    this.module = module;
    this.reflection = reflection;
    this.entries = new Map();
  }

  /** Compiles `wgsl` on `device`; a compilation error is a PatinaError with the compiler's messages. */
  static async create(device, wgsl, reflection) {
    const module = device.createShaderModule({ code: wgsl });
    const info = await module.getCompilationInfo();
    const errors = info.messages.filter((m) => m.type === 'error');
    if (errors.length) {
      throw new PatinaError(errors.map((m) => `${m.lineNum}:${m.linePos}: ${m.message}`).join('\n'));
    }
    return new Program(device, module, reflection);
  }

  /** The names of the entry points. */
  entryPoints() {
    return this.reflection.entry_points.map((e) => e.name);
  }

  /** Entry point `name`. */
  entry(name) {
    if (!this.entries.has(name)) {
      const r = this.reflection.entry_points.find((e) => e.name === name);
      if (!r) throw new PatinaError(`no entry point \`${name}\`; the module has: ${this.entryPoints().join(', ')}`);
      this.entries.set(name, new Entry(this, r));
    }
    return this.entries.get(name);
  }
}

/**
 * Uploads a texture prepared as the runtime prepares it: `levels` of linear
 * RGBA f32 texels (x fastest, then y from the top, then z or the layer), level
 * 0 first; `type` is the parameter's (`texture2d`, `texture3d`,
 * `texture2d_array`, or `texturecube`, whose six faces are the layers, +x, -x,
 * +y, -y, +z, -z). Returns the view and a sampler for `bindTexture`.
 */
export function uploadTexture(device, type, levels) {
  const top = levels[0];
  const volume = type === 'texture3d';
  const texture = device.createTexture({
    size: [top.width, top.height, top.depth],
    dimension: volume ? '3d' : '2d',
    format: 'rgba32float',
    mipLevelCount: levels.length,
    usage: GPUTextureUsage.TEXTURE_BINDING | GPUTextureUsage.COPY_DST,
  });
  levels.forEach((level, mipLevel) => {
    device.queue.writeTexture(
      { texture, mipLevel },
      level.texels,
      { bytesPerRow: level.width * 16, rowsPerImage: level.height },
      [level.width, level.height, level.depth],
    );
  });
  const dimensions = { texture2d: '2d', texture3d: '3d', texture2d_array: '2d-array', texturecube: '2d-array' };
  const view = texture.createView({ dimension: dimensions[type] });
  return { view, sampler: device.createSampler() };
}
