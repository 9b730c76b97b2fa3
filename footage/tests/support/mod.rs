//! Small writers of camera files, per the same published layouts the readers follow (see the
//! `photron` and `cine` module docs), so the tests can round-trip known pixels. Shared by the
//! tests and the benchmarks (`#[path]`).
#![allow(dead_code)]

use std::path::{Path, PathBuf};

/// A deterministic test picture: frame `i`, values in `0..=max`, different per pixel and per
/// frame, hitting 0 and `max`.
pub fn pattern(width: u32, height: u32, i: u32, max: u16) -> Vec<u16> {
    let n = width as usize * height as usize;
    (0..n)
        .map(|p| {
            let v = (p as u64 * 7919 + u64::from(i) * 104_729) % (u64::from(max) + 1);
            if p == 0 {
                0
            } else if p == n - 1 {
                max
            } else {
                v as u16
            }
        })
        .collect()
}

/// Packs samples most significant bit first, `bits` each.
pub fn pack_msb(values: &[u16], bits: usize) -> Vec<u8> {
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

/// Photron header flavour.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CihStyle {
    Text,
    Xml,
}

/// What goes into a Photron header.
#[derive(Debug, Clone)]
pub struct MrawSpec {
    pub width: u32,
    pub height: u32,
    /// `Color Bit`: 8, 12 or 16.
    pub color_bit: u32,
    pub effective_bits: u32,
    pub effective_high: bool,
    pub start_frame: i64,
    pub rate: u32,
    pub shutter_denominator: u32,
    pub style: CihStyle,
}

impl MrawSpec {
    pub fn new(width: u32, height: u32, color_bit: u32, style: CihStyle) -> Self {
        MrawSpec {
            width,
            height,
            color_bit,
            effective_bits: color_bit.min(12),
            effective_high: false,
            start_frame: -25,
            rate: 20_000,
            shutter_denominator: 40_000,
            style,
        }
    }

    /// The header's bytes declaring `frames` frames.
    pub fn header(&self, frames: u64) -> Vec<u8> {
        let side = if self.effective_high {
            "Higher"
        } else {
            "Lower"
        };
        match self.style {
            CihStyle::Text => format!(
                "#Camera Information Header\nDate : 2024/1/2\nTime : 10:11\n\
                 Record Rate(fps) : {}\nShutter Speed(s) : 1/{}\nTotal Frame : {frames}\n\
                 Start Frame : {}\nImage Width : {}\nImage Height : {}\nColor Type : Mono\n\
                 Color Bit : {}\nFile Format : MRaw\nEffectiveBit Depth : {}\n\
                 EffectiveBit Side : {side}\nPartition Number: 1\n\n",
                self.rate,
                self.shutter_denominator,
                self.start_frame,
                self.width,
                self.height,
                self.color_bit,
                self.effective_bits
            )
            .into_bytes(),
            CihStyle::Xml => {
                // A binary preamble as in real .cihx files, then the XML.
                let mut b =
                    b"!!! This file can not be edited. !!!\0\0CIHX\0\x3c\0\0\0\x10\x29".to_vec();
                b.extend_from_slice(
                    format!(
                        "<?xml version='1.0' encoding='UTF-8'?>\n<cih>\n<imageFileInfo>\
                         <fileFormat>Mraw</fileFormat></imageFileInfo>\n<imageDataInfo>\
                         <resolution><width>{}</width><height>{}</height></resolution>\
                         <colorInfo><type>Mono</type><bit>{}</bit></colorInfo>\
                         <effectiveBit><depth>{}</depth><side>{side}</side></effectiveBit>\
                         </imageDataInfo>\n<frameInfo><totalFrame>{frames}</totalFrame>\
                         <startFrame>{}</startFrame></frameInfo>\n<recordInfo>\
                         <recordRate>{}</recordRate><shutterSpeed>{}</shutterSpeed>\
                         </recordInfo>\n</cih>\n",
                        self.width,
                        self.height,
                        self.color_bit,
                        self.effective_bits,
                        self.start_frame,
                        self.rate,
                        self.shutter_denominator
                    )
                    .as_bytes(),
                );
                b.extend_from_slice(&[0; 16]);
                b
            }
        }
    }

    /// The `.mraw` bytes of these frames (values already within the effective bits; shifted
    /// up for the `Higher` side).
    pub fn mraw(&self, frames: &[Vec<u16>]) -> Vec<u8> {
        let mut out = Vec::new();
        for f in frames {
            match self.color_bit {
                8 => out.extend(f.iter().map(|&v| v as u8)),
                12 => out.extend(pack_msb(f, 12)),
                _ => {
                    let shift = if self.effective_high {
                        16 - self.effective_bits
                    } else {
                        0
                    };
                    for &v in f {
                        out.extend_from_slice(&(v << shift).to_le_bytes());
                    }
                }
            }
        }
        out
    }

    /// Writes `NAME.cih`/`NAME.cihx` and `NAME.mraw` in `dir`; returns the header's path.
    pub fn write(&self, dir: &Path, name: &str, frames: &[Vec<u16>]) -> PathBuf {
        let ext = match self.style {
            CihStyle::Text => "cih",
            CihStyle::Xml => "cihx",
        };
        let header = dir.join(format!("{name}.{ext}"));
        std::fs::write(&header, self.header(frames.len() as u64)).unwrap();
        std::fs::write(dir.join(format!("{name}.mraw")), self.mraw(frames)).unwrap();
        header
    }
}

/// How a `.cine`'s images are stored.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CineLayout {
    Mono8,
    Mono16,
    Packed10,
    Packed12,
    Bgr8,
    Bgr16,
}

/// What goes into a `.cine`.
#[derive(Debug, Clone)]
pub struct CineSpec {
    pub width: u32,
    pub height: u32,
    pub layout: CineLayout,
    /// CINEFILEHEADER.Compression (0 grey/colour, 1 JPEG, 2 raw Bayer).
    pub compression: u16,
    pub cfa: u32,
    pub real_bpp: u32,
    pub first_image: i32,
    pub frame_rate: u32,
    /// SETUP.dFrameRate, written only if the SETUP is long enough.
    pub d_frame_rate: f64,
    pub shutter_ns: u32,
    pub trigger_seconds: u32,
    pub trigger_fractions: u32,
    /// Rows stored bottom-up (written with the `bFlipV` that says so for the layout).
    pub bottom_up: bool,
    /// SETUP.Length (13484 in current files; shorter in old ones).
    pub setup_length: u16,
    /// Bytes of annotation before each image's `ImageSize` (AnnotationSize − 8).
    pub annotation_extra: u32,
}

impl CineSpec {
    pub fn new(width: u32, height: u32, layout: CineLayout) -> Self {
        CineSpec {
            width,
            height,
            layout,
            compression: 0,
            cfa: 0,
            real_bpp: match layout {
                CineLayout::Mono8 | CineLayout::Bgr8 => 8,
                CineLayout::Packed10 => 10,
                _ => 12,
            },
            first_image: -100,
            frame_rate: 3000,
            d_frame_rate: 2999.5,
            shutter_ns: 125_000,
            trigger_seconds: 1_700_000_000,
            trigger_fractions: 1 << 31,
            bottom_up: true,
            setup_length: 13484,
            annotation_extra: 4,
        }
    }

    fn bits_and_compression(&self) -> (u16, u32) {
        match self.layout {
            CineLayout::Mono8 => (8, 0),
            CineLayout::Mono16 => (16, 0),
            CineLayout::Packed10 => (16, 256),
            CineLayout::Packed12 => (16, 1024),
            CineLayout::Bgr8 => (24, 0),
            CineLayout::Bgr16 => (48, 0),
        }
    }

    /// One image's pixel bytes from a top-down grey picture (for colour: B = v / 2,
    /// G = v, R = max − v).
    pub fn image_bytes(&self, top_down: &[u16]) -> Vec<u8> {
        let w = self.width as usize;
        let mut rows: Vec<&[u16]> = top_down.chunks(w).collect();
        if self.bottom_up {
            rows.reverse();
        }
        let v: Vec<u16> = rows.concat();
        match self.layout {
            CineLayout::Mono8 => v.iter().map(|&x| x as u8).collect(),
            CineLayout::Mono16 => v.iter().flat_map(|x| x.to_le_bytes()).collect(),
            CineLayout::Packed10 => pack_msb(&v, 10),
            CineLayout::Packed12 => pack_msb(&v, 12),
            CineLayout::Bgr8 => v
                .iter()
                .flat_map(|&x| [(x / 2) as u8, x as u8, (255 - x) as u8])
                .collect(),
            CineLayout::Bgr16 => v
                .iter()
                .flat_map(|&x| {
                    let mut p = [0u8; 6];
                    p[0..2].copy_from_slice(&(x / 2).to_le_bytes());
                    p[2..4].copy_from_slice(&x.to_le_bytes());
                    p[4..6].copy_from_slice(&(4095u16.saturating_sub(x)).to_le_bytes());
                    p
                })
                .collect(),
        }
    }

    /// The whole file, `frames` top-down.
    pub fn file(&self, frames: &[Vec<u16>]) -> Vec<u8> {
        let n = frames.len();
        let setup_len = usize::from(self.setup_length);
        let off_bitmap = 44usize;
        let off_setup = off_bitmap + 40;
        let off_offsets = off_setup + setup_len;
        let mut f = vec![0u8; off_offsets + 8 * n];
        // CINEFILEHEADER
        f[0..2].copy_from_slice(b"CI");
        f[2..4].copy_from_slice(&44u16.to_le_bytes());
        f[4..6].copy_from_slice(&self.compression.to_le_bytes());
        f[6..8].copy_from_slice(&1u16.to_le_bytes());
        f[8..12].copy_from_slice(&self.first_image.to_le_bytes());
        f[12..16].copy_from_slice(&(n as u32).to_le_bytes());
        f[16..20].copy_from_slice(&self.first_image.to_le_bytes());
        f[20..24].copy_from_slice(&(n as u32).to_le_bytes());
        f[24..28].copy_from_slice(&(off_bitmap as u32).to_le_bytes());
        f[28..32].copy_from_slice(&(off_setup as u32).to_le_bytes());
        f[32..36].copy_from_slice(&(off_offsets as u32).to_le_bytes());
        f[36..40].copy_from_slice(&self.trigger_fractions.to_le_bytes());
        f[40..44].copy_from_slice(&self.trigger_seconds.to_le_bytes());
        // BITMAPINFOHEADER
        let (bits, bi_compression) = self.bits_and_compression();
        let image_size = self.image_bytes(&frames[0]).len() as u32;
        let b = &mut f[off_bitmap..off_bitmap + 40];
        b[0..4].copy_from_slice(&40u32.to_le_bytes());
        b[4..8].copy_from_slice(&(self.width as i32).to_le_bytes());
        b[8..12].copy_from_slice(&(self.height as i32).to_le_bytes());
        b[12..14].copy_from_slice(&1u16.to_le_bytes());
        b[14..16].copy_from_slice(&bits.to_le_bytes());
        b[16..20].copy_from_slice(&bi_compression.to_le_bytes());
        b[20..24].copy_from_slice(&image_size.to_le_bytes());
        // SETUP (fields past its Length are not written)
        let s = &mut f[off_setup..off_setup + setup_len];
        let mut put = |at: usize, bytes: &[u8]| {
            if at + bytes.len() <= s.len() {
                s[at..at + bytes.len()].copy_from_slice(bytes);
            }
        };
        put(0, &(self.frame_rate.min(65535) as u16).to_le_bytes());
        put(140, b"ST");
        put(142, &self.setup_length.to_le_bytes());
        put(768, &self.frame_rate.to_le_bytes());
        put(772, &(self.shutter_ns / 1000).to_le_bytes());
        // Plain images are bottom-up and packed ones top-down unless bFlipV says otherwise.
        let packed = matches!(self.layout, CineLayout::Packed10 | CineLayout::Packed12);
        put(760, &u32::from(packed == self.bottom_up).to_le_bytes());
        put(808, &self.cfa.to_le_bytes());
        put(896, &self.real_bpp.to_le_bytes());
        put(1568, &self.shutter_ns.to_le_bytes());
        put(13472, &self.d_frame_rate.to_le_bytes());
        // Images
        for (i, frame) in frames.iter().enumerate() {
            let at = f.len() as u64;
            f[off_offsets + 8 * i..off_offsets + 8 * i + 8].copy_from_slice(&at.to_le_bytes());
            let annotation = 8 + self.annotation_extra;
            f.extend_from_slice(&annotation.to_le_bytes());
            f.extend(std::iter::repeat_n(0xA5u8, self.annotation_extra as usize));
            let px = self.image_bytes(frame);
            f.extend_from_slice(&(px.len() as u32).to_le_bytes());
            f.extend_from_slice(&px);
        }
        f
    }
}

/// A multi-page grey TIFF of these frames, 8-bit if `bits` is 8, else 16-bit.
pub fn tiff_stack(width: u32, height: u32, bits: u8, frames: &[Vec<u16>]) -> Vec<u8> {
    use tiff::encoder::{TiffEncoder, colortype};
    let mut out = std::io::Cursor::new(Vec::new());
    {
        let mut enc = TiffEncoder::new(&mut out).unwrap();
        for f in frames {
            if bits == 8 {
                let v: Vec<u8> = f.iter().map(|&x| x as u8).collect();
                enc.write_image::<colortype::Gray8>(width, height, &v)
                    .unwrap();
            } else {
                enc.write_image::<colortype::Gray16>(width, height, f)
                    .unwrap();
            }
        }
    }
    out.into_inner()
}
