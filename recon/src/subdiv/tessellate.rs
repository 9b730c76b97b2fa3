//! Tessellation of the limit surface: the quads of a refined level with every vertex pushed
//! to its limit position, plus unit limit normals.
//!
//! The quads are exactly the faces of level k (see [`crate::subdiv::refine`] for their order and
//! vertex numbering), so vertex i of the tessellation is the limit point of level-k vertex i and
//! the first control-vertex-count vertices are the limit points of the control vertices. Faces
//! keep the control mesh's winding, so normals point to the side the control faces are wound
//! counter-clockwise around.

use super::error::TopologyError;
use super::limit::LimitStencils;
use super::refine::Refiner;

/// A quad mesh of limit points.
#[derive(Debug, Clone, PartialEq)]
pub struct Tessellation {
    /// Limit positions, one per level-k vertex.
    pub positions: Vec<[f64; 3]>,
    /// Unit limit normals (zero where undefined), parallel to `positions`.
    pub normals: Vec<[f64; 3]>,
    /// Level-k faces, counter-clockwise.
    pub quads: Vec<[usize; 4]>,
}

impl Tessellation {
    /// The same surface seen from its other side: every quad's winding reversed
    /// ([a, b, c, d] → [a, d, c, b], so the 0–2 diagonal of [`Tessellation::triangles`] is
    /// kept) and every normal negated. Used for a [`crate::template::Template::mirrored`]
    /// template, whose +z is ventral, so that the normals point dorsal.
    pub fn flipped(mut self) -> Self {
        for q in &mut self.quads {
            q.swap(1, 3);
        }
        for n in &mut self.normals {
            *n = [-n[0], -n[1], -n[2]];
        }
        self
    }

    /// [`Tessellation::flipped`] when `flip`, else unchanged.
    pub fn flipped_if(self, flip: bool) -> Self {
        if flip { self.flipped() } else { self }
    }

    /// Each quad split along its 0–2 diagonal into two counter-clockwise triangles.
    pub fn triangles(&self) -> Vec<[usize; 3]> {
        self.quads
            .iter()
            .flat_map(|&[a, b, c, d]| [[a, b, c], [a, c, d]])
            .collect()
    }
}

/// The fixed part of a tessellation at one level: quads and limit stencils in terms of the
/// control vertices. Build once per template, evaluate per frame.
#[derive(Debug, Clone)]
pub struct Tessellator {
    stencils: LimitStencils,
    quads: Vec<[usize; 4]>,
}

impl Tessellator {
    /// Prepares the tessellation of `refiner`'s level `level`.
    ///
    /// # Errors
    /// [`TopologyError::LevelOutOfRange`] beyond the refiner's depth;
    /// [`TopologyError::NotAQuad`] at level 0 of a cage that is not all quads.
    pub fn new(refiner: &Refiner, level: usize) -> Result<Self, TopologyError> {
        let stencils = refiner.limit_stencils(level)?;
        let t = refiner.level(level).topology();
        let quads = (0..t.num_faces())
            .map(|f| {
                let fv = t.face(f);
                <[usize; 4]>::try_from(fv).map_err(|_| TopologyError::NotAQuad {
                    level,
                    face: f,
                    len: fv.len(),
                })
            })
            .collect::<Result<_, _>>()?;
        Ok(Self { stencils, quads })
    }

    /// The limit stencils of the tessellation vertices (in terms of the control vertices).
    pub fn stencils(&self) -> &LimitStencils {
        &self.stencils
    }

    /// The tessellation for the given control points.
    ///
    /// # Panics
    /// If `control` does not have one point per control vertex.
    pub fn evaluate(&self, control: &[[f64; 3]]) -> Tessellation {
        Tessellation {
            positions: self.stencils.positions(control),
            normals: self.stencils.normals(control),
            quads: self.quads.clone(),
        }
    }
}

/// One-shot tessellation: [`Tessellator::new`] then [`Tessellator::evaluate`].
///
/// # Errors
/// As [`Tessellator::new`].
pub fn tessellate(
    refiner: &Refiner,
    control: &[[f64; 3]],
    level: usize,
) -> Result<Tessellation, TopologyError> {
    Ok(Tessellator::new(refiner, level)?.evaluate(control))
}
