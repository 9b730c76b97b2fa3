use super::super::{
    CutSpread, MetricsRow, MetricsSpread, Stations, Surface, analyse_stroke, measure_wing,
    metrics_csv, stroke_csv,
};
use super::grid;

/// 18 rows per wing-frame in the column order of docs/method.md, "File formats", missing values
/// empty, cut in percent.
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
        spread: None,
    }]);
    let lines: Vec<&str> = csv.lines().collect();
    assert_eq!(
        lines[0],
        "wing,frame,direction,cut,twist_deg,camber_ratio,camber_position,length_mm,camber_mm,\
         twist_sd_deg,camber_ratio_sd,camber_position_sd,identifiable,twist_identifiable,\
         camber_identifiable"
    );
    assert!(
        lines[1].ends_with(",,,,,,"),
        "no uncertainty: empty fields: {}",
        lines[1]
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

    // With a spread: the s.d.s and flags of each cut, in the cuts' order.
    let cut = |rho: f64| {
        Some(CutSpread {
            twist_sd_deg: 0.5,
            camber_ratio_sd: 0.002,
            camber_position_sd: 0.125,
            twist_rho: Some(0.25),
            camber_rho: Some(rho),
        })
    };
    let mut chordwise: Vec<Option<CutSpread>> = w.chordwise.iter().map(|_| cut(0.25)).collect();
    chordwise[1] = cut(0.9);
    chordwise[9] = None;
    let spread = MetricsSpread {
        sigma_mm: 0.1,
        draws: 16,
        chordwise,
        spanwise: w.spanwise.iter().map(|_| cut(0.25)).collect(),
    };
    let csv = metrics_csv([MetricsRow {
        wing: "w",
        frame: 7,
        metrics: &w,
        spread: Some(&spread),
    }]);
    let lines: Vec<&str> = csv.lines().collect();
    assert!(
        lines[1].ends_with(",0.5,0.002,0.125,true,true,true"),
        "{}",
        lines[1]
    );
    assert!(
        lines[2].ends_with(",0.5,0.002,0.125,false,true,false"),
        "{}",
        lines[2]
    );
    assert!(lines[10].ends_with(",,,,,,"), "{}", lines[10]);
    assert!(lines[11].ends_with(",true,true,true"), "{}", lines[11]);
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
