//! Sampled curves: the one linear interpolator that comparisons and reports read curves
//! through, for archive channels and measured CSV columns alike.

/// Linear interpolation of the curve `(times_s, values)` at `t_s`; `None` outside its
/// sampled time span (no extrapolation: a comparison must not invent data), for a curve
/// without samples, or for a NaN time.
///
/// `times_s` must not decrease. At a repeated time stamp (an archive records the left and
/// right limits of a jump at an event time) the value is the last sample of that time, the
/// right limit; at a sample time the value is that sample's, exactly.
pub fn interpolate(times_s: &[f64], values: &[f64], t_s: f64) -> Option<f64> {
    let (&first, &last) = (times_s.first()?, times_s.last()?);
    if !(first..=last).contains(&t_s) {
        return None;
    }
    // Index of the first sample strictly after t_s; at least 1, since times_s[0] <= t_s.
    let k = times_s.partition_point(|&x| x <= t_s);
    let (t0, v0) = (times_s[k - 1], *values.get(k - 1)?);
    if k == times_s.len() || t_s == t0 {
        return Some(v0);
    }
    let (t1, v1) = (times_s[k], *values.get(k)?);
    Some(v0 + (v1 - v0) * (t_s - t0) / (t1 - t0))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn interpolation_is_linear_and_bounded() {
        let (t, v) = ([0.0, 1.0, 3.0], [10.0, 20.0, 0.0]);
        assert_eq!(interpolate(&t, &v, 0.0), Some(10.0));
        assert_eq!(interpolate(&t, &v, 0.25), Some(12.5));
        assert_eq!(interpolate(&t, &v, 1.0), Some(20.0));
        assert_eq!(interpolate(&t, &v, 2.5), Some(5.0));
        assert_eq!(interpolate(&t, &v, 3.0), Some(0.0));
        assert_eq!(interpolate(&t, &v, -0.1), None);
        assert_eq!(interpolate(&t, &v, 3.1), None);
        assert_eq!(interpolate(&t, &v, f64::NAN), None);
        assert_eq!(interpolate(&[], &[], 0.0), None);
        assert_eq!(interpolate(&[2.0], &[7.0], 2.0), Some(7.0));
    }

    #[test]
    fn a_jump_at_a_repeated_time_gives_its_right_limit() {
        let (t, v) = ([0.0, 1.0, 1.0, 2.0], [0.0, 1.0, 5.0, 7.0]);
        assert_eq!(interpolate(&t, &v, 1.0), Some(5.0));
        assert_eq!(interpolate(&t, &v, 1.5), Some(6.0));
        assert_eq!(interpolate(&t, &v, 0.5), Some(0.5));
    }

    #[test]
    fn a_sample_next_to_a_non_finite_one_is_returned_exactly() {
        let (t, v) = ([0.0, 1.0, 2.0], [4.0, 3.0, f64::NAN]);
        assert_eq!(interpolate(&t, &v, 1.0), Some(3.0));
        assert!(interpolate(&t, &v, 1.5).unwrap().is_nan());
    }

    #[test]
    fn fewer_values_than_times_give_none_not_a_panic() {
        assert_eq!(interpolate(&[0.0, 1.0, 2.0], &[1.0], 1.5), None);
        assert_eq!(interpolate(&[0.0, 1.0, 2.0], &[1.0], 0.0), Some(1.0));
    }
}
