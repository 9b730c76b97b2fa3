//! Packed pixels and the Bayer green channel.
//!
//! Hand-written because the layouts are a few lines each and no maintained crate decodes
//! these camera-specific packings (Photron's 12-bit MRAW, Phantom's P10/P12L); the loops are
//! written over whole byte groups so that the compiler vectorizes them (a 1-megapixel 12-bit
//! frame unpacks in well under a millisecond).
//!
//! Both vendors pack **most significant bit first**, big-endian across byte boundaries:
//! - 12 bit: 3 bytes `AAAAAAAA AAAABBBB BBBBBBBB` hold pixels A, B (Photron FASTCAM MRAW as
//!   read by pyMRAW's `_read_uint12_video`; Phantom P12L, "The Cine File Format", Vision
//!   Research, `BI_PACKED_12P`, as read by pycine's `unpack_12bit`);
//! - 10 bit: 5 bytes hold 4 pixels, the first in the top 10 bits (Phantom P10, same sources,
//!   pycine's `unpack_10bit`).

/// Unpacks `dst.len()` MSB-first 12-bit samples from `src`.
///
/// # Panics
/// If `src` is shorter than `ceil(dst.len() × 12 / 8)` bytes.
pub(crate) fn unpack12(src: &[u8], dst: &mut [u16]) {
    let pairs = dst.len() / 2;
    for (d, s) in dst[..pairs * 2]
        .chunks_exact_mut(2)
        .zip(src[..pairs * 3].chunks_exact(3))
    {
        let (a, b, c) = (u16::from(s[0]), u16::from(s[1]), u16::from(s[2]));
        d[0] = (a << 4) | (b >> 4);
        d[1] = ((b & 0x0f) << 8) | c;
    }
    unpack_tail(src, 12, pairs * 2, dst);
}

/// Unpacks `dst.len()` MSB-first 10-bit samples from `src`.
///
/// # Panics
/// If `src` is shorter than `ceil(dst.len() × 10 / 8)` bytes.
pub(crate) fn unpack10(src: &[u8], dst: &mut [u16]) {
    let quads = dst.len() / 4;
    for (d, s) in dst[..quads * 4]
        .chunks_exact_mut(4)
        .zip(src[..quads * 5].chunks_exact(5))
    {
        let s: [u16; 5] = std::array::from_fn(|i| u16::from(s[i]));
        d[0] = (s[0] << 2) | (s[1] >> 6);
        d[1] = ((s[1] & 0x3f) << 4) | (s[2] >> 4);
        d[2] = ((s[2] & 0x0f) << 6) | (s[3] >> 2);
        d[3] = ((s[3] & 0x03) << 8) | s[4];
    }
    unpack_tail(src, 10, quads * 4, dst);
}

/// The samples from `first` on, bit by bit (the few that do not fill a whole byte group).
fn unpack_tail(src: &[u8], bits: usize, first: usize, dst: &mut [u16]) {
    for (i, d) in dst.iter_mut().enumerate().skip(first) {
        let mut v = 0u16;
        for k in 0..bits {
            let bit = i * bits + k;
            let byte = src[bit / 8];
            v = (v << 1) | u16::from((byte >> (7 - bit % 8)) & 1);
        }
        *d = v;
    }
}

/// Reverses the order of the rows of a `width`-wide image in place (bottom-up files).
pub(crate) fn flip_rows<T>(pixels: &mut [T], width: usize) {
    let height = pixels.len() / width;
    for r in 0..height / 2 {
        let (top, bottom) = pixels.split_at_mut((height - 1 - r) * width);
        top[r * width..(r + 1) * width].swap_with_slice(&mut bottom[..width]);
    }
}

/// The green channel of a Bayer mosaic, in place: sites where `(row + col) % 2 ==
/// green_parity` are green and keep their value; every other site (red or blue) gets the
/// rounded mean of its green 4-neighbours (two or three at the border).
///
/// Bilinear green is the simplest full-resolution grey that keeps recorded values where the
/// sensor measured green (half the pixels) and stays within the recorded range.
pub(crate) fn bayer_green<T>(pixels: &mut [T], width: usize, height: usize, green_parity: usize)
where
    T: Copy + Into<u32> + TryFrom<u32>,
{
    let src: Vec<T> = pixels.to_vec();
    for r in 0..height {
        let first = (r + green_parity + 1) % 2;
        for c in (first..width).step_by(2) {
            let mut sum = 0u32;
            let mut n = 0u32;
            let mut add = |rr: usize, cc: usize| {
                sum += src[rr * width + cc].into();
                n += 1;
            };
            if r > 0 {
                add(r - 1, c);
            }
            if r + 1 < height {
                add(r + 1, c);
            }
            if c > 0 {
                add(r, c - 1);
            }
            if c + 1 < width {
                add(r, c + 1);
            }
            // A 1 × 1 mosaic has no neighbours (n = 0): the value stays. The mean of values
            // of type T fits in T.
            if let Some(mean) = (sum + n / 2).checked_div(n)
                && let Ok(v) = T::try_from(mean)
            {
                pixels[r * width + c] = v;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Packs MSB-first, the inverse of the unpackers.
    fn pack(values: &[u16], bits: usize) -> Vec<u8> {
        let mut out = vec![0u8; (values.len() * bits).div_ceil(8)];
        for (i, &v) in values.iter().enumerate() {
            for k in 0..bits {
                if (v >> (bits - 1 - k)) & 1 == 1 {
                    let bit = i * bits + k;
                    out[bit / 8] |= 1 << (7 - bit % 8);
                }
            }
        }
        out
    }

    #[test]
    fn twelve_bit_round_trip_with_odd_tail() {
        let v: Vec<u16> = (0..7).map(|i| (i * 611 + 5) % 4096).collect();
        let mut d = vec![0; 7];
        unpack12(&pack(&v, 12), &mut d);
        assert_eq!(d, v);
        let mut d = [0u16; 2];
        unpack12(&[0xAB, 0xCD, 0xEF], &mut d);
        assert_eq!(d, [0xABC, 0xDEF]);
    }

    #[test]
    fn ten_bit_round_trip_with_tail() {
        let v: Vec<u16> = (0..11).map(|i| (i * 97 + 1023) % 1024).collect();
        let mut d = vec![0; 11];
        unpack10(&pack(&v, 10), &mut d);
        assert_eq!(d, v);
    }

    #[test]
    fn flip_rows_reverses() {
        let mut p = [1, 2, 3, 4, 5, 6];
        flip_rows(&mut p, 2);
        assert_eq!(p, [5, 6, 3, 4, 1, 2]);
    }

    #[test]
    fn bayer_green_keeps_green_and_averages_the_rest() {
        // 3 × 3, green where (r + c) even; red/blue sites hold 1000.
        let mut p: Vec<u16> = vec![10, 1000, 30, 1000, 50, 1000, 70, 1000, 90];
        bayer_green(&mut p, 3, 3, 0);
        assert_eq!(p, vec![10, 30, 30, 43, 50, 57, 70, 70, 90]);
    }
}
