//! The paper's figures of a stored result, drawn by [`crate::figures`] (blocking, CPU-bound;
//! call on a blocking thread): Figs 6–9 of one wing of a reconstruction, and Figs 7–8 of one
//! wing of an aggregate with ± s.d. error bars on the stroke timing of one of its members; as
//! SVG or as PNG (the same picture).

use nodus_recon::pipeline::{Reconstruction, WingInput};

use super::{Error, Result, reconstruction};
use crate::figures;
use crate::store::{self, Db};

/// A figure's file: `{name}.{ext}`, `ext` being `svg` or `png`.
#[derive(Debug, Clone)]
pub struct FigureFile {
    pub name: String,
    pub ext: String,
}

impl FigureFile {
    /// The file named `file` if its name is one of `names` and its extension `svg` or `png`.
    pub fn parse(file: &str, names: &[&str]) -> Option<Self> {
        file.rsplit_once('.')
            .filter(|(n, e)| names.contains(n) && ["svg", "png"].contains(e))
            .map(|(n, e)| Self {
                name: n.to_owned(),
                ext: e.to_owned(),
            })
    }

    /// The file's media type.
    pub fn media(&self) -> &'static str {
        if self.ext == "svg" {
            "image/svg+xml"
        } else {
            "image/png"
        }
    }
}

/// Figure `file` (fig6 … fig9) of wing `wing` of reconstruction `reconstruction_id`.
///
/// # Errors
/// Not found without the wing; a conflict if it has no stroke analysis to plot.
pub fn of_reconstruction(
    rec: &Reconstruction,
    wings: &[WingInput],
    reconstruction_id: i64,
    wing: &str,
    file: &FigureFile,
) -> Result<Vec<u8>> {
    if !rec.wings.iter().any(|w| w.name == wing) {
        return Err(Error::NotFound(format!(
            "reconstruction {reconstruction_id} has no wing {wing:?}"
        )));
    }
    let made = figures::adapt::from_reconstruction(rec, wings).map_err(Error::internal)?;
    let Some(w) = made.wings.iter().find(|w| w.wing == wing) else {
        let reason = made
            .skipped
            .iter()
            .find(|(n, _)| *n == wing)
            .map_or("no stroke analysis", |(_, r)| r.as_str());
        return Err(Error::Conflict(format!(
            "wing {wing:?} has no figures: {reason}"
        )));
    };
    let name = &file.name;
    let fig = w
        .render()
        .map_err(Error::internal)?
        .into_iter()
        .find(|f| f.name == *name)
        .ok_or_else(|| Error::Internal(anyhow::anyhow!("figure {name} not rendered")))?;
    Ok(if file.ext == "svg" {
        fig.svg.into_bytes()
    } else {
        fig.png
    })
}

/// Figure `file` (fig7 or fig8) of wing `wing` of an aggregate, read from its result blob
/// `aggregate_sha256`, timed by the stroke of the member reconstruction whose result is
/// `timing_sha256`.
///
/// # Errors
/// Not found without the wing; a conflict if the timing member has no stroke analysis of it.
pub fn of_aggregate(
    blobs: &crate::blobs::Blobs,
    aggregate_id: i64,
    aggregate_sha256: &str,
    timing_sha256: &str,
    wing: &str,
    file: &FigureFile,
) -> Result<Vec<u8>> {
    let agg: nodus_recon::aggregate::Aggregate =
        nodus_recon::aggregate::decode(&blobs.get(aggregate_sha256)?).map_err(Error::internal)?;
    if !agg.metrics.iter().any(|m| m.wing == wing) {
        return Err(Error::NotFound(format!(
            "aggregate {aggregate_id} has no wing {wing:?}"
        )));
    }
    let rec = reconstruction::result(blobs, timing_sha256)?;
    let (camber, twist) = figures::adapt::aggregate_series(&agg, &rec, wing)
        .map_err(|e| Error::Conflict(e.to_string()))?;
    let svg = if file.name == "fig7" {
        figures::fig7::svg(&camber)
    } else {
        figures::fig8::svg(&twist)
    }
    .map_err(Error::internal)?;
    if file.ext == "svg" {
        return Ok(svg.into_bytes());
    }
    let fig = figures::Figure::from_svg("aggregate", svg).map_err(Error::internal)?;
    Ok(fig.png)
}

/// Figure `file` (fig7 or fig8) of wing `wing` of aggregate `aggregate_id`, timed by its first
/// member, drawn on a blocking thread ([`of_aggregate`]).
///
/// # Errors
/// Not found without the aggregate, its first member or the wing; a conflict if it has no
/// members, or the first has no stroke analysis of the wing.
pub async fn aggregate_figure(
    db: &Db,
    blobs: &crate::blobs::Blobs,
    aggregate_id: i64,
    wing: String,
    file: FigureFile,
) -> Result<Vec<u8>> {
    let a = store::aggregates::get(db.read(), aggregate_id)
        .await?
        .ok_or_else(|| Error::not_found("aggregate", aggregate_id))?;
    let first = store::aggregates::members(db.read(), aggregate_id)
        .await?
        .first()
        .copied()
        .ok_or_else(|| Error::Conflict(format!("aggregate {aggregate_id} has no members")))?;
    let timing = reconstruction::row(db, first).await?;
    let blobs = blobs.clone();
    tokio::task::spawn_blocking(move || {
        of_aggregate(
            &blobs,
            aggregate_id,
            &a.result_sha256,
            &timing.result_sha256,
            &wing,
            &file,
        )
    })
    .await?
}
