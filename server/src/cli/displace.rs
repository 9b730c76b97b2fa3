//! `nodus mesh displace`: the mesosurface of a template (paper Fig. 10E): its rest surface at
//! a tessellation level, displaced along the limit normal by a height map, with template UVs,
//! new normals and optionally a venation texture from a top-down image.
//!
//! ```text
//! nodus mesh displace --template fw.json --height procedural --level 4 fw.glb
//! nodus mesh displace --template fw.json --height h.png --scale-mm 1.5e-5 --offset-mm -0.5 \
//!     --venation top.png --mm-per-px 0.02 --origin-px 120,80 --sections fw.csv fw.obj
//! ```
//!
//! # Inputs
//! - `--height`: `procedural` (the Kesel-like profile of docs/method.md, "Mesosurface"), a
//!   grayscale PNG (`*.png`, 16-bit; h = offset + scale · value mm, `--scale-mm` is mm per
//!   unit of sample value) or corrugation profiles (`*.csv`, header `span,x_c,z_c`).
//! - `--venation`: a top-down image of the wing (any PNG; veins dark), placed in the wing
//!   plane by `--mm-per-px` and `--origin-px` (the pixel (col,row) of the template's x = y = 0;
//!   image x to the right = root → tip, down = leading → trailing).
//!
//! # Outputs
//! - `*.glb`: binary glTF with `TEXCOORD_0` and the texture embedded.
//! - `*.obj`: OBJ with `vt`/`vn`, plus `<stem>.mtl` and, with `--venation`, `<stem>.png`.
//! - `--sections FILE`: the corrugation sections at 30, 50 and 70 % span as CSV (heights
//!   dorsal-positive, also for a mirrored template).
//! - `--render FILE`: a 960 × 720 PNG of the displaced, textured template, Lambert-shaded and
//!   seen obliquely from above (the picture `GET /reconstructions/{id}/render.png` draws, from
//!   `nodus_recon::meso::render`).
//!
//! File I/O lives here; everything else is `nodus_recon::meso`.

use std::path::{Path, PathBuf};

use anyhow::{Context, bail};
use nodus_recon::export::UpAxis;
use nodus_recon::meso::{
    HeightMap, HeightMapDescription, HeightSource, ImageToWing, MesoGlbOptions, ProceduralProfile,
    RestUv, RidgeImage, VenationStyle, corrugation_sections, displace, mtl, obj_with_uv,
    sections_csv, textured_glb, venation_texture, vertex_heights,
};
use nodus_recon::template::Template;

/// Subcommands of `nodus mesh` beyond `subdivide` and `limit`.
#[derive(Debug, clap::Subcommand)]
pub enum Command {
    /// Displace a template's rest surface by a height map (corrugation), with UVs and an
    /// optional venation texture; writes OBJ (+ MTL, PNG) or GLB.
    Displace(Args),
}

/// Arguments of `nodus mesh displace` (see the module docs).
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Template JSON (docs/method.md, "File formats").
    #[arg(long)]
    pub template: PathBuf,
    /// `procedural`, a 16-bit grayscale PNG (needs --scale-mm) or a profiles CSV.
    #[arg(long)]
    pub height: String,
    /// PNG height maps: mm per unit of sample value.
    #[arg(long)]
    pub scale_mm: Option<f64>,
    /// PNG height maps: height (mm) of sample value 0.
    #[arg(long, default_value_t = 0.0)]
    pub offset_mm: f64,
    /// Top-down image of the wing for the venation texture.
    #[arg(long)]
    pub venation: Option<PathBuf>,
    /// Scale of the top-down image (mm per pixel).
    #[arg(long)]
    pub mm_per_px: Option<f64>,
    /// Pixel (col,row) of the template's origin in the top-down image.
    #[arg(long, value_delimiter = ',', num_args = 2, default_values_t = [0.0, 0.0])]
    pub origin_px: Vec<f64>,
    /// Ridge filter for the veins: `sato` or `frangi`.
    #[arg(long, default_value = "sato", value_parser = ["sato", "frangi"])]
    pub filter: String,
    /// Ridge-filter scales (px), comma-separated.
    #[arg(long, value_delimiter = ',', default_values_t = [1.0, 2.0, 3.0])]
    pub sigmas_px: Vec<f64>,
    /// Texture width × height in texels (along u, along v).
    #[arg(long, value_delimiter = ',', num_args = 2, default_values_t = [1024, 256])]
    pub texture_size: Vec<usize>,
    /// Tessellation level of the displaced mesh.
    #[arg(long, default_value_t = 3)]
    pub level: usize,
    /// Also write the 30/50/70 % span corrugation sections to this CSV.
    #[arg(long)]
    pub sections: Option<PathBuf>,
    /// Also write a shaded, textured picture of the displaced template to this PNG.
    #[arg(long)]
    pub render: Option<PathBuf>,
    /// Output `.obj` or `.glb`.
    pub output: PathBuf,
}

/// Runs a `nodus mesh` subcommand.
pub fn run(command: Command) -> anyhow::Result<()> {
    match command {
        Command::Displace(args) => run_displace(args),
    }
}

fn read(path: &Path) -> anyhow::Result<Vec<u8>> {
    std::fs::read(path).with_context(|| format!("reading {}", path.display()))
}

fn write(path: &Path, bytes: impl AsRef<[u8]>) -> anyhow::Result<()> {
    std::fs::write(path, bytes).with_context(|| format!("writing {}", path.display()))
}

fn run_displace(args: Args) -> anyhow::Result<()> {
    if args.level > 6 {
        bail!("--level {} is too deep (at most 6)", args.level);
    }
    let ext = args
        .output
        .extension()
        .and_then(|e| e.to_str())
        .map(str::to_ascii_lowercase);
    if !matches!(ext.as_deref(), Some("obj" | "glb")) {
        bail!(
            "the output must end in .obj or .glb: {}",
            args.output.display()
        );
    }
    let text = String::from_utf8(read(&args.template)?)
        .with_context(|| format!("{} is not UTF-8", args.template.display()))?;
    let template: Template = serde_json::from_str(&text)
        .with_context(|| format!("parsing template {}", args.template.display()))?;
    template
        .validate()
        .with_context(|| format!("invalid template {}", args.template.display()))?;

    let map = if args.height == "procedural" {
        HeightMap::Procedural(ProceduralProfile::default())
    } else {
        let path = Path::new(&args.height);
        let lower = args.height.to_ascii_lowercase();
        if lower.ends_with(".png") {
            let Some(scale) = args.scale_mm else {
                bail!(
                    "--height {}: a PNG height map needs --scale-mm",
                    args.height
                );
            };
            let desc = HeightMapDescription::new(HeightSource::Image {
                offset_mm: args.offset_mm,
                mm_per_unit: scale,
            });
            HeightMap::from_description(&desc, Some(&read(path)?))
                .with_context(|| format!("height map {}", path.display()))?
        } else if lower.ends_with(".csv") {
            let text = String::from_utf8(read(path)?)
                .with_context(|| format!("{} is not UTF-8", path.display()))?;
            HeightMap::Profiles(
                nodus_recon::meso::SpanProfiles::from_csv(&text)
                    .with_context(|| format!("profiles {}", path.display()))?,
            )
        } else {
            bail!(
                "--height must be `procedural`, a .png or a .csv, got {}",
                args.height
            );
        }
    };

    let (uv, tessellator) = RestUv::new(&template, args.level)?;
    // Dorsal normals on both sides: a mirrored (right-wing) template's +z is ventral.
    let rest = tessellator
        .evaluate(&template.vertices)
        .flipped_if(template.mirrored);
    let heights = vertex_heights(&uv, &map);
    let mesh = displace(&rest, &uv, &heights)?;

    let texture = match &args.venation {
        None => None,
        Some(path) => {
            let Some(mm_per_px) = args.mm_per_px else {
                bail!("--venation needs --mm-per-px");
            };
            let image = RidgeImage::from_png(&read(path)?)
                .with_context(|| format!("venation image {}", path.display()))?;
            let style = VenationStyle {
                filter: if args.filter == "frangi" {
                    nodus_recon::meso::RidgeFilter::Frangi
                } else {
                    nodus_recon::meso::RidgeFilter::Sato
                },
                sigmas_px: args.sigmas_px.clone(),
                ..VenationStyle::default()
            };
            let map = ImageToWing {
                mm_per_px,
                origin_px: [args.origin_px[0], args.origin_px[1]],
            };
            let size = [args.texture_size[0], args.texture_size[1]];
            Some(venation_texture(&image, &map, &uv.chord, size, &style)?.to_png())
        }
    };

    if let Some(path) = &args.sections {
        let mut sections = corrugation_sections(
            &mesh,
            &uv.chord,
            template.vertices.len(),
            &template.edge_tags,
            &[0.3, 0.5, 0.7],
        )?;
        // Heights dorsal-positive on both sides: a mirrored template's dorsal side is −z.
        for s in &mut sections {
            for p in &mut s.profile {
                p[1] *= template.dorsal_sign();
            }
        }
        write(path, sections_csv(&sections))?;
    }

    if let Some(path) = &args.render {
        use nodus_recon::meso::RgbaTexture;
        use nodus_recon::meso::render::{SceneMesh, View, render};
        let tex = match &texture {
            Some(png) => Some(RgbaTexture::from_png(png)?),
            None => None,
        };
        let scene = [SceneMesh {
            mesh: &mesh,
            texture: tex.as_ref(),
        }];
        write(
            path,
            render(&scene, &View::oblique([0.0, 0.0, 1.0], [960, 720])).to_png(),
        )?;
    }

    if ext.as_deref() == Some("glb") {
        let options = MesoGlbOptions {
            name: template.name.clone(),
            up: UpAxis::PlusZ,
            texture_png: texture,
        };
        write(&args.output, textured_glb(&mesh, &options))?;
    } else {
        let stem = args
            .output
            .file_stem()
            .and_then(|s| s.to_str())
            .unwrap_or("wing")
            .to_owned();
        let (mtl_name, png_name) = (format!("{stem}.mtl"), format!("{stem}.png"));
        let obj = obj_with_uv(&mesh, &template.name, Some((&mtl_name, "venation")));
        write(&args.output, obj)?;
        let texture_ref = texture.as_ref().map(|_| png_name.as_str());
        write(
            &args.output.with_file_name(&mtl_name),
            mtl("venation", texture_ref),
        )?;
        if let Some(png) = &texture {
            write(&args.output.with_file_name(&png_name), png)?;
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use nodus_recon::synth::planform::Planform;

    /// The synthetic forewing through the procedural profile: GLB and OBJ + MTL + sections
    /// written; the OBJ has one `vt` per `v`, the sections three spans.
    #[test]
    fn displace_a_template_to_obj_and_glb() {
        let dir = std::env::temp_dir().join(format!("nodus-displace-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let p = Planform::forewing();
        let t = p
            .template("fw", &p.markers(|k| format!("pt{}", k + 1)))
            .unwrap();
        let template = dir.join("fw.json");
        std::fs::write(&template, serde_json::to_string(&t).unwrap()).unwrap();
        // A top-down image with one dark vein along the span, 0.1 mm/px, origin at (5, 40).
        let (w, h) = (400usize, 120usize);
        let mut gray = Vec::with_capacity(w * h);
        for r in 0..h {
            for _ in 0..w {
                let d = r as f64 - 60.0;
                gray.push((230.0 - 150.0 * (-(d * d) / 8.0).exp()) as u8);
            }
        }
        let mut png_bytes = Vec::new();
        {
            let mut enc = png::Encoder::new(&mut png_bytes, w as u32, h as u32);
            enc.set_color(png::ColorType::Grayscale);
            enc.set_depth(png::BitDepth::Eight);
            enc.write_header().unwrap().write_image_data(&gray).unwrap();
        }
        let top = dir.join("top.png");
        std::fs::write(&top, png_bytes).unwrap();
        let args = |output: &str| Args {
            template: template.clone(),
            height: "procedural".into(),
            scale_mm: None,
            offset_mm: 0.0,
            venation: Some(top.clone()),
            mm_per_px: Some(0.1),
            origin_px: vec![5.0, 40.0],
            filter: "sato".into(),
            sigmas_px: vec![1.0, 2.0],
            texture_size: vec![128, 32],
            level: 2,
            sections: Some(dir.join("sections.csv")),
            render: Some(dir.join("fw-render.png")),
            output: dir.join(output),
        };
        run(Command::Displace(args("fw.glb"))).unwrap();
        let glb = std::fs::read(dir.join("fw.glb")).unwrap();
        assert_eq!(&glb[..4], b"glTF");
        run(Command::Displace(args("fw.obj"))).unwrap();
        let obj = std::fs::read_to_string(dir.join("fw.obj")).unwrap();
        let count = |p: &str| obj.lines().filter(|l| l.starts_with(p)).count();
        assert!(count("v ") > 100);
        assert_eq!(count("v "), count("vt "));
        let mtl = std::fs::read_to_string(dir.join("fw.mtl")).unwrap();
        assert!(mtl.contains("map_Kd fw.png"));
        assert!(
            std::fs::read(dir.join("fw.png"))
                .unwrap()
                .starts_with(b"\x89PNG")
        );
        // The picture: its size, and the wing drawn over the white background.
        let pic = image::load_from_memory(&std::fs::read(dir.join("fw-render.png")).unwrap())
            .unwrap()
            .into_rgb8();
        assert_eq!(pic.dimensions(), (960, 720));
        assert!(pic.pixels().filter(|p| p.0 != [255, 255, 255]).count() > 960 * 720 / 20);
        let csv = std::fs::read_to_string(dir.join("sections.csv")).unwrap();
        for s in ["0.3,", "0.5,", "0.7,"] {
            assert!(csv.lines().any(|l| l.starts_with(s)), "{s}");
        }
        // A PNG height map without its scale is refused, naming the flag.
        let mut bad = args("x.glb");
        bad.height = top.display().to_string();
        let err = run(Command::Displace(bad)).unwrap_err().to_string();
        assert!(err.contains("--scale-mm"), "{err}");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
