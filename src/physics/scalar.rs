//! The number type the physics is written in.
//!
//! Every law that depends on the state is generic over a [`Scalar`]: `f64` for the residual
//! the solvers integrate, a dual number (`num_dual::DualSVec64<N>`) for its exact derivatives
//! by forward-mode automatic differentiation (docs/model.md §18). The same code runs for both,
//! so there is one definition of each law and its derivative cannot drift from it.
//! Parameters stay `f64`: they enter the dual arithmetic as constants, whose derivative part
//! is empty (`num_dual::Derivative` is an `Option` for that reason) and costs nothing.
//!
//! Branches (choked or not, flow direction, clamps, friction state) are taken on the real
//! part, so a dual evaluation follows exactly the path of the `f64` one. The helpers here
//! keep the `f64` path bit for bit what the standard library computes (`f64::max`,
//! `f64::clamp`, `f64::hypot`), and give the dual path the derivative of the branch taken.

use num_dual::DualNum;

/// A real number of the physics: `f64`, or a dual number over `f64` that carries
/// derivatives along.
pub trait Scalar: DualNum<Primitive = f64> + Copy {}

impl<T: DualNum<Primitive = f64> + Copy> Scalar for T {}

/// The constant `value` (no derivative).
#[inline]
pub fn constant<D: Scalar>(value: f64) -> D {
    D::from(value)
}

/// `x`, but at least `floor`: `f64::max` on the real part. At `x == floor` the constant is
/// taken, so a derivative never meets the infinite slope of a square root or arccosine at
/// the clamp.
#[inline]
pub fn at_least<D: Scalar>(x: D, floor: f64) -> D {
    if D::NDERIV == 0 {
        D::from(x.re().max(floor))
    } else if x > floor {
        x
    } else {
        D::from(floor)
    }
}

/// `x` clamped to `[lo, hi]`: `f64::clamp` on the real part; the bounds are constants, and at
/// either bound the bound is taken (see [`at_least`]).
#[inline]
pub fn clamped<D: Scalar>(x: D, lo: f64, hi: f64) -> D {
    if D::NDERIV == 0 {
        D::from(x.re().clamp(lo, hi))
    } else if x <= lo {
        D::from(lo)
    } else if x >= hi {
        D::from(hi)
    } else {
        x
    }
}

/// `x` clamped to `[lo, hi]` with bounds that carry derivatives themselves (a friction limit
/// that depends on the state): `f64::clamp` on the real part, and the derivative of the bound
/// or of `x`, whichever is taken.
#[inline]
pub fn clamped_between<D: Scalar>(x: D, lo: D, hi: D) -> D {
    if D::NDERIV == 0 {
        D::from(x.re().clamp(lo.re(), hi.re()))
    } else if x <= lo {
        lo
    } else if x >= hi {
        hi
    } else {
        x
    }
}

/// `sqrt(a^2 + b^2)`: `f64::hypot` in `f64` (no overflow or underflow of the squares); the
/// dual path differentiates the square root of the sum, whose real part agrees to round-off.
#[inline]
pub fn hypot<D: Scalar>(a: D, b: D) -> D {
    if D::NDERIV == 0 {
        D::from(a.re().hypot(b.re()))
    } else {
        (a * a + b * b).sqrt()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use num_dual::Dual64;

    fn slope(x: Dual64) -> f64 {
        x.eps
    }

    #[test]
    fn f64_path_is_the_standard_library() {
        for (x, floor) in [(3.0_f64, 1.0), (-2.0, 0.0), (0.0, 0.0), (f64::NAN, 0.5), (1e-300, 0.0)] {
            assert_eq!(at_least(x, floor).to_bits(), f64::max(x, floor).to_bits(), "{x} {floor}");
        }
        for x in [-2.0_f64, -1.0, 0.3, 1.0, 7.0] {
            assert_eq!(clamped(x, -1.0, 1.0), x.clamp(-1.0, 1.0));
            assert_eq!(clamped_between(x, -0.5, 0.5), x.clamp(-0.5, 0.5));
        }
        assert!(clamped(f64::NAN, -1.0, 1.0).is_nan());
        for (a, b) in [(3.0_f64, 4.0_f64), (1e200, 1e200), (1e-200, 0.0), (-5.0, 1e-6)] {
            assert_eq!(hypot(a, b).to_bits(), f64::hypot(a, b).to_bits());
        }
        assert_eq!(constant::<f64>(2.5), 2.5);
    }

    #[test]
    fn dual_path_takes_the_derivative_of_the_branch() {
        let x = |v: f64| Dual64::from_re(v).derivative();
        // inside: identity; clamped: constant, also exactly at the bound
        assert_eq!((at_least(x(3.0), 1.0).re, slope(at_least(x(3.0), 1.0))), (3.0, 1.0));
        assert_eq!((at_least(x(0.5), 1.0).re, slope(at_least(x(0.5), 1.0))), (1.0, 0.0));
        assert_eq!(slope(at_least(x(1.0), 1.0)), 0.0);
        assert_eq!(slope(clamped(x(0.2), -1.0, 1.0)), 1.0);
        assert_eq!(slope(clamped(x(1.0), -1.0, 1.0)), 0.0);
        assert_eq!(slope(clamped(x(-3.0), -1.0, 1.0)), 0.0);
        // bounds with derivatives: the bound's own derivative where it is taken
        let lim = Dual64::new(2.0, 5.0);
        assert_eq!(slope(clamped_between(x(3.0), -lim, lim)), 5.0);
        assert_eq!(slope(clamped_between(x(-3.0), -lim, lim)), -5.0);
        assert_eq!(slope(clamped_between(x(1.0), -lim, lim)), 1.0);
        // d hypot(a, b) / da = a / hypot
        let h = hypot(x(3.0), Dual64::from_re(4.0));
        assert!((h.re - 5.0).abs() < 1e-15 && (slope(h) - 0.6).abs() < 1e-15);
        assert_eq!(slope(constant::<Dual64>(2.0)), 0.0);
    }
}
