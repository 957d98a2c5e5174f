//! The built-in functions, declared once.
//!
//! [`TABLE`] lists every intrinsic with its name and overloads. An overload is
//! written over a type variable `T` drawn from a [`Class`] of types, with
//! parameters and result as [`Pat`]terns over `T`. The checker resolves calls
//! against this table; the backends `match` on [`Intrinsic`] with no wildcard
//! arm, so adding an intrinsic does not compile until every backend has it.

use crate::tir::{Scalar, TextureKind, Type};

#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Intrinsic {
    Sin,
    Cos,
    Tan,
    Asin,
    Acos,
    Atan,
    Atan2,
    Sinh,
    Cosh,
    Tanh,
    Pow,
    Exp,
    Exp2,
    Log,
    Log2,
    Sqrt,
    InverseSqrt,
    Abs,
    Sign,
    Floor,
    Ceil,
    Round,
    Fract,
    Trunc,
    Min,
    Max,
    Clamp,
    Saturate,
    Mix,
    Step,
    Smoothstep,
    Fma,
    Radians,
    Degrees,
    Length,
    Distance,
    Dot,
    Cross,
    Normalize,
    Reflect,
    Refract,
    FaceForward,
    Determinant,
    Transpose,
    Any,
    All,
    Select,
    CountOneBits,
    ReverseBits,
    BitcastFloat,
    BitcastInt,
    BitcastUint,
    Dx,
    Dy,
    Fwidth,
    TexelFetch,
    TextureSize,
    TextureLevels,
    TextureLayers,
}

/// The set of types a type variable `T` may stand for.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Class {
    /// `float` and float vectors.
    FloatSV,
    /// Float vectors only.
    FloatVec,
    /// `vec3` only.
    Vec3,
    /// `int`, `uint`, `float` and their vectors.
    NumSV,
    /// Vectors of `int`, `uint` or `float`.
    NumVec,
    /// `int`, `float` and their vectors.
    SignedSV,
    /// `int`, `uint` and their vectors.
    IntSV,
    /// `bool` and bool vectors.
    BoolSV,
    /// Every scalar and vector type.
    AnySV,
    /// Every vector type.
    AnyVec,
    /// `int`, `uint`, `float` and their vectors (32-bit types for bit casts).
    Bits32SV,
    /// `mat2`, `mat3`, `mat4`.
    Mat,
    /// `texture2d`.
    Tex2d,
    /// `texture3d`.
    Tex3d,
    /// `texture2d_array`.
    Tex2dArray,
    /// `texturecube`.
    TexCube,
    /// Every texture type.
    AnyTex,
}

impl Class {
    pub fn contains(self, t: Type) -> bool {
        let sv = |allowed: &[Scalar], vectors: bool, scalars: bool| match t {
            Type::Scalar(s) => scalars && allowed.contains(&s),
            Type::Vector { scalar, .. } => vectors && allowed.contains(&scalar),
            _ => false,
        };
        use Scalar::*;
        match self {
            Class::FloatSV => sv(&[Float], true, true),
            Class::FloatVec => sv(&[Float], true, false),
            Class::Vec3 => t == Type::Vector { size: 3, scalar: Float },
            Class::NumSV | Class::Bits32SV => sv(&[Int, Uint, Float], true, true),
            Class::NumVec => sv(&[Int, Uint, Float], true, false),
            Class::SignedSV => sv(&[Int, Float], true, true),
            Class::IntSV => sv(&[Int, Uint], true, true),
            Class::BoolSV => sv(&[Bool], true, true),
            Class::AnySV => sv(&[Bool, Int, Uint, Float], true, true),
            Class::AnyVec => sv(&[Bool, Int, Uint, Float], true, false),
            Class::Mat => matches!(t, Type::Matrix { .. }),
            Class::Tex2d => t == Type::Texture(TextureKind::Texture2d),
            Class::Tex3d => t == Type::Texture(TextureKind::Texture3d),
            Class::Tex2dArray => t == Type::Texture(TextureKind::Texture2dArray),
            Class::TexCube => t == Type::Texture(TextureKind::TextureCube),
            Class::AnyTex => matches!(t, Type::Texture(_)),
        }
    }

    pub fn describe(self) -> &'static str {
        match self {
            Class::FloatSV => "float or a float vector",
            Class::FloatVec => "a float vector",
            Class::Vec3 => "vec3",
            Class::NumSV => "a number or a numeric vector",
            Class::NumVec => "a numeric vector",
            Class::SignedSV => "int, float or their vectors",
            Class::IntSV => "int, uint or their vectors",
            Class::BoolSV => "bool or a bool vector",
            Class::AnySV => "a scalar or a vector",
            Class::AnyVec => "a vector",
            Class::Bits32SV => "int, uint, float or their vectors",
            Class::Mat => "a matrix",
            Class::Tex2d => "texture2d",
            Class::Tex3d => "texture3d",
            Class::Tex2dArray => "texture2d_array",
            Class::TexCube => "texturecube",
            Class::AnyTex => "a texture",
        }
    }
}

/// A parameter or result type written in terms of `T`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Pat {
    /// `T` itself.
    T,
    /// The scalar type of `T`.
    S,
    /// A scalar that applies to every component: the scalar type of `T` in
    /// the source, which the checker widens to `T` with a splat, so that in
    /// the typed IR the argument is a `T` (see [`instantiate_arg`]).
    Each,
    /// `bool` shaped like `T`: `bool` for a scalar, `bvecN` for a vector.
    B,
    /// `bool`.
    Bool,
    /// `float`.
    Float,
    /// `T`'s shape with another scalar, for bit casts.
    Shape(Scalar),
    /// A fixed type.
    Of(Type),
}

const INT: Pat = Pat::Of(Type::Scalar(Scalar::Int));
const IVEC2: Pat = Pat::Of(Type::Vector { size: 2, scalar: Scalar::Int });
const IVEC3: Pat = Pat::Of(Type::Vector { size: 3, scalar: Scalar::Int });
const VEC4: Pat = Pat::Of(Type::Vector { size: 4, scalar: Scalar::Float });

#[derive(Clone, Copy, Debug)]
pub struct Overload {
    pub class: Class,
    pub params: &'static [Pat],
    pub ret: Pat,
}

#[derive(Clone, Copy, Debug)]
pub struct IntrinsicDef {
    pub fun: Intrinsic,
    pub name: &'static str,
    pub overloads: &'static [Overload],
    pub doc: &'static str,
}

const fn o(class: Class, params: &'static [Pat], ret: Pat) -> Overload {
    Overload { class, params, ret }
}

use Class::*;
use Pat::*;

const UNARY_FLOAT: &[Overload] = &[o(FloatSV, &[T], T)];
const BINARY_FLOAT: &[Overload] = &[o(FloatSV, &[T, T], T)];

macro_rules! table {
    ($($fun:ident $name:literal $overloads:expr, $doc:literal;)*) => {
        /// Every intrinsic, in the order the reference lists them.
        pub const TABLE: &[IntrinsicDef] = &[
            $(IntrinsicDef { fun: Intrinsic::$fun, name: $name, overloads: $overloads, doc: $doc },)*
        ];
    };
}

table! {
    Sin "sin" UNARY_FLOAT, "sine of an angle in radians";
    Cos "cos" UNARY_FLOAT, "cosine of an angle in radians";
    Tan "tan" UNARY_FLOAT, "tangent of an angle in radians";
    Asin "asin" UNARY_FLOAT, "arc sine, in radians";
    Acos "acos" UNARY_FLOAT, "arc cosine, in radians";
    Atan "atan" UNARY_FLOAT, "arc tangent, in radians";
    Atan2 "atan2" BINARY_FLOAT, "`atan2(y, x)`: the angle of the point (x, y), in (-pi, pi]";
    Sinh "sinh" UNARY_FLOAT, "hyperbolic sine";
    Cosh "cosh" UNARY_FLOAT, "hyperbolic cosine";
    Tanh "tanh" UNARY_FLOAT, "hyperbolic tangent";
    Pow "pow" BINARY_FLOAT, "`pow(x, y)`: x raised to y (x >= 0)";
    Exp "exp" UNARY_FLOAT, "e raised to x";
    Exp2 "exp2" UNARY_FLOAT, "2 raised to x";
    Log "log" UNARY_FLOAT, "natural logarithm";
    Log2 "log2" UNARY_FLOAT, "base-2 logarithm";
    Sqrt "sqrt" UNARY_FLOAT, "square root";
    InverseSqrt "inverseSqrt" UNARY_FLOAT, "1 / sqrt(x)";
    Abs "abs" &[o(NumSV, &[T], T)], "absolute value";
    Sign "sign" &[o(SignedSV, &[T], T)], "-1, 0 or 1 by the sign of x";
    Floor "floor" UNARY_FLOAT, "largest whole number not above x";
    Ceil "ceil" UNARY_FLOAT, "smallest whole number not below x";
    Round "round" UNARY_FLOAT, "nearest whole number, halves to even";
    Fract "fract" UNARY_FLOAT, "x - floor(x)";
    Trunc "trunc" UNARY_FLOAT, "x rounded toward zero";
    Min "min" &[o(NumSV, &[T, T], T), o(NumVec, &[T, Each], T)], "the smaller value, per component";
    Max "max" &[o(NumSV, &[T, T], T), o(NumVec, &[T, Each], T)], "the larger value, per component";
    Clamp "clamp" &[o(NumSV, &[T, T, T], T), o(NumVec, &[T, Each, Each], T)], "`clamp(x, lo, hi)`: min(max(x, lo), hi)";
    Saturate "saturate" UNARY_FLOAT, "clamp(x, 0.0, 1.0)";
    Mix "mix" &[o(FloatSV, &[T, T, T], T), o(FloatVec, &[T, T, Each], T)], "`mix(a, b, t)`: a * (1 - t) + b * t";
    Step "step" &[o(FloatSV, &[T, T], T), o(FloatVec, &[Each, T], T)], "`step(edge, x)`: 1.0 where x >= edge, else 0.0";
    Smoothstep "smoothstep" &[o(FloatSV, &[T, T, T], T), o(FloatVec, &[Each, Each, T], T)], "`smoothstep(lo, hi, x)`: Hermite ramp from 0 at lo to 1 at hi";
    Fma "fma" &[o(FloatSV, &[T, T, T], T)], "`fma(a, b, c)`: a * b + c";
    Radians "radians" UNARY_FLOAT, "degrees to radians";
    Degrees "degrees" UNARY_FLOAT, "radians to degrees";
    Length "length" &[o(FloatSV, &[T], S)], "Euclidean length";
    Distance "distance" &[o(FloatSV, &[T, T], S)], "Euclidean distance";
    Dot "dot" &[o(NumVec, &[T, T], S)], "dot product";
    Cross "cross" &[o(Vec3, &[T, T], T)], "cross product";
    Normalize "normalize" &[o(FloatVec, &[T], T)], "the vector scaled to length 1";
    Reflect "reflect" &[o(FloatVec, &[T, T], T)], "`reflect(i, n)`: i reflected about the normal n";
    Refract "refract" &[o(FloatVec, &[T, T, S], T)], "`refract(i, n, eta)`: i refracted through a surface with normal n";
    FaceForward "faceForward" &[o(FloatVec, &[T, T, T], T)], "`faceForward(n, i, nref)`: n if dot(nref, i) < 0, else -n";
    Determinant "determinant" &[o(Mat, &[T], Float)], "determinant of a matrix";
    Transpose "transpose" &[o(Mat, &[T], T)], "transpose of a matrix";
    Any "any" &[o(BoolSV, &[T], Bool)], "true if any component is true";
    All "all" &[o(BoolSV, &[T], Bool)], "true if every component is true";
    Select "select" &[o(AnySV, &[T, T, B], T), o(AnyVec, &[T, T, Bool], T)], "`select(f, t, c)`: t where c is true, else f, per component";
    CountOneBits "countOneBits" &[o(IntSV, &[T], T)], "number of bits set";
    ReverseBits "reverseBits" &[o(IntSV, &[T], T)], "bits in reverse order";
    BitcastFloat "bitcast_float" &[o(Bits32SV, &[T], Shape(Scalar::Float))], "reinterprets the 32 bits as float";
    BitcastInt "bitcast_int" &[o(Bits32SV, &[T], Shape(Scalar::Int))], "reinterprets the 32 bits as int";
    BitcastUint "bitcast_uint" &[o(Bits32SV, &[T], Shape(Scalar::Uint))], "reinterprets the 32 bits as uint";
    Dx "dx" UNARY_FLOAT, "derivative along the render's x axis (fine); uniform control flow only";
    Dy "dy" UNARY_FLOAT, "derivative along the render's y axis (fine); uniform control flow only";
    Fwidth "fwidth" UNARY_FLOAT, "abs(dx(x)) + abs(dy(x)); uniform control flow only";
    TexelFetch "texel_fetch" &[o(Tex2d, &[T, IVEC2, INT], VEC4), o(Tex3d, &[T, IVEC3, INT], VEC4), o(Tex2dArray, &[T, IVEC2, INT, INT], VEC4), o(TexCube, &[T, IVEC2, INT, INT], VEC4)], "`texel_fetch(t, texel, level)` (`texel_fetch(t, texel, layer, level)` for an array, `texel_fetch(t, texel, face, level)` for a cube map): one texel, linear RGBA, no filtering; the level, layer and texel are clamped into range";
    TextureSize "texture_size" &[o(Tex2d, &[T, INT], IVEC2), o(Tex3d, &[T, INT], IVEC3), o(Tex2dArray, &[T, INT], IVEC2), o(TexCube, &[T, INT], IVEC2)], "`texture_size(t, level)`: the size in texels of a mip level (clamped into range)";
    TextureLevels "texture_levels" &[o(AnyTex, &[T], INT)], "number of mip levels";
    TextureLayers "texture_layers" &[o(Tex2dArray, &[T], INT)], "number of layers of an array texture";
}

impl Intrinsic {
    pub fn def(self) -> &'static IntrinsicDef {
        // The table has one entry per variant, in declaration order.
        &TABLE[self as usize]
    }

    pub fn name(self) -> &'static str {
        self.def().name
    }

    pub fn from_name(name: &str) -> Option<Intrinsic> {
        TABLE.iter().find(|d| d.name == name).map(|d| d.fun)
    }

    /// The intrinsics that read a bound texture.
    pub fn is_texture(self) -> bool {
        matches!(
            self,
            Intrinsic::TexelFetch | Intrinsic::TextureSize | Intrinsic::TextureLevels | Intrinsic::TextureLayers
        )
    }

    /// Derivatives need uniform control flow.
    pub fn is_derivative(self) -> bool {
        matches!(self, Intrinsic::Dx | Intrinsic::Dy | Intrinsic::Fwidth)
    }
}

/// Applies a pattern to a bound `T`: the type a call's argument or result has
/// in the source.
pub fn instantiate(pat: Pat, t: Type) -> Type {
    let shape = |s: Scalar| match t {
        Type::Vector { size, .. } => Type::Vector { size, scalar: s },
        _ => Type::Scalar(s),
    };
    match pat {
        Pat::T => t,
        Pat::S | Pat::Each => Type::Scalar(t.scalar().unwrap_or(Scalar::Float)),
        Pat::B => shape(Scalar::Bool),
        Pat::Bool => Type::Scalar(Scalar::Bool),
        Pat::Float => Type::Scalar(Scalar::Float),
        Pat::Shape(s) => shape(s),
        Pat::Of(fixed) => fixed,
    }
}

/// The type an argument has in the typed IR: [`instantiate`]'s, except that a
/// [`Pat::Each`] argument has been widened to `T`.
pub fn instantiate_arg(pat: Pat, t: Type) -> Type {
    match pat {
        Pat::Each => t,
        _ => instantiate(pat, t),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn texture_intrinsics_are_those_taking_textures() {
        for d in TABLE {
            let takes = d.overloads.iter().any(|o| matches!(o.class, Tex2d | Tex3d | Tex2dArray | TexCube | AnyTex));
            assert_eq!(d.fun.is_texture(), takes, "{}", d.name);
        }
    }

    #[test]
    fn table_order_matches_enum() {
        for (i, d) in TABLE.iter().enumerate() {
            assert_eq!(d.fun as usize, i, "{} is out of order in TABLE", d.name);
        }
    }
}
