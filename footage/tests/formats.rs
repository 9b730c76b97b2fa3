//! Every format round-trips known pixels through files written per its published layout, the
//! real Photron recording matches its reference reader's sums, and every kind of bad file is
//! a typed error, never a panic.

mod support;

use std::io::Cursor;
use std::path::PathBuf;

use nodus_footage::cine::Cine;
use nodus_footage::photron::Mraw;
use nodus_footage::tiff_stack::TiffStack;
use nodus_footage::{FootageError, Format, Frame, FrameSource, Grey, Samples, TriggerTime};
use support::{CihStyle, CineLayout, CineSpec, MrawSpec, pattern};

fn values(f: &Frame) -> Vec<u16> {
    match &f.samples {
        Samples::U8(s) => s.iter().map(|&v| u16::from(v)).collect(),
        Samples::U16(s) => s.clone(),
    }
}

/// Reads every frame in a scrambled order and checks each against what was written.
fn check_all(src: &mut dyn FrameSource, frames: &[Vec<u16>]) {
    let n = frames.len();
    assert_eq!(src.description().frames, n as u64);
    for k in 0..n {
        let i = (k * 7 + 3) % n;
        let f = src.read_frame(i as u64).unwrap();
        assert_eq!(values(&f), frames[i], "frame {i}");
    }
}

/// The error of opening `path` (the readers are not `Debug`, so no `unwrap_err`).
fn open_err(path: &std::path::Path) -> FootageError {
    match nodus_footage::open(path) {
        Err(e) => e,
        Ok(_) => panic!("{} opened", path.display()),
    }
}

mod photron {
    use super::*;

    /// The directory of the real recording (`../shared/data/photron` beside the checkout).
    fn real_dir() -> Option<PathBuf> {
        let dir = std::env::var_os("NODUS_PHOTRON_DATA")
            .map(PathBuf::from)
            .unwrap_or_else(|| {
                PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../shared/data/photron")
            });
        dir.join("beam.cihx").exists().then_some(dir)
    }

    /// The real SA-Z recording (16-bit container, 12 effective bits) gives, frame by frame,
    /// the sums pyMRAW 0.33 gives (its README), and 0 and 4095 as extremes.
    #[test]
    fn real_recording_matches_reference_sums() {
        let Some(dir) = real_dir() else {
            eprintln!(
                "SKIPPED real_recording_matches_reference_sums: no ../shared/data/photron/beam.cihx"
            );
            return;
        };
        let mut m = Mraw::open(&dir.join("beam.cihx")).unwrap();
        let d = m.description().clone();
        assert_eq!(d.format, Format::PhotronMraw);
        assert_eq!(
            (d.frames, d.width, d.height, d.bit_depth),
            (4, 1024, 80, 12)
        );
        assert_eq!((d.frame_rate_hz, d.first_frame), (Some(50_000.0), 0));
        assert_eq!(d.exposure_s, Some(5e-6));
        let sums = [62_998_095, 62_707_115, 63_193_821, 63_477_990];
        let (mut lo, mut hi) = (u16::MAX, 0);
        for (i, want) in sums.iter().enumerate().rev() {
            let f = m.read_frame(i as u64).unwrap();
            assert_eq!(f.sum(), *want, "frame {i}");
            let v = values(&f);
            lo = lo.min(*v.iter().min().unwrap());
            hi = hi.max(*v.iter().max().unwrap());
        }
        assert_eq!((lo, hi), (0, 4095));
    }

    #[test]
    fn eight_bit_cih_round_trip() {
        let dir = tempfile::tempdir().unwrap();
        let spec = MrawSpec::new(33, 7, 8, CihStyle::Text);
        let frames: Vec<_> = (0..5).map(|i| pattern(33, 7, i, 255)).collect();
        let path = spec.write(dir.path(), "a", &frames);
        let mut m = nodus_footage::open(&path).unwrap();
        let d = m.description().clone();
        assert_eq!(
            (d.width, d.height, d.bit_depth, d.first_frame),
            (33, 7, 8, -25)
        );
        assert_eq!(d.frame_rate_hz, Some(20_000.0));
        assert_eq!(d.exposure_s, Some(1.0 / 40_000.0));
        assert!(matches!(m.read_frame(0).unwrap().samples, Samples::U8(_)));
        check_all(m.as_mut(), &frames);
    }

    /// 12-bit packed, two pixels in three bytes, frames back to back.
    #[test]
    fn twelve_bit_packed_cihx_round_trip() {
        let dir = tempfile::tempdir().unwrap();
        let spec = MrawSpec::new(10, 4, 12, CihStyle::Xml);
        let frames: Vec<_> = (0..6).map(|i| pattern(10, 4, i, 4095)).collect();
        let path = spec.write(dir.path(), "b", &frames);
        let mut m = nodus_footage::open(&path).unwrap();
        assert_eq!(m.description().bit_depth, 12);
        assert_eq!(m.description().exposure_s, Some(1.0 / 40_000.0));
        check_all(m.as_mut(), &frames);
    }

    #[test]
    fn sixteen_bit_text_and_xml_round_trip() {
        for style in [CihStyle::Text, CihStyle::Xml] {
            let spec = MrawSpec::new(9, 5, 16, style);
            let frames: Vec<_> = (0..3).map(|i| pattern(9, 5, i, 4095)).collect();
            let mut m = Mraw::new(&spec.header(3), Cursor::new(spec.mraw(&frames))).unwrap();
            assert_eq!(m.description().bit_depth, 12);
            check_all(&mut m, &frames);
        }
    }

    /// On the `Higher` side the 12 bits sit at the top of the u16: 4095 still reads 4095.
    #[test]
    fn effective_bits_on_the_higher_side_are_shifted_down() {
        let mut spec = MrawSpec::new(4, 4, 16, CihStyle::Text);
        spec.effective_high = true;
        let frames = vec![pattern(4, 4, 0, 4095)];
        let mut m = Mraw::new(&spec.header(1), Cursor::new(spec.mraw(&frames))).unwrap();
        assert_eq!(m.read_frame(0).unwrap().get(3, 3), 4095);
        check_all(&mut m, &frames);
    }
}

mod cine {
    use super::*;

    fn round_trip(spec: &CineSpec, max: u16) -> Cine<Cursor<Vec<u8>>> {
        let frames: Vec<_> = (0..4)
            .map(|i| pattern(spec.width, spec.height, i, max))
            .collect();
        let mut c = Cine::new(Cursor::new(spec.file(&frames))).unwrap();
        check_all(&mut c, &frames);
        c
    }

    #[test]
    fn mono_8_and_16_bit() {
        let c = round_trip(&CineSpec::new(12, 5, CineLayout::Mono8), 255);
        assert_eq!(c.description().bit_depth, 8);
        let c = round_trip(&CineSpec::new(12, 5, CineLayout::Mono16), 4095);
        assert_eq!(c.description().bit_depth, 12);
        let mut spec = CineSpec::new(12, 5, CineLayout::Mono16);
        spec.real_bpp = 16;
        assert_eq!(round_trip(&spec, 65535).description().bit_depth, 16);
    }

    /// P10 and P12L, pixel counts that are not whole byte groups (7 × 3 = 21 px).
    #[test]
    fn packed_10_and_12_bit() {
        let c = round_trip(&CineSpec::new(7, 3, CineLayout::Packed10), 1023);
        assert_eq!(c.description().bit_depth, 10);
        let c = round_trip(&CineSpec::new(7, 3, CineLayout::Packed12), 4095);
        assert_eq!(c.description().bit_depth, 12);
    }

    /// Header facts: first image number, rate (dFrameRate, else FrameRate), exposure
    /// (ShutterNs, else Shutter µs), trigger time.
    #[test]
    fn header_fields() {
        let c = round_trip(&CineSpec::new(6, 4, CineLayout::Mono16), 4095);
        let d = c.description();
        assert_eq!(d.format, Format::PhantomCine);
        assert_eq!((d.first_frame, d.frame_rate_hz), (-100, Some(2999.5)));
        assert_eq!(d.exposure_s, Some(125e-6));
        assert_eq!(
            d.trigger_time,
            Some(TriggerTime {
                unix_seconds: 1_700_000_000,
                nanos: 500_000_000
            })
        );
        // An old, short SETUP: no dFrameRate, no ShutterNs.
        let mut spec = CineSpec::new(6, 4, CineLayout::Mono8);
        spec.setup_length = 1024;
        let c = round_trip(&spec, 255);
        assert_eq!(c.description().frame_rate_hz, Some(3000.0));
        assert_eq!(c.description().exposure_s, Some(125e-6));
    }

    /// The stored row order (as FFmpeg's cinedec.c reads it): with `bFlipV` 0, a plain image's
    /// first stored row is the bottom one, a packed image's the top one.
    #[test]
    fn stored_row_order() {
        let top_down = vec![1u16, 2, 3, 4];
        let spec = CineSpec::new(2, 2, CineLayout::Mono8);
        let file = spec.file(std::slice::from_ref(&top_down));
        assert_eq!(&file[file.len() - 4..], &[3, 4, 1, 2]);
        assert_eq!(file[84 + 760], 0, "bFlipV");
        let mut c = Cine::new(Cursor::new(file)).unwrap();
        assert_eq!(values(&c.read_frame(0).unwrap()), top_down);

        let mut spec = CineSpec::new(2, 2, CineLayout::Packed12);
        spec.bottom_up = false;
        let file = spec.file(std::slice::from_ref(&top_down));
        assert_eq!(
            &file[file.len() - 6..],
            &[0x00, 0x10, 0x02, 0x00, 0x30, 0x04]
        );
        assert_eq!(file[84 + 760], 0, "bFlipV");
        let mut c = Cine::new(Cursor::new(file)).unwrap();
        assert_eq!(values(&c.read_frame(0).unwrap()), top_down);
    }

    #[test]
    fn top_down_files() {
        let mut spec = CineSpec::new(5, 4, CineLayout::Packed12);
        spec.bottom_up = false;
        spec.annotation_extra = 0;
        round_trip(&spec, 4095);
    }

    /// Raw Bayer: green sites keep their value, red and blue ones get the mean of their green
    /// neighbours; CFA 3 (gb/rg) has green where row + column is even, 4 (rg/gb) where odd.
    #[test]
    fn raw_bayer_gives_the_green_channel() {
        for (cfa, parity) in [(3u32, 0usize), (4, 1)] {
            let (w, h) = (6u32, 4u32);
            let mosaic: Vec<u16> = (0..w * h)
                .map(|p| {
                    let (r, c) = ((p / w) as usize, (p % w) as usize);
                    if (r + c) % 2 == parity {
                        100 + p as u16
                    } else {
                        4000
                    }
                })
                .collect();
            let mut spec = CineSpec::new(w, h, CineLayout::Mono16);
            spec.compression = 2;
            spec.cfa = cfa;
            let mut c = Cine::new(Cursor::new(spec.file(std::slice::from_ref(&mosaic)))).unwrap();
            assert_eq!(c.description().grey, Grey::BayerGreen);
            let f = c.read_frame(0).unwrap();
            for r in 0..h {
                for col in 0..w {
                    let p = (r * w + col) as usize;
                    let got = f.get(col, r);
                    if (r as usize + col as usize) % 2 == parity {
                        assert_eq!(got, mosaic[p]);
                    } else {
                        assert!(
                            (100..100 + (w * h) as u16).contains(&got),
                            "{r},{col}: {got}"
                        );
                    }
                }
            }
            // (1, 1) is red or blue for CFA 4: the mean of its four green neighbours.
            if parity == 1 {
                let n = [(0, 1), (2, 1), (1, 0), (1, 2)]
                    .map(|(r, c): (u32, u32)| u32::from(mosaic[(r * w + c) as usize]));
                assert_eq!(u32::from(f.get(1, 1)), (n.iter().sum::<u32>() + 2) / 4);
            }
        }
    }

    #[test]
    fn interpolated_colour_gives_green() {
        let c = round_trip(&CineSpec::new(5, 3, CineLayout::Bgr8), 255);
        assert_eq!(c.description().grey, Grey::RgbGreen);
        assert_eq!(c.description().bit_depth, 8);
        let c = round_trip(&CineSpec::new(5, 3, CineLayout::Bgr16), 4095);
        assert_eq!(c.description().bit_depth, 12);
    }

    #[test]
    fn opened_by_path() {
        let dir = tempfile::tempdir().unwrap();
        let spec = CineSpec::new(8, 2, CineLayout::Packed12);
        let frames: Vec<_> = (0..3).map(|i| pattern(8, 2, i, 4095)).collect();
        let path = dir.path().join("x.cine");
        std::fs::write(&path, spec.file(&frames)).unwrap();
        let mut c = nodus_footage::open(&path).unwrap();
        check_all(c.as_mut(), &frames);
    }
}

mod tiff {
    use super::*;

    #[test]
    fn stacks_of_8_and_16_bit_pages() {
        for (bits, max) in [(8u8, 255u16), (16, 65535)] {
            let frames: Vec<_> = (0..5).map(|i| pattern(13, 6, i, max)).collect();
            let bytes = support::tiff_stack(13, 6, bits, &frames);
            let mut t = TiffStack::new(Cursor::new(bytes)).unwrap();
            let d = t.description().clone();
            assert_eq!(
                (d.format, d.bit_depth, d.width, d.height),
                (Format::TiffStack, bits, 13, 6)
            );
            assert_eq!((d.frame_rate_hz, d.first_frame), (None, 0));
            check_all(&mut t, &frames);
        }
    }
}

mod bad_files {
    use super::*;

    fn cine_frames() -> (CineSpec, Vec<Vec<u16>>) {
        let spec = CineSpec::new(8, 4, CineLayout::Packed12);
        let frames = (0..5).map(|i| pattern(8, 4, i, 4095)).collect();
        (spec, frames)
    }

    fn cine_err(bytes: Vec<u8>) -> FootageError {
        Cine::new(Cursor::new(bytes)).unwrap_err()
    }

    fn mraw_err(header: &[u8], mraw: Vec<u8>) -> FootageError {
        Mraw::new(header, Cursor::new(mraw)).unwrap_err()
    }

    /// A cine cut inside its fourth image: three are complete, and the error says so.
    #[test]
    fn truncated_cine_counts_readable_frames() {
        let (spec, frames) = cine_frames();
        let mut bytes = spec.file(&frames);
        let per_image = 8 + 4 + 8 * 4 * 12 / 8;
        bytes.truncate(bytes.len() - per_image - 10);
        let e = cine_err(bytes);
        assert!(
            matches!(
                e,
                FootageError::Truncated {
                    declared: 5,
                    readable: 3,
                    ..
                }
            ),
            "{e}"
        );
        assert!(e.to_string().contains("only the first 3"), "{e}");
    }

    /// Cutting a small cine at every length is always an error, never a panic.
    #[test]
    fn cine_cut_anywhere_is_an_error() {
        let (spec, frames) = cine_frames();
        let bytes = spec.file(&frames);
        for len in 0..bytes.len() {
            assert!(
                Cine::new(Cursor::new(bytes[..len].to_vec())).is_err(),
                "{len}"
            );
        }
    }

    #[test]
    fn cine_corrupt_headers() {
        let (spec, frames) = cine_frames();
        let good = spec.file(&frames);
        let mut b = good.clone();
        b[0..2].copy_from_slice(b"XX");
        assert!(matches!(cine_err(b), FootageError::WrongMagic { .. }));
        let mut b = good.clone();
        b[84 + 140..84 + 142].copy_from_slice(b"??");
        assert!(matches!(cine_err(b), FootageError::CorruptHeader { .. }));
        // BITMAPINFOHEADER offset past the end.
        let mut b = good.clone();
        b[24..28].copy_from_slice(&u32::MAX.to_le_bytes());
        let e = cine_err(b);
        assert!(e.to_string().contains("BITMAPINFOHEADER"), "{e}");
    }

    /// A frame count the file cannot hold: its offsets table alone runs past the end. The
    /// error comes before any table of that size is allocated.
    #[test]
    fn cine_impossible_frame_count() {
        let (spec, frames) = cine_frames();
        let mut b = spec.file(&frames);
        b[20..24].copy_from_slice(&u32::MAX.to_le_bytes());
        let e = cine_err(b);
        assert!(
            matches!(
                e,
                FootageError::ImpossibleFrameCount {
                    declared: 4_294_967_295,
                    ..
                }
            ),
            "{e}"
        );
    }

    #[test]
    fn cine_absurd_dimensions() {
        let (spec, frames) = cine_frames();
        for (w, h) in [(0i32, 4i32), (1 << 20, 4), (30_000, 30_000), (-5, 4)] {
            let mut b = spec.file(&frames);
            b[48..52].copy_from_slice(&w.to_le_bytes());
            b[52..56].copy_from_slice(&h.to_le_bytes());
            let e = cine_err(b);
            assert!(
                matches!(
                    e,
                    FootageError::AbsurdDimensions { .. } | FootageError::CorruptHeader { .. }
                ),
                "{w}×{h}: {e}"
            );
        }
    }

    #[test]
    fn cine_unsupported_encodings() {
        let (mut spec, frames) = cine_frames();
        spec.compression = 1;
        assert!(matches!(
            cine_err(spec.file(&frames)),
            FootageError::UnsupportedEncoding { .. }
        ));
        let mut spec = CineSpec::new(4, 2, CineLayout::Mono16);
        let frames = vec![pattern(4, 2, 0, 4095)];
        let mut b = spec.file(&frames);
        b[44 + 14..44 + 16].copy_from_slice(&32u16.to_le_bytes());
        let e = cine_err(b);
        assert!(matches!(e, FootageError::UnsupportedBitDepth { .. }), "{e}");
        spec.compression = 2;
        spec.cfa = 9;
        assert!(matches!(
            cine_err(spec.file(&frames)),
            FootageError::UnsupportedEncoding { .. }
        ));
    }

    /// An image whose annotation size is corrupt fails alone, as that frame's error.
    #[test]
    fn cine_corrupt_frame_annotation() {
        let (spec, frames) = cine_frames();
        let mut b = spec.file(&frames);
        let table = 84 + 13484;
        let off = u64::from_le_bytes(b[table + 16..table + 24].try_into().unwrap()) as usize;
        b[off..off + 4].copy_from_slice(&u32::MAX.to_le_bytes());
        let mut c = Cine::new(Cursor::new(b)).unwrap();
        assert!(c.read_frame(1).is_ok());
        let e = c.read_frame(2).unwrap_err();
        assert!(
            matches!(e, FootageError::CorruptFrame { index: 2, .. }),
            "{e}"
        );
        let e = c.read_frame(5).unwrap_err();
        assert!(
            matches!(
                e,
                FootageError::FrameOutOfRange {
                    index: 5,
                    frames: 5
                }
            ),
            "{e}"
        );
    }

    /// An `.mraw` short of its header's frame count: the complete frames are counted.
    #[test]
    fn truncated_mraw_counts_readable_frames() {
        let spec = MrawSpec::new(10, 4, 12, CihStyle::Text);
        let frames: Vec<_> = (0..6).map(|i| pattern(10, 4, i, 4095)).collect();
        let mut mraw = spec.mraw(&frames);
        mraw.truncate(mraw.len() - 61);
        let e = mraw_err(&spec.header(6), mraw);
        assert!(
            matches!(
                e,
                FootageError::Truncated {
                    declared: 6,
                    readable: 4,
                    ..
                }
            ),
            "{e}"
        );
        // A header claiming billions of frames of a small file: refused, nothing allocated.
        let e = mraw_err(&spec.header(u64::from(u32::MAX)), spec.mraw(&frames));
        assert!(
            matches!(e, FootageError::Truncated { readable: 6, .. }),
            "{e}"
        );
    }

    #[test]
    fn photron_header_problems() {
        let spec = MrawSpec::new(4, 2, 16, CihStyle::Text);
        let frames = vec![pattern(4, 2, 0, 4095)];
        let mraw = spec.mraw(&frames);
        let header = String::from_utf8(spec.header(1)).unwrap();
        let cases = [
            (header.replace("Image Width : 4\n", ""), "Image Width"),
            (
                header.replace("Total Frame : 1", "Total Frame : many"),
                "Total Frame",
            ),
            (
                header.replace("Color Bit : 16", "Color Bit : 10"),
                "Color Bit 10",
            ),
            (
                header.replace("Color Type : Mono", "Color Type : Color"),
                "Color",
            ),
            (
                header.replace("File Format : MRaw", "File Format : TIFF"),
                "TIFF",
            ),
            (
                header.replace("Image Width : 4", "Image Width : 100000"),
                "absurd",
            ),
            (
                header.replace("Image Height : 2", "Image Height : 0"),
                "absurd",
            ),
            (
                header
                    .replace("Color Bit : 16", "Color Bit : 12")
                    .replace("Image Width : 4", "Image Width : 3")
                    .replace("Image Height : 2", "Image Height : 1"),
                "odd pixel count",
            ),
        ];
        for (text, says) in cases {
            let e = mraw_err(text.as_bytes(), mraw.clone());
            assert!(e.to_string().contains(says), "{says}: {e}");
        }
        let e = mraw_err(&[0xff, 0xfe, 0x00, 0x01], mraw.clone());
        assert!(matches!(e, FootageError::CorruptHeader { .. }), "{e}");
        let xml = MrawSpec::new(4, 2, 16, CihStyle::Xml).header(1);
        let cut = &xml[..xml.len() - 30];
        let e = mraw_err(cut, mraw);
        assert!(e.to_string().contains("</cih>"), "{e}");
    }

    #[test]
    fn missing_mraw_names_it() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("lonely.cih");
        std::fs::write(&path, MrawSpec::new(4, 2, 8, CihStyle::Text).header(1)).unwrap();
        let e = open_err(&path);
        assert!(
            matches!(&e, FootageError::Open { path, .. } if path.ends_with("lonely.mraw")),
            "{e}"
        );
    }

    #[test]
    fn tiff_problems() {
        let e = TiffStack::new(Cursor::new(b"not a tiff at all".to_vec())).unwrap_err();
        assert!(matches!(e, FootageError::Tiff(_)), "{e}");
        // Pages of different sizes.
        let mut out = Cursor::new(Vec::new());
        {
            use ::tiff::encoder::{TiffEncoder, colortype};
            let mut enc = TiffEncoder::new(&mut out).unwrap();
            enc.write_image::<colortype::Gray8>(4, 4, &[0; 16]).unwrap();
            enc.write_image::<colortype::Gray8>(5, 4, &[0; 20]).unwrap();
        }
        let e = TiffStack::new(Cursor::new(out.into_inner())).unwrap_err();
        assert!(matches!(e, FootageError::CorruptHeader { .. }), "{e}");
        let mut out = Cursor::new(Vec::new());
        {
            use ::tiff::encoder::{TiffEncoder, colortype};
            let mut enc = TiffEncoder::new(&mut out).unwrap();
            enc.write_image::<colortype::RGB8>(2, 2, &[0; 12]).unwrap();
        }
        let e = TiffStack::new(Cursor::new(out.into_inner())).unwrap_err();
        assert!(matches!(e, FootageError::UnsupportedEncoding { .. }), "{e}");
    }

    #[test]
    fn unknown_extension() {
        let e = open_err(std::path::Path::new("clip.xyz"));
        assert!(matches!(e, FootageError::UnknownFormat { .. }), "{e}");
        let e = open_err(std::path::Path::new("clip.mraw"));
        assert!(e.to_string().contains(".cih"), "{e}");
    }
}
