//! Order statistics of finite values, shared by the host's locator and calibration and the
//! samplers' thresholds.

/// The `q`-quantile (in [0, 1], linear between order statistics) of finite values; `None` for
/// none.
pub fn quantile(values: impl IntoIterator<Item = f64>, q: f64) -> Option<f64> {
    let mut v: Vec<f64> = values.into_iter().filter(|x| x.is_finite()).collect();
    if v.is_empty() || !(0.0..=1.0).contains(&q) {
        return None;
    }
    v.sort_by(f64::total_cmp);
    let at = q * (v.len() - 1) as f64;
    let (i, frac) = (at.floor() as usize, at.fract());
    let next = v.get(i + 1).copied().unwrap_or(v[i]);
    Some(v[i] + frac * (next - v[i]))
}

/// The median of finite values; `None` for none.
pub fn median(values: impl IntoIterator<Item = f64>) -> Option<f64> {
    let mut v: Vec<f64> = values.into_iter().filter(|x| x.is_finite()).collect();
    if v.is_empty() {
        return None;
    }
    v.sort_by(f64::total_cmp);
    let n = v.len();
    Some(match n % 2 {
        1 => v[n / 2],
        _ => 0.5 * (v[n / 2 - 1] + v[n / 2]),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn order_statistics_of_finite_values() {
        assert_eq!(median([3.0, f64::NAN, 1.0, 2.0]), Some(2.0));
        assert_eq!(median([4.0, 1.0]), Some(2.5));
        assert_eq!(median([]), None);
        assert_eq!(quantile([4.0, 1.0, 3.0, 2.0, 5.0], 0.25), Some(2.0));
        assert_eq!(quantile([1.0, 2.0], 0.25), Some(1.25));
        assert_eq!(quantile([7.0], 0.25), Some(7.0));
        assert_eq!(quantile([f64::NAN], 0.25), None);
        assert_eq!(quantile([1.0], 1.5), None);
    }
}
