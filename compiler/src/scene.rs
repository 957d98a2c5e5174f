//! Wrapping a material in a texture entry point: the scene renderer and
//! channel baking.
//!
//! A `material` returns a `surface::Surface`, which no render target holds.
//! The runtime renders one by building a new `texture` entry point in the
//! typed IR around it, so both backends run it as they run any other entry
//! point and see the same geometry and shading:
//!
//! - [`compose_channel`] returns one field of the surface (`--channel`);
//! - [`compose_scene`] casts a camera ray per pixel, intersects one analytic
//!   shape, calls the material with the hit point as its built-in inputs
//!   (a call whose `inputs` replace `uv`, `position`, `normal`, `tangent`,
//!   `bitangent`, `view` and `light`), and lights the result with the
//!   functions of `std::scene`, which the checker loads for every program
//!   with a material.
//!
//! The wrapper's parameters are the material's, in order (so the body reads
//! them unchanged), then the scene's, with the values given as defaults, then
//! those of the entry points used as light filters (gobos and cube maps).
//! The material and the filters are called through copies of their bodies
//! that take their parameters as function parameters.

use crate::ast::EntryKind;
use crate::span::Span;
use crate::tir::{
    BuiltinInput, ConstValue, EntryParam, EntryPoint, Expr, ExprId, Function, FunctionId, Literal, Local, LocalId,
    LocalKind, Module, Scalar, Statement, Stmt, Type, TypeId,
};

/// The fields of `surface::Surface`, in order; `--channel` takes these names.
pub const CHANNELS: [&str; 8] =
    ["base_color", "alpha", "metallic", "roughness", "normal", "emission", "occlusion", "shadow"];

/// The analytic shapes of the scene renderer (see `stdlib/scene.ptn`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Shape {
    Sphere,
    Plane,
    Cube,
    Torus,
    Quad,
}

impl Shape {
    pub const ALL: [Shape; 5] = [Shape::Sphere, Shape::Plane, Shape::Cube, Shape::Torus, Shape::Quad];

    pub fn name(self) -> &'static str {
        match self {
            Shape::Sphere => "sphere",
            Shape::Plane => "plane",
            Shape::Cube => "cube",
            Shape::Torus => "torus",
            Shape::Quad => "quad",
        }
    }

    pub fn from_name(name: &str) -> Option<Shape> {
        Shape::ALL.into_iter().find(|s| s.name() == name)
    }

    /// Where a camera looks at the shape from by default.
    pub fn default_eye(self) -> [f32; 3] {
        match self {
            Shape::Plane => [0.0, 1.2, 2.6],
            Shape::Quad => [0.0, 0.0, 2.8],
            Shape::Cube => [2.6, 2.0, 3.4],
            Shape::Sphere | Shape::Torus => [0.0, 1.0, 2.8],
        }
    }
}

/// The kinds of light, numbered as `scene::incoming` takes them.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum LightKind {
    Directional = 0,
    Point = 1,
    Spot = 2,
}

/// One light of a scene.
#[derive(Clone, Debug, PartialEq)]
pub struct Light {
    pub kind: LightKind,
    pub position: [f32; 3],
    /// Where a directional or spot light shines (need not be unit length).
    pub direction: [f32; 3],
    /// Linear RGB with the intensity folded in.
    pub color: [f32; 3],
    /// A spot's inner and outer half-angles, in degrees.
    pub cone: [f32; 2],
    /// An entry point of the program that filters the light: for a spot, a
    /// gobo evaluated at the point's place in the light's image (`uv`); for
    /// a point light, a cube map evaluated at the direction from the light
    /// (`position` and `normal`; `uv` its latitude-longitude coordinates).
    pub filter: Option<String>,
}

/// A pinhole camera.
#[derive(Clone, Debug, PartialEq)]
pub struct Camera {
    pub eye: [f32; 3],
    pub target: [f32; 3],
    /// Vertical field of view, in degrees.
    pub fov: f32,
}

/// What `compose_scene` builds around a material.
#[derive(Clone, Debug, PartialEq)]
pub struct Scene {
    pub shape: Shape,
    pub camera: Camera,
    pub lights: Vec<Light>,
    pub ambient: [f32; 3],
    pub background: [f32; 3],
    /// The image's width over its height.
    pub aspect: f32,
}

impl Scene {
    /// The default scene for `shape`: a camera in front and above, one white
    /// directional key light from the upper left, a little ambient light.
    pub fn new(shape: Shape) -> Scene {
        Scene {
            shape,
            camera: Camera { eye: shape.default_eye(), target: [0.0, 0.0, 0.0], fov: 40.0 },
            lights: vec![Light {
                kind: LightKind::Directional,
                position: [0.0; 3],
                direction: [0.6, -0.8, -0.5],
                color: [1.0, 1.0, 1.0],
                cone: [20.0, 30.0],
                filter: None,
            }],
            ambient: [0.08, 0.08, 0.1],
            background: [0.02, 0.02, 0.025],
            aspect: 1.0,
        }
    }
}

/// Why a material could not be wrapped in a scene or a channel bake.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum ComposeError {
    /// The request is refused: an unknown material or channel, a scene that
    /// cannot be rendered, a name the scene needs taken by the program.
    Refused(String),
    /// A compiler bug (E9999): the composed program broke an invariant.
    Internal(String),
}

impl std::fmt::Display for ComposeError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            ComposeError::Refused(m) => f.write_str(m),
            ComposeError::Internal(m) => write!(f, "internal error (E9999): {m}"),
        }
    }
}

impl std::error::Error for ComposeError {}

/// The index of the entry point called `name`, if it is a material.
fn material_index(module: &Module, name: &str) -> Result<usize, ComposeError> {
    let i = module
        .entry_points
        .iter()
        .position(|e| e.name == name)
        .ok_or_else(|| ComposeError::Refused(format!("no entry point `{name}`")))?;
    if module.entry_points[i].kind != EntryKind::Material {
        return Err(ComposeError::Refused(format!("`{name}` is not a material")));
    }
    Ok(i)
}

/// A new texture entry point `<material>_<channel>` that returns one channel
/// of material `material`'s surface: `float` channels as they are, `color`s
/// as colour, and the normal in tangent space encoded as `n * 0.5 + 0.5`,
/// a normal map of OpenGL's convention. Returns the module and its index.
pub fn compose_channel(module: &Module, material: &str, channel: &str) -> Result<(Module, usize), ComposeError> {
    let mi = material_index(module, material)?;
    let field = CHANNELS.iter().position(|c| *c == channel).ok_or_else(|| {
        ComposeError::Refused(format!(
            "a surface has no channel `{channel}`; the channels are: {}",
            CHANNELS.join(", ")
        ))
    })?;
    let mut out = module.clone();
    let ep = out.entry_points[mi].clone();
    let types: Vec<TypeId> = ep.params.iter().map(|p| p.ty).collect();
    let callee = callable_copy(&mut out, ep.function, &types);
    let mut b = Builder::new(&out, &format!("{}_{channel}", ep.name), TypeId::from_index(0));
    let args = (0..types.len() as u32).map(|i| b.uniform(i, &ep.params)).collect();
    let s = b.call_fn(callee, args, vec![]);
    let s = b.bind("surface", s);
    let value = b.field(s, CHANNELS[field]);
    let (value, is_color) = match channel {
        "normal" => {
            let inputs = [BuiltinInput::Tangent, BuiltinInput::Bitangent, BuiltinInput::Normal];
            let frame: Vec<ExprId> = inputs.iter().map(|i| b.builtin(*i)).collect();
            let ts = b.call("std::surface", "to_tangent_space", vec![value, frame[0], frame[1], frame[2]])?;
            let half = b.vec3([0.5; 3]);
            let scaled = b.binary(crate::tir::BinaryOp::Mul, ts, half);
            (b.binary(crate::tir::BinaryOp::Add, scaled, half), false)
        }
        "base_color" | "emission" => (value, true),
        _ => (value, false),
    };
    let ret = b.f.expr_type(value);
    b.f.ret = ret;
    b.ret(value);
    if let Some(breach) = b.breach {
        return Err(ComposeError::Internal(breach));
    }
    let f = b.f;
    finish(out, f, ep.params.clone(), ret, is_color, ep.doc.clone())
}

/// A new texture entry point `<material>_scene` that renders material
/// `material` on `scene`'s shape, lit by its lights. Returns the module and
/// its index. Parameters of the scene are named `camera_eye`,
/// `camera_target`, `camera_fov`, `aspect`, `ambient`, `background`, and
/// per light `light<i>_kind`, `_position`, `_direction`, `_color`, `_cone`.
pub fn compose_scene(module: &Module, material: &str, scene: &Scene) -> Result<(Module, usize), ComposeError> {
    use crate::tir::BinaryOp;
    let mi = material_index(module, material)?;
    check_scene(scene)?;
    let mut out = module.clone();
    let ep = out.entry_points[mi].clone();
    let types: Vec<TypeId> = ep.params.iter().map(|p| p.ty).collect();
    let callee = callable_copy(&mut out, ep.function, &types);
    let mut params = ep.params.clone();
    let ty = |out: &mut Module, t: Type| out.types.insert(t);
    let f32t = ty(&mut out, Type::Scalar(Scalar::Float));
    let i32t = ty(&mut out, Type::Scalar(Scalar::Int));
    let v2t = ty(&mut out, Type::Vector { size: 2, scalar: Scalar::Float });
    let v3t = ty(&mut out, Type::Vector { size: 3, scalar: Scalar::Float });
    let vec = |t: TypeId, v: &[f32]| ConstValue::Composite(t, v.iter().map(|&c| ConstValue::Float(c)).collect());
    let add = |params: &mut Vec<EntryParam>, name: String, ty: TypeId, v: ConstValue, doc: &str| {
        if params.iter().any(|p| p.name == name) {
            return Err(ComposeError::Refused(format!(
                "the material has a parameter `{name}`, which the scene renderer needs; rename it"
            )));
        }
        params.push(EntryParam {
            name,
            ty,
            default: Some(v),
            range: None,
            color_space: crate::tir::ColorSpace::Linear,
            is_color: false,
            doc: Some(doc.to_string()),
            span: Span::default(),
        });
        Ok(params.len() as u32 - 1)
    };
    let cam = &scene.camera;
    let eye = add(&mut params, "camera_eye".into(), v3t, vec(v3t, &cam.eye), "where the camera is")?;
    let target = add(&mut params, "camera_target".into(), v3t, vec(v3t, &cam.target), "what the camera looks at")?;
    let fov =
        add(&mut params, "camera_fov".into(), f32t, ConstValue::Float(cam.fov), "vertical field of view, degrees")?;
    let aspect = add(&mut params, "aspect".into(), f32t, ConstValue::Float(scene.aspect), "image width / height")?;
    let ambient = add(&mut params, "ambient".into(), v3t, vec(v3t, &scene.ambient), "ambient light")?;
    let background = add(&mut params, "background".into(), v3t, vec(v3t, &scene.background), "where rays miss")?;
    let mut lights = Vec::new();
    for (i, l) in scene.lights.iter().enumerate() {
        let n = |what: &str| format!("light{i}_{what}");
        let kind = add(&mut params, n("kind"), i32t, ConstValue::Int(l.kind as i32), "0 directional, 1 point, 2 spot")?;
        let position = add(&mut params, n("position"), v3t, vec(v3t, &l.position), "where the light is")?;
        let direction = add(&mut params, n("direction"), v3t, vec(v3t, &l.direction), "where it shines")?;
        let color = add(&mut params, n("color"), v3t, vec(v3t, &l.color), "colour times intensity")?;
        let cone = add(&mut params, n("cone"), v2t, vec(v2t, &l.cone), "a spot's half-angles, degrees")?;
        lights.push((kind, position, direction, color, cone));
    }
    // Filters: each entry point used once, its parameters after the scene's.
    // Each filter: its name, its callable copy and the index of its first parameter.
    let mut filters: Vec<(String, FunctionId, u32, usize)> = Vec::new();
    for l in &scene.lights {
        let Some(name) = &l.filter else { continue };
        if l.kind == LightKind::Directional {
            return Err(ComposeError::Refused(format!(
                "the filter `{name}` needs a spot light (a gobo) or a point light (a cube map)"
            )));
        }
        if filters.iter().any(|f| &f.0 == name) {
            continue;
        }
        let fe = out
            .entry_points
            .iter()
            .find(|e| &e.name == name)
            .cloned()
            .ok_or_else(|| ComposeError::Refused(format!("no entry point `{name}` to filter a light with")))?;
        if fe.kind != EntryKind::Texture {
            return Err(ComposeError::Refused(format!("the light filter `{name}` must be a `texture` entry point")));
        }
        let size = match out.ty(fe.output) {
            Type::Scalar(_) => 1,
            Type::Vector { size, .. } => size,
            _ => 0,
        };
        if size == 2 {
            return Err(ComposeError::Refused(format!(
                "the light filter `{name}` returns a vec2; a filter returns float, color or vec4"
            )));
        }
        let offset = params.len() as u32;
        for p in &fe.params {
            if params.iter().any(|q| q.name == p.name) {
                return Err(ComposeError::Refused(format!(
                    "the filter `{name}` has a parameter `{}` that another one has; rename it",
                    p.name
                )));
            }
            params.push(p.clone());
        }
        let types: Vec<TypeId> = fe.params.iter().map(|p| p.ty).collect();
        filters.push((name.clone(), callable_copy(&mut out, fe.function, &types), offset, types.len()));
    }

    let mut b = Builder::new(&out, &format!("{}_scene", ep.name), v3t);
    let screen = b.builtin(BuiltinInput::Uv);
    let args = [eye, target, fov, aspect].map(|i| b.uniform(i, &params));
    let ray = b.call("std::scene", "camera_ray", vec![screen, args[0], args[1], args[2], args[3]])?;
    let ray = b.bind("ray", ray);
    let trace = format!("trace_{}", scene.shape.name());
    let ray_arg = b.get(ray);
    let hit = b.call("std::scene", &trace, vec![ray_arg])?;
    let hit = b.bind("hit", hit);
    let dir = b.field(ray, "dir");
    let view = b.push(Expr::Unary { op: crate::tir::UnaryOp::Neg, arg: dir }, v3t);
    let view = b.bind("view", view);
    let mut incoming = Vec::new();
    for (i, &(kind, position, direction, _, cone)) in lights.iter().enumerate() {
        let p = b.field(hit, "position");
        let args = [kind, position, direction, cone].map(|u| b.uniform(u, &params));
        let inc = b.call("std::scene", "incoming", vec![p, args[0], args[1], args[2], args[3]])?;
        incoming.push(b.bind(&format!("incoming{i}"), inc));
    }
    // The material sees the hit point and its frame; `light` is the first light's direction.
    let mut inputs = Vec::new();
    for (input, field) in [
        (BuiltinInput::Uv, "uv"),
        (BuiltinInput::Position, "position"),
        (BuiltinInput::Normal, "normal"),
        (BuiltinInput::Tangent, "tangent"),
        (BuiltinInput::Bitangent, "bitangent"),
    ] {
        let v = b.field(hit, field);
        inputs.push((input, v));
    }
    let v = b.get(view);
    inputs.push((BuiltinInput::View, v));
    let light_dir = match incoming.first() {
        Some(&inc) => b.field(inc, "dir"),
        None => b.get(view),
    };
    inputs.push((BuiltinInput::Light, light_dir));
    let args = (0..types.len() as u32).map(|i| b.uniform(i, &params)).collect();
    let s = b.call_fn(callee, args, inputs);
    let s = b.bind("surface", s);
    let (sv, amb) = (b.get(s), b.uniform(ambient, &params));
    let mut lit = b.call("std::scene", "ambient", vec![sv, amb])?;
    for (i, (l, &(_, position, direction, color, cone))) in scene.lights.iter().zip(&lights).enumerate() {
        let filter = match &l.filter {
            None => b.vec3([1.0; 3]),
            Some(name) => {
                let Some(&(_, fid, first, count)) = filters.iter().find(|f| &f.0 == name) else {
                    return Err(ComposeError::Internal(format!("the filter `{name}` was not prepared")));
                };
                let hp = b.field(hit, "position");
                let lp = b.uniform(position, &params);
                if l.kind == LightKind::Spot {
                    let (ld, lc) = (b.uniform(direction, &params), b.uniform(cone, &params));
                    let g = b.call("std::scene", "spot_uv", vec![hp, lp, ld, lc])?;
                    let g = b.bind(&format!("gobo{i}"), g);
                    let (g1, g2) = (b.get(g), b.get(g));
                    let uv = b.push(Expr::Swizzle { vector: g1, pattern: [0, 1, 0, 0], len: 2 }, v2t);
                    let inside = b.push(Expr::Swizzle { vector: g2, pattern: [2, 0, 0, 0], len: 1 }, f32t);
                    let zero = b.float(0.0);
                    let pos = b.push(Expr::Compose { ty: v3t, components: vec![uv, zero] }, v3t);
                    let args = (first..first + count as u32).map(|i| b.uniform(i, &params)).collect();
                    let value = b.call_fn(fid, args, vec![(BuiltinInput::Uv, uv), (BuiltinInput::Position, pos)]);
                    let c = b.call("std::scene", "filter_color", vec![value])?;
                    b.call("std::scene", "gobo_mask", vec![c, inside])?
                } else {
                    let d = b.call("std::scene", "light_to_point", vec![hp, lp])?;
                    let d = b.bind(&format!("cube{i}"), d);
                    let dv = b.get(d);
                    let uv = b.call("std::scene", "direction_uv", vec![dv])?;
                    let (d1, d2) = (b.get(d), b.get(d));
                    let inputs = vec![(BuiltinInput::Uv, uv), (BuiltinInput::Position, d1), (BuiltinInput::Normal, d2)];
                    let args = (first..first + count as u32).map(|i| b.uniform(i, &params)).collect();
                    let value = b.call_fn(fid, args, inputs);
                    b.call("std::scene", "filter_color", vec![value])?
                }
            }
        };
        let shadow = if i == 0 { b.field(s, "shadow") } else { b.float(1.0) };
        let (sv, vv, inc, lc) = (b.get(s), b.get(view), b.get(incoming[i]), b.uniform(color, &params));
        let term = b.call("std::scene", "direct", vec![sv, vv, inc, lc, filter, shadow])?;
        lit = b.binary(BinaryOp::Add, lit, term);
    }
    let (sv, hv, bg) = (b.get(s), b.get(hit), b.uniform(background, &params));
    let pixel = b.call("std::scene", "finish", vec![lit, sv, hv, bg])?;
    b.ret(pixel);
    if let Some(breach) = b.breach {
        return Err(ComposeError::Internal(breach));
    }
    let f = b.f;
    finish(out, f, params, v3t, true, ep.doc.clone())
}

/// Most lights in a scene (each adds five parameters and a call per pixel).
pub const MAX_LIGHTS: usize = 8;

/// Refuses scenes whose shading would divide by zero or normalize a zero vector.
fn check_scene(scene: &Scene) -> Result<(), ComposeError> {
    let finite = |v: &[f32]| v.iter().all(|c| c.is_finite());
    let c = &scene.camera;
    if !finite(&c.eye) || !finite(&c.target) || c.eye == c.target {
        return Err(ComposeError::Refused("the camera's eye and target must be two different, finite points".into()));
    }
    if !(1.0..=170.0).contains(&c.fov) {
        return Err(ComposeError::Refused(format!(
            "the camera's field of view must be 1 to 170 degrees, not {}",
            c.fov
        )));
    }
    if !(scene.aspect.is_finite() && scene.aspect > 0.0) {
        return Err(ComposeError::Refused(format!("the aspect ratio must be positive, not {}", scene.aspect)));
    }
    if scene.lights.len() > MAX_LIGHTS {
        return Err(ComposeError::Refused(format!(
            "{} lights is more than the limit of {MAX_LIGHTS}",
            scene.lights.len()
        )));
    }
    for (i, l) in scene.lights.iter().enumerate() {
        if !finite(&l.position) || !finite(&l.direction) || !finite(&l.color) {
            return Err(ComposeError::Refused(format!("light {i} has a value that is not finite")));
        }
        if l.kind != LightKind::Point && l.direction.iter().all(|c| *c == 0.0) {
            return Err(ComposeError::Refused(format!("light {i} has no direction")));
        }
        if l.kind == LightKind::Spot && !(0.0 <= l.cone[0] && l.cone[0] < l.cone[1] && l.cone[1] < 90.0) {
            return Err(ComposeError::Refused(format!(
                "spot light {i} needs 0 <= inner < outer < 90 degrees, got {:?}",
                l.cone
            )));
        }
    }
    Ok(())
}

/// Adds the built function as entry point `name` and checks the module again.
fn finish(
    mut out: Module,
    mut f: Function,
    params: Vec<EntryParam>,
    ret: TypeId,
    is_color: bool,
    doc: Option<String>,
) -> Result<(Module, usize), ComposeError> {
    let name = f.name.clone();
    if out.entry_points.iter().any(|e| e.name == name) {
        return Err(ComposeError::Refused(format!("the program already has an entry point `{name}`")));
    }
    let index = out.entry_points.len();
    f.entry_point = Some(index);
    let span = f.span;
    let function = out.functions.append(f, span);
    out.entry_points.push(EntryPoint {
        name,
        kind: EntryKind::Texture,
        function,
        params,
        output: ret,
        output_is_color: is_color,
        doc,
    });
    let errors = crate::valid::validate(&out);
    if let Some(e) = errors.first() {
        return Err(ComposeError::Internal(format!("the composed entry point is invalid: {}", e.message)));
    }
    Ok((out, index))
}

/// A copy of entry point body `function` that other functions can call: its
/// uniform reads become reads of function parameters, one per entry point
/// parameter of types `params`, which callers pass.
fn callable_copy(out: &mut Module, function: FunctionId, params: &[TypeId]) -> FunctionId {
    let mut f = out.functions[function].clone();
    f.entry_point = None;
    f.name = format!("{}_body", f.name);
    let locals: Vec<LocalId> = params
        .iter()
        .enumerate()
        .map(|(i, &ty)| f.locals.append(Local { name: format!("param{i}"), ty, kind: LocalKind::Param }, f.span))
        .collect();
    f.params = locals.clone();
    f.defaults = vec![None; locals.len()];
    for h in f.exprs.handles().collect::<Vec<_>>() {
        if let Expr::Uniform(i) = f.exprs[h] {
            f.exprs[h] = Expr::Local(locals[i as usize]);
        }
    }
    let span = f.span;
    out.functions.append(f, span)
}

/// Builds the body of a composed entry point, one `let` per call result.
struct Builder<'m> {
    module: &'m Module,
    f: Function,
    /// The first invariant the builder found broken (a field or type the
    /// standard library's scene module should have): the composition fails
    /// with it as an internal error instead of using a made-up value.
    breach: Option<String>,
}

impl<'m> Builder<'m> {
    fn new(module: &'m Module, name: &str, ret: TypeId) -> Builder<'m> {
        let f = Function::new(name, "main", ret, crate::span::FileId::default(), Span::default());
        Builder { module, f, breach: None }
    }

    fn push(&mut self, e: Expr, ty: TypeId) -> ExprId {
        self.f.expr_types.push(ty);
        self.f.exprs.append(e, Span::default())
    }

    fn ty_of(&self, e: ExprId) -> TypeId {
        self.f.expr_type(e)
    }

    /// A type that the module already has (every type used here is).
    fn existing(&mut self, t: Type) -> TypeId {
        match self.module.types.iter().find(|(_, ty)| **ty == t) {
            Some((h, _)) => h,
            None => {
                self.breach.get_or_insert_with(|| format!("the module has no type {t:?}"));
                TypeId::from_index(0)
            }
        }
    }

    fn float(&mut self, v: f32) -> ExprId {
        let t = self.existing(Type::Scalar(Scalar::Float));
        self.push(Expr::Literal(Literal::Float(v)), t)
    }

    fn vec3(&mut self, v: [f32; 3]) -> ExprId {
        let t = self.existing(Type::Vector { size: 3, scalar: Scalar::Float });
        let c = v.map(|x| self.float(x)).to_vec();
        self.push(Expr::Compose { ty: t, components: c }, t)
    }

    fn builtin(&mut self, b: BuiltinInput) -> ExprId {
        let t = self.existing(b.ty());
        self.push(Expr::Builtin(b), t)
    }

    fn uniform(&mut self, i: u32, params: &[EntryParam]) -> ExprId {
        self.push(Expr::Uniform(i), params[i as usize].ty)
    }

    fn binary(&mut self, op: crate::tir::BinaryOp, left: ExprId, right: ExprId) -> ExprId {
        let t = self.ty_of(left);
        self.push(Expr::Binary { op, left, right }, t)
    }

    /// `let name = value;`, read back with `get`.
    fn bind(&mut self, name: &str, value: ExprId) -> LocalId {
        let ty = self.ty_of(value);
        let local = self.f.locals.append(Local { name: name.to_string(), ty, kind: LocalKind::Let }, Span::default());
        self.f.body.stmts.push(Statement { kind: Stmt::Init { local, value }, span: Span::default() });
        local
    }

    fn get(&mut self, l: LocalId) -> ExprId {
        let ty = self.f.locals[l].ty;
        self.push(Expr::Local(l), ty)
    }

    /// Field `name` of the struct held by local `l`.
    fn field(&mut self, l: LocalId, name: &str) -> ExprId {
        let base = self.get(l);
        let Type::Struct(s) = self.module.ty(self.ty_of(base)) else {
            self.breach.get_or_insert_with(|| format!("field `{name}` of a value that is not a struct"));
            return base;
        };
        let def = &self.module.structs[s];
        let Some(index) = def.fields.iter().position(|f| f.name == name) else {
            self.breach.get_or_insert_with(|| format!("struct `{}` has no field `{name}`", def.name));
            return base;
        };
        let ty = def.fields[index].ty;
        self.push(Expr::Field { base, index: index as u32 }, ty)
    }

    fn call_fn(&mut self, function: FunctionId, args: Vec<ExprId>, inputs: Vec<(BuiltinInput, ExprId)>) -> ExprId {
        let ret = self.module.functions[function].ret;
        self.push(Expr::Call { function, args, inputs }, ret)
    }

    /// A call to `module::name`, the overload whose parameters take `args`.
    fn call(&mut self, module: &str, name: &str, args: Vec<ExprId>) -> Result<ExprId, ComposeError> {
        let types: Vec<TypeId> = args.iter().map(|a| self.ty_of(*a)).collect();
        let found = self.module.functions.iter().find(|(_, f)| {
            f.module == module
                && f.name == name
                && f.entry_point.is_none()
                && f.params.iter().map(|p| f.locals[*p].ty).eq(types.iter().copied())
        });
        let Some((fid, _)) = found else {
            return Err(ComposeError::Internal(format!("`{module}::{name}` with these arguments is missing")));
        };
        Ok(self.call_fn(fid, args, Vec::new()))
    }

    fn ret(&mut self, value: ExprId) {
        self.f.body.stmts.push(Statement { kind: Stmt::Return(value), span: Span::default() });
    }
}
