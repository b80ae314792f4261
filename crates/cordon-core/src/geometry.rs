//! Vector types and small geometric helpers.

/// A point or displacement in `D`-dimensional space (m, or m/s for velocities).
pub type Vector<const D: usize> = nalgebra::SVector<f64, D>;

/// A planar vector, the paper's setting.
pub type Vec2 = Vector<2>;

/// Twice the signed area of the triangle `(a, b, c)` projected on the first
/// two axes: positive when `a -> b -> c` turns counter-clockwise, negative
/// when clockwise, zero when collinear (m²).
///
/// For `D < 2` there is no plane and the result is 0.
#[inline]
pub fn signed_area2<const D: usize>(a: &Vector<D>, b: &Vector<D>, c: &Vector<D>) -> f64 {
    if D < 2 {
        return 0.0;
    }
    let (abx, aby) = (b[0] - a[0], b[1] - a[1]);
    let (acx, acy) = (c[0] - a[0], c[1] - a[1]);
    abx * acy - aby * acx
}

/// The sign of a signed area as -1, 0 or +1.
#[inline]
pub fn orientation_sign(area2: f64) -> i8 {
    if area2 > 0.0 {
        1
    } else if area2 < 0.0 {
        -1
    } else {
        0
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn counter_clockwise_triangle_has_positive_area() {
        let a = Vec2::new(0.0, 0.0);
        let b = Vec2::new(4.0, 0.0);
        let c = Vec2::new(1.0, 3.0_f64.sqrt());
        assert!((signed_area2(&a, &b, &c) - 4.0 * 3.0_f64.sqrt()).abs() < 1e-12);
        assert_eq!(orientation_sign(signed_area2(&a, &c, &b)), -1);
        assert_eq!(orientation_sign(signed_area2(&a, &b, &(a + (b - a) * 0.5))), 0);
    }
}
