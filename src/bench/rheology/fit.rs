//! Least squares for the rheometer's curves: a small Levenberg-Marquardt with a numerical
//! Jacobian and the parameters' standard errors from the covariance at the optimum.
//!
//! Hand-written rather than a crate: the fits have two to five parameters, the crates that
//! do this (`levenberg-marquardt`, `argmin`) bring in a linear-algebra stack (nalgebra or
//! ndarray) the project does not otherwise build, and a dense solve of a 5 x 5 system is a
//! few lines.

/// A fitted model: its parameters, their standard errors (the square roots of the
/// covariance's diagonal, residual variance times (JᵀJ)⁻¹), and the root-mean-square
/// residual.
#[derive(Clone, Debug, PartialEq)]
pub struct Fit {
    pub params: Vec<f64>,
    pub errors: Vec<f64>,
    pub rms: f64,
}

/// Solves `a x = b` (n x n, row major) by Gaussian elimination with partial pivoting;
/// `None` when `a` is singular.
pub(crate) fn solve(mut a: Vec<f64>, mut b: Vec<f64>) -> Option<Vec<f64>> {
    let n = b.len();
    for col in 0..n {
        let pivot =
            (col..n).max_by(|&r, &s| a[r * n + col].abs().total_cmp(&a[s * n + col].abs()))?;
        if a[pivot * n + col].abs() < 1e-300 {
            return None;
        }
        if pivot != col {
            for k in 0..n {
                a.swap(pivot * n + k, col * n + k);
            }
            b.swap(pivot, col);
        }
        for r in col + 1..n {
            let f = a[r * n + col] / a[col * n + col];
            for k in col..n {
                a[r * n + k] -= f * a[col * n + k];
            }
            b[r] -= f * b[col];
        }
    }
    let mut x = vec![0.0; n];
    for r in (0..n).rev() {
        let s: f64 = (r + 1..n).map(|k| a[r * n + k] * x[k]).sum();
        x[r] = (b[r] - s) / a[r * n + r];
    }
    x.iter().all(|v| v.is_finite()).then_some(x)
}

/// The inverse of `a` (n x n), column by column; `None` when singular.
fn inverse(a: &[f64], n: usize) -> Option<Vec<f64>> {
    let mut inv = vec![0.0; n * n];
    for c in 0..n {
        let mut e = vec![0.0; n];
        e[c] = 1.0;
        let x = solve(a.to_vec(), e)?;
        for r in 0..n {
            inv[r * n + c] = x[r];
        }
    }
    Some(inv)
}

fn sum_squares(model: &impl Fn(f64, &[f64]) -> f64, x: &[f64], y: &[f64], p: &[f64]) -> f64 {
    x.iter()
        .zip(y)
        .map(|(&xi, &yi)| (model(xi, p) - yi).powi(2))
        .sum()
}

/// Fits `model(x, params)` to the points `(x, y)` from `start`: Levenberg-Marquardt on
/// the sum of squared residuals (forward-difference Jacobian, step 1e-7 of each parameter's
/// size), until the sum changes by less than 1e-15 of itself or 500 iterations pass.
/// `None` when the points are fewer than the parameters or the model is not finite there.
pub fn levenberg_marquardt(
    model: impl Fn(f64, &[f64]) -> f64,
    x: &[f64],
    y: &[f64],
    start: &[f64],
) -> Option<Fit> {
    let (n, m) = (start.len(), x.len());
    if m < n || x.len() != y.len() {
        return None;
    }
    let mut p = start.to_vec();
    let mut cost = sum_squares(&model, x, y, &p);
    if !cost.is_finite() {
        return None;
    }
    let jacobian = |p: &[f64]| -> Vec<f64> {
        let mut j = vec![0.0; m * n];
        let base: Vec<f64> = x.iter().map(|&xi| model(xi, p)).collect();
        for k in 0..n {
            let h = 1e-7 * p[k].abs().max(1e-12);
            let mut q = p.to_vec();
            q[k] += h;
            for (i, &xi) in x.iter().enumerate() {
                j[i * n + k] = (model(xi, &q) - base[i]) / h;
            }
        }
        j
    };
    let normal = |j: &[f64], p: &[f64]| -> (Vec<f64>, Vec<f64>) {
        let mut jtj = vec![0.0; n * n];
        let mut jtr = vec![0.0; n];
        for (i, (&xi, &yi)) in x.iter().zip(y).enumerate() {
            let r = yi - model(xi, p);
            for a in 0..n {
                jtr[a] += j[i * n + a] * r;
                for b in 0..n {
                    jtj[a * n + b] += j[i * n + a] * j[i * n + b];
                }
            }
        }
        (jtj, jtr)
    };
    let mut lambda = 1e-3;
    for _ in 0..500 {
        let j = jacobian(&p);
        let (jtj, jtr) = normal(&j, &p);
        let mut improved = false;
        for _ in 0..30 {
            let mut a = jtj.clone();
            for d in 0..n {
                a[d * n + d] += lambda * jtj[d * n + d].max(1e-300);
            }
            let Some(delta) = solve(a, jtr.clone()) else {
                lambda *= 10.0;
                continue;
            };
            let q: Vec<f64> = p.iter().zip(&delta).map(|(a, b)| a + b).collect();
            let c = sum_squares(&model, x, y, &q);
            if c.is_finite() && c <= cost {
                let change = cost - c;
                p = q;
                cost = c;
                lambda = (lambda * 0.3).max(1e-12);
                improved = change > 1e-15 * cost.max(1e-300);
                break;
            }
            lambda *= 10.0;
        }
        if !improved {
            break;
        }
    }
    let j = jacobian(&p);
    let (jtj, _) = normal(&j, &p);
    let dof = (m - n).max(1) as f64;
    let variance = cost / dof;
    let errors = match inverse(&jtj, n) {
        Some(inv) => (0..n)
            .map(|d| (inv[d * n + d] * variance).max(0.0).sqrt())
            .collect(),
        None => vec![f64::INFINITY; n],
    };
    Some(Fit {
        params: p,
        errors,
        rms: (cost / m as f64).sqrt(),
    })
}

/// Relaxation modulus of a plateau and `(p.len() - 1) / 2` exponentials:
/// `p = [G_e, G_1, tau_1, G_2, tau_2, ...]`, G(t) = G_e + Σ G_k exp(-t / tau_k).
pub fn prony(t: f64, p: &[f64]) -> f64 {
    p[0] + p[1..]
        .chunks_exact(2)
        .map(|g| g[0] * (-t / g[1]).exp())
        .sum::<f64>()
}

/// Burgers creep compliance: `p = [J_0, J_1, tau_r, 1 / eta]`,
/// J(t) = J_0 + J_1 (1 - exp(-t / tau_r)) + t / eta.
pub fn burgers(t: f64, p: &[f64]) -> f64 {
    p[0] + p[1] * (1.0 - (-t / p[2]).exp()) + t * p[3]
}

/// The plateau-plus-exponentials fit of a relaxation curve, from a start guessed off the
/// data: the plateau from the last tenth of the curve, the first relaxation time where the
/// curve falls through 1/e of its drop, a second one (with `two`) ten times shorter.
pub fn fit_relaxation(t: &[f64], g: &[f64], two: bool) -> Option<Fit> {
    let (first, plateau) = start_levels(g)?;
    let drop = first - plateau;
    let at = g
        .iter()
        .position(|&v| (v - plateau).abs() < drop.abs() / std::f64::consts::E)
        .unwrap_or(g.len() / 3);
    let tau = t[at.max(1).min(t.len() - 1)].max(t[1] - t[0]);
    let start = if two {
        vec![plateau, 0.6 * drop, tau, 0.4 * drop, 0.1 * tau]
    } else {
        vec![plateau, drop, tau]
    };
    levenberg_marquardt(prony, t, g, &start)
}

/// The Burgers fit of a creep compliance curve.
pub fn fit_creep(t: &[f64], j: &[f64]) -> Option<Fit> {
    let (first, _) = start_levels(j)?;
    let n = t.len();
    let tail = n * 3 / 4;
    let slope = (j[n - 1] - j[tail]) / (t[n - 1] - t[tail]).max(f64::MIN_POSITIVE);
    let end = j[n - 1] - slope * t[n - 1];
    let at = j
        .iter()
        .position(|&v| v - first > (end - first) * (1.0 - 1.0 / std::f64::consts::E))
        .unwrap_or(n / 4);
    let tau = t[at.max(1).min(n - 1)].max(t[1] - t[0]);
    levenberg_marquardt(burgers, t, j, &[first, end - first, tau, slope.max(0.0)])
}

/// The curve's first value and its mean over the last tenth; `None` for fewer than 8
/// points.
fn start_levels(v: &[f64]) -> Option<(f64, f64)> {
    if v.len() < 8 {
        return None;
    }
    let tail = &v[v.len() - v.len() / 10..];
    Some((v[0], tail.iter().sum::<f64>() / tail.len() as f64))
}

/// Windows the envelope fit splits a relaxation curve into.
pub const ENVELOPE_WINDOWS: usize = 24;

/// The plateau-plus-one-exponential fit of a relaxation curve that may ring (a sample
/// with inertia overshoots and oscillates about its plateau, several modes at once): the
/// plateau is the mean of the curve's last quarter, and `A exp(-t / tau)` is fitted to
/// its envelope, the root mean square of G(t) - plateau over each of
/// [`ENVELOPE_WINDOWS`] equal windows of time (blind to the modes' phases), from the
/// second window (the first holds the dashpots' spike of the step) to the last before the
/// plateau's quarter. A curve that decays without ringing gives the same tau (its root
/// mean square decays as it does). Returns [G_e, A, tau] with their errors (the
/// plateau's: the standard error of the quarter's mean).
pub fn fit_relaxation_envelope(t: &[f64], g: &[f64]) -> Option<Fit> {
    let n = g.len();
    if n < 4 * ENVELOPE_WINDOWS {
        return None;
    }
    let tail = &g[n - n / 4..];
    let plateau = tail.iter().sum::<f64>() / tail.len() as f64;
    let spread =
        (tail.iter().map(|v| (v - plateau).powi(2)).sum::<f64>() / tail.len() as f64).sqrt();
    let per = n / ENVELOPE_WINDOWS;
    let (mut wt, mut wr) = (Vec::new(), Vec::new());
    for w in 1..ENVELOPE_WINDOWS * 3 / 4 {
        let r = w * per..(w + 1) * per;
        let ms = g[r.clone()]
            .iter()
            .map(|v| (v - plateau).powi(2))
            .sum::<f64>()
            / per as f64;
        wt.push(t[r].iter().sum::<f64>() / per as f64);
        wr.push(ms.sqrt());
    }
    let exp1 = |x: f64, p: &[f64]| p[0] * (-x / p[1]).exp();
    let last = wr.len() - 1;
    let tau0 = (wt[last] - wt[0]) / (wr[0] / wr[last].max(1e-300)).ln().max(0.1);
    let f = levenberg_marquardt(exp1, &wt, &wr, &[wr[0] * (wt[0] / tau0).exp(), tau0])?;
    let sign = if g[0] >= plateau { 1.0 } else { -1.0 };
    Some(Fit {
        // The envelope's amplitude at t = 0 is a root mean square: sqrt 2 of a ringing
        // mode's peak.
        params: vec![
            plateau,
            sign * std::f64::consts::SQRT_2 * f.params[0],
            f.params[1],
        ],
        errors: vec![
            spread / (tail.len() as f64).sqrt(),
            std::f64::consts::SQRT_2 * f.errors[0],
            f.errors[1],
        ],
        rms: f.rms,
    })
}

/// A fit kept only where it means something: every parameter and error finite (an error may
/// be infinite where the covariance is singular) and the parameters at `positive` (its
/// relaxation or retardation times, its moduli) above zero. A curve that does not decay
/// within its hold gives an envelope fit with a negative or infinite time: that is no fit.
pub fn physical(fit: Option<Fit>, positive: &[usize]) -> Option<Fit> {
    fit.filter(|f| {
        f.params.iter().all(|v| v.is_finite())
            && f.rms.is_finite()
            && positive
                .iter()
                .all(|&k| f.params.get(k).is_some_and(|v| *v > 0.0))
    })
}

/// A relaxation time past this many holds is no fit: the curve does not decay within the
/// hold, and the fit only extrapolates.
pub const MAX_TAU_HOLDS: f64 = 10.0;

/// [`fit_relaxation_envelope`], kept where it means something ([`physical`]): its time
/// positive and at most [`MAX_TAU_HOLDS`] holds, and its plateau G_e not below zero by more
/// than two standard errors (a liquid's plateau is zero within its scatter). The
/// amplitude's sign is the ringing's phase at the first reading, so G_e + G_1 may be
/// negative in a good fit.
pub fn physical_relaxation_envelope(t: &[f64], g: &[f64]) -> Option<Fit> {
    let hold = t.last().copied().unwrap_or(0.0);
    physical(fit_relaxation_envelope(t, g), &[2])
        .filter(|f| f.params[2] <= MAX_TAU_HOLDS * hold && f.params[0] > -2.0 * f.errors[0])
}
