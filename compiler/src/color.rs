//! Colour spaces: the sRGB transfer function (IEC 61966-2-1) both ways, the
//! one definition that colour literals, `--set` colours, image decoding,
//! PNG encoding and baking all use.
//!
//! Patina computes in linear light. sRGB-encoded values appear only at the
//! edges: `#rrggbb` literals and images declared `in srgb` are decoded with
//! [`srgb_to_linear`], and colour output written to 8- or 16-bit files is
//! encoded with [`linear_to_srgb`]. Alpha is never encoded.

/// Decodes an sRGB-encoded value on [0, 1] to linear light.
pub fn srgb_to_linear(v: f32) -> f32 {
    if v <= 0.04045 {
        v / 12.92
    } else {
        ((v + 0.055) / 1.055).powf(2.4)
    }
}

/// Encodes a linear value as sRGB, clamping it to [0, 1] first.
pub fn linear_to_srgb(v: f32) -> f32 {
    let v = v.clamp(0.0, 1.0);
    if v <= 0.003_130_8 {
        v * 12.92
    } else {
        1.055 * v.powf(1.0 / 2.4) - 0.055
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trips_every_8_bit_value() {
        for i in 0..=255u8 {
            let v = f32::from(i) / 255.0;
            assert!((linear_to_srgb(srgb_to_linear(v)) - v).abs() < 1e-5, "{i}");
        }
        assert!((srgb_to_linear(188.0 / 255.0) - 0.5029).abs() < 1e-3);
    }
}
