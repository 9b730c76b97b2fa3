//! Corrugation profiles z/c against x/c at span stations (e.g. digitised from Kesel 2000),
//! interpolated along the span and scaled to the local chord.
//!
//! # Model
//! Station k at span fraction u_k (= r̂ = x/x_tip, the template's u) has a polyline
//! (x/c, z/c)_i with x/c increasing in [0, 1]; x/c is the template's v (0 leading, 1
//! trailing). The dimensionless profile at (u, v) is
//!
//! ```text
//! Z_k(v)    = piecewise-linear interpolation of station k's polyline at x/c = v
//!             (its end values held beyond its first and last point)
//! Z(v; u)   = (1 − t) Z_k(v) + t Z_{k+1}(v),  t = (u − u_k)/(u_{k+1} − u_k), u_k ≤ u ≤ u_{k+1}
//!             (the first / last station held below u_0 / above the last station)
//! h(u, v)   = c(u) · Z(v; u)        (mm, c the local chord of the rest surface)
//! ```
//!
//! Linear, not splines, in both directions: a digitised pleated profile is a polyline with
//! sharp ridge and valley corners, and an interpolating cubic through it overshoots beside
//! every corner (inventing folds that are not in the data); along the span there are only
//! three measured sections (proximal, nodal, distal), so anything above linear would be
//! extrapolating shape from three samples (docs/method.md, "Mesosurface").
//!
//! # CSV form
//! A header `span,x_c,z_c` and one row per profile point: span fraction u_k, x/c, z/c; rows of
//! one station share its span value (in any order of stations, points in increasing x/c).

use serde::{Deserialize, Serialize};

use super::MesoError;

/// One profile: its span fraction and its (x/c, z/c) polyline.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ProfileStation {
    /// Span fraction u of the section, in [0, 1].
    pub span: f64,
    /// (x/c, z/c) points, x/c strictly increasing.
    pub points: Vec<[f64; 2]>,
}

/// Validated stations, sorted by span.
#[derive(Debug, Clone, PartialEq)]
pub struct SpanProfiles {
    stations: Vec<ProfileStation>,
}

fn bad(reason: String) -> MesoError {
    MesoError::Profiles(reason)
}

impl SpanProfiles {
    /// Sorts and checks the stations: at least one; spans finite, in [0, 1] and distinct;
    /// each profile has ≥ 2 finite points with x/c strictly increasing.
    ///
    /// # Errors
    /// [`MesoError::Profiles`] naming the station.
    pub fn new(mut stations: Vec<ProfileStation>) -> Result<Self, MesoError> {
        if stations.is_empty() {
            return Err(bad("no profile stations".into()));
        }
        for s in &stations {
            if !(s.span.is_finite() && (0.0..=1.0).contains(&s.span)) {
                return Err(bad(format!("span {} is not in [0, 1]", s.span)));
            }
            if s.points.len() < 2 {
                return Err(bad(format!(
                    "station at span {} has fewer than 2 points",
                    s.span
                )));
            }
            if s.points.iter().flatten().any(|v| !v.is_finite()) {
                return Err(bad(format!(
                    "station at span {} has a non-finite value",
                    s.span
                )));
            }
            if s.points.windows(2).any(|w| w[1][0] <= w[0][0]) {
                return Err(bad(format!(
                    "station at span {}: x/c must increase strictly",
                    s.span
                )));
            }
        }
        stations.sort_by(|a, b| a.span.total_cmp(&b.span));
        if let Some(w) = stations.windows(2).find(|w| w[0].span == w[1].span) {
            return Err(bad(format!("two stations at span {}", w[0].span)));
        }
        Ok(Self { stations })
    }

    /// Parses the CSV form (module docs).
    ///
    /// # Errors
    /// [`MesoError::Profiles`] naming the line, then as [`SpanProfiles::new`].
    pub fn from_csv(text: &str) -> Result<Self, MesoError> {
        let mut reader = csv::ReaderBuilder::new()
            .trim(csv::Trim::All)
            .from_reader(text.as_bytes());
        let headers = reader
            .headers()
            .map_err(|e| bad(e.to_string()))?
            .iter()
            .map(str::to_owned)
            .collect::<Vec<_>>();
        if headers != ["span", "x_c", "z_c"] {
            return Err(bad(format!(
                "header must be span,x_c,z_c, got {}",
                headers.join(",")
            )));
        }
        let mut stations: Vec<ProfileStation> = Vec::new();
        for (i, rec) in reader.records().enumerate() {
            let line = i + 2;
            let rec = rec.map_err(|e| bad(format!("line {line}: {e}")))?;
            let num = |k: usize| -> Result<f64, MesoError> {
                rec.get(k)
                    .unwrap_or("")
                    .parse::<f64>()
                    .map_err(|e| bad(format!("line {line}, column {}: {e}", headers[k])))
            };
            let (span, x, z) = (num(0)?, num(1)?, num(2)?);
            match stations.iter_mut().find(|s| s.span == span) {
                Some(s) => s.points.push([x, z]),
                None => stations.push(ProfileStation {
                    span,
                    points: vec![[x, z]],
                }),
            }
        }
        Self::new(stations)
    }

    /// The stations, by increasing span.
    pub fn stations(&self) -> &[ProfileStation] {
        &self.stations
    }

    /// Z(v; u) = z/c (module docs).
    pub fn z_over_c(&self, uv: [f64; 2]) -> f64 {
        let [u, v] = uv;
        let s = &self.stations;
        let k = s.partition_point(|st| st.span <= u);
        if k == 0 {
            return polyline_at(&s[0].points, v);
        }
        if k == s.len() {
            return polyline_at(&s[k - 1].points, v);
        }
        let (a, b) = (&s[k - 1], &s[k]);
        let t = (u - a.span) / (b.span - a.span);
        (1.0 - t) * polyline_at(&a.points, v) + t * polyline_at(&b.points, v)
    }
}

/// Piecewise-linear interpolation of a polyline with increasing x at `x`, end values held.
pub(crate) fn polyline_at(points: &[[f64; 2]], x: f64) -> f64 {
    let i = points.partition_point(|p| p[0] <= x);
    if i == 0 {
        return points[0][1];
    }
    if i == points.len() {
        return points[i - 1][1];
    }
    let (a, b) = (points[i - 1], points[i]);
    a[1] + (x - a[0]) / (b[0] - a[0]) * (b[1] - a[1])
}
