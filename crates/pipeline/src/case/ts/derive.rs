//! Models derived from what the case writes instead of matrices (METHOD.md §11, §11b): the grid
//! of several premises written by hand, sector nonlinearity from the equations, and
//! linearisation at operating points.

use super::*;

impl TsSection {
    /// `[ts] premises` written by hand: moves them into `premise` (premise 1) and
    /// [`TsSection::grid`] (every premise with its sets), or, for a single entry, into `premise`
    /// and `memberships`. [`TsSection::model`] then checks each premise and proves its cover.
    ///
    /// # Errors
    /// [`Error::Input`] naming `[ts] premises`: given with `premise`, `memberships`,
    /// `[ts.sector]` or `[ts.linearization]`; an entry without sets; more than 64 rules; a mix
    /// of measured and estimated premises.
    pub fn derive_grid(&mut self, origin: &str) -> Result<(), Error> {
        if self.premises.is_empty() || self.premises_derived {
            return Ok(());
        }
        if self.premise != PremiseSpec::default() || !self.memberships.is_empty() {
            return Err(err(
                origin,
                "premises",
                "give premise and memberships (one premise) or premises (several, each with its memberships), not both",
            ));
        }
        if self.sector.is_some() || self.linearization.is_some() {
            return Err(err(
                origin,
                "premises",
                "[ts.sector] derives its own premises, and [ts.linearization] takes one premise",
            ));
        }
        if self.premises.len() > MAX_TS_PREMISES {
            return Err(err(
                origin,
                "premises",
                format!(
                    "{} premises: at most {MAX_TS_PREMISES} (a [ts] model has at most {MAX_TS_RULES} rules, and the certificate's vertices grow as the cube of the rules)",
                    self.premises.len()
                ),
            ));
        }
        // an entry as premise and sets
        let split = |p: &PremiseSpec| {
            let sets = p.memberships.clone();
            let spec = PremiseSpec {
                memberships: Vec::new(),
                ..p.clone()
            };
            (spec, sets)
        };
        let n = self.states.len();
        let mut rules = 1usize;
        for (k, p) in self.premises.iter().enumerate() {
            let key = format!("premises[{}]", k + 1);
            if p.memberships.is_empty() {
                return Err(err(
                    origin,
                    &format!("{key}.memberships"),
                    "each premise needs its fuzzy sets (memberships = [...])",
                ));
            }
            let (spec, sets) = split(p);
            check_premise(origin, &key, &spec, n, false)?;
            prove_cover(origin, &format!("{key}.memberships"), &sets, p.domain)?;
            if let Some(j) = self.premises[..k].iter().position(|q| q.state == p.state) {
                return Err(err(
                    origin,
                    &format!("{key}.state"),
                    format!(
                        "state {} is premise {} already: a grid's premises are distinct states",
                        p.state,
                        j + 1
                    ),
                ));
            }
            rules = rules.saturating_mul(p.memberships.len());
        }
        if rules > MAX_TS_RULES {
            return Err(err(
                origin,
                "premises",
                format!(
                    "the grid of the premises' sets has {rules} rules; a [ts] model has at most {MAX_TS_RULES}, and the certificate's vertices grow as the cube of the rules"
                ),
            ));
        }
        if self
            .premises
            .iter()
            .any(|p| p.measured != self.premises[0].measured)
        {
            return Err(err(
                origin,
                "premises",
                "measured must be the same for every premise: the observer and the controller read all of them from the sensors or estimate all of them",
            ));
        }
        if self.premises.len() == 1 {
            let (spec, sets) = split(&self.premises[0]);
            self.premise = spec;
            self.memberships = sets;
        } else {
            self.grid = self.premises.iter().map(split).collect();
            self.premise = self.grid[0].0.clone();
        }
        self.premises_derived = true;
        Ok(())
    }

    /// With `[ts.sector]`: the rule matrices, the memberships and the premise built from the
    /// quasi-LPV form by sector nonlinearity (METHOD.md §11), with its proven premise bounds,
    /// its exactness against `[ts.equations]` on samples of the region and its membership-rate
    /// bound recorded in [`TsSection::sector_summary`]; without the section, nothing.
    ///
    /// # Errors
    /// [`Error::Input`] naming `[ts.sector]` and the reason: A, B, memberships or premise written
    /// beside it, no `[ts.equations]`, any error of the construction (an unknown symbol, a
    /// region without the equilibrium, an unbounded or constant premise, …), a mismatch above
    /// [`SECTOR_TOLERANCE`].
    pub fn derive_sector(&mut self, origin: &str) -> Result<(), Error> {
        let Some(sec) = self.sector.clone() else {
            return Ok(());
        };
        if self.sector_summary.is_some() {
            return Ok(());
        }
        let e = |key: &str, what: String| section_error(origin, "ts.sector", key, what);
        if !self.a.is_empty()
            || !self.b.is_empty()
            || !self.memberships.is_empty()
            || self.premise != PremiseSpec::default()
        {
            return Err(e(
                "",
                "give either A, B, memberships and premise in [ts], or [ts.sector], not both"
                    .into(),
            ));
        }
        let Some(eq) = &self.equations else {
            return Err(e(
                "",
                "needs [ts.equations]: the construction is checked against the plant's own equations"
                    .into(),
            ));
        };
        if !(sec.u_max.is_finite() && sec.u_max > 0.0) {
            return Err(e(
                "u_max",
                format!("must be finite and > 0, got {}", sec.u_max),
            ));
        }
        let nd = self.bd.first().map_or(0, Vec::len);
        // the disturbances are 0 in the check (B_d is constant and given in [ts])
        let constants: Vec<(String, f64)> = (eq.parameters.iter().map(|(k, v)| (k.clone(), *v)))
            .chain(
                self.disturbance_names(nd)
                    .into_iter()
                    .map(|d| (d.name, 0.0)),
            )
            .collect();
        let list = sec.premise_list().map_err(|why| e("premise", why))?;
        if list.len() >= usize::BITS as usize || 1usize << list.len() > MAX_TS_RULES {
            return Err(e(
                "premises",
                format!(
                    "{} premises would give 2^{} rules; a [ts] model has at most {MAX_TS_RULES} (6 premises), and the certificate's vertices grow as the cube of the rules (2 premises: 64, 3: 512, 4: 4096)",
                    list.len(),
                    list.len()
                ),
            ));
        }
        if list.iter().any(|p| p.measured != list[0].measured) {
            return Err(e(
                "premises",
                "measured must be the same for every premise: the observer and the controller read all of them from the sensors or estimate all of them".into(),
            ));
        }
        let premise_names: Vec<String> = list.iter().map(|p| p.name.clone()).collect();
        let lpv = tsmodel::sector::QuasiLpv {
            states: self.states.iter().map(|s| s.name.clone()).collect(),
            inputs: self.inputs.iter().map(|s| s.name.clone()).collect(),
            dynamics: eq.dx.clone(),
            premises: list
                .iter()
                .map(|p| (p.name.clone(), p.expr.clone()))
                .collect(),
            a: sec.a.clone(),
            b: sec.b.clone(),
            constants,
        };
        let region: Vec<(f64, f64)> = sec.region.iter().map(|r| (r[0], r[1])).collect();
        let model =
            tsmodel::sector::SectorModel::new(&lpv, &region).map_err(|er| e("", er.to_string()))?;
        let samples = 4000;
        let (rewrite, affine) = model
            .exactness(samples, sec.u_max, 1)
            .map_err(|er| e("", er.to_string()))?;
        if rewrite > SECTOR_TOLERANCE {
            return Err(e(
                "A",
                format!(
                    "A(z) x + B(z) u differs from [ts.equations] dx by {rewrite:.2e} (relative) on the region: the quasi-LPV form must equal the dynamics"
                ),
            ));
        }
        if affine > SECTOR_TOLERANCE {
            return Err(e(
                "A",
                format!(
                    "an entry of A(z) or B(z) is not affine in {}: the corner models miss it by {affine:.2e} (relative)",
                    premise_names.join(", ")
                ),
            ));
        }
        let m = self.inputs.len();
        let u_box = vec![
            tsmodel::interval::Interval {
                lo: -sec.u_max,
                hi: sec.u_max
            };
            m
        ];
        let rate = model
            .membership_rate_bound(&u_box)
            .map(|(phi, _)| phi)
            .map_err(|er| er.to_string());
        self.a = model.a.iter().map(matrix_rows).collect();
        self.b = model.b.iter().map(matrix_rows).collect();
        let names: Vec<&str> = self.states.iter().map(|s| s.name.as_str()).collect();
        let mut specs = Vec::new();
        for (k, p) in list.iter().enumerate() {
            let z = model.premise_bounds[k];
            let premise = tsmodel::interval::Expression::parse("premise", &p.expr, &names)
                .map_err(|er| e("premise.expr", er.to_string()))?;
            let first_state = (0..names.len()).find(|&j| premise.uses(j)).unwrap_or(0);
            let sets = vec![
                Membership::Sector {
                    lo: z.lo,
                    hi: z.hi,
                    upper: false,
                },
                Membership::Sector {
                    lo: z.lo,
                    hi: z.hi,
                    upper: true,
                },
            ];
            let spec = PremiseSpec {
                name: p.name.clone(),
                state: first_state + 1,
                expr: Some(p.expr.clone()),
                abs: false,
                measured: p.measured,
                domain: [z.lo, z.hi],
                memberships: Vec::new(),
            };
            specs.push((spec, sets));
        }
        let z = model.premise_bounds[0];
        self.premise = specs[0].0.clone();
        if specs.len() == 1 {
            self.memberships = specs[0].1.clone();
        } else {
            self.grid = specs;
        }
        self.sector_summary = Some(SectorSummary {
            premise_bounds: [z.lo, z.hi],
            premises: (premise_names.iter().zip(&model.premise_bounds))
                .map(|(n, b)| (n.clone(), [b.lo, b.hi]))
                .collect(),
            region: sec.region.clone(),
            rewrite_error: rewrite,
            affine_error: affine,
            assembled_error: f64::NAN,
            samples,
            membership_rate_bound: rate,
        });
        let assembled = self.assembled_error(origin, &sec.region, sec.u_max, samples)?;
        if assembled.is_nan() || assembled > SECTOR_TOLERANCE {
            return Err(e(
                "",
                format!(
                    "the T–S model as assembled (rule matrices, rule base, premise map) differs from [ts.equations] by {assembled:.2e} (relative) on the region, although the construction is exact: an internal error, please report it"
                ),
            ));
        }
        if let Some(summary) = &mut self.sector_summary {
            summary.assembled_error = assembled;
        }
        Ok(())
    }

    /// Worst relative mismatch `|f − f_TS| / (1 + |f|)` of the section's model (as
    /// `sim::run::TsPlant` evaluates it) against `[ts.equations]` on `samples` uniform samples
    /// of `region` plus its corners (up to 2^10, as the construction's own check), inputs uniform in `[−u_max, u_max]`, d = 0.
    fn assembled_error(
        &self,
        origin: &str,
        region: &[[f64; 2]],
        u_max: f64,
        samples: usize,
    ) -> Result<f64, Error> {
        use rand::{Rng, SeedableRng};
        use sim::run::Plant as _;
        let model = self.model(origin)?;
        let premise = self.premise_map(origin)?;
        let Some(eq) = self.equation_plant(origin)? else {
            return Ok(0.0);
        };
        let ts = sim::run::TsPlant {
            model: &model,
            premise: &premise,
        };
        let (n, m, nd) = (model.n(), model.m(), model.nd());
        let mut rng = rand::rngs::StdRng::seed_from_u64(2);
        // the corners as `tsmodel::sector::SectorModel::exactness` takes them
        let corners = 1usize << n.min(10);
        let (mut x, mut u, d) = (vec![0.0; n], vec![0.0; m], vec![0.0; nd]);
        let (mut f, mut g) = (vec![0.0; n], vec![0.0; n]);
        let mut worst = 0.0f64;
        for k in 0..samples + corners {
            for (j, (xj, [lo, hi])) in x.iter_mut().zip(region).enumerate() {
                *xj = if k < samples {
                    rng.random_range(*lo..=*hi)
                } else if (k - samples) >> j & 1 == 1 {
                    *hi
                } else {
                    *lo
                };
            }
            for uk in &mut u {
                *uk = rng.random_range(-u_max..=u_max);
            }
            eq.derivative(&x, &u, &d, &mut f);
            ts.derivative(&x, &u, &d, &mut g);
            if f.iter().any(|v| !v.is_finite()) {
                // the equations themselves are undefined here: the construction's own check
                // (which passed) skips such a sample too; it says nothing of the translation
                continue;
            }
            for (fi, gi) in f.iter().zip(&g) {
                // a model not finite where the equations are (no rule fires) is the worst
                let e = (fi - gi).abs() / (1.0 + fi.abs());
                worst = if e.is_nan() {
                    f64::INFINITY
                } else {
                    worst.max(e)
                };
            }
        }
        Ok(worst)
    }

    /// Derives `A` and `B` of a `[ts.linearization]` case (METHOD.md §11b): the equations of
    /// `[ts.equations]` (disturbances 0) linearised at each operating point by
    /// `tsmodel::linearize` (the Jacobian at the equilibrium, Teixeira–Żak's least change of it
    /// through `f(x_k, 0)` elsewhere). No-op without the section or when already derived.
    ///
    /// # Errors
    /// [`Error::Input`] naming `[ts.linearization]` and the reason: `A` or `B` written beside it,
    /// `[ts.sector]` beside it, no `[ts.equations]`, not one point per membership, a point whose
    /// premise is not at its membership's peak (its rule would fire elsewhere than where it was
    /// linearised) or outside the region, a region that does not contain the equilibrium,
    /// any error of the linearisation (a derivative that does not exist at a point, …).
    pub fn derive_linearization(&mut self, origin: &str) -> Result<(), Error> {
        let Some(lin) = self.linearization.clone() else {
            return Ok(());
        };
        if self.linearization_summary.is_some() {
            return Ok(());
        }
        let e = |key: &str, what: String| section_error(origin, "ts.linearization", key, what);
        if self.sector.is_some() {
            return Err(e(
                "",
                "give [ts.sector] or [ts.linearization], not both".into(),
            ));
        }
        if !self.a.is_empty() || !self.b.is_empty() {
            return Err(e(
                "",
                "A and B are derived here: remove them from [ts] (the memberships and the premise stay)".into(),
            ));
        }
        let Some(eq) = &self.equations else {
            return Err(e(
                "",
                "needs [ts.equations]: the rules are linearisations of the plant's own equations"
                    .into(),
            ));
        };
        let n = self.states.len();
        if lin.points.len() != self.memberships.len() {
            return Err(e(
                "points",
                format!(
                    "{} operating points for {} memberships: one point per rule",
                    lin.points.len(),
                    self.memberships.len()
                ),
            ));
        }
        if !lin.region.is_empty() {
            if lin.region.len() != n {
                return Err(e(
                    "region",
                    format!("{} intervals for {n} states", lin.region.len()),
                ));
            }
            for (s, [lo, hi]) in self.states.iter().zip(&lin.region) {
                if !(lo.is_finite() && hi.is_finite() && lo < hi) {
                    return Err(e(
                        "region",
                        format!("'{}': need finite lo < hi, got [{lo}, {hi}]", s.name),
                    ));
                }
                if !(*lo <= 0.0 && 0.0 <= *hi) {
                    return Err(e(
                        "region",
                        format!(
                            "'{}': [{lo}, {hi}] does not contain the equilibrium 0",
                            s.name
                        ),
                    ));
                }
            }
        }
        // the disturbances enter as inputs of the linearisation, so that ∂f/∂d can be checked
        // against the B_d the case gives (the model's B_d is constant)
        let nd = self.bd.first().map_or(0, Vec::len);
        let m = self.inputs.len();
        let plant = tsmodel::linearize::EquationSet {
            states: self.states.iter().map(|s| s.name.clone()).collect(),
            inputs: (self.inputs.iter().map(|s| s.name.clone()))
                .chain(self.disturbance_names(nd).into_iter().map(|d| d.name))
                .collect(),
            dynamics: eq.dx.clone(),
            constants: eq.parameters.iter().map(|(k, v)| (k.clone(), *v)).collect(),
        };
        let rule_base =
            RuleBase::new(self.memberships.clone()).map_err(|er| err(origin, "memberships", er))?;
        if self.premise.expr.is_none() && !(1..=n).contains(&self.premise.state) {
            return Err(err(
                origin,
                "premise.state",
                format!("must be 1 to {n} (1-based), got {}", self.premise.state),
            ));
        }
        let premise = self.premise_map(origin)?;
        for (k, (x, mu)) in lin.points.iter().zip(&self.memberships).enumerate() {
            if x.len() != n {
                return Err(e(
                    "points",
                    format!("point {} has {} values, expected {n}", k + 1, x.len()),
                ));
            }
            if let Some((s, [lo, hi])) = (self.states.iter().zip(&lin.region))
                .zip(x)
                .find(|((_, [lo, hi]), v)| !(lo..=hi).contains(v))
                .map(|((s, r), _)| (s, r))
            {
                return Err(e(
                    "points",
                    format!(
                        "point {} is outside the region in '{}' ([{lo}, {hi}])",
                        k + 1,
                        s.name
                    ),
                ));
            }
            use tsmodel::PremiseMap as _;
            let xi = premise.premise(x, &[]);
            // the rule must fire alone there (weight 1), so the model at x_k is A_k x_k
            let alone = rule_base.weights(xi).is_ok_and(|w| w[k] >= 1.0 - 1e-9);
            if !alone {
                return Err(e(
                    "points",
                    format!(
                        "point {} has premise {} = {xi}, where rule {} does not fire alone (its membership peaks at {}): a rule must be linearised where it fires",
                        k + 1,
                        self.premise.name,
                        k + 1,
                        mu.peak()
                    ),
                ));
            }
        }
        let rules = tsmodel::linearize::linearize(&plant, &lin.points)
            .map_err(|er| e("", er.to_string()))?;
        for (k, full) in rules.b.iter().enumerate() {
            for (i, row) in self.bd.iter().enumerate() {
                for (c, &given) in row.iter().enumerate() {
                    let derived = full[(i, m + c)];
                    if (derived - given).abs() > 1e-9 * (1.0 + given.abs()) {
                        return Err(e(
                            "",
                            format!(
                                "Bd[{}][{}] = {given} in [ts], but the equations give ∂dx[{}]/∂{} = {derived} at operating point {}: the disturbance enters as B_d d",
                                i + 1,
                                c + 1,
                                i + 1,
                                self.disturbance_names(nd)[c].name,
                                k + 1
                            ),
                        ));
                    }
                }
            }
        }
        self.a = rules.a.iter().map(matrix_rows).collect();
        self.b = rules
            .b
            .iter()
            .map(|full| matrix_rows(&full.columns(0, m).into_owned()))
            .collect();
        self.linearization_summary = Some(LinearizationSummary {
            points: lin.points.clone(),
            region: lin.region.clone(),
            dropped_offsets: rules.dropped_offsets,
        });
        Ok(())
    }
}
