//! Numbers in messages and on the terminal: nine significant digits at
//! most, so `1.9999999999999998` shows as `2` and `1e200` as `1e200`. The
//! data files (`summary.json`, `timeseries.csv`, `runs.csv`) keep every bit.

/// `v` to nine significant digits, shortest form: plain between 10^-4 and
/// 10^9, exponent notation outside.
pub fn num(v: f64) -> String {
    if !v.is_finite() {
        return format!("{v}");
    }
    if v == 0.0 {
        return "0".into();
    }
    let r: f64 = format!("{v:.8e}").parse().unwrap_or(v);
    if (1e-4..1e9).contains(&r.abs()) {
        format!("{r}")
    } else {
        format!("{r:e}")
    }
}

/// `(x, y)` with [`num`].
pub fn pair(x: f64, y: f64) -> String {
    format!("({}, {})", num(x), num(y))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn numbers_show_nine_significant_digits_at_most() {
        assert_eq!(num(1.9999999999999998), "2");
        assert_eq!(num(1.7499999999999998), "1.75");
        assert_eq!(num(0.1 + 0.2), "0.3");
        assert_eq!(num(1e200), "1e200");
        assert_eq!(num(-2.5e-300), "-2.5e-300");
        assert_eq!(num(123456789.0), "123456789");
        assert_eq!(num(1234567891.0), "1.23456789e9");
        assert_eq!(num(0.0), "0");
        assert_eq!(num(f64::NAN), "NaN");
        assert_eq!(pair(0.2, -1.0), "(0.2, -1)");
    }
}
