//! The typed IR: what the checker produces and every backend consumes.
//!
//! A [`Module`] is a whole program: the root file, every user module it uses
//! and the parts of the standard library it reaches, with names already
//! resolved and every expression typed. Types live in a deduplicating arena, so
//! two types are equal exactly when their [`TypeId`]s are.
//!
//! Inside a [`Function`], [`Statement`]s form a tree of blocks, and each
//! statement points into the function's arena of [`Expr`]s. Expressions are
//! pure: evaluating one never changes state, so an expression is evaluated when
//! the statement that owns it runs, and reads locals as they are at that
//! moment. Constructs that are expressions in the source but need control flow
//! (`if` and block expressions) are already rewritten into statements that
//! store into a temporary local; an `if` whose branches are plain scalar or
//! vector expressions becomes a `select` instead. The type of every expression and the span of
//! every expression and statement are kept in side tables.
//!
//! What the checker guarantees to backends (the invariants they may assume):
//! every operand has the type its operator or intrinsic requires, with vector
//! and scalar operands of arithmetic already splatted to the same shape; every
//! call names a function and passes all its arguments in parameter order;
//! there is no recursion; every loop has a finite trip count (constant bounds
//! or a `max_iterations` cap); derivatives only occur in uniform control flow.

use crate::arena::{Arena, Handle, UniqueArena};
use crate::ast::EntryKind;
pub use crate::ast::{BinaryOp, UnaryOp};
use crate::intrinsics::Intrinsic;
use crate::span::{FileId, Span};

pub type TypeId = Handle<Type>;
pub type StructId = Handle<StructDef>;
pub type ConstId = Handle<ConstDef>;
pub type FunctionId = Handle<Function>;
pub type LocalId = Handle<Local>;
pub type ExprId = Handle<Expr>;

#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Scalar {
    Bool,
    Int,
    Uint,
    Float,
}

impl Scalar {
    pub fn name(self) -> &'static str {
        match self {
            Scalar::Bool => "bool",
            Scalar::Int => "int",
            Scalar::Uint => "uint",
            Scalar::Float => "float",
        }
    }

    pub fn is_numeric(self) -> bool {
        self != Scalar::Bool
    }

    pub fn is_integer(self) -> bool {
        matches!(self, Scalar::Int | Scalar::Uint)
    }
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum TextureKind {
    Texture2d,
    Texture3d,
    Texture2dArray,
    /// A cube map: six square faces (+x, -x, +y, -y, +z, -z) with mip levels,
    /// read by direction with seamless filtering in the standard library; the
    /// GPU sees a `texture_2d_array` of six layers (WGSL has no `textureLoad`
    /// for cube textures, and filtering is done in code).
    TextureCube,
}

impl TextureKind {
    pub fn name(self) -> &'static str {
        match self {
            TextureKind::Texture2d => "texture2d",
            TextureKind::Texture3d => "texture3d",
            TextureKind::Texture2dArray => "texture2d_array",
            TextureKind::TextureCube => "texturecube",
        }
    }
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Type {
    Scalar(Scalar),
    /// A vector of 2, 3 or 4 components.
    Vector {
        size: u8,
        scalar: Scalar,
    },
    /// A square float matrix of `size` columns of `size` rows, column-major.
    Matrix {
        size: u8,
    },
    Array {
        base: TypeId,
        len: u32,
    },
    Struct(StructId),
    Texture(TextureKind),
}

impl Type {
    /// The scalar of a scalar or vector type.
    pub fn scalar(self) -> Option<Scalar> {
        match self {
            Type::Scalar(s) | Type::Vector { scalar: s, .. } => Some(s),
            Type::Matrix { .. } => Some(Scalar::Float),
            _ => None,
        }
    }

    /// Number of components of a scalar (1) or vector type.
    pub fn components(self) -> Option<u8> {
        match self {
            Type::Scalar(_) => Some(1),
            Type::Vector { size, .. } => Some(size),
            _ => None,
        }
    }
}

#[derive(Clone, Debug, PartialEq)]
pub struct StructField {
    pub name: String,
    pub ty: TypeId,
    pub doc: Option<String>,
}

#[derive(Clone, Debug, PartialEq)]
pub struct StructDef {
    pub name: String,
    pub module: String,
    pub fields: Vec<StructField>,
    pub doc: Option<String>,
    pub file: FileId,
}

/// A value known at compile time.
#[derive(Clone, Debug, PartialEq)]
pub enum ConstValue {
    Bool(bool),
    Int(i32),
    Uint(u32),
    Float(f32),
    /// A vector, matrix (columns), array or struct (fields in order).
    Composite(TypeId, Vec<ConstValue>),
}

impl ConstValue {
    pub fn as_f64(&self) -> Option<f64> {
        match *self {
            ConstValue::Int(v) => Some(f64::from(v)),
            ConstValue::Uint(v) => Some(f64::from(v)),
            ConstValue::Float(v) => Some(f64::from(v)),
            _ => None,
        }
    }
}

#[derive(Clone, Debug, PartialEq)]
pub struct ConstDef {
    pub name: String,
    pub module: String,
    pub ty: TypeId,
    pub value: ConstValue,
    pub file: FileId,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum LocalKind {
    Param,
    Let,
    Var,
    LoopIndex,
    /// A temporary made by the checker, such as the result of an `if` expression.
    Temp,
}

#[derive(Clone, Debug, PartialEq)]
pub struct Local {
    pub name: String,
    pub ty: TypeId,
    pub kind: LocalKind,
}

/// Values every entry point and the functions it calls can read.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum BuiltinInput {
    /// `vec2`: texture coordinates of the shading point.
    Uv,
    /// `vec3`: the shading point.
    Position,
    /// `vec3`: the surface normal at the shading point.
    Normal,
    /// `float`: seconds since the start of an animation; uniform over a render.
    Time,
    /// `vec3`: the surface's tangent, the direction `uv.x` grows along it.
    Tangent,
    /// `vec3`: the surface's bitangent, the direction of the image's up
    /// (`uv.y` falling): tangent-space normal maps of OpenGL's convention read
    /// `n.x * tangent + n.y * bitangent + n.z * normal`.
    Bitangent,
    /// `vec3`: the unit direction from the shading point toward the eye.
    View,
    /// `vec3`: the unit direction from the shading point toward the scene's
    /// first light, for effects such as parallax self-shadowing.
    Light,
}

impl BuiltinInput {
    /// Every input, in the order the callable functions of entry points take them.
    pub const ALL: [BuiltinInput; 8] = [
        BuiltinInput::Uv,
        BuiltinInput::Position,
        BuiltinInput::Normal,
        BuiltinInput::Time,
        BuiltinInput::Tangent,
        BuiltinInput::Bitangent,
        BuiltinInput::View,
        BuiltinInput::Light,
    ];

    pub fn name(self) -> &'static str {
        match self {
            BuiltinInput::Uv => "uv",
            BuiltinInput::Position => "position",
            BuiltinInput::Normal => "normal",
            BuiltinInput::Time => "time",
            BuiltinInput::Tangent => "tangent",
            BuiltinInput::Bitangent => "bitangent",
            BuiltinInput::View => "view",
            BuiltinInput::Light => "light",
        }
    }

    pub fn from_name(name: &str) -> Option<BuiltinInput> {
        BuiltinInput::ALL.into_iter().find(|b| b.name() == name)
    }

    pub fn ty(self) -> Type {
        match self {
            BuiltinInput::Uv => Type::Vector { size: 2, scalar: Scalar::Float },
            BuiltinInput::Position
            | BuiltinInput::Normal
            | BuiltinInput::Tangent
            | BuiltinInput::Bitangent
            | BuiltinInput::View
            | BuiltinInput::Light => Type::Vector { size: 3, scalar: Scalar::Float },
            BuiltinInput::Time => Type::Scalar(Scalar::Float),
        }
    }

    /// Whether the value is the same for every pixel of a render.
    pub fn is_uniform(self) -> bool {
        self == BuiltinInput::Time
    }

    /// The value in a flat render (and in a volume), where the surface is the
    /// image plane seen from straight above: `uv` and `position` vary, the
    /// frame is fixed. `None` for the inputs that vary or are set per render.
    pub fn flat_value(self) -> Option<[f32; 3]> {
        match self {
            BuiltinInput::Uv | BuiltinInput::Position | BuiltinInput::Time => None,
            BuiltinInput::Normal | BuiltinInput::View | BuiltinInput::Light => Some([0.0, 0.0, 1.0]),
            BuiltinInput::Tangent => Some([1.0, 0.0, 0.0]),
            // Row 0 is the top of the image, so the image's up is -y.
            BuiltinInput::Bitangent => Some([0.0, -1.0, 0.0]),
        }
    }
}

#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Literal {
    Bool(bool),
    Int(i32),
    Uint(u32),
    Float(f32),
}

#[derive(Clone, Debug, PartialEq)]
pub enum Expr {
    Literal(Literal),
    Const(ConstId),
    /// The zero value of a type (false, 0, 0.0, and so on component-wise).
    ZeroValue(TypeId),
    /// The current value of a local.
    Local(LocalId),
    /// An entry point parameter (a uniform or a texture), by index.
    Uniform(u32),
    Builtin(BuiltinInput),
    Unary {
        op: UnaryOp,
        arg: ExprId,
    },
    /// Both operands have the same type, except for matrix products
    /// (`mat * vec`, `vec * mat`, `mat * float`, `float * mat`) and shifts,
    /// whose right operand is `uint` or `int` of the left's shape.
    Binary {
        op: BinaryOp,
        left: ExprId,
        right: ExprId,
    },
    /// A call. `inputs` replace built-in inputs for the callee and everything
    /// it calls: the scene renderer calls a material with the hit point's
    /// `position`, `normal` and `uv` (see `scene`). Source calls have none.
    Call {
        function: FunctionId,
        args: Vec<ExprId>,
        inputs: Vec<(BuiltinInput, ExprId)>,
    },
    Intrinsic {
        fun: Intrinsic,
        args: Vec<ExprId>,
    },
    /// A vector from scalars and vectors of its scalar type whose sizes add up
    /// to its size; a matrix from its columns; an array from its elements; a
    /// struct from its fields in order.
    Compose {
        ty: TypeId,
        components: Vec<ExprId>,
    },
    /// A vector with every component equal to a scalar.
    Splat {
        size: u8,
        value: ExprId,
    },
    /// Component-wise conversion of a scalar or vector to another scalar type.
    Convert {
        value: ExprId,
        to: Scalar,
    },
    /// `pattern[..len]` are component indices into the vector.
    Swizzle {
        vector: ExprId,
        pattern: [u8; 4],
        len: u8,
    },
    Field {
        base: ExprId,
        index: u32,
    },
    /// Indexing an array, vector or matrix; the index is clamped into range.
    Index {
        base: ExprId,
        index: ExprId,
    },
}

impl Expr {
    /// The expressions this one reads, in order. Every variant is listed, so a
    /// new kind of expression cannot be added without saying what it reads.
    pub fn operands(&self) -> Vec<ExprId> {
        match self {
            Expr::Literal(_)
            | Expr::Const(_)
            | Expr::ZeroValue(_)
            | Expr::Local(_)
            | Expr::Uniform(_)
            | Expr::Builtin(_) => Vec::new(),
            Expr::Unary { arg, .. } => vec![*arg],
            Expr::Binary { left, right, .. } => vec![*left, *right],
            Expr::Call { args, inputs, .. } => args.iter().copied().chain(inputs.iter().map(|i| i.1)).collect(),
            Expr::Intrinsic { args, .. } => args.clone(),
            Expr::Compose { components, .. } => components.clone(),
            Expr::Splat { value, .. } | Expr::Convert { value, .. } => vec![*value],
            Expr::Swizzle { vector, .. } => vec![*vector],
            Expr::Field { base, .. } => vec![*base],
            Expr::Index { base, index } => vec![*base, *index],
        }
    }
}

/// One step of a path into a local: `v.field`, `v[i]` or a swizzle `v.xy`.
#[derive(Clone, Debug, PartialEq)]
pub enum Access {
    Field(u32),
    Index(ExprId),
    /// Only as the last step: assigns to these components, which are distinct.
    Swizzle {
        pattern: [u8; 4],
        len: u8,
    },
}

#[derive(Clone, Debug, PartialEq)]
pub struct Place {
    pub local: LocalId,
    pub path: Vec<Access>,
}

#[derive(Clone, Debug, PartialEq)]
pub enum Stmt {
    /// Declares a local and gives it its first value.
    Init {
        local: LocalId,
        value: ExprId,
    },
    Store {
        place: Place,
        value: ExprId,
    },
    If {
        cond: ExprId,
        accept: Block,
        reject: Block,
    },
    /// `for index in start..end`, evaluated once; at most `max_iterations`
    /// iterations run when the bound is a runtime value.
    For {
        index: LocalId,
        start: ExprId,
        end: ExprId,
        max_iterations: Option<u32>,
        body: Block,
    },
    Break,
    Continue,
    Return(ExprId),
}

#[derive(Clone, Debug, PartialEq)]
pub struct Statement {
    pub kind: Stmt,
    pub span: Span,
}

#[derive(Clone, Debug, Default, PartialEq)]
pub struct Block {
    pub stmts: Vec<Statement>,
}

#[derive(Clone, Debug)]
pub struct Function {
    /// The name as written, such as `fbm`.
    pub name: String,
    /// The module that defines it: `std::noise`, a user module, or the root.
    pub module: String,
    pub is_pub: bool,
    pub doc: Option<String>,
    pub params: Vec<LocalId>,
    /// Default values of parameters, in parameter order.
    pub defaults: Vec<Option<ConstValue>>,
    pub ret: TypeId,
    pub locals: Arena<Local>,
    pub exprs: Arena<Expr>,
    /// The type of each expression, indexed like `exprs`.
    pub expr_types: Vec<TypeId>,
    pub body: Block,
    pub file: FileId,
    pub span: Span,
    /// Set when this is the body of `Module::entry_points[i]`.
    pub entry_point: Option<usize>,
}

impl Function {
    /// A private function with no parameters and an empty body.
    pub fn new(name: &str, module: &str, ret: TypeId, file: FileId, span: Span) -> Function {
        Function {
            name: name.to_string(),
            module: module.to_string(),
            is_pub: false,
            doc: None,
            params: Vec::new(),
            defaults: Vec::new(),
            ret,
            locals: Default::default(),
            exprs: Default::default(),
            expr_types: Vec::new(),
            body: Block::default(),
            file,
            span,
            entry_point: None,
        }
    }

    pub fn expr_type(&self, e: ExprId) -> TypeId {
        self.expr_types[e.index()]
    }

    /// Every call this function makes: the callee and the call expression.
    /// In a checked program each one is reachable from the body.
    pub fn calls(&self) -> impl Iterator<Item = (FunctionId, ExprId)> + '_ {
        self.exprs
            .iter()
            .filter_map(|(h, e)| if let Expr::Call { function, .. } = e { Some((*function, h)) } else { None })
    }
}

/// How a texture's image stores its values, and what the runtime builds from
/// it when it is bound. An sRGB image is decoded to linear values first.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum ColorSpace {
    /// Data (heights, normals, masks) or linear colour, used as stored, with mip levels.
    #[default]
    Linear,
    /// Colour encoded with the sRGB transfer function, as most 8-bit images are.
    Srgb,
    /// Linear values, bound as a summed-area table (`in sat`) instead of mip levels.
    SummedArea,
    /// sRGB colour, decoded, then bound as a summed-area table (`in srgb_sat`).
    SrgbSummedArea,
    /// Linear values whose alpha is tested against 0.5 (`in cutout`): each
    /// mip level's alpha is rescaled to keep level 0's coverage.
    Cutout,
    /// sRGB colour with a tested alpha (`in srgb_cutout`).
    SrgbCutout,
}

impl ColorSpace {
    pub fn name(self) -> &'static str {
        match self {
            ColorSpace::Linear => "linear",
            ColorSpace::Srgb => "srgb",
            ColorSpace::SummedArea => "sat",
            ColorSpace::SrgbSummedArea => "srgb_sat",
            ColorSpace::Cutout => "cutout",
            ColorSpace::SrgbCutout => "srgb_cutout",
        }
    }

    pub fn from_name(name: &str) -> Option<ColorSpace> {
        [
            ColorSpace::Linear,
            ColorSpace::Srgb,
            ColorSpace::SummedArea,
            ColorSpace::SrgbSummedArea,
            ColorSpace::Cutout,
            ColorSpace::SrgbCutout,
        ]
        .into_iter()
        .find(|c| c.name() == name)
    }

    pub fn is_srgb(self) -> bool {
        matches!(self, ColorSpace::Srgb | ColorSpace::SrgbSummedArea | ColorSpace::SrgbCutout)
    }

    /// Alpha is tested against this threshold, and mip levels keep its coverage.
    pub fn cutout_threshold(self) -> Option<f32> {
        matches!(self, ColorSpace::Cutout | ColorSpace::SrgbCutout).then_some(0.5)
    }

    pub fn is_summed_area(self) -> bool {
        matches!(self, ColorSpace::SummedArea | ColorSpace::SrgbSummedArea)
    }
}

#[derive(Clone, Debug, PartialEq)]
pub struct EntryParam {
    pub name: String,
    pub ty: TypeId,
    pub default: Option<ConstValue>,
    pub range: Option<(f64, f64)>,
    /// For a texture: how its image's values are encoded (`in srgb`, or linear by default).
    pub color_space: ColorSpace,
    /// Declared `color` (linear RGB), not `vec3`: hosts may offer a colour picker.
    pub is_color: bool,
    pub doc: Option<String>,
    pub span: Span,
}

#[derive(Clone, Debug, PartialEq)]
pub struct EntryPoint {
    pub name: String,
    pub kind: EntryKind,
    pub function: FunctionId,
    pub params: Vec<EntryParam>,
    pub output: TypeId,
    /// The output is linear RGB colour (declared `-> color`), not raw data.
    pub output_is_color: bool,
    pub doc: Option<String>,
}

#[derive(Clone, Debug, Default)]
pub struct Module {
    pub types: UniqueArena<Type>,
    pub structs: Arena<StructDef>,
    pub consts: Arena<ConstDef>,
    pub functions: Arena<Function>,
    pub entry_points: Vec<EntryPoint>,
}

impl Module {
    pub fn ty(&self, t: TypeId) -> Type {
        self.types[t]
    }

    /// The type's name as it is written in Patina.
    pub fn type_name(&self, t: TypeId) -> String {
        match self.types[t] {
            Type::Scalar(s) => s.name().to_string(),
            Type::Vector { size, scalar } => {
                let prefix = match scalar {
                    Scalar::Bool => "b",
                    Scalar::Int => "i",
                    Scalar::Uint => "u",
                    Scalar::Float => "",
                };
                format!("{prefix}vec{size}")
            }
            Type::Matrix { size } => format!("mat{size}"),
            Type::Array { base, len } => format!("[{}; {len}]", self.type_name(base)),
            Type::Struct(s) => self.structs[s].name.clone(),
            Type::Texture(k) => k.name().to_string(),
        }
    }

    pub fn entry_point(&self, name: &str) -> Option<&EntryPoint> {
        self.entry_points.iter().find(|e| e.name == name)
    }
}
