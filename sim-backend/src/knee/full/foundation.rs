//! The elastic-foundation pressure–overclosure law (Blankevoort et al.,
//! J. Biomech. 24, 1991): a layer of thickness h and modulus
//! K = (1−ν)E / ((1+ν)(1−2ν)) under a rigid indenter carries
//! p(d) = −K ln(1 − d/h) at overclosure d; linear continuation past 0.9 h.

/// The law for one polyethylene layer.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Foundation {
    /// Foundation modulus K (MPa).
    pub modulus: f64,
    /// Layer thickness h (mm).
    pub thickness: f64,
}

impl Foundation {
    /// Pressure (MPa) and its derivative (MPa/mm) at overclosure `d` (mm, > 0).
    #[inline]
    pub fn pressure(&self, d: f64) -> (f64, f64) {
        let h = self.thickness;
        let dl = 0.9 * h;
        if d < dl {
            (-self.modulus * (1.0 - d / h).ln(), self.modulus / (h - d))
        } else {
            let p0 = -self.modulus * (0.1f64).ln();
            let k0 = self.modulus / (h - dl);
            (p0 + k0 * (d - dl), k0)
        }
    }

    /// [`Self::pressure`] and [`Self::energy`] at `d` with one logarithm
    /// (the same values, bit for bit).
    #[inline]
    pub fn pressure_energy(&self, d: f64) -> (f64, f64, f64) {
        let h = self.thickness;
        if d < 0.9 * h {
            let ln = (1.0 - d / h).ln();
            (
                -self.modulus * ln,
                self.modulus / (h - d),
                self.modulus * ((h - d) * ln + d),
            )
        } else {
            let (p, k) = self.pressure(d);
            (p, k, self.energy(d))
        }
    }

    /// Stored energy per unit area (N/mm = mJ/mm²) at overclosure `d`.
    pub fn energy(&self, d: f64) -> f64 {
        let h = self.thickness;
        let dl = 0.9 * h;
        let e = |x: f64| self.modulus * ((h - x) * (1.0 - x / h).ln() + x);
        if d < dl {
            e(d)
        } else {
            let (p0, k0) = self.pressure(dl);
            e(dl) + p0 * (d - dl) + 0.5 * k0 * (d - dl) * (d - dl)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn derivative_and_energy_are_consistent() {
        let f = Foundation {
            modulus: 2000.0,
            thickness: 8.0,
        };
        for d in [0.001, 0.05, 1.0, 7.5] {
            let (p, k) = f.pressure(d);
            let (p2, _) = f.pressure(d + 1e-7);
            assert!(((p2 - p) / 1e-7 - k).abs() / k < 1e-4);
            let de = (f.energy(d + 1e-7) - f.energy(d)) / 1e-7;
            assert!((de - p).abs() / p < 1e-4);
        }
    }

    /// The one-logarithm form gives the two functions' bits on both
    /// branches of the law. Checked by breaking it (the energy as
    /// K·(h − d)·ln + K·d, the modulus multiplied out): fails here.
    #[test]
    fn pressure_and_energy_together_equal_each_alone() {
        let f = Foundation {
            modulus: 2000.0,
            thickness: 8.0,
        };
        for k in 0..2000 {
            let d = k as f64 * 0.005 + 1e-4;
            let (p, dp) = f.pressure(d);
            let (p1, dp1, e1) = f.pressure_energy(d);
            assert_eq!(
                [p1, dp1, e1].map(f64::to_bits),
                [p, dp, f.energy(d)].map(f64::to_bits),
                "at {d} mm"
            );
        }
    }
}
