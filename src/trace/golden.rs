//! Golden-section search for the least value of a function along a ray between two samples:
//! where sphere tracing's samples straddle a minimum (a near miss, a penumbra) that decides
//! a cover or a visibility.

/// The minimum of `f` over `(lo, hi)` by golden-section steps (f unimodal there, to first
/// order, as along a near miss's short chord), or `best` (s, f(s)) if nothing lower is found.
pub fn golden_min(
    mut f: impl FnMut(f64) -> f64,
    (mut lo, mut hi): (f64, f64),
    mut best: (f64, f64),
) -> (f64, f64) {
    const G: f64 = 0.618_033_988_749_895;
    let mut a = hi - G * (hi - lo);
    let mut b = lo + G * (hi - lo);
    let (mut fa, mut fb) = (f(a), f(b));
    for _ in 0..10 {
        if fa < fb {
            (hi, b, fb) = (b, a, fa);
            a = hi - G * (hi - lo);
            fa = f(a);
        } else {
            (lo, a, fa) = (a, b, fb);
            b = lo + G * (hi - lo);
            fb = f(b);
        }
    }
    for (s, v) in [(a, fa), (b, fb)] {
        if v.is_finite() && v < best.1 {
            best = (s, v);
        }
    }
    best
}
