//! Memory layout of Patina types under WGSL's rules, and the uniform structs.
//!
//! Every struct naga sees needs explicit member offsets. Patina uses WGSL's
//! alignment and size rules (which for the types a uniform may hold agree
//! with std140, see below), so one computation serves function-local
//! structs, the parameter block and the reflection a host uses to fill it.
//!
//! Uniform parameters are stored in a *host-shareable* form: `bool` becomes a
//! `uint` (0 or 1), because WGSL forbids `bool` in uniform buffers, and `mat2`
//! becomes a `vec4` holding its two columns, because std140 would pad mat2's
//! columns to 16 bytes while WGSL packs them to 8. Everything else is stored as
//! is, and vec3 members may be followed by a scalar in their last 4 bytes, which
//! both WGSL and std140 allow.

use crate::tir::{Module, Scalar, Type, TypeId};

/// Alignment and size of a type in bytes.
pub fn align_size(module: &Module, ty: TypeId) -> (u32, u32) {
    match module.ty(ty) {
        Type::Scalar(_) => (4, 4),
        Type::Vector { size: 2, .. } => (8, 8),
        Type::Vector { size: 3, .. } => (16, 12),
        Type::Vector { .. } => (16, 16),
        Type::Matrix { size } => {
            let (col_align, col_size): (u32, u32) = match size {
                2 => (8, 8),
                3 => (16, 16),
                _ => (16, 16),
            };
            (col_align, col_size.saturating_mul(u32::from(size)))
        }
        Type::Array { base, len } => {
            let (a, s) = align_size(module, base);
            (a, round_up(s, a).saturating_mul(len))
        }
        Type::Struct(s) => {
            let mut offset = 0;
            let mut align = 1;
            for f in &module.structs[s].fields {
                let (a, sz) = align_size(module, f.ty);
                offset = round_up(offset, a).saturating_add(sz);
                align = align.max(a);
            }
            (align, round_up(offset, align))
        }
        Type::Texture(_) => (1, 0),
    }
}

/// The stride between array elements.
pub fn array_stride(module: &Module, base: TypeId) -> u32 {
    let (a, s) = align_size(module, base);
    round_up(s, a)
}

pub fn round_up(value: u32, align: u32) -> u32 {
    value.div_ceil(align.max(1)).saturating_mul(align.max(1))
}

/// How a uniform parameter is stored in the parameter block.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Stored {
    /// Stored as its own type.
    Plain,
    /// A `bool` stored as a `uint`, nonzero meaning true.
    BoolAsUint,
    /// A `bool` vector stored as a `uvec`.
    BoolVecAsUvec(u8),
    /// A `mat2` stored as a `vec4`: column 0 in `xy`, column 1 in `zw`.
    Mat2AsVec4,
}

/// One member of the parameter block.
#[derive(Clone, Debug, PartialEq)]
pub struct ParamSlot {
    /// Index of the entry point parameter.
    pub param: usize,
    pub stored: Stored,
    pub offset: u32,
    pub size: u32,
    pub align: u32,
}

/// The parameter block of an entry point: its non-texture parameters in order.
#[derive(Clone, Debug, PartialEq, Default)]
pub struct ParamBlock {
    pub slots: Vec<ParamSlot>,
    /// Size of the whole block, a multiple of 16 as uniform buffers need.
    pub size: u32,
}

pub fn stored_form(module: &Module, ty: TypeId) -> Stored {
    match module.ty(ty) {
        Type::Scalar(Scalar::Bool) => Stored::BoolAsUint,
        Type::Vector { size, scalar: Scalar::Bool } => Stored::BoolVecAsUvec(size),
        Type::Matrix { size: 2 } => Stored::Mat2AsVec4,
        _ => Stored::Plain,
    }
}

/// Lays out the non-texture parameters of entry point `entry`.
pub fn param_block(module: &Module, entry: usize) -> ParamBlock {
    let ep = &module.entry_points[entry];
    let mut slots = Vec::new();
    let mut offset = 0;
    for (i, p) in ep.params.iter().enumerate() {
        if matches!(module.ty(p.ty), Type::Texture(_)) {
            continue;
        }
        let stored = stored_form(module, p.ty);
        let (align, size) = match stored {
            Stored::Mat2AsVec4 => (16, 16),
            Stored::BoolVecAsUvec(2) => (8, 8),
            Stored::BoolVecAsUvec(3) => (16, 12),
            Stored::BoolVecAsUvec(_) => (16, 16),
            Stored::Plain | Stored::BoolAsUint => align_size(module, p.ty),
        };
        offset = round_up(offset, align);
        slots.push(ParamSlot { param: i, stored, offset, size, align });
        offset += size;
    }
    ParamBlock { slots, size: round_up(offset, 16) }
}
