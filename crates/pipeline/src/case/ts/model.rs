//! The model of a `[ts]` section as the design and the simulation read it: the T–S model with
//! every shape and number checked, the plant of `[ts.equations]` and the premise map.

use super::*;

impl TsSection {
    /// The T–S model, every shape and number checked against the others, and the memberships
    /// proven to cover the premise domain (on each of 4096 pieces of it the sum of the grades'
    /// lower bounds, exact for quasi-concave grades (`Membership::range_on`), is positive: some
    /// rule fires at every premise value in the domain, so the weights are defined there).
    ///
    /// # Errors
    /// [`Error::Input`] naming `[ts]`, the key and the reason.
    pub fn model(&self, origin: &str) -> Result<TsModel, Error> {
        let r = self.a.len();
        if r == 0 {
            return Err(err(origin, "A", "no rule matrices"));
        }
        if self.b.len() != r {
            return Err(err(
                origin,
                "B",
                format!("{} matrices for the {r} rules of A", self.b.len()),
            ));
        }
        if self.grid.is_empty() && self.memberships.len() != r {
            return Err(err(
                origin,
                "memberships",
                format!(
                    "{} memberships for the {r} rules of A",
                    self.memberships.len()
                ),
            ));
        }
        let a: Vec<DMatrix<f64>> = (self.a.iter().enumerate())
            .map(|(i, m)| matrix(origin, &format!("A[{}]", i + 1), m))
            .collect::<Result<_, _>>()?;
        let b: Vec<DMatrix<f64>> = (self.b.iter().enumerate())
            .map(|(i, m)| matrix(origin, &format!("B[{}]", i + 1), m))
            .collect::<Result<_, _>>()?;
        let c = self.reference_output_map(origin, r)?;
        let bd = matrix(origin, "Bd", &self.bd)?;
        let df = matrix(origin, "Df", &self.df)?;
        let n = self.states.len();
        if a[0].nrows() != n {
            return Err(err(
                origin,
                "A[1]",
                format!(
                    "is {}×{}, expected {n}×{n} for the {n} states",
                    a[0].nrows(),
                    a[0].ncols()
                ),
            ));
        }
        if b[0].ncols() != self.inputs.len() {
            return Err(err(
                origin,
                "B[1]",
                format!(
                    "has {} columns for the {} inputs",
                    b[0].ncols(),
                    self.inputs.len()
                ),
            ));
        }
        if !self.disturbances.is_empty() && bd.ncols() != self.disturbances.len() {
            return Err(err(
                origin,
                "Bd",
                format!(
                    "has {} columns for the {} disturbances",
                    bd.ncols(),
                    self.disturbances.len()
                ),
            ));
        }
        if !self.sensors.is_empty() && c.nrows() != self.sensors.len() {
            return Err(err(
                origin,
                "C",
                format!(
                    "has {} rows for the {} sensors",
                    c.nrows(),
                    self.sensors.len()
                ),
            ));
        }
        if n > 64 || r > MAX_TS_RULES || c.nrows() > 64 || b[0].ncols() > 64 {
            return Err(err(
                origin,
                "A",
                format!("at most 64 states, inputs and sensors and {MAX_TS_RULES} rules"),
            ));
        }
        if self.grid.is_empty() {
            check_premise(
                origin,
                "premise",
                &self.premise,
                n,
                self.sector_summary.is_some(),
            )?;
            prove_cover(
                origin,
                "memberships",
                &self.memberships,
                self.premise.domain,
            )?;
            let rules = RuleBase::new(self.memberships.clone())
                .map_err(|e| err(origin, "memberships", e))?;
            return TsModel::new(a, b, c, bd, df, rules).map_err(|e| err(origin, "model", e));
        }
        // a grid: every premise's sets cover its domain, so some rule fires wherever every
        // premise is in its domain (the weights are products of the premises' grades)
        for (k, (spec, sets)) in self.grid.iter().enumerate() {
            let key = format!("premises[{}]", k + 1);
            check_premise(origin, &key, spec, n, self.sector_summary.is_some())?;
            prove_cover(origin, &format!("{key}.memberships"), sets, spec.domain)?;
        }
        let rules = RuleBase::grid(self.grid.iter().map(|(_, sets)| sets.clone()).collect())
            .map_err(|e| err(origin, "premises", e))?;
        if rules.rules() != r {
            return Err(err(
                origin,
                "A",
                format!(
                    "{r} rule matrices for the {} rules of the premises' grid ({}, premise 1 varying fastest)",
                    rules.rules(),
                    self.grid.iter().map(|(_, sets)| sets.len().to_string()).collect::<Vec<_>>().join(" × ")
                ),
            ));
        }
        TsModel::new(a, b, c, bd, df, rules).map_err(|e| err(origin, "model", e))
    }

    /// The plant of `[ts.equations]`, compiled and checked: one expression per state, every
    /// name a state, input, disturbance or parameter (identifiers, each once), the parameters
    /// finite, and every expression finite at the operating point x = 0, u = 0, d = 0; `None`
    /// without the section.
    ///
    /// # Errors
    /// [`Error::Input`] naming `[ts.equations]`, the expression and the symbol.
    pub fn equation_plant(&self, origin: &str) -> Result<Option<EquationPlant>, Error> {
        let Some(eq) = &self.equations else {
            return Ok(None);
        };
        let e = |key: &str, what: String| {
            Error::Input(format!("{origin}: [ts.equations] {key}: {what}"))
        };
        let (n, m) = (self.states.len(), self.inputs.len());
        let nd = self.bd.first().map_or(0, Vec::len);
        if eq.dx.len() != n {
            return Err(e(
                "dx",
                format!("{} expressions for the {n} states", eq.dx.len()),
            ));
        }
        let dist = self.disturbance_names(nd);
        let names: Vec<(&str, &str)> = (self.states.iter().map(|s| (s.name.as_str(), "state")))
            .chain(self.inputs.iter().map(|s| (s.name.as_str(), "input")))
            .chain(dist.iter().map(|s| (s.name.as_str(), "disturbance")))
            .chain(eq.parameters.keys().map(|k| (k.as_str(), "parameter")))
            .collect();
        for (i, (name, kind)) in names.iter().enumerate() {
            if !is_identifier(name) {
                return Err(e(
                    "names",
                    format!("the {kind} '{name}' is not a name an expression can use (letters, digits, _)"),
                ));
            }
            if names[..i].iter().any(|(other, _)| other == name) {
                return Err(e("names", format!("'{name}' names two things")));
            }
        }
        for (k, v) in &eq.parameters {
            if !v.is_finite() {
                return Err(e(&format!("parameters.{k}"), format!("{v} is not finite")));
            }
        }
        let mut rhs = Vec::new();
        for (i, text) in eq.dx.iter().enumerate() {
            let key = format!("dx[{}]", i + 1);
            if text.chars().count() > sim::signal::MAX_FORMULA_CHARS {
                return Err(e(
                    &key,
                    format!("longer than {} characters", sim::signal::MAX_FORMULA_CHARS),
                ));
            }
            let all: Vec<&str> = names.iter().map(|(n, _)| *n).collect();
            let expr = tsmodel::interval::Expression::parse("dx", text, &all)
                .map_err(|er| e(&key, er.to_string()))?;
            rhs.push(expr);
        }
        let plant = EquationPlant {
            rhs,
            names: eq.parameters.keys().cloned().collect(),
            parameters: eq.parameters.values().copied().collect(),
            n,
            m,
            nd,
        };
        let mut dx = vec![0.0; n];
        sim::run::Plant::derivative(
            &plant,
            &vec![0.0; n],
            &vec![0.0; m],
            &vec![0.0; nd],
            &mut dx,
        );
        if let Some(i) = dx.iter().position(|v| !v.is_finite()) {
            return Err(e(
                &format!("dx[{}]", i + 1),
                format!("'{}' is not finite at the operating point x = 0, u = 0, d = 0 (a division by zero?)", eq.dx[i]),
            ));
        }
        Ok(Some(plant))
    }

    /// The premise map.
    ///
    /// # Errors
    /// [`Error::Input`] when `premise.expr` does not parse over the state names.
    pub fn premise_map(&self, origin: &str) -> Result<StatePremise, Error> {
        let expr = match &self.premise.expr {
            Some(text) => {
                let names: Vec<&str> = self.states.iter().map(|s| s.name.as_str()).collect();
                let e = tsmodel::interval::Expression::parse("premise", text, &names)
                    .map_err(|e| err(origin, "premise.expr", e))?;
                Some(std::sync::Arc::new(e))
            }
            None => None,
        };
        let names: Vec<&str> = self.states.iter().map(|s| s.name.as_str()).collect();
        let more = (self.grid.iter().skip(1))
            .map(|(spec, _)| match spec.expr.as_deref() {
                Some(text) => tsmodel::interval::Expression::parse("premise", text, &names)
                    .map(|e| PremiseTerm::Expr(std::sync::Arc::new(e)))
                    .map_err(|e| err(origin, "premise.expr", e)),
                None => Ok(PremiseTerm::State {
                    index: spec.state.saturating_sub(1),
                    abs: spec.abs,
                }),
            })
            .collect::<Result<_, _>>()?;
        Ok(StatePremise {
            index: self.premise.state.saturating_sub(1),
            abs: self.premise.abs,
            expr,
            more,
        })
    }
}
