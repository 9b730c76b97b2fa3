use super::*;
use Provenance::*;
use approx::assert_relative_eq;

mod fill_gaps {
    use super::*;

    #[test]
    fn provenance_of_every_sample() {
        let s = [
            None,
            Some(1.0),
            None,
            None,
            Some(4.0),
            None,
            Some(6.0),
            None,
        ];
        let out = fill_gaps(&s, 2);
        let p: Vec<Provenance> = out.iter().map(|o| o.1).collect();
        // Leading and trailing samples are never extrapolated.
        assert_eq!(
            p,
            [
                Missing,
                Observed,
                Interpolated,
                Interpolated,
                Observed,
                Interpolated,
                Observed,
                Missing
            ]
        );
        assert!(out[0].0.is_nan() && out[7].0.is_nan());
        assert_eq!(out[4].0, 4.0);
    }

    #[test]
    fn long_gaps_stay_missing() {
        let mut s = vec![Some(0.0); 30];
        for v in s.iter_mut().skip(5).take(11) {
            *v = None;
        }
        let out = fill_gaps(&s, DEFAULT_MAX_GAP);
        assert!(out[5..16].iter().all(|o| o.1 == Missing));
        let out = fill_gaps(&s, 11);
        assert!(out[5..16].iter().all(|o| o.1 == Interpolated));
    }

    #[test]
    fn reproduces_a_line() {
        // Natural splines reproduce linear functions exactly, whatever the knots.
        let s: Vec<Option<f64>> = (0..20)
            .map(|i| (i % 3 != 1).then_some(2.0 - 0.5 * i as f64))
            .collect();
        for (i, (v, p)) in fill_gaps(&s, 10).iter().enumerate() {
            if *p == Interpolated {
                assert_relative_eq!(*v, 2.0 - 0.5 * i as f64, epsilon = 1e-12);
            }
        }
    }

    #[test]
    fn close_to_a_smooth_signal() {
        // A wingbeat-like sine sampled at 40 frames per cycle, with a 6-frame hole.
        let f = |i: f64| (2.0 * std::f64::consts::PI * i / 40.0).sin();
        let s: Vec<Option<f64>> = (0..120)
            .map(|i| (!(50..56).contains(&i)).then(|| f(i as f64)))
            .collect();
        let out = fill_gaps(&s, DEFAULT_MAX_GAP);
        for (i, o) in out.iter().enumerate().take(56).skip(50) {
            assert_eq!(o.1, Interpolated);
            // The cubic-Hermite bound (5/384)·h⁴·max|f⁗| with h = 7 frames is 0.019; the spline,
            // which also uses the samples around the hole, does ~6× better (3e-3 seen).
            assert_relative_eq!(o.0, f(i as f64), epsilon = 1e-2);
        }
    }

    #[test]
    fn two_observations_give_a_line() {
        let out = fill_gaps(&[Some(1.0), None, None, Some(4.0)], 10);
        assert_relative_eq!(out[1].0, 2.0, epsilon = 1e-12);
        assert_relative_eq!(out[2].0, 3.0, epsilon = 1e-12);
    }
}

mod fill_track {
    use super::*;

    #[test]
    fn fills_all_coordinates_and_reports_fraction() {
        let track: Vec<Option<Vector3<f64>>> = (0..10)
            .map(|i| {
                (i != 4 && i != 5 && i != 0)
                    .then(|| Vector3::new(i as f64, 2.0 * i as f64, -(i as f64)))
            })
            .collect();
        let f = fill_track(&track, 10);
        assert_eq!(f.provenance[0], Missing);
        assert_eq!(f.provenance[4], Interpolated);
        assert_relative_eq!(
            f.points[4].unwrap(),
            Vector3::new(4.0, 8.0, -4.0),
            epsilon = 1e-12
        );
        // 2 interpolated of 9 with a value.
        assert_relative_eq!(f.interpolated_fraction(), 2.0 / 9.0, epsilon = 1e-15);
        assert_eq!(interpolated_fraction(&[Missing]), 0.0);
    }
}
