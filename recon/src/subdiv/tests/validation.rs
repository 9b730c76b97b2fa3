//! Topology and tag validation errors name the offending element.

use super::super::{BoundaryMode, Corner, Crease, Level, Refiner, Tags, Topology, TopologyError};
use super::{grid, nonquads};

mod topology {
    use super::*;

    #[test]
    fn out_of_range_index() {
        let err = Topology::new(3, &[[0, 1, 3]]).unwrap_err();
        assert_eq!(
            err,
            TopologyError::VertexOutOfRange {
                face: 0,
                vertex: 3,
                num_vertices: 3
            }
        );
    }

    #[test]
    fn degenerate_faces() {
        let err = Topology::new(4, &[vec![0, 1, 2], vec![2, 3]]).unwrap_err();
        assert_eq!(err, TopologyError::DegenerateFace { face: 1, len: 2 });
        let err = Topology::new(4, &[[0, 1, 1, 2]]).unwrap_err();
        assert_eq!(err, TopologyError::RepeatedVertex { face: 0, vertex: 1 });
        let empty: [[usize; 3]; 0] = [];
        assert_eq!(
            Topology::new(0, &empty).unwrap_err(),
            TopologyError::NoFaces
        );
    }

    #[test]
    fn non_manifold_edge() {
        // Three triangles on edge (0, 1).
        let err = Topology::new(5, &[[0, 1, 2], [1, 0, 3], [0, 1, 4]]).unwrap_err();
        // The third face also repeats the first's direction; either finding is an error, and
        // the winding check comes first only for the second face.
        assert_eq!(
            err,
            TopologyError::NonManifoldEdge {
                v0: 0,
                v1: 1,
                faces: vec![0, 1, 2]
            }
        );
    }

    #[test]
    fn inconsistent_winding() {
        let err = Topology::new(4, &[[0, 1, 2], [0, 1, 3]]).unwrap_err();
        assert_eq!(
            err,
            TopologyError::InconsistentWinding {
                v0: 0,
                v1: 1,
                face0: 0,
                face1: 1
            }
        );
    }

    #[test]
    fn non_manifold_vertex() {
        // Two triangles touching only at vertex 0 (a bow tie).
        let err = Topology::new(5, &[[0, 1, 2], [0, 3, 4]]).unwrap_err();
        assert_eq!(err, TopologyError::NonManifoldVertex { vertex: 0 });
    }

    #[test]
    fn isolated_vertices_are_allowed() {
        let t = Topology::new(5, &[[0, 1, 2, 3]]).unwrap();
        assert!(t.vertex_edges(4).is_empty());
        let (p, f) = grid(2, 2);
        let mut p = p;
        p.push([5.0, 5.0, 5.0]);
        let r = Refiner::new(Level::new(p.len(), &f, &Tags::default()).unwrap(), 2);
        assert_eq!(r.refine(&p, 2)[4], [5.0, 5.0, 5.0]);
        assert_eq!(
            r.limit_stencils(2).unwrap().positions(&p)[4],
            [5.0, 5.0, 5.0]
        );
    }
}

mod tags {
    use super::*;

    #[test]
    fn unknown_crease_edge() {
        let (p, f) = grid(3, 3);
        let tags = Tags {
            creases: vec![Crease {
                v0: 0,
                v1: 4,
                sharpness: 1.0,
            }],
            ..Tags::default()
        };
        let err = Level::new(p.len(), &f, &tags).unwrap_err();
        assert_eq!(err, TopologyError::UnknownCreaseEdge { v0: 0, v1: 4 });
    }

    #[test]
    fn bad_corner_and_sharpness() {
        let (p, f) = grid(3, 3);
        let tags = Tags {
            corners: vec![Corner {
                vertex: 9,
                sharpness: 1.0,
            }],
            ..Tags::default()
        };
        assert_eq!(
            Level::new(p.len(), &f, &tags).unwrap_err(),
            TopologyError::CornerOutOfRange {
                vertex: 9,
                num_vertices: 9
            }
        );
        let tags = Tags {
            corners: vec![Corner {
                vertex: 4,
                sharpness: -1.0,
            }],
            ..Tags::default()
        };
        assert!(matches!(
            Level::new(p.len(), &f, &tags).unwrap_err(),
            TopologyError::BadSharpness { .. }
        ));
    }
}

mod limits {
    use super::*;

    #[test]
    fn level_zero_limit_needs_quads() {
        let (p, f) = nonquads();
        let r = Refiner::new(
            Level::new(p.len(), &f, &Tags::with_boundary(BoundaryMode::EdgeOnly)).unwrap(),
            1,
        );
        assert!(matches!(
            r.limit_stencils(0).unwrap_err(),
            TopologyError::NotAQuad { level: 0, .. }
        ));
        assert!(r.limit_stencils(1).is_ok());
        assert_eq!(
            r.limit_stencils(2).unwrap_err(),
            TopologyError::LevelOutOfRange {
                level: 2,
                max_level: 1
            }
        );
        assert_eq!(r.level(0).levels_for_exact_limit(), 1);
        assert_eq!(
            r.control_limit_stencils().unwrap().position.num_rows(),
            p.len()
        );
    }
}
