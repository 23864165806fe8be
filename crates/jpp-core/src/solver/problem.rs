//! Problem description: decision variables with box bounds, costs and
//! constraints bound to subsets of the variables (after Drake's
//! `MathematicalProgram` and its `Binding`s).

use std::sync::Arc;

use crate::{Error, Result};

/// A differentiable scalar function of the variables it is bound to.
pub trait Cost: Send + Sync {
    /// Number of variables it reads.
    fn num_vars(&self) -> usize;
    /// Returns `f(x)` and writes `∂f/∂x` into `grad` (both of length
    /// [`num_vars`](Self::num_vars)).
    fn eval(&self, x: &[f64], grad: &mut [f64]) -> f64;
}

/// A differentiable vector function `c(x)` of the variables it is bound
/// to, kept within bounds `lower ≤ c(x) ≤ upper` (an equality where they
/// are equal, one-sided where the other is infinite).
pub trait Constraint: Send + Sync {
    /// Number of variables it reads.
    fn num_vars(&self) -> usize;
    /// Number of outputs.
    fn num_outputs(&self) -> usize;
    /// Writes `c(x)` into `values` and the Jacobian `∂c/∂x`, row-major
    /// (`num_outputs × num_vars`), into `jacobian`.
    fn eval(&self, x: &[f64], values: &mut [f64], jacobian: &mut [f64]);
}

/// A [`Cost`] from a closure `|x, grad| -> f`.
pub struct FnCost<F> {
    n: usize,
    f: F,
}

impl<F: Fn(&[f64], &mut [f64]) -> f64 + Send + Sync> FnCost<F> {
    /// A cost of `n` variables.
    pub fn new(n: usize, f: F) -> Self {
        Self { n, f }
    }
}

impl<F: Fn(&[f64], &mut [f64]) -> f64 + Send + Sync> Cost for FnCost<F> {
    fn num_vars(&self) -> usize {
        self.n
    }
    fn eval(&self, x: &[f64], grad: &mut [f64]) -> f64 {
        (self.f)(x, grad)
    }
}

/// A [`Constraint`] from a closure `|x, values, jacobian|`.
pub struct FnConstraint<F> {
    n: usize,
    m: usize,
    f: F,
}

impl<F: Fn(&[f64], &mut [f64], &mut [f64]) + Send + Sync> FnConstraint<F> {
    /// A constraint of `n` variables with `m` outputs.
    pub fn new(n: usize, m: usize, f: F) -> Self {
        Self { n, m, f }
    }
}

impl<F: Fn(&[f64], &mut [f64], &mut [f64]) + Send + Sync> Constraint for FnConstraint<F> {
    fn num_vars(&self) -> usize {
        self.n
    }
    fn num_outputs(&self) -> usize {
        self.m
    }
    fn eval(&self, x: &[f64], values: &mut [f64], jacobian: &mut [f64]) {
        (self.f)(x, values, jacobian)
    }
}

/// Handle of a constraint in a [`Problem`], to change its bounds later.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ConstraintId(usize);

#[derive(Clone)]
struct CostBinding {
    name: String,
    cost: Arc<dyn Cost>,
    vars: Vec<usize>,
}

#[derive(Clone)]
struct ConstraintBinding {
    name: String,
    constraint: Arc<dyn Constraint>,
    vars: Vec<usize>,
    /// First row of this constraint in the stacked constraint vector.
    row: usize,
    lower: Vec<f64>,
    upper: Vec<f64>,
}

/// Minimise `Σ costs(x)` subject to `lower ≤ x ≤ upper` and every
/// constraint's bounds. Variables are indexed `0..num_vars`.
#[derive(Clone)]
pub struct Problem {
    lower: Vec<f64>,
    upper: Vec<f64>,
    costs: Vec<CostBinding>,
    constraints: Vec<ConstraintBinding>,
    num_rows: usize,
}

fn check_bounds(what: &str, lower: &[f64], upper: &[f64], expected: usize) -> Result<()> {
    for (name, v) in [("lower bounds", lower), ("upper bounds", upper)] {
        if v.len() != expected {
            return Err(Error::SizeMismatch { what: format!("{what}: {name}"), expected, got: v.len() });
        }
    }
    // (A lower bound of +∞ or an upper of −∞ is met by no number: such an
    // equality would read c − ∞ and make the solve NaN.)
    let bad =
        |(l, u): (&f64, &f64)| l.is_nan() || u.is_nan() || l > u || *l == f64::INFINITY || *u == f64::NEG_INFINITY;
    match lower.iter().zip(upper).position(bad) {
        Some(index) => {
            Err(Error::InvalidBounds { what: what.to_string(), index, lower: lower[index], upper: upper[index] })
        }
        None => Ok(()),
    }
}

fn check_vars(what: &str, vars: &[usize], expected: usize, num_vars: usize) -> Result<()> {
    if vars.len() != expected {
        return Err(Error::SizeMismatch { what: format!("{what}: bound variables"), expected, got: vars.len() });
    }
    match vars.iter().find(|&&v| v >= num_vars) {
        Some(&index) => Err(Error::NoSuchVariable { what: what.to_string(), index, num_vars }),
        None => Ok(()),
    }
}

impl Problem {
    /// A problem of `num_vars` unbounded variables, with no costs yet.
    pub fn new(num_vars: usize) -> Self {
        Self {
            lower: vec![f64::NEG_INFINITY; num_vars],
            upper: vec![f64::INFINITY; num_vars],
            costs: Vec::new(),
            constraints: Vec::new(),
            num_rows: 0,
        }
    }

    /// Sets box bounds on every variable (±∞ allowed).
    pub fn set_bounds(&mut self, lower: &[f64], upper: &[f64]) -> Result<()> {
        check_bounds("variable bounds", lower, upper, self.num_vars())?;
        self.lower = lower.to_vec();
        self.upper = upper.to_vec();
        Ok(())
    }

    /// Adds a cost bound to the variables `vars` (in the order the cost reads them).
    pub fn add_cost(&mut self, name: &str, cost: impl Cost + 'static, vars: &[usize]) -> Result<()> {
        check_vars(name, vars, cost.num_vars(), self.num_vars())?;
        self.costs.push(CostBinding { name: name.to_string(), cost: Arc::new(cost), vars: vars.to_vec() });
        Ok(())
    }

    /// Adds a constraint `lower ≤ c(x[vars]) ≤ upper`.
    pub fn add_constraint(
        &mut self,
        name: &str,
        constraint: impl Constraint + 'static,
        vars: &[usize],
        lower: &[f64],
        upper: &[f64],
    ) -> Result<ConstraintId> {
        check_vars(name, vars, constraint.num_vars(), self.num_vars())?;
        check_bounds(name, lower, upper, constraint.num_outputs())?;
        let row = self.num_rows;
        self.num_rows += constraint.num_outputs();
        self.constraints.push(ConstraintBinding {
            name: name.to_string(),
            constraint: Arc::new(constraint),
            vars: vars.to_vec(),
            row,
            lower: lower.to_vec(),
            upper: upper.to_vec(),
        });
        Ok(ConstraintId(self.constraints.len() - 1))
    }

    /// Changes the bounds of a constraint.
    pub fn set_constraint_bounds(&mut self, id: ConstraintId, lower: &[f64], upper: &[f64]) -> Result<()> {
        let count = self.constraints.len();
        let b = self.constraints.get_mut(id.0).ok_or_else(|| {
            Error::InvalidInput(format!("constraint id {} is not one of this problem's {count} constraints", id.0))
        })?;
        check_bounds(&b.name, lower, upper, b.lower.len())?;
        b.lower = lower.to_vec();
        b.upper = upper.to_vec();
        Ok(())
    }

    /// Number of decision variables.
    pub fn num_vars(&self) -> usize {
        self.lower.len()
    }

    /// Total constraint outputs (rows of the stacked constraint vector).
    pub fn num_constraint_rows(&self) -> usize {
        self.num_rows
    }

    /// Variable lower bounds.
    pub fn lower(&self) -> &[f64] {
        &self.lower
    }

    /// Variable upper bounds.
    pub fn upper(&self) -> &[f64] {
        &self.upper
    }

    /// Stacked constraint lower and upper bounds, row by row.
    pub fn constraint_bounds(&self) -> (Vec<f64>, Vec<f64>) {
        let mut lo = Vec::with_capacity(self.num_rows);
        let mut hi = Vec::with_capacity(self.num_rows);
        for b in &self.constraints {
            lo.extend_from_slice(&b.lower);
            hi.extend_from_slice(&b.upper);
        }
        (lo, hi)
    }

    /// The constraint name and its output index of stacked row `row`.
    pub fn row_name(&self, row: usize) -> Option<(&str, usize)> {
        self.constraints
            .iter()
            .find(|b| (b.row..b.row + b.lower.len()).contains(&row))
            .map(|b| (b.name.as_str(), row - b.row))
    }

    /// Names of the costs, in the order they were added.
    pub fn cost_names(&self) -> Vec<&str> {
        self.costs.iter().map(|b| b.name.as_str()).collect()
    }

    /// Total cost at `x`, its gradient written into `grad`.
    pub fn eval_cost(&self, x: &[f64], grad: &mut [f64]) -> Result<f64> {
        self.check_x(x)?;
        if grad.len() != x.len() {
            return Err(Error::SizeMismatch { what: "cost gradient".into(), expected: x.len(), got: grad.len() });
        }
        grad.fill(0.0);
        let mut total = 0.0;
        let (mut xs, mut gs) = (Vec::new(), Vec::new());
        for b in &self.costs {
            xs.clear();
            xs.extend(b.vars.iter().map(|&v| x[v]));
            gs.clear();
            gs.resize(b.vars.len(), 0.0);
            total += b.cost.eval(&xs, &mut gs);
            for (&v, g) in b.vars.iter().zip(&gs) {
                grad[v] += g;
            }
        }
        Ok(total)
    }

    /// Stacked constraint values at `x` into `values` and the dense Jacobian
    /// (`num_constraint_rows × num_vars`) into `jacobian`.
    pub fn eval_constraints(&self, x: &[f64], values: &mut [f64], jacobian: &mut faer::Mat<f64>) -> Result<()> {
        self.check_x(x)?;
        if values.len() != self.num_rows {
            return Err(Error::SizeMismatch {
                what: "constraint values".into(),
                expected: self.num_rows,
                got: values.len(),
            });
        }
        if jacobian.nrows() != self.num_rows || jacobian.ncols() != x.len() {
            return Err(Error::SizeMismatch {
                what: "constraint Jacobian (rows × columns)".into(),
                expected: self.num_rows * x.len(),
                got: jacobian.nrows() * jacobian.ncols(),
            });
        }
        jacobian.fill(0.0);
        let (mut xs, mut js) = (Vec::new(), Vec::new());
        for b in &self.constraints {
            let (m, k) = (b.lower.len(), b.vars.len());
            xs.clear();
            xs.extend(b.vars.iter().map(|&v| x[v]));
            js.clear();
            js.resize(m * k, 0.0);
            b.constraint.eval(&xs, &mut values[b.row..b.row + m], &mut js);
            // Column by column: the Jacobian is column-major.
            for (c, &v) in b.vars.iter().enumerate() {
                let col = &mut jacobian.col_as_slice_mut(v)[b.row..b.row + m];
                for (r, out) in col.iter_mut().enumerate() {
                    *out += js[r * k + c];
                }
            }
        }
        Ok(())
    }

    fn check_x(&self, x: &[f64]) -> Result<()> {
        if x.len() != self.num_vars() {
            return Err(Error::SizeMismatch { what: "x".into(), expected: self.num_vars(), got: x.len() });
        }
        Ok(())
    }
}
