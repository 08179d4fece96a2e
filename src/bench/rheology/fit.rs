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
fn solve(mut a: Vec<f64>, mut b: Vec<f64>) -> Option<Vec<f64>> {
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

/// The plateau-plus-one-exponential fit of a relaxation curve that may ring (a sample
/// with inertia overshoots and oscillates about its plateau): the plateau is the mean of
/// the curve's last quarter, and `A exp(-t / tau)` is fitted to the envelope, the peaks of
/// |G(t) - plateau| (every point where it is a local maximum; a curve that decays without
/// ringing is its own envelope). Returns [G_e, A, tau] with their errors (the plateau's
/// is the standard error of the quarter's mean).
pub fn fit_relaxation_envelope(t: &[f64], g: &[f64]) -> Option<Fit> {
    let n = g.len();
    if n < 8 {
        return None;
    }
    let tail = &g[n - n / 4..];
    let plateau = tail.iter().sum::<f64>() / tail.len() as f64;
    let spread =
        (tail.iter().map(|v| (v - plateau).powi(2)).sum::<f64>() / tail.len() as f64).sqrt();
    let d: Vec<f64> = g.iter().map(|v| (v - plateau).abs()).collect();
    let (mut pt, mut pd) = (vec![t[0]], vec![d[0]]);
    for i in 1..n - 1 {
        if d[i] >= d[i - 1] && d[i] > d[i + 1] && t[i] < t[n - 1 - n / 4] {
            pt.push(t[i]);
            pd.push(d[i]);
        }
    }
    // Peaks within the noise of the plateau say nothing of the decay.
    let keep: Vec<usize> = (0..pt.len()).filter(|&i| pd[i] > 2.0 * spread).collect();
    let (kt, kd): (Vec<f64>, Vec<f64>) = if keep.len() >= 3 {
        keep.iter().map(|&i| (pt[i], pd[i])).unzip()
    } else {
        // No ringing: the curve before its last quarter is the envelope.
        (0..n - n / 4)
            .filter(|&i| d[i] > 2.0 * spread)
            .map(|i| (t[i], d[i]))
            .unzip()
    };
    if kt.len() < 3 {
        return None;
    }
    let exp1 = |x: f64, p: &[f64]| p[0] * (-x / p[1]).exp();
    let tau0 =
        (kt[kt.len() - 1] - kt[0]).max(t[1] - t[0]) / (kd[0] / kd[kd.len() - 1]).ln().max(0.1);
    let f = levenberg_marquardt(exp1, &kt, &kd, &[kd[0], tau0])?;
    let sign = if g[0] >= plateau { 1.0 } else { -1.0 };
    Some(Fit {
        params: vec![plateau, sign * f.params[0], f.params[1]],
        errors: vec![
            spread / (tail.len() as f64).sqrt(),
            f.errors[0],
            f.errors[1],
        ],
        rms: f.rms,
    })
}
