//! Pacejka magic formula, paper (2) with G = B, L = C, V = E (METHOD.md §7).

use serde::{Deserialize, Serialize};

/// `F(α) = D sin(C atan(B(1−E)α + E atan(Bα)))` for one tyre.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct MagicFormula {
    /// Stiffness factor B (1/rad).
    pub b: f64,
    /// Shape factor C.
    pub c: f64,
    /// Peak value D (N).
    pub d: f64,
    /// Curvature factor E.
    pub e: f64,
}

impl MagicFormula {
    /// The curve whose initial slope `B C D` equals `stiffness`: `B = stiffness / (C D)`.
    pub fn with_initial_slope(stiffness: f64, c: f64, d: f64, e: f64) -> Self {
        Self {
            b: stiffness / (c * d),
            c,
            d,
            e,
        }
    }

    /// Lateral force (N) at slip angle `alpha` (rad).
    #[inline]
    pub fn force(&self, alpha: f64) -> f64 {
        let ba = self.b * alpha;
        self.d * (self.c * (ba * (1.0 - self.e) + self.e * ba.atan()).atan()).sin()
    }

    /// `dF/dα` (N/rad).
    pub fn slope(&self, alpha: f64) -> f64 {
        let ba = self.b * alpha;
        let phi = ba * (1.0 - self.e) + self.e * ba.atan();
        let dphi = self.b * (1.0 - self.e) + self.e * self.b / (1.0 + ba * ba);
        self.d * (self.c * phi.atan()).cos() * self.c * dphi / (1.0 + phi * phi)
    }

    /// Initial slope `B C D` (N/rad): the linear-tyre stiffness.
    pub fn initial_slope(&self) -> f64 {
        self.b * self.c * self.d
    }

    /// The positive slip angle of the peak force (where `C atan(φ) = π/2`), found by bisection
    /// on the monotone φ(α); `None` if the curve has no peak (C ≤ 1).
    pub fn peak_slip(&self) -> Option<f64> {
        if self.c <= 1.0 {
            return None;
        }
        let target = (std::f64::consts::FRAC_PI_2 / self.c).tan();
        let phi = |a: f64| {
            let ba = self.b * a;
            ba * (1.0 - self.e) + self.e * ba.atan()
        };
        let (mut lo, mut hi) = (0.0, 1.0 / self.b);
        while phi(hi) < target {
            hi *= 2.0;
            if hi > 1e6 {
                return None;
            }
        }
        for _ in 0..200 {
            let mid = 0.5 * (lo + hi);
            if phi(mid) < target {
                lo = mid
            } else {
                hi = mid
            }
        }
        Some(0.5 * (lo + hi))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn front() -> MagicFormula {
        MagicFormula::with_initial_slope(60712.0, 1.3, 3531.6, -1.0)
    }

    #[test]
    fn initial_slope_equals_the_given_stiffness() {
        let mf = front();
        assert!((mf.initial_slope() - 60712.0).abs() / 60712.0 < 1e-12);
        let h = 1e-7;
        let fd = (mf.force(h) - mf.force(-h)) / (2.0 * h);
        assert!((fd - 60712.0).abs() / 60712.0 < 1e-9, "{fd}");
        assert!((mf.slope(0.0) - 60712.0).abs() / 60712.0 < 1e-12);
    }

    #[test]
    fn odd_symmetry() {
        let mf = front();
        for k in 1..100 {
            let a = k as f64 * 0.005;
            assert_eq!(mf.force(-a), -mf.force(a));
        }
    }

    #[test]
    fn peak_force_is_d_where_the_slope_vanishes() {
        let mf = front();
        let ap = mf.peak_slip().unwrap();
        assert!((mf.force(ap) - mf.d).abs() < 1e-9 * mf.d);
        assert!(mf.slope(ap).abs() < 1e-6 * mf.initial_slope());
        // it is a maximum: lower on both sides
        assert!(mf.force(ap * 0.9) < mf.d && mf.force(ap * 1.1) < mf.d);
        // analytic slope agrees with finite differences away from 0
        for &a in &[0.02, 0.1, 0.2] {
            let h = 1e-6;
            let fd = (mf.force(a + h) - mf.force(a - h)) / (2.0 * h);
            assert!((fd - mf.slope(a)).abs() < 1e-5 * mf.initial_slope());
        }
    }
}
