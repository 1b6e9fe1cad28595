//! Cheaper forms of two `f64` functions the rig calls on every physics step,
//! bit for bit equal to the standard library's: `tanh` where it saturates,
//! and `round` (which on baseline x86-64 is a software routine, there being
//! no `roundsd` before SSE 4.1).

/// `x.tanh()`, bit for bit, without the library call where it is exactly
/// ±1: for |x| ≥ 19.5, 1 − tanh|x| = 2/(e^{2|x|} + 1) < 2⁻⁵⁵, below half an
/// ulp of 1, so the correctly rounded result is ±1.0 (what the library
/// returns; `the_saturated_tanh_is_the_librarys` checks it over the range).
/// NaN and everything below the bound go to the library.
#[inline]
pub fn tanh(x: f64) -> f64 {
    if x.abs() >= TANH_ONE {
        1.0f64.copysign(x)
    } else {
        x.tanh()
    }
}

/// Where `tanh` is ±1.0 in `f64`.
const TANH_ONE: f64 = 19.5;

/// `x.round()` (half away from zero), bit for bit, through the integer
/// truncation the CPU has: for |x| < 2⁵² the truncation and the fraction
/// `x − trunc x` are exact; the sign of a zero result is `x`'s, as
/// `round` gives it. Larger, infinite and NaN inputs go to the library.
#[inline]
pub fn round(x: f64) -> f64 {
    if x.abs() >= ROUND_EXACT || x.is_nan() {
        return x.round();
    }
    let t = (x as i64) as f64;
    let d = x - t;
    let r = if d >= 0.5 {
        t + 1.0
    } else if d <= -0.5 {
        t - 1.0
    } else {
        t
    };
    r.copysign(x)
}

/// Below this every `f64` has a fractional part (2⁵²).
const ROUND_EXACT: f64 = 4_503_599_627_370_496.0;

#[cfg(test)]
mod tests {
    use super::*;

    fn sweep(mut f: impl FnMut(f64)) {
        // Dense near the edges that matter, and a pseudo-random spread of
        // magnitudes and signs.
        let mut s = 0x9e37_79b9_7f4a_7c15u64;
        for _ in 0..2_000_000 {
            s ^= s << 13;
            s ^= s >> 7;
            s ^= s << 17;
            let u = (s >> 11) as f64 / (1u64 << 53) as f64;
            let mag = 10f64.powf(u * 36.0 - 18.0);
            f(if s & 1 == 0 { mag } else { -mag });
        }
        for k in 0..200_000 {
            let x = 19.0 + k as f64 * 2e-5;
            f(x);
            f(-x);
            f(0.5 + (k as f64 - 1e5) * 1e-16);
            f(-2.5 + (k as f64 - 1e5) * 1e-15);
        }
        for x in [
            0.0,
            -0.0,
            0.5,
            -0.5,
            1.5,
            2.5,
            -2.5,
            0.49999999999999994,
            -0.49999999999999994,
            ROUND_EXACT - 0.5,
            -(ROUND_EXACT - 0.5),
            ROUND_EXACT,
            1e300,
            f64::MIN_POSITIVE,
            f64::INFINITY,
            f64::NEG_INFINITY,
            TANH_ONE,
            -TANH_ONE,
            TANH_ONE.next_down(),
        ] {
            f(x);
        }
    }

    #[test]
    fn the_saturated_tanh_is_the_librarys() {
        sweep(|x| assert_eq!(tanh(x).to_bits(), x.tanh().to_bits(), "tanh({x:e})"));
        assert!(tanh(f64::NAN).is_nan());
    }

    #[test]
    fn the_truncating_round_is_the_librarys() {
        sweep(|x| assert_eq!(round(x).to_bits(), x.round().to_bits(), "round({x:e})"));
        assert!(round(f64::NAN).is_nan());
    }
}
