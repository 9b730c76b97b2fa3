use super::super::{
    MetricsRow, Stations, Surface, analyse_stroke, measure_wing, metrics_csv, stroke_csv,
};
use super::grid;

/// 18 rows per wing-frame in METHOD.md's column order, missing values empty, cut in percent.
#[test]
fn metrics_table() {
    let m = grid(11, 5, false, |u, v| [30.0 * u, 8.0 * (0.5 - v), 0.0]);
    let s = Surface {
        positions: &m.positions,
        triangles: &m.triangles,
        tags: &m.tags,
    };
    let mut st = Stations::default();
    st.chordwise.push(1.25);
    let w = measure_wing(&s, [0.0; 3], [30.0, 0.0, 0.0], &st).unwrap();
    let csv = metrics_csv([MetricsRow {
        wing: "right, hind",
        frame: 7,
        metrics: &w,
    }]);
    let lines: Vec<&str> = csv.lines().collect();
    assert_eq!(
        lines[0],
        "wing,frame,direction,cut,twist_deg,camber_ratio,camber_position,length_mm,camber_mm"
    );
    assert_eq!(lines.len(), 1 + 19);
    assert!(
        lines[1].starts_with("\"right, hind\",7,chordwise,10,0,0,0,8,0"),
        "{}",
        lines[1]
    );
    assert!(
        lines[10].starts_with("\"right, hind\",7,chordwise,125,,,,,"),
        "{}",
        lines[10]
    );
    assert!(lines[11].contains(",spanwise,10,"));
    assert!(lines[4].contains(",chordwise,40,"));
}

#[test]
fn stroke_table() {
    let root = vec![[0.0; 3]; 5];
    let tip: Vec<[f64; 3]> = [10.0f64, 20.0, 30.0, 20.0, 10.0]
        .iter()
        .map(|d| [d.to_radians().cos(), 0.0, d.to_radians().sin()])
        .collect();
    let s = analyse_stroke(&root, &tip, &[[0.0, 0.0, 1.0]], 1.0).unwrap();
    let csv = stroke_csv("fl", 100, &s);
    let lines: Vec<&str> = csv.lines().collect();
    assert_eq!(
        lines[0],
        "wing,frame,wingbeat,t_over_T,half_stroke,flap_deg"
    );
    assert!(lines[1].starts_with("fl,100,,,upstroke,"), "{}", lines[1]);
    assert!(
        lines[3].starts_with("fl,102,0,,downstroke,"),
        "{}",
        lines[3]
    );
}
