//! OBJ text with tags: parsing, errors, round trip.

use super::super::{BoundaryMode, ObjError, parse_obj, write_obj};

mod parse {
    use super::*;

    #[test]
    fn vertices_faces_and_tags() {
        let text = "# a comment\n\
            v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nvt 0 0\n\
            f 1/1 2/1 3/1 -1/1\n\
            t interpolateboundary 1/0/0 2\n\
            t crease 2/1/0 0 1 2.5\n\
            t corner 2/2/0 0 2 10.0 3.0\n";
        let m = parse_obj(text).unwrap();
        assert_eq!(m.positions.len(), 4);
        assert_eq!(m.faces, vec![vec![0, 1, 2, 3]]);
        assert_eq!(m.tags.boundary, BoundaryMode::EdgeOnly);
        assert!(m.boundary_tagged);
        assert_eq!(m.tags.creases.len(), 1);
        assert_eq!(m.tags.creases[0].sharpness, 2.5);
        assert_eq!(m.tags.corners[1].vertex, 2);
        assert_eq!(m.tags.corners[1].sharpness, 3.0);
    }

    #[test]
    fn errors_name_the_line() {
        assert_eq!(
            parse_obj("v 0 0 0\nf 1 2 3\n").unwrap_err(),
            ObjError::BadIndex {
                line: 2,
                index: 2,
                count: 1
            }
        );
        assert!(matches!(
            parse_obj("v 0 0\n").unwrap_err(),
            ObjError::Syntax { line: 1, .. }
        ));
        assert!(matches!(
            parse_obj("t hole 1/0/0 0\n").unwrap_err(),
            ObjError::UnsupportedTag { line: 1, .. }
        ));
    }
}

mod write {
    use super::*;

    #[test]
    fn round_trip_is_exact() {
        let positions = vec![[0.1, 1.0 / 3.0, -2.5e-7], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]];
        let normals = vec![[0.0, 0.0, 1.0]; 3];
        let text = write_obj(&["test"], &positions, Some(&normals), &[[0, 1, 2]]);
        let m = parse_obj(&text).unwrap();
        assert_eq!(m.positions, positions);
        assert_eq!(m.faces, vec![vec![0, 1, 2]]);
    }
}
