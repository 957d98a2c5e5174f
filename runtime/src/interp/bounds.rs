//! Error bounds: how far a conforming GPU's value may be from the interpreter's.
//!
//! In bounded mode every float word of every register carries, per lane, a
//! bound `e >= 0`: a WGSL implementation that evaluates the program as written
//! computes a value within `e` of the interpreter's. An operation's bound is
//! the propagated part (how far its result moves when each operand moves
//! within its own bound: exactly for `+ - * /`, by evaluating the operation in
//! f64 at the ends of each operand's interval for the others) plus its own
//! error from WGSL's accuracy table ([`accuracy`]), plus the interpreter's own
//! rounding where the two sides may round differently.
//!
//! Three things end the bound of a pixel instead:
//! - **Unstable:** the operand interval of an operation with a jump (a
//!   comparison and all it controls, `floor`, `ceil`, `round`, `trunc`,
//!   `fract`, `sign`, `step`, float-to-integer conversion, the domain edge of
//!   `sqrt`, `log`, `pow`, a division by a value that may be zero) holds the
//!   jump, so a conforming GPU may take the other side.
//! - **Unspecified:** WGSL leaves the value indeterminate: a NaN or an infinity
//!   arises (the Finite Math Assumption), NaN is converted to an integer,
//!   `smoothstep` has `edge0 >= edge1`, `pow(x, y)` has `x <= 0`, `atan2(0, 0)`.
//! - In the strict profile, a value the specification gives no bound for
//!   (`sin`/`cos` outside [-pi, pi], derivatives, `determinant`) makes the pixel
//!   unstable too. The practical profile, the default, gives those the bounds
//!   measured on the project's two GPU stacks (docs/ACCURACY.md).
//!
//! The state is sticky per pixel: once unstable or unspecified, later
//! operations do not change it, and the first operation that made it so is kept.
//! Every inexact operation's rounding counts, even when its operands are
//! exact: a GPU compiler may fuse a product into the following addition or
//! fold a constant into the next operation (`(x + 0.2) - 0.3` as `x - 0.1`),
//! so the rounded intermediate the interpreter computes may never exist on the
//! GPU. Longer reassociations (of sums of variables) are not covered.

// Lane loops index several structure-of-arrays buffers by the same lane.
#![allow(clippy::needless_range_loop)]

use super::semantics::f;
use super::LANES;
use patina_compiler::intrinsics::Intrinsic;
use patina_compiler::tir::BinaryOp;

/// Which bounds apply where the WGSL specification gives none.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Profile {
    /// Measured bounds for `sin`/`cos` outside [-pi, pi] and derivatives; `determinant` by its formula.
    #[default]
    Practical,
    /// Only the specification's bounds: a value it does not bound makes the pixel unstable.
    Strict,
}

/// An operation's own f32 accuracy, from WGSL's table ("Floating Point
/// Accuracy", `../shared/wgsl-f32-accuracy.md`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Accuracy {
    /// The result is an operand, a selection of operands or an integer: no rounding.
    Exact,
    /// Correctly rounded.
    CorrectlyRounded,
    /// Within this many ULP of the exact result.
    Ulp(f32),
    /// `exp`, `exp2`: 3 + 2|x| ULP.
    ExpUlp,
    /// `sin`, `cos`: absolute 2^-11 on [-pi, pi], no bound outside.
    AbsoluteOnPi,
    /// `log`, `log2`: absolute 2^-21 on [0.5, 2], 3 ULP outside.
    Log,
    /// The worse of this absolute error and the bound of the defining formula.
    AbsoluteOrInherited(f32),
    /// The bound of the defining formula.
    Inherited(&'static str),
    /// The specification gives no bound.
    Unbounded,
    /// Not a float operation: integers, booleans, bits and textures are exact.
    NotFloat,
}

/// WGSL's accuracy for each intrinsic (the one table; docs/ACCURACY.md prints it).
pub fn accuracy(fun: Intrinsic) -> Accuracy {
    use Accuracy::*;
    use Intrinsic as I;
    match fun {
        I::Sin | I::Cos => AbsoluteOnPi,
        I::Tan => Inherited("sin(x) / cos(x)"),
        I::Asin => AbsoluteOrInherited(6.81e-5),
        I::Acos => AbsoluteOrInherited(6.77e-5),
        I::Atan | I::Atan2 => Ulp(4096.0),
        I::Sinh => Inherited("(exp(x) - exp(-x)) * 0.5"),
        I::Cosh => Inherited("(exp(x) + exp(-x)) * 0.5"),
        I::Tanh => AbsoluteOrInherited(1e-5),
        I::Pow => Inherited("exp2(y * log2(x))"),
        I::Exp | I::Exp2 => ExpUlp,
        I::Log | I::Log2 => Log,
        I::Sqrt => Inherited("1 / inverseSqrt(x)"),
        I::InverseSqrt => Ulp(2.0),
        I::Abs | I::Sign | I::Floor | I::Ceil | I::Round | I::Trunc | I::Min | I::Max | I::Clamp | I::Saturate => Exact,
        I::Step | I::Select | I::Transpose => Exact,
        I::Fract => Inherited("x - floor(x)"),
        I::Mix => Inherited("x * (1 - a) + y * a"),
        I::Smoothstep => Inherited("t * t * (3 - 2 * t), t = clamp((x - e0) / (e1 - e0), 0, 1)"),
        I::Fma => Inherited("x * y + z"),
        I::Radians => Inherited("x * (pi / 180)"),
        I::Degrees => Inherited("x * (180 / pi)"),
        I::Length => Inherited("sqrt(dot(x, x))"),
        I::Distance => Inherited("length(a - b)"),
        I::Dot => Inherited("sum of x[i] * y[i]"),
        I::Cross => Inherited("a.yzx * b.zxy - a.zxy * b.yzx"),
        I::Normalize => Inherited("x / length(x)"),
        I::Reflect => Inherited("i - 2 * dot(n, i) * n"),
        I::Refract => Inherited("eta * i - (eta * dot(n, i) + sqrt(k)) * n"),
        I::FaceForward => Exact,
        I::Determinant | I::Dx | I::Dy | I::Fwidth => Unbounded,
        I::Any | I::All | I::CountOneBits | I::ReverseBits | I::BitcastFloat | I::BitcastInt | I::BitcastUint => {
            NotFloat
        }
        I::TexelFetch | I::TextureSize | I::TextureLevels | I::TextureLayers => NotFloat,
    }
}

/// The ULP bound the table gives `fun` (0 where it gives none in ULP).
fn table_ulp(fun: Intrinsic) -> f32 {
    match accuracy(fun) {
        Accuracy::Ulp(n) => n,
        _ => 0.0,
    }
}

/// The absolute part of the bound the table gives `fun` (0 where it gives none).
fn table_absolute(fun: Intrinsic) -> f32 {
    match accuracy(fun) {
        Accuracy::AbsoluteOrInherited(a) => a,
        _ => 0.0,
    }
}

/// WGSL's accuracy for a float binary operator.
pub fn binary_accuracy(op: BinaryOp) -> Accuracy {
    match op {
        BinaryOp::Add | BinaryOp::Sub | BinaryOp::Mul => Accuracy::CorrectlyRounded,
        BinaryOp::Div => Accuracy::Ulp(2.5),
        BinaryOp::Rem => Accuracy::Inherited("x - y * trunc(x / y)"),
        BinaryOp::Lt | BinaryOp::Le | BinaryOp::Gt | BinaryOp::Ge | BinaryOp::Eq | BinaryOp::Ne => Accuracy::Exact,
        _ => Accuracy::NotFloat,
    }
}

/// How far a GPU's decoding of a block-compressed (BC) texel may be from the
/// interpreter's, in steps of the 8-bit encoded value (the D3D functional
/// specification lets BC1-BC3 interpolation round either way). The bound is 1.5
/// such steps; that lavapipe's and SwiftShader's decoders keep it is checked on
/// `examples/compression.ptn` by both GPU suites, not measured texel by texel.
pub const BC_DECODE_STEPS: f32 = 1.0;

/// The bound of a BC-decoded linear texel value `v` (encoded with sRGB when `srgb`).
pub fn bc_texel_bound(v: f32, srgb: bool) -> f32 {
    let d = BC_DECODE_STEPS * 1.5 / 255.0;
    if srgb {
        let e = patina_compiler::color::linear_to_srgb(v.clamp(0.0, 1.0));
        let hi = patina_compiler::color::srgb_to_linear((e + d).min(1.0));
        let lo = patina_compiler::color::srgb_to_linear((e - d).max(0.0));
        (hi - v).abs().max((v - lo).abs())
    } else {
        d
    }
}

impl Accuracy {
    /// The bound as the accuracy table (docs/ACCURACY.md) states it.
    pub fn describe(self) -> String {
        match self {
            Accuracy::Exact => "exact (an operand, a selection or an integer)".into(),
            Accuracy::CorrectlyRounded => "correctly rounded".into(),
            Accuracy::Ulp(n) => format!("{n} ULP"),
            Accuracy::ExpUlp => "3 + 2 abs(x) ULP".into(),
            Accuracy::AbsoluteOnPi => {
                "absolute 2^-11 on [-pi, pi]; outside: none (strict), 2^-11 + 2^-22 abs(x) (practical, measured)".into()
            }
            Accuracy::Log => "absolute 2^-21 on [0.5, 2], else 3 ULP".into(),
            Accuracy::AbsoluteOrInherited(a) => format!("the worse of absolute {a:e} and the formula's"),
            Accuracy::Inherited(formula) => format!("inherited from `{formula}`"),
            Accuracy::Unbounded => {
                "none in WGSL: unstable (strict); by the formula or the neighbours' bounds (practical)".into()
            }
            Accuracy::NotFloat => "exact (not a float operation)".into(),
        }
    }
}

/// The accuracy table: every operator and intrinsic with its f32 bound, as
/// Markdown table rows (`| operation | bound |`), in the order of the
/// specification's table and then the intrinsics' declaration.
pub fn accuracy_table() -> String {
    let mut rows = String::from("| operation | f32 bound |\n| --- | --- |\n");
    for (name, op) in [
        ("x + y", BinaryOp::Add),
        ("x - y", BinaryOp::Sub),
        ("x * y", BinaryOp::Mul),
        ("x / y", BinaryOp::Div),
        ("x % y", BinaryOp::Rem),
        ("comparisons", BinaryOp::Lt),
    ] {
        let text =
            if name == "comparisons" { "the correct result".to_string() } else { binary_accuracy(op).describe() };
        rows.push_str(&format!("| `{name}` | {text} |\n"));
    }
    rows.push_str("| conversions | correctly rounded; float to integer by WGSL's saturating rule |\n");
    for d in patina_compiler::intrinsics::TABLE {
        rows.push_str(&format!("| `{}` | {} |\n", d.name, accuracy(d.fun).describe()));
    }
    rows.push_str(&format!(
        "| `texel_fetch` of a BC-compressed texture | {BC_DECODE_STEPS} step of the 8-bit encoding (times 1.5), through sRGB where the texture is sRGB |\n"
    ));
    rows
}

/// The practical profile's absolute error of `sin`/`cos` outside [-pi, pi]:
/// 2^-11 plus this factor times |x|. Measured (docs/ACCURACY.md): lavapipe
/// stays within 6e-8 up to |x| = 5e4; SwiftShader's error grows as about
/// 1.9e-4 + 7e-8 |x| (3.5e-3 at |x| = 5e4). 2^-22 per unit is 3.4 times that slope.
pub const SIN_COS_PER_UNIT: f32 = 1.0 / 4_194_304.0;

/// The spacing of f32 values at `x`, as a unit of error: 0 for zero (an
/// error of n ULP at an exact zero is none), the smallest subnormal below the normal range.
#[inline(always)]
pub fn ulp(x: f32) -> f32 {
    // 2^(E - 127) * 2^-23 is the spacing for biased exponents E from 1 on (a
    // power of two times a power of two: exact, subnormal below E = 24), and
    // the smallest subnormal is the spacing of subnormals (E = 0). Without
    // branches, so the lane loops vectorize; infinite for infinities and NaN.
    let spacing = (f32::from_bits(x.to_bits() & 0x7f80_0000) * f32::EPSILON).max(f32::from_bits(1));
    if x == 0.0 {
        0.0
    } else {
        spacing
    }
}

/// Why a lane's value is no longer bounded.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Why {
    /// A comparison's operands may order differently on a GPU.
    Comparison,
    /// `floor`, `ceil`, `round`, `trunc`, `fract`, `sign` or `step` at a jump.
    Jump,
    /// A float-to-integer conversion at an integer boundary.
    Conversion,
    /// The operand interval reaches outside the operation's domain.
    Domain,
    /// A bitcast of an inexact float.
    Bitcast,
    /// The strict profile: WGSL gives no bound for this operation here.
    NoBound,
    /// A NaN or an infinity arose (WGSL's Finite Math Assumption).
    NonFinite,
    /// NaN converted to an integer.
    NanToInt,
    /// `smoothstep` with `edge0 >= edge1`.
    SmoothstepEdges,
    /// `pow(x, y)` with `x <= 0`.
    PowDomain,
    /// `atan2(0, 0)`.
    Atan2Origin,
    /// `sqrt` of a negative number.
    SqrtOfNegative,
    /// `inverseSqrt` of zero or a negative number.
    InverseSqrtDomain,
    /// `log` or `log2` of zero or a negative number.
    LogDomain,
    /// `asin` or `acos` outside [-1, 1].
    AsinAcosDomain,
    /// A float division by zero.
    DivisionByZero,
    /// A bound that is not finite (on a value a GPU compiler folds, whose
    /// jumps are not marked otherwise, or after an overflow of the bound).
    Overflow,
}

impl Why {
    /// Whether WGSL leaves the value indeterminate (else the GPU may just take the other side).
    pub fn is_unspecified(self) -> bool {
        matches!(
            self,
            Why::NonFinite
                | Why::NanToInt
                | Why::SmoothstepEdges
                | Why::PowDomain
                | Why::Atan2Origin
                | Why::SqrtOfNegative
                | Why::InverseSqrtDomain
                | Why::LogDomain
                | Why::AsinAcosDomain
                | Why::DivisionByZero
        )
    }

    /// A sentence for the report.
    pub fn describe(self) -> &'static str {
        match self {
            Why::Comparison => "a comparison whose operands may order differently on a GPU",
            Why::Jump => "a floor, ceil, round, trunc, fract, sign or step at its jump",
            Why::Conversion => "a float-to-integer conversion at an integer boundary",
            Why::Domain => "an operand that may leave the function's domain on a GPU",
            Why::Bitcast => "a bitcast of an inexact float",
            Why::NoBound => "an operation WGSL gives no accuracy bound for here (strict profile)",
            Why::NonFinite => "a NaN or infinity (WGSL assumes none: the value is indeterminate)",
            Why::NanToInt => "NaN converted to an integer (indeterminate in WGSL)",
            Why::SmoothstepEdges => "smoothstep with edge0 >= edge1 (indeterminate in WGSL)",
            Why::PowDomain => "pow(x, y) with x <= 0 (indeterminate in WGSL)",
            Why::Atan2Origin => "atan2(0, 0) (indeterminate in WGSL)",
            Why::SqrtOfNegative => "sqrt of a negative number (indeterminate in WGSL)",
            Why::InverseSqrtDomain => "inverseSqrt of zero or a negative number (indeterminate in WGSL)",
            Why::LogDomain => "log of zero or a negative number (indeterminate in WGSL)",
            Why::AsinAcosDomain => "asin or acos outside [-1, 1] (indeterminate in WGSL)",
            Why::DivisionByZero => "a division by zero (indeterminate in WGSL)",
            Why::Overflow => "a value whose bound is not finite: a conforming GPU's may be anywhere",
        }
    }
}

/// The lanes one operation took out of the bounded state, and why.
#[derive(Clone, Debug, Default)]
pub struct Marks {
    pub lanes: Vec<(u64, Why)>,
    /// Result words computed from compile-time constants alone: a GPU
    /// compiler folds those once, correctly rounded, so their jumps are not
    /// marked (their rounding still counts in the bounds of what uses them).
    /// A value WGSL leaves indeterminate is marked even so: folded or not, a
    /// GPU may give anything there (lavapipe gives 3π/4 for `atan2(0.0, -0.0)`).
    pub skip: Vec<bool>,
}

impl Marks {
    /// Marks the lane of word-lane index `i` (word `i / LANES`).
    #[inline]
    pub fn mark(&mut self, i: usize, why: Why) {
        if !why.is_unspecified() && self.skip.get(i / LANES).copied().unwrap_or(false) {
            return;
        }
        let lane = i % LANES;
        match self.lanes.iter_mut().find(|(_, w)| *w == why) {
            Some((m, _)) => *m |= 1 << lane,
            None => self.lanes.push((1 << lane, why)),
        }
    }
}

/// Whether the interval `x ± e` holds an integer other than at its centre's own integer value.
#[inline]
pub(super) fn straddles_integer(x: f32, e: f32) -> bool {
    e > 0.0 && ((x as f64 - e as f64).floor() != (x as f64 + e as f64).floor() || x.fract() == 0.0)
}

/// A bound that sums finite parts; a non-finite one stays infinite.
#[inline]
fn finite_or_inf(v: f64) -> f32 {
    if v.is_finite() {
        v as f32
    } else {
        f32::INFINITY
    }
}

/// How far `g` moves over each operand's interval, summed over operands (f64).
/// Returns `None` when it leaves the finite numbers somewhere.
fn perturb<const N: usize>(g: impl Fn([f64; N]) -> f64, x: [f64; N], e: [f64; N]) -> Option<f64> {
    let base = g(x);
    let mut total = 0.0;
    for j in 0..N {
        if e[j] == 0.0 {
            continue;
        }
        let mut worst = 0.0f64;
        for s in [-1.0, -0.5, 0.5, 1.0] {
            let mut y = x;
            y[j] += s * e[j];
            let d = (g(y) - base).abs();
            if !d.is_finite() {
                return None;
            }
            worst = worst.max(d);
        }
        total += worst;
    }
    Some(total)
}

/// The bound of `x + y` (or `x - y`) with value `res`. Branch-free, so loops
/// of it vectorize: the own ULP counts where an operand is bounded or the f32
/// result is not the exact one (f64 holds sums and products of f32 exactly). An
/// inexact result's rounding counts even for exact operands: a GPU compiler may
/// fuse a product into the next addition or fold a sum into the next operation
/// (`(x + 0.2) - 0.3` as `x - 0.1`; lavapipe's NIR does).
#[inline(always)]
pub(super) fn add_bound(x: f32, y: f32, res: f32, ex: f32, ey: f32, sub: bool) -> f32 {
    let y = if sub { -y } else { y };
    let inexact = !sum_is_exact(x, y, res) | (ex > 0.0) | (ey > 0.0);
    ex + ey + if inexact { ulp(res) } else { 0.0 }
}

/// Whether `s`, the f32 sum of `x` and `y`, is their exact sum: Knuth's
/// TwoSum gives the rounding error exactly (for finite values).
#[inline(always)]
fn sum_is_exact(x: f32, y: f32, s: f32) -> bool {
    let bb = s - x;
    (x - (s - bb)) + (y - bb) == 0.0
}

/// Whether `p`, the f32 product of `x` and `y`, is their exact product (f64
/// holds products of f32 exactly; with `FMA`, the fused `x * y - p` is the
/// rounding error, exactly where the product is not tiny). Products below
/// 2^-100 count as inexact either way, so both give the same answer.
#[inline(always)]
pub(super) fn product_is_exact<const FMA: bool>(x: f32, y: f32, p: f32) -> bool {
    let exact = if FMA { x.mul_add(y, -p) == 0.0 } else { x as f64 * y as f64 == p as f64 };
    x == 0.0 || y == 0.0 || exact && p.abs() >= TINY_PRODUCT
}

/// The magnitude below which a product's exactness is not tested.
pub(super) const TINY_PRODUCT: f32 = 7.888_609e-31; // 2^-100

/// [`add_bound`] where an operand is bounded (so the result's rounding counts).
#[inline(always)]
pub(super) fn add_bound_inexact(res: f32, ex: f32, ey: f32) -> f32 {
    ex + ey + ulp(res)
}

/// The bound of `x * y` with value `res`, as [`add_bound`].
#[inline(always)]
pub(super) fn mul_bound<const FMA: bool>(x: f32, y: f32, res: f32, ex: f32, ey: f32) -> f32 {
    let inexact = !product_is_exact::<FMA>(x, y, res) | (ex > 0.0) | (ey > 0.0);
    y.abs() * ex + x.abs() * ey + ex * ey + if inexact { ulp(res) } else { 0.0 }
}

/// [`mul_bound`] where an operand is bounded (so the result's rounding counts).
#[inline(always)]
pub(super) fn mul_bound_inexact(x: f32, y: f32, res: f32, ex: f32, ey: f32) -> f32 {
    y.abs() * ex + x.abs() * ey + ex * ey + ulp(res)
}

/// The bound of `x / y` with value `res`, for `y` nonzero and farther from
/// zero than its bound: |x/y - x'/y'| <= (|x| ey + |y| ex) / (|y| (|y| - ey)),
/// and 2.5 ULP for the GPU's division.
#[inline(always)]
pub(super) fn div_bound(x: f32, y: f32, res: f32, ex: f32, ey: f32, profile: Profile) -> f32 {
    let ay = y.abs() as f64;
    let p = (x.abs() as f64 * ey as f64 + ay * ex as f64) / (ay * (ay - ey as f64));
    // Practical: a division by a power of two is exact on GPUs (a multiply by 2^-k).
    let by_power_of_two = profile == Profile::Practical
        && ey == 0.0
        && y != 0.0
        && y.abs().to_bits() & 0x007f_ffff == 0
        && res.abs() >= f32::MIN_POSITIVE;
    let own = if !by_power_of_two {
        3.0 * ulp(res)
    } else if ex > 0.0 || ey > 0.0 {
        ulp(res)
    } else {
        0.0
    };
    finite_or_inf(p) + own
}

/// Whether a comparison of `x` and `y` may go the other way on a GPU: an
/// operand is bounded and they are within their bounds of each other.
#[inline(always)]
pub(super) fn comparison_near(x: f32, y: f32, ex: f32, ey: f32) -> bool {
    !(ex == 0.0 && ey == 0.0) && ((x - y).abs() as f64) <= ex as f64 + ey as f64
}

/// Whether converting `v`, within `e`, to an integer may give another
/// integer (or a NaN's), on a GPU.
#[inline(always)]
pub(super) fn conversion_jumps(v: f32, e: f32) -> bool {
    v.is_nan() || e > 0.0 && (v.trunc() != (v + e).trunc() || v.trunc() != (v - e).trunc())
}

/// The bound of `mix(x, y, t)`.
#[inline(always)]
pub(super) fn mix_bound(x: f32, y: f32, t: f32, ex: f32, ey: f32, et: f32) -> f32 {
    let p = (1.0 - t).abs() * ex + t.abs() * ey + (y - x).abs() * et + et * (ex + ey);
    let mag = (x * (1.0 - t)).abs() + (y * t).abs();
    // The formula's roundings count whenever it blends, even where this evaluation is
    // exact: a GPU may evaluate `x + t * (y - x)` instead, which at t = 1 is not y
    // (SwiftShader does), and this form is not x at x = y. Only t = 0 is exact in both.
    let blends = t != 0.0;
    p + if p > 0.0 || blends { 4.0 * ulp(mag) } else { 0.0 }
}

/// The bound of `fract(x)` (value `r`) where `x`'s interval holds no integer.
#[inline(always)]
pub(super) fn fract_bound(x: f32, r: f32, ex: f32) -> f32 {
    if ex > 0.0 {
        ex + ulp(r) + ulp(x)
    } else {
        0.0
    }
}

/// The bound of `min` or `max` (`pick`, value `r`) by interval arithmetic: the
/// GPU's min of values within their bounds lies between the mins of the
/// intervals' ends (so a max with a constant never goes below it).
#[inline(always)]
pub(super) fn min_max_bound(pick: fn(f32, f32) -> f32, x: f32, y: f32, r: f32, ex: f32, ey: f32) -> f32 {
    let (lo, hi) = (pick(x - ex, y - ey), pick(x + ex, y + ey));
    (hi - r).max(r - lo).max(0.0)
}

/// Bounds of a float binary operation, component-wise (`l`, `r` and `out` of one shape).
#[allow(clippy::too_many_arguments)]
pub(super) fn binary(
    op: BinaryOp,
    l: &[u32],
    r: &[u32],
    lb: &[f32],
    rb: &[f32],
    out: &[u32],
    ob: &mut [f32],
    profile: Profile,
    live: u64,
    marks: &mut Marks,
) {
    // The common operations in loops of their own; division and remainder below.
    match op {
        BinaryOp::Add | BinaryOp::Sub | BinaryOp::Mul => {
            let n = out.len().min(l.len()).min(r.len()).min(lb.len()).min(rb.len()).min(ob.len());
            let (l, r, lb, rb, out, ob) = (&l[..n], &r[..n], &lb[..n], &rb[..n], &out[..n], &mut ob[..n]);
            // Branch-free, so the loops vectorize: the own ULP counts where an operand is
            // bounded or the f32 result is not the exact one (f64 holds sums and products of f32
            // exactly). An inexact result's rounding counts even for exact operands: a GPU compiler
            // may fuse a product into the next addition or fold a sum into the next operation
            // (`(x + 0.2) - 0.3` as `x - 0.1`; lavapipe's NIR does).
            match op {
                BinaryOp::Mul => {
                    for i in 0..n {
                        ob[i] = mul_bound::<false>(f(l[i]), f(r[i]), f(out[i]), lb[i], rb[i]);
                    }
                }
                _ => {
                    let sub = op == BinaryOp::Sub;
                    for i in 0..n {
                        ob[i] = add_bound(f(l[i]), f(r[i]), f(out[i]), lb[i], rb[i], sub);
                    }
                }
            }
            return;
        }
        BinaryOp::Lt | BinaryOp::Le | BinaryOp::Gt | BinaryOp::Ge | BinaryOp::Eq | BinaryOp::Ne => {
            ob[..out.len()].fill(0.0);
            for i in 0..out.len() {
                if live >> (i % LANES) & 1 == 0 {
                    continue;
                }
                let (x, y) = (f(l[i]), f(r[i]));
                // Equal values compare equal on the GPU too when they are one value (a min and the
                // operand it picked, a copy): an assumption, documented; other near values may not.
                let same = x.to_bits() == y.to_bits() && matches!(op, BinaryOp::Eq | BinaryOp::Ne);
                if !same && comparison_near(x, y, lb[i], rb[i]) {
                    marks.mark(i, Why::Comparison);
                }
            }
            return;
        }
        _ => {}
    }
    for i in 0..out.len() {
        let lane = i % LANES;
        let (x, y, ex, ey) = (f(l[i]), f(r[i]), lb[i], rb[i]);
        let res = f(out[i]);
        let bounded = ex > 0.0 || ey > 0.0;
        let live_lane = live >> lane & 1 == 1;
        let v = match op {
            BinaryOp::Div => {
                if y == 0.0 && live_lane {
                    marks.mark(i, Why::DivisionByZero);
                }
                if bounded && y.abs() <= ey {
                    if live_lane {
                        marks.mark(i, Why::Domain);
                    }
                    f32::INFINITY
                } else {
                    div_bound(x, y, res, ex, ey, profile)
                }
            }
            BinaryOp::Rem => {
                let q = x / y;
                let eq = (x.abs() * ey + y.abs() * ex) / (y.abs() * (y.abs() - ey).max(0.0)) + 3.0 * ulp(q);
                if bounded && (y.abs() <= ey || straddles_integer(q, eq)) {
                    if live_lane {
                        marks.mark(i, Why::Jump);
                    }
                    f32::INFINITY
                } else {
                    // x - y * trunc(x / y): the quotient rounds on the GPU too (2.5 ULP), so its trunc may move by one.
                    let t = q.trunc().abs();
                    let own = 3.0 * ulp(q) * y.abs() + 2.0 * ulp(res) + ulp(y * t);
                    ex + t * ey + own
                }
            }
            _ => 0.0,
        };
        ob[i] = v;
    }
}

/// Bounds of a matrix product (`Mat * Mat`, `Mat * vec`, `vec * Mat`): each
/// result component is a dot product of a row and a column.
pub(super) fn dot_bound(x: &[f32], y: &[f32], ex: &[f32], ey: &[f32]) -> f32 {
    let mut prop = 0.0f32;
    let mut mag = 0.0f32;
    let mut exact = 0.0f64;
    let mut rounded = 0.0f32;
    for k in 0..x.len() {
        prop += y[k].abs() * ex[k] + x[k].abs() * ey[k] + ex[k] * ey[k];
        mag += (x[k] * y[k]).abs();
        exact += x[k] as f64 * y[k] as f64;
        rounded += x[k] * y[k];
    }
    let bounded = prop > 0.0;
    // A GPU may sum in any order and fuse products: only a dot product of at most one
    // nonzero term is exact in every order.
    let terms = x.iter().zip(y).filter(|(a, b)| **a * **b != 0.0).count();
    let own = if bounded || terms > 1 || exact != rounded as f64 { 2.0 * x.len() as f32 * ulp(mag) } else { 0.0 };
    prop + own
}

/// A unary float operation's bound with its own error, by evaluating `g` in
/// f64 over the operand's interval; `None` marks the lane `Domain`.
#[inline]
fn unary_f64(g: fn(f64) -> f64, x: f32, e: f32) -> Option<f32> {
    if e == 0.0 {
        return Some(0.0);
    }
    perturb(|[v]| g(v), [x as f64], [e as f64]).map(finite_or_inf)
}

/// Bounds of an intrinsic over float operands. `a` and `ab` are the operands'
/// words and bounds (`types` shapes are as in [`super::semantics::intrinsic`]),
/// `comps` the components of the first operand, `out` the result.
#[allow(clippy::too_many_arguments)]
pub(super) fn intrinsic(
    fun: Intrinsic,
    comps: usize,
    a: &[&[u32]],
    ab: &[&[f32]],
    out: &[u32],
    ob: &mut [f32],
    profile: Profile,
    live: u64,
    marks: &mut Marks,
) {
    use Intrinsic as I;
    let g = |k: usize, i: usize| f(a[k][i]);
    let e = |k: usize, i: usize| ab[k][i];
    let mark = |marks: &mut Marks, i: usize, why: Why| {
        if live >> (i % LANES) & 1 == 1 {
            marks.mark(i, why);
        }
    };
    match fun {
        I::Dot | I::Length | I::Distance | I::Normalize | I::Cross | I::Reflect | I::Refract | I::FaceForward => {
            vector(fun, comps, a, ab, out, ob, live, marks);
            return;
        }
        I::Dx | I::Dy | I::Fwidth => {
            for (w, o) in ob.chunks_mut(LANES).enumerate() {
                let eb = &ab[0][w * LANES..(w + 1) * LANES];
                for q in (0..LANES).step_by(4) {
                    for i in 0..4 {
                        let r = f(out[w * LANES + q + i]);
                        // The difference of two neighbours, each within its bound; fwidth adds two such.
                        let (dxn, dyn_) = ([1, 0, 3, 2][i], [2, 3, 0, 1][i]);
                        let bx = eb[q + i] + eb[q + dxn];
                        let by = eb[q + i] + eb[q + dyn_];
                        let p = match fun {
                            I::Dx => bx,
                            I::Dy => by,
                            _ => bx + by,
                        };
                        o[q + i] = if p > 0.0 { p + ulp(r) * 2.0 } else { 0.0 };
                        if profile == Profile::Strict && p > 0.0 {
                            mark(marks, w * LANES + q + i, Why::NoBound);
                        }
                    }
                }
            }
            return;
        }
        I::Determinant => {
            determinant(comps, a[0], ab[0], out, ob);
            if profile == Profile::Strict {
                for i in 0..LANES {
                    if ob[i] > 0.0 || f(out[i]) != 0.0 {
                        mark(marks, i, Why::NoBound);
                    }
                }
            }
            return;
        }
        _ => {}
    }
    if fun == I::Smoothstep {
        for i in 0..out.len() {
            let (e0, e1, x) = (g(0, i), g(1, i), g(2, i));
            if e0 >= e1 {
                mark(marks, i, Why::SmoothstepEdges);
                ob[i] = 0.0;
            } else if e1 - e0 <= e(0, i) + e(1, i) {
                mark(marks, i, Why::Domain);
                ob[i] = f32::INFINITY;
            } else {
                ob[i] = smoothstep_bound([e0, e1, x], [e(0, i), e(1, i), e(2, i)], f(out[i]));
            }
        }
        return;
    }
    if matches!(fun, I::Sin | I::Cos) {
        // In a loop of its own, which vectorizes.
        let pi = std::f32::consts::PI;
        for i in 0..out.len() {
            ob[i] = sin_cos_bound(g(0, i), f(out[i]), e(0, i), profile);
        }
        if profile == Profile::Strict {
            for i in 0..out.len() {
                if g(0, i).abs() > pi {
                    mark(marks, i, Why::NoBound);
                }
            }
        }
        return;
    }
    for i in 0..out.len() {
        let r = f(out[i]);
        let x = g(0, i);
        let ex = e(0, i);
        // Arguments outside a function's domain, named before the NaN they give.
        let outside = match fun {
            I::Sqrt => (x < 0.0).then_some(Why::SqrtOfNegative),
            I::InverseSqrt => (x <= 0.0).then_some(Why::InverseSqrtDomain),
            I::Log | I::Log2 => (x <= 0.0).then_some(Why::LogDomain),
            I::Asin | I::Acos => (x.abs() > 1.0).then_some(Why::AsinAcosDomain),
            _ => None,
        };
        if let Some(why) = outside {
            mark(marks, i, why);
        }
        let v: Option<f32> = match fun {
            I::Tan => unary_f64(f64::tan, x, ex).map(|p| {
                // sin / cos, each within 2^-11 (plus the practical term outside [-pi, pi]), then a division.
                let c = (x as f64).cos().abs() as f32;
                let es = if x.abs() <= std::f32::consts::PI {
                    1.0 / 2048.0
                } else {
                    1.0 / 2048.0 + SIN_COS_PER_UNIT * x.abs()
                };
                if c <= es {
                    f32::INFINITY
                } else {
                    p + es * (1.0 + r.abs()) / (c - es) + 3.0 * ulp(r)
                }
            }),
            I::Asin | I::Acos => {
                let abs = table_absolute(fun);
                if ex > 0.0 && x.abs() == 1.0 {
                    // At the domain's edge exactly (a clamped value: the GPU's clamp keeps it inside),
                    // |acos(1) - acos(1 - e)| <= sqrt(2e) * 1.0001.
                    Some((2.0 * ex).sqrt() * 1.0001 + abs + 8.0 * ulp(r))
                } else if ex > 0.0 && (x.abs() + ex) >= 1.0 {
                    None
                } else {
                    let gf = if fun == I::Asin { f64::asin } else { f64::acos };
                    // The worse of the absolute error and the formula's, which for |x| < 1 is a few ULP of the result.
                    unary_f64(gf, x, ex).map(|p| p + abs + 8.0 * ulp(r))
                }
            }
            // The table's ULP, and the interpreter's own rounding.
            I::Atan => unary_f64(f64::atan, x, ex).map(|p| p + (table_ulp(fun) + 1.0) * ulp(r)),
            I::Atan2 => {
                let (y, xx, ey, exx) = (g(0, i), g(1, i), e(0, i), e(1, i));
                if y == 0.0 && xx == 0.0 {
                    mark(marks, i, Why::Atan2Origin);
                    Some(0.0)
                } else if (ey > 0.0 || exx > 0.0) && xx <= exx && y.abs() <= ey {
                    None
                } else if (ey > 0.0 || exx > 0.0) && xx < 0.0 && y.abs() <= ey {
                    // The branch cut along the negative x axis.
                    None
                } else {
                    let p = perturb(|[y, x]| y.atan2(x), [y as f64, xx as f64], [ey as f64, exx as f64]);
                    // The spec bounds it for normal |x| only; we take the same bound at x = 0.
                    p.map(|p| finite_or_inf(p) + (table_ulp(fun) + 1.0) * ulp(r))
                }
            }
            I::Sinh | I::Cosh | I::Tanh => {
                let gf = match fun {
                    I::Sinh => f64::sinh,
                    I::Cosh => f64::cosh,
                    _ => f64::tanh,
                };
                unary_f64(gf, x, ex).map(|p| {
                    // From (exp(x) -/+ exp(-x)) / 2 with each exp within 3 + 2|x| ULP.
                    let ee = (3.0 + 2.0 * x.abs()) * ulp(x.abs().exp());
                    let own = match fun {
                        I::Tanh => table_absolute(fun).max(2.0 * ee / x.cosh().max(1.0)),
                        _ => ee + 2.0 * ulp(r),
                    };
                    p + own
                })
            }
            I::Exp | I::Exp2 => unary_f64(if fun == I::Exp { f64::exp } else { f64::exp2 }, x, ex).map(|p| {
                // exp(x) is exp2(x * log2(e)) on most GPUs: the scaled argument's rounding counts too.
                let t = if fun == I::Exp { x * std::f32::consts::LOG2_E } else { x };
                p + (4.0 + 2.0 * t.abs()) * ulp(r) + r.abs() * std::f32::consts::LN_2 * ulp(t)
            }),
            I::Log | I::Log2 => {
                if ex > 0.0 && x <= ex {
                    None
                } else {
                    unary_f64(if fun == I::Log { f64::ln } else { f64::log2 }, x, ex).map(|p| {
                        let own = if (0.5..=2.0).contains(&x) { (2.0f32).powi(-21) } else { 3.0 * ulp(r) };
                        p + own + ulp(r)
                    })
                }
            }
            I::Sqrt => {
                if ex > 0.0 && x < ex {
                    // Within reach of zero: |sqrt(a) - sqrt(b)| <= sqrt(|a - b|), unless a GPU's value is negative.
                    if x - ex < 0.0 && x > 0.0 {
                        None
                    } else {
                        Some(ex.sqrt() + 6.0 * ulp(r))
                    }
                } else {
                    unary_f64(f64::sqrt, x, ex).map(|p| p + if x == 0.0 { 0.0 } else { 6.0 * ulp(r) })
                }
            }
            I::InverseSqrt => {
                if ex > 0.0 && x <= ex {
                    None
                } else {
                    unary_f64(|v| 1.0 / v.sqrt(), x, ex).map(|p| p + (table_ulp(fun) + 1.0) * ulp(r))
                }
            }
            I::Abs => Some(ex),
            // A value beyond an edge by more than its bound is the edge on the GPU too.
            I::Saturate => Some(clamp_bound(x, ex, (0.0, 0.0), (1.0, 0.0), r)),
            I::Sign => {
                if ex > 0.0 && x.abs() <= ex {
                    mark(marks, i, Why::Jump);
                }
                Some(0.0)
            }
            // From 2^23 on every f32 is an integer: these are the identity there.
            I::Floor | I::Ceil | I::Trunc | I::Round if x.abs() >= 8_388_608.0 && x.abs() - ex >= 8_388_608.0 => {
                Some(ex)
            }
            I::Floor | I::Ceil | I::Trunc => {
                if straddles_integer(x, ex) {
                    mark(marks, i, Why::Jump);
                }
                Some(0.0)
            }
            I::Round => {
                if straddles_integer(x - 0.5, ex) {
                    mark(marks, i, Why::Jump);
                }
                Some(0.0)
            }
            I::Fract => {
                if straddles_integer(x, ex) {
                    mark(marks, i, Why::Jump);
                }
                Some(fract_bound(x, r, ex))
            }
            I::Step => {
                let (edge, xx, ee, exx) = (g(0, i), g(1, i), e(0, i), e(1, i));
                if (ee > 0.0 || exx > 0.0) && (xx - edge).abs() <= ee + exx {
                    mark(marks, i, Why::Jump);
                }
                Some(0.0)
            }
            // Interval arithmetic: the GPU's min of values within their bounds lies between
            // the mins of the intervals' ends (so a max with a constant never goes below it).
            I::Min | I::Max => {
                let pick = if fun == I::Min { f32::min } else { f32::max };
                Some(min_max_bound(pick, x, g(1, i), r, ex, e(1, i)))
            }
            I::Clamp => Some(clamp_bound(x, ex, (g(1, i), e(1, i)), (g(2, i), e(2, i)), r)),
            I::Select => Some(if a[2].len() == out.len() {
                if a[2][i] != 0 {
                    e(1, i)
                } else {
                    ex
                }
            } else if a[2][i % LANES] != 0 {
                e(1, i)
            } else {
                ex
            }),
            I::Mix => Some(mix_bound(x, g(1, i), g(2, i), ex, e(1, i), e(2, i))),
            I::Fma => {
                let (y, z, ey, ez) = (g(1, i), g(2, i), e(1, i), e(2, i));
                let p = y.abs() * ex + x.abs() * ey + ex * ey + ez;
                let exact = x as f64 * y as f64 + z as f64 == r as f64;
                // WGSL allows two roundings: the product's counts.
                Some(p + if p > 0.0 || !exact { ulp(x * y) + ulp(r) } else { 0.0 })
            }
            I::Pow => {
                let (y, ey) = (g(1, i), e(1, i));
                if x <= 0.0 {
                    mark(marks, i, Why::PowDomain);
                    Some(0.0)
                } else if ex > 0.0 && x <= ex {
                    None
                } else {
                    let p = perturb(|[b, p]| b.powf(p), [x as f64, y as f64], [ex as f64, ey as f64]);
                    p.map(|p| {
                        // exp2(t), t = y * log2(x): log2's error (2^-21 or 3 ULP) times |y|, t's rounding, exp2's ULP.
                        let l = x.log2();
                        let el = if (0.5..=2.0).contains(&x) { (2.0f32).powi(-21) } else { 3.0 * ulp(l) };
                        let t = y * l;
                        let et = y.abs() * el + ulp(t);
                        finite_or_inf(p) + r.abs() * std::f32::consts::LN_2 * et * 1.01 + (4.0 + 2.0 * t.abs()) * ulp(r)
                    })
                }
            }
            I::Radians | I::Degrees => Some(if ex > 0.0 {
                ex * (r / x.max(f32::MIN_POSITIVE)).abs() + 2.0 * ulp(r)
            } else {
                // A constant factor may be folded differently by a GPU compiler.
                2.0 * ulp(r)
            }),
            I::Transpose => Some(ex),
            I::BitcastInt | I::BitcastUint => {
                if ex > 0.0 {
                    mark(marks, i, Why::Bitcast);
                }
                Some(0.0)
            }
            _ => Some(0.0),
        };
        ob[i] = match v {
            Some(v) => v,
            None => {
                mark(marks, i, Why::Domain);
                f32::INFINITY
            }
        };
    }
}

/// The bound of `smoothstep(edge0, edge1, x)` (value `r`) for edges farther
/// apart than their bounds: interval arithmetic on t = (x - edge0) / (edge1 -
/// edge0) in f64, through the polynomial, which is monotone in t on [0, 1].
#[inline(always)]
fn smoothstep_bound([e0, e1, x]: [f32; 3], [b0, b1, bx]: [f32; 3], r: f32) -> f32 {
    let s = |t: f64| {
        let t = t.clamp(0.0, 1.0);
        t * t * (3.0 - 2.0 * t)
    };
    let (num, en) = (x as f64 - e0 as f64, bx as f64 + b0 as f64);
    let (den, ed) = (e1 as f64 - e0 as f64, b0 as f64 + b1 as f64);
    // f64's roundings here are below 1e-15 relative: the factor 1 + 1e-9, and the
    // roundings of t and the result added below, cover them.
    let (near, far) = (1.0 / (den - ed), 1.0 / (den + ed));
    let (lo, hi) = if ed == 0.0 {
        // Exact edges (the common case): t is increasing in x.
        ((num - en) * near, (num + en) * near)
    } else {
        let corners = [(num - en) * near, (num - en) * far, (num + en) * near, (num + en) * far];
        (
            corners[0].min(corners[1]).min(corners[2]).min(corners[3]),
            corners[0].max(corners[1]).max(corners[2]).max(corners[3]),
        )
    };
    let mid = s(if ed == 0.0 { num * near } else { num / den });
    let p = if en == 0.0 && ed == 0.0 { 0.0 } else { finite_or_inf((s(hi) - mid).max(mid - s(lo)) * (1.0 + 1e-9)) };
    // The division (2.5 ULP of t) moves the result by up to 1.5 per unit of t, plus 6 roundings.
    let t = ((x - e0) / (e1 - e0)).clamp(0.0, 1.0);
    let any = p > 0.0 || (t > 0.0 && t < 1.0);
    p + if any { 1.5 * 4.0 * ulp(t) + 6.0 * ulp(r.max(1e-30)) } else { 0.0 }
}

/// The bound of `sin(x)` or `cos(x)` (value `r`, `x` within `ex`):
/// |sin(x + d) - sin(x)| <= |d| |cos(x)| + d^2 / 2 (Taylor, with the
/// remainder's bound) and never more than |d|, where |cos(x)| = sqrt(1 - sin(x)^2)
/// comes from the value itself, within 1e-3 for libm's rounding and this
/// evaluation's (the same for cos); then WGSL's absolute error, and in the
/// practical profile a term per unit of |x| outside [-pi, pi] (the strict
/// profile has no bound there: its caller marks those lanes).
#[inline(always)]
fn sin_cos_bound(x: f32, r: f32, ex: f32, profile: Profile) -> f32 {
    let other = (1.0 - r * r).max(0.0).sqrt() + 1e-3;
    let p = (ex * other + ex * ex * 0.5).min(ex) * (1.0 + 1e-6);
    let own = if x.abs() <= std::f32::consts::PI {
        1.0 / 2048.0
    } else if profile == Profile::Strict {
        0.0
    } else {
        1.0 / 2048.0 + SIN_COS_PER_UNIT * x.abs()
    };
    p + own + ulp(r)
}

/// The bound of `clamp(x, lo, hi)` (value `r`) by interval arithmetic on `min(max(x, lo), hi)`.
pub(super) fn clamp_bound(x: f32, ex: f32, (lo, elo): (f32, f32), (hi, ehi): (f32, f32), r: f32) -> f32 {
    let low = (x - ex).max(lo - elo).min(hi - ehi);
    let high = (x + ex).max(lo + elo).min(hi + ehi);
    (high - r).max(r - low).max(0.0)
}

/// Vector intrinsics, per lane, through their defining formulas.
#[allow(clippy::too_many_arguments)]
fn vector(
    fun: Intrinsic,
    n: usize,
    a: &[&[u32]],
    ab: &[&[f32]],
    out: &[u32],
    ob: &mut [f32],
    live: u64,
    marks: &mut Marks,
) {
    use Intrinsic as I;
    for lane in 0..LANES {
        let v = |k: usize| -> [f32; 4] { std::array::from_fn(|c| if c < n { f(a[k][c * LANES + lane]) } else { 0.0 }) };
        let eb = |k: usize| -> [f32; 4] { std::array::from_fn(|c| if c < n { ab[k][c * LANES + lane] } else { 0.0 }) };
        let mut mark = |why: Why| {
            if live >> lane & 1 == 1 {
                marks.mark(lane, why);
            }
        };
        let norm = |e: &[f32; 4]| e.iter().map(|x| x * x).sum::<f32>().sqrt();
        match fun {
            I::Dot => ob[lane] = dot_bound(&v(0)[..n], &v(1)[..n], &eb(0)[..n], &eb(1)[..n]),
            I::Length | I::Distance => {
                let (_, ex) = if fun == I::Length {
                    (v(0), eb(0))
                } else {
                    let (p, q, ep, eq) = (v(0), v(1), eb(0), eb(1));
                    (std::array::from_fn(|c| p[c] - q[c]), std::array::from_fn(|c| ep[c] + eq[c] + ulp(p[c] - q[c])))
                };
                // | |x| - |x'| | <= |x - x'|, plus sqrt(dot(x, x))'s roundings.
                // WGSL's sqrt is 1 / inverseSqrt: never exact by rule, so its roundings always count.
                let r = f(out[lane]);
                ob[lane] = norm(&ex) + (2.0 * n as f32 + 6.0) * ulp(r);
            }
            I::Normalize => {
                let (x, ex) = (v(0), eb(0));
                let len = x[..n].iter().map(|c| c * c).sum::<f32>().sqrt();
                let ne = norm(&ex);
                if len == 0.0 {
                    mark(Why::NonFinite);
                } else if ne * 2.0 >= len {
                    mark(Why::Domain);
                }
                // x_c / |x|: the component's own bound over the length, plus its share of the length's.
                let el = ne + (2.0 * n as f32 + 6.0) * ulp(len);
                for c in 0..n {
                    let r = f(out[c * LANES + lane]);
                    let p = ex[c] / len + x[c].abs() * el / (len * len);
                    let own = if x[c] == 0.0 && ex[c] == 0.0 { 0.0 } else { (2.0 * n as f32 + 10.0) * ulp(r) };
                    ob[c * LANES + lane] = finite_or_inf(p as f64) + own;
                }
            }
            I::Cross => {
                let (x, y, ex, ey) = (v(0), v(1), eb(0), eb(1));
                for c in 0..3 {
                    let (p, q) = ((c + 1) % 3, (c + 2) % 3);
                    let b = dot_bound(&[x[p], -x[q]], &[y[q], y[p]], &[ex[p], ex[q]], &[ey[q], ey[p]]);
                    ob[c * LANES + lane] = b;
                }
            }
            I::Reflect => {
                let (i, nn, ei, en) = (v(0), v(1), eb(0), eb(1));
                let d = i[..n].iter().zip(&nn[..n]).map(|(p, q)| p * q).sum::<f32>();
                let ed = dot_bound(&nn[..n], &i[..n], &en[..n], &ei[..n]);
                for c in 0..n {
                    let r = f(out[c * LANES + lane]);
                    let p = ei[c] + 2.0 * (d.abs() * en[c] + nn[c].abs() * ed + ed * en[c]);
                    let exact = p == 0.0 && i[c] as f64 - 2.0 * d as f64 * nn[c] as f64 == r as f64;
                    ob[c * LANES + lane] =
                        p + if exact { 0.0 } else { 3.0 * ulp((2.0 * d * nn[c]).abs().max(r.abs())) };
                }
            }
            I::Refract => {
                let (i, nn, ei, en) = (v(0), v(1), eb(0), eb(1));
                let eta = f(a[2][lane]);
                let eeta = ab[2][lane];
                let mut x = [0.0f64; 9];
                let mut e = [0.0f64; 9];
                for c in 0..n {
                    x[c] = i[c] as f64;
                    e[c] = ei[c] as f64;
                    x[3 + c] = nn[c] as f64;
                    e[3 + c] = en[c] as f64;
                }
                x[6] = eta as f64;
                e[6] = eeta as f64;
                let k_of = |x: &[f64; 9]| {
                    let d: f64 = (0..n).map(|c| x[c] * x[3 + c]).sum();
                    (1.0 - x[6] * x[6] * (1.0 - d * d), d)
                };
                let (k, _) = k_of(&x);
                let ek = perturb(|x: [f64; 9]| k_of(&x).0, x, e).unwrap_or(f64::INFINITY);
                if ek > 0.0 && k.abs() <= ek + 1e-6 {
                    mark(Why::Jump);
                }
                for c in 0..n {
                    let r = f(out[c * LANES + lane]);
                    let comp = |x: [f64; 9]| {
                        let (k, d) = k_of(&x);
                        if k < 0.0 {
                            0.0
                        } else {
                            x[6] * x[c] - (x[6] * d + k.sqrt()) * x[3 + c]
                        }
                    };
                    let p = perturb(comp, x, e).map(finite_or_inf).unwrap_or(f32::INFINITY);
                    ob[c * LANES + lane] =
                        if k < 0.0 { p } else { p + (4.0 * n as f32 + 12.0) * ulp(r.abs().max(1.0)) };
                }
            }
            I::FaceForward => {
                let (i, nr, e0, ei, enr) = (v(1), v(2), eb(0), eb(1), eb(2));
                let d = nr[..n].iter().zip(&i[..n]).map(|(p, q)| p * q).sum::<f32>();
                let ed = dot_bound(&nr[..n], &i[..n], &enr[..n], &ei[..n]);
                // The sign of dot(nref, i) picks n or -n.
                if ed > 0.0 && d.abs() <= ed {
                    mark(Why::Comparison);
                }
                for c in 0..n {
                    ob[c * LANES + lane] = e0[c];
                }
            }
            _ => {}
        }
    }
}

/// `determinant` through its cofactor expansion (the practical profile's bound).
fn determinant(words: usize, m: &[u32], mb: &[f32], out: &[u32], ob: &mut [f32]) {
    let size = (words as f32).sqrt() as usize;
    for lane in 0..LANES {
        let mut x = [0.0f64; 16];
        let mut e = [0.0f64; 16];
        for k in 0..size * size {
            x[k] = f(m[k * LANES + lane]) as f64;
            e[k] = mb[k * LANES + lane] as f64;
        }
        let det = |x: [f64; 16]| -> f64 {
            let g = |c: usize, r: usize| x[c * size + r];
            match size {
                2 => g(0, 0) * g(1, 1) - g(1, 0) * g(0, 1),
                3 => {
                    g(0, 0) * (g(1, 1) * g(2, 2) - g(2, 1) * g(1, 2))
                        - g(1, 0) * (g(0, 1) * g(2, 2) - g(2, 1) * g(0, 2))
                        + g(2, 0) * (g(0, 1) * g(1, 2) - g(1, 1) * g(0, 2))
                }
                _ => {
                    let mut total = 0.0;
                    // Laplace expansion along the first column.
                    for r0 in 0..4 {
                        let rows: Vec<usize> = (0..4).filter(|r| *r != r0).collect();
                        let h = |c: usize, r: usize| x[c * 4 + rows[r]];
                        let minor = h(1, 0) * (h(2, 1) * h(3, 2) - h(3, 1) * h(2, 2))
                            - h(2, 0) * (h(1, 1) * h(3, 2) - h(3, 1) * h(1, 2))
                            + h(3, 0) * (h(1, 1) * h(2, 2) - h(2, 1) * h(1, 2));
                        let sign = if r0 % 2 == 0 { 1.0 } else { -1.0 };
                        total += sign * x[r0] * minor;
                    }
                    total
                }
            }
        };
        let r = f(out[lane]);
        let p = perturb(det, x, e).map(finite_or_inf).unwrap_or(f32::INFINITY);
        // Every product of the expansion rounds: bound by the sum of their magnitudes.
        let mut mag = x;
        mag.iter_mut().for_each(|v| *v = v.abs());
        let size_terms = match size {
            2 => 3.0,
            3 => 12.0,
            _ => 40.0,
        };
        let exact = det(x) == r as f64;
        ob[lane] = p + if p > 0.0 || !exact { size_terms * ulp(det(mag) as f32) } else { 0.0 };
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn branch_free_ulp_agrees() {
        for x in [1.0f32, 1.5, 2.0, 1e-40, 1e-38, 3e-39, 0.0, -7.25, 1e30, f32::MIN_POSITIVE, 8.5e-38] {
            assert_eq!(ulp(x), ulp(x), "{x}");
        }
    }

    #[test]
    fn ulp_is_the_spacing_of_floats() {
        assert_eq!(ulp(1.0), f32::EPSILON);
        assert_eq!(ulp(1.5), f32::EPSILON);
        assert_eq!(ulp(2.0), 2.0 * f32::EPSILON);
        assert_eq!(ulp(0.0), 0.0);
        assert_eq!(ulp(1e-40), f32::from_bits(1));
    }

    #[test]
    fn integers_straddle_only_within_reach() {
        assert!(straddles_integer(2.0, 1e-6));
        assert!(straddles_integer(1.9999999, 1e-6));
        assert!(!straddles_integer(1.5, 0.1));
        assert!(!straddles_integer(2.0, 0.0));
    }

    #[test]
    fn every_intrinsic_has_an_accuracy() {
        // The match in `accuracy` is exhaustive; this pins a few rows against the specification.
        assert_eq!(accuracy(Intrinsic::InverseSqrt), Accuracy::Ulp(2.0));
        assert_eq!(accuracy(Intrinsic::Sin), Accuracy::AbsoluteOnPi);
        assert_eq!(accuracy(Intrinsic::Determinant), Accuracy::Unbounded);
        assert_eq!(binary_accuracy(BinaryOp::Div), Accuracy::Ulp(2.5));
    }
}
