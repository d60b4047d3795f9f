//! The non-negative lasso of `fit = "l1"` (see the [parent module](super)): running sums
//! with forgetting of the Gram matrix `G = sum x x^T` and the cross term `h = sum x z` of
//! one chamber's rows, coordinate descent on them (warm-started from the last solve), and
//! small least-squares refits on a few of the columns. Column 0 is the chamber's scale
//! `s`: unpenalised and of either sign; every other column is a deviation, `>= 0` and
//! penalised. Everything is allocated when built; nothing here allocates afterwards.

/// The most columns (the scale included) a refit takes: the support of a solve keeps the
/// `MAX_SUPPORT - 1` largest deviations.
pub(super) const MAX_SUPPORT: usize = 12;

/// The most coordinate-descent passes of one solve.
const MAX_PASSES: usize = 200;

/// A pivot below this fraction of its diagonal makes a column linearly dependent on the
/// refit's earlier columns: it is dropped.
const PIVOT_TOLERANCE: f64 = 1e-9;

/// A set of at most [`MAX_SUPPORT`] column indices, column 0 (the scale) first.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct Columns {
    len: usize,
    idx: [usize; MAX_SUPPORT],
}

impl Columns {
    /// Column 0 alone.
    pub(super) fn scale_only() -> Self {
        Self {
            len: 1,
            idx: [0; MAX_SUPPORT],
        }
    }

    /// The columns.
    pub(super) fn as_slice(&self) -> &[usize] {
        &self.idx[..self.len]
    }

    /// Appends `j` if there is room and it is not listed; whether it was added.
    pub(super) fn push(&mut self, j: usize) -> bool {
        if self.len >= MAX_SUPPORT || self.as_slice().contains(&j) {
            return false;
        }
        self.idx[self.len] = j;
        self.len += 1;
        true
    }

    /// These columns without `j`.
    pub(super) fn without(&self, j: usize) -> Self {
        let mut out = Self::scale_only();
        for &c in &self.as_slice()[1..] {
            if c != j {
                out.push(c);
            }
        }
        out
    }
}

/// A least-squares refit on a few columns: coefficients per column of the set (0 for a
/// column dropped as negative or dependent) and the residual sum of squares.
#[derive(Debug, Clone, Copy)]
pub(super) struct Refit {
    pub(super) columns: Columns,
    pub(super) coef: [f64; MAX_SUPPORT],
    pub(super) residual: f64,
}

impl Refit {
    /// The coefficient of column `j` (0 if not in the set).
    pub(super) fn coef_of(&self, j: usize) -> f64 {
        self.columns
            .as_slice()
            .iter()
            .position(|&c| c == j)
            .map_or(0.0, |k| self.coef[k])
    }
}

/// The running sums and the solution of one chamber's lasso.
#[derive(Debug, Clone)]
pub(super) struct Lasso {
    p: usize,
    /// `G`, row-major `p x p` (kept symmetric).
    gram: Vec<f64>,
    /// `h`.
    rhs: Vec<f64>,
    /// Which columns may be nonzero (a reported valve's deviations may not).
    pub(super) free: Vec<bool>,
    /// The solution (warm start of the next solve).
    beta: Vec<f64>,
    /// `h - G beta`.
    grad: Vec<f64>,
}

impl Lasso {
    /// Sums for `p` columns, all zero.
    pub(super) fn new(p: usize) -> Self {
        Self {
            p,
            gram: vec![0.0; p * p],
            rhs: vec![0.0; p],
            free: vec![true; p],
            beta: vec![0.0; p],
            grad: vec![0.0; p],
        }
    }

    /// The number of columns.
    pub(super) fn columns(&self) -> usize {
        self.p
    }

    /// Adds the row `x` (`p` regressors) with observation `z`, after scaling the sums by
    /// `forget`.
    pub(super) fn add_row(&mut self, x: &[f64], forget: f64, z: f64) {
        let p = self.p;
        for (j, (row, rhs)) in self
            .gram
            .chunks_exact_mut(p)
            .zip(self.rhs.iter_mut())
            .enumerate()
        {
            let xj = x[j];
            *rhs = forget * *rhs + xj * z;
            if xj == 0.0 {
                row.iter_mut().for_each(|g| *g *= forget);
            } else {
                for (g, &xl) in row.iter_mut().zip(x) {
                    *g = forget * *g + xj * xl;
                }
            }
        }
    }

    /// Forgets every row and the solution.
    pub(super) fn clear(&mut self) {
        self.gram.fill(0.0);
        self.rhs.fill(0.0);
        self.beta.fill(0.0);
        self.free.fill(true);
    }

    /// Sets the scale column's own sums `G_00` and `h_0` (those of every row since the
    /// fit's restart, while the deviations' sums start with the bank).
    pub(super) fn set_scale_sums(&mut self, g00: f64, h0: f64) {
        self.gram[0] = g00;
        self.rhs[0] = h0;
    }

    /// `G_jj`: column `j`'s excitation.
    pub(super) fn diagonal(&self, j: usize) -> f64 {
        self.gram[j * self.p + j]
    }

    /// The lasso solution of column `j`.
    #[cfg(test)]
    pub(super) fn beta(&self, j: usize) -> f64 {
        self.beta[j]
    }

    /// Minimises `1/2 (zz - 2 h^T b + b^T G b) + sum_j>0 lambda_j b_j` over `b_0` free and
    /// `b_j >= 0` (0 where not free) by cyclic coordinate descent from the last solution,
    /// with `lambda_j = sqrt(penalty variance G_jj)`: a deviation alone enters when it
    /// would lower the residual by more than `penalty` times `variance`. Stops when no
    /// coordinate moves the fit by more than 1 % of the residual standard deviation;
    /// returns the passes made.
    pub(super) fn descend(&mut self, penalty: f64, variance: f64) -> usize {
        let p = self.p;
        for j in 0..p {
            if !self.free[j] || self.diagonal(j) <= 0.0 {
                self.beta[j] = 0.0;
            }
        }
        // grad = h - G beta.
        for (j, g) in self.grad.iter_mut().enumerate() {
            let row = &self.gram[j * p..(j + 1) * p];
            *g = self.rhs[j] - row.iter().zip(&self.beta).map(|(a, b)| a * b).sum::<f64>();
        }
        let tolerance = 1e-4 * variance;
        let mut passes = 0;
        while passes < MAX_PASSES {
            passes += 1;
            let mut largest = 0.0f64;
            for j in 0..p {
                let gjj = self.diagonal(j);
                if !self.free[j] || gjj <= 0.0 {
                    continue;
                }
                let old = self.beta[j];
                let new = if j == 0 {
                    old + self.grad[j] / gjj
                } else {
                    let lambda = (penalty * variance * gjj).sqrt();
                    (old + (self.grad[j] - lambda) / gjj).max(0.0)
                };
                let d = new - old;
                if d == 0.0 {
                    continue;
                }
                self.beta[j] = new;
                let row = &self.gram[j * p..(j + 1) * p];
                for (g, &gl) in self.grad.iter_mut().zip(row) {
                    *g -= d * gl;
                }
                largest = largest.max(d * d * gjj);
            }
            if largest <= tolerance {
                break;
            }
        }
        passes
    }

    /// Column 0 and the nonzero deviations of the solution, the largest (`b_j sqrt(G_jj)`,
    /// their part of the fit) first if there are more than fit a refit.
    pub(super) fn support(&self) -> Columns {
        let mut out = Columns::scale_only();
        let size = |j: usize| self.beta[j] * self.diagonal(j).sqrt();
        loop {
            let next = (1..self.p)
                .filter(|&j| self.beta[j] > 0.0 && !out.as_slice().contains(&j))
                .max_by(|&a, &b| size(a).total_cmp(&size(b)));
            match next {
                Some(j) if out.push(j) => {}
                _ => return out,
            }
        }
    }

    /// The least squares of `z` (with `sum z^2 = zz`) on `columns`, the deviations kept
    /// `>= 0` (a negative one is dropped and the rest refitted) and a column dependent on
    /// the earlier ones dropped.
    pub(super) fn refit(&self, columns: Columns, zz: f64) -> Refit {
        let p = self.p;
        let k = columns.len;
        let cols = columns.idx;
        let mut active = [false; MAX_SUPPORT];
        active[..k].fill(true);
        let mut coef = [0.0; MAX_SUPPORT];
        for _ in 0..=k {
            // Cholesky of G on the active columns, dropping dependent ones.
            let mut l = [[0.0; MAX_SUPPORT]; MAX_SUPPORT];
            let mut restart = false;
            for a in 0..k {
                if !active[a] {
                    continue;
                }
                for b in 0..=a {
                    if !active[b] {
                        continue;
                    }
                    let mut sum = self.gram[cols[a] * p + cols[b]];
                    for c in 0..b {
                        if active[c] {
                            sum -= l[a][c] * l[b][c];
                        }
                    }
                    if a == b {
                        let diag = self.gram[cols[a] * p + cols[a]];
                        if sum <= PIVOT_TOLERANCE * diag || diag <= 0.0 {
                            active[a] = false;
                            restart = true;
                            break;
                        }
                        l[a][a] = sum.sqrt();
                    } else {
                        l[a][b] = sum / l[b][b];
                    }
                }
                if restart {
                    break;
                }
            }
            if restart {
                continue;
            }
            // Solve L L^T c = h.
            let mut y = [0.0; MAX_SUPPORT];
            for a in 0..k {
                if !active[a] {
                    continue;
                }
                let mut sum = self.rhs[cols[a]];
                for c in 0..a {
                    if active[c] {
                        sum -= l[a][c] * y[c];
                    }
                }
                y[a] = sum / l[a][a];
            }
            coef = [0.0; MAX_SUPPORT];
            for a in (0..k).rev() {
                if !active[a] {
                    continue;
                }
                let mut sum = y[a];
                for c in a + 1..k {
                    if active[c] {
                        sum -= l[c][a] * coef[c];
                    }
                }
                coef[a] = sum / l[a][a];
            }
            // The most negative deviation leaves.
            let worst = (1..k)
                .filter(|&a| active[a] && coef[a] < 0.0)
                .min_by(|&a, &b| coef[a].total_cmp(&coef[b]));
            match worst {
                Some(a) => active[a] = false,
                None => break,
            }
        }
        let mut explained = 0.0;
        for a in 0..k {
            if !active[a] {
                coef[a] = 0.0;
            }
            explained += coef[a] * self.rhs[cols[a]];
        }
        Refit {
            columns,
            coef,
            residual: (zz - explained).max(0.0),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Rows of three regressors, `z = 2 x0 + 0.5 x2` exactly: the lasso with a small
    /// penalty picks column 2, not column 1, and the refit recovers the coefficients.
    #[test]
    fn finds_the_sparse_solution() {
        let mut l = Lasso::new(3);
        let mut zz = 0.0;
        for k in 0..200 {
            let t = k as f64 * 0.1;
            let x = [1.0 + 0.3 * t.sin(), (1.7 * t).cos(), (0.9 * t).sin().abs()];
            let z = 2.0 * x[0] + 0.5 * x[2];
            zz += z * z;
            l.add_row(&x, 1.0, z);
        }
        l.descend(4.0, 1e-6);
        assert!(l.beta(1) == 0.0 && l.beta(2) > 0.4, "{:?}", l.beta);
        let r = l.refit(l.support(), zz);
        assert!((r.coef_of(0) - 2.0).abs() < 1e-9 && (r.coef_of(2) - 0.5).abs() < 1e-9);
        assert!(r.residual < 1e-9 * zz, "{}", r.residual);
        // Two identical columns: the refit keeps the first and drops the second.
        let mut twin = Columns::scale_only();
        twin.push(2);
        twin.push(2);
        assert_eq!(twin.as_slice(), &[0, 2]);
        let mut l2 = Lasso::new(3);
        for k in 0..50 {
            let t = k as f64;
            let x = [1.0, t.sin(), t.sin()];
            l2.add_row(&x, 1.0, x[0] + x[1]);
        }
        let mut both = Columns::scale_only();
        both.push(1);
        both.push(2);
        let r = l2.refit(both, 1e9);
        assert!(r.coef_of(2) == 0.0 && (r.coef_of(1) - 1.0).abs() < 1e-9);
    }
}
