//! design.json read back: parsed, every stored matrix checked against the plant (a hand-edited
//! file is bad input, never a panic), and the certificate of raw matrices (`certify_matrices`).

use super::*;

/// Reads a design.json written by `tsftc design` or `tsftc run`.
///
/// # Errors
/// [`Error::Read`] or [`Error::Json`], naming the file.
pub fn read_design_file(path: &std::path::Path) -> Result<DesignFile, Error> {
    let text = std::fs::read_to_string(path).map_err(|source| Error::Read {
        path: path.to_path_buf(),
        source,
    })?;
    parse_design(path, &text)
}

/// Parses design.json text; `origin` names it in errors.
///
/// # Errors
/// [`Error::Json`] naming the origin, the line and the field.
pub fn parse_design(origin: &std::path::Path, text: &str) -> Result<DesignFile, Error> {
    let design: DesignFile = serde_json::from_str(text).map_err(|source| {
        // other files of tsftc's handed to `verify` by mistake: say what they are and what to
        // do instead of only naming the first missing field
        let value: Option<serde_json::Value> = serde_json::from_str(text).ok();
        let has = |k: &str| value.as_ref().and_then(|v| v.get(k)).is_some();
        let instead = if has("feasible") && !has("plant") {
            Some("the answer of `tsftc synth controller|observer` (one stage's gains, without the plant and the other stage)")
        } else if has("A") && !has("plant") {
            Some("a MODEL.json (raw matrices, for `tsftc analyze` and `tsftc synth`)")
        } else {
            None
        };
        match instead {
            Some(what) => Error::Input(format!(
                "{}: this is {what}, not a design.json: `verify` re-checks a design.json written \
                 by `tsftc design` or `tsftc run` (plant, observer and gains together); to design \
                 on your own matrices, write them into a case's [ts] section (docs/guide/ts.md, \"Bring \
                 your own T–S model\") and run `tsftc design CASE.toml`",
                origin.display()
            )),
            None => Error::Json {
                path: origin.to_path_buf(),
                what: "design file",
                source,
            },
        }
    })?;
    design.check().map_err(|what| {
        Error::Input(format!(
            "{}: not a consistent design file: {what}",
            origin.display()
        ))
    })?;
    Ok(design)
}

impl DesignFile {
    /// Checks that the stored observer and gains fit the stored plant (which is itself checked
    /// when read): every matrix the certificate (§6) and the runtime (§4) multiply, with its
    /// shape and finite entries, so a hand-edited file is an input error, never a panic.
    ///
    /// # Errors
    /// The first matrix that does not fit, with its shape and the expected one.
    pub fn check(&self) -> Result<(), String> {
        check_parts(
            &self.plant,
            &self.observer,
            &self.controller.k,
            self.certificate_margin,
        )?;
        if let Some(mp) = &self.measured_premise {
            mp.check(&self.plant)?;
        }
        Ok(())
    }
}

impl MeasuredPremise {
    /// What makes the certificate's restriction to `j = rule(i)` sound (METHOD.md §6a): each
    /// row reads its state exactly (`rows[i] C = e_{states[i]}ᵀ`) and no fault reaches it
    /// (`rows[i] D_f = 0`), to 1e-9 of the rows' size. A hand-edited design file that breaks
    /// either is refused rather than certified on vertices it no longer has.
    ///
    /// # Errors
    /// The first row that fails, in words.
    pub fn check(&self, plant: &Plant) -> Result<(), String> {
        let (n, p) = (plant.c.ncols(), plant.c.nrows());
        if plant.outputs.is_some() {
            // with rule-dependent outputs (§3d) rows · y also carries C_j − C and D_j u
            return Err(
                "measured_premise: the plant has rule-dependent outputs, which a fixed reading of y does not measure".into(),
            );
        }
        if self.rows.shape() != (self.states.len(), p) || self.rows.iter().any(|v| !v.is_finite()) {
            return Err(format!(
                "measured_premise: rows are {}×{}, expected {}×{p} and finite",
                self.rows.nrows(),
                self.rows.ncols(),
                self.states.len()
            ));
        }
        for (i, &j) in self.states.iter().enumerate() {
            if j >= n {
                return Err(format!("measured_premise: state {} of {n}", j + 1));
            }
            // relative to the sizes of the row and of each column it meets, so a tiny D_f
            // column cannot pass a row that is not blind to it
            let row = self.rows.row(i);
            let rn = row.norm();
            let reads = row * &plant.c;
            let faults = row * &plant.df;
            let off = (0..n)
                .map(|c| {
                    let want = if c == j { 1.0 } else { 0.0 };
                    (reads[c] - want).abs() / (1.0f64).max(rn * plant.c.column(c).norm())
                })
                .fold(0.0, f64::max);
            let leak = (0..plant.df.ncols())
                .map(|c| faults[c].abs() / (rn * plant.df.column(c).norm()).max(f64::MIN_POSITIVE))
                .fold(0.0, f64::max);
            if off > 1e-9 || leak > 1e-9 {
                return Err(format!(
                    "measured_premise: row {} does not read state {} from fault-free sensors (relative |row·C − e| = {off:.1e}, |row·D_f| = {leak:.1e})",
                    i + 1,
                    j + 1
                ));
            }
        }
        Ok(())
    }
}

/// Shapes and finiteness of an observer and gains against the plant they were made for (see
/// [`DesignFile::check`]).
fn check_parts(
    p: &Plant,
    o: &ObserverDesign,
    k: &[DMatrix<f64>],
    margin: f64,
) -> Result<(), String> {
    let (r, n) = (p.a.len(), p.a[0].nrows());
    let (m, q, s) = (p.b[0].ncols(), p.c.nrows(), p.df.ncols());
    let ne = n + s;
    let fits = |what: String, mat: &nalgebra::DMatrix<f64>, rows: usize, cols: usize| {
        if mat.shape() != (rows, cols) {
            Err(format!(
                "{what} is {}×{}, expected {rows}×{cols}",
                mat.nrows(),
                mat.ncols()
            ))
        } else if mat.iter().any(|v| !v.is_finite()) {
            Err(format!("{what} holds a non-finite number"))
        } else {
            Ok(())
        }
    };
    let count = |what: &str, len: usize| {
        if len == r {
            Ok(())
        } else {
            Err(format!("{what}: {len} matrices for {r} rules"))
        }
    };
    count("observer.M", o.m.len())?;
    count("observer.N", o.n.len())?;
    count("observer.Bbar", o.b_bar.len())?;
    count("controller.K", k.len())?;
    fits("observer.T".into(), &o.t, ne, ne)?;
    fits("observer.H".into(), &o.h, ne, q)?;
    fits("observer.Ibar".into(), &o.i_bar, ne, n)?;
    for j in 0..r {
        fits(format!("observer.M[{j}]"), &o.m[j], ne, ne)?;
        fits(format!("observer.N[{j}]"), &o.n[j], ne, q)?;
        fits(format!("observer.Bbar[{j}]"), &o.b_bar[j], ne, m)?;
        fits(format!("controller.K[{j}]"), &k[j], m, q)?;
    }
    if !(margin.is_finite() && margin >= 0.0) {
        return Err(format!(
            "certificate margin = {margin}: must be finite and ≥ 0"
        ));
    }
    // rule-dependent outputs (§3d): the runtime's x̂-form and the certificate read the same
    // stored Ã_j, K_j, C̃_l; a design for such a plant must carry them, and the other way round
    match (&p.outputs, &o.rule_outputs) {
        (None, None) => {}
        (Some(_), None) => {
            return Err("the plant has rule-dependent outputs (plant.outputs) but observer.rule_outputs is missing: the observer could only run on one C, which is not what was certified".into())
        }
        (None, Some(_)) => {
            return Err("observer.rule_outputs is given but the plant has one C (no plant.outputs)".into())
        }
        (Some(_), Some(ro)) => {
            count("observer.rule_outputs.a_tilde", ro.a_tilde.len())?;
            count("observer.rule_outputs.c_tilde", ro.c_tilde.len())?;
            count("observer.rule_outputs.d_tilde", ro.d_tilde.len())?;
            count("observer.K", o.k.len())?;
            for j in 0..r {
                fits(format!("observer.rule_outputs.a_tilde[{j}]"), &ro.a_tilde[j], ne, ne)?;
                fits(format!("observer.rule_outputs.c_tilde[{j}]"), &ro.c_tilde[j], q, n)?;
                fits(format!("observer.rule_outputs.d_tilde[{j}]"), &ro.d_tilde[j], q, m)?;
                fits(format!("observer.K[{j}]"), &o.k[j], ne, q)?;
                // the certificate takes no feedthrough (§6b); the runtime would use this one
                if ro.d_tilde[j].iter().any(|v| *v != 0.0) {
                    return Err(format!(
                        "observer.rule_outputs.d_tilde[{j}] is not zero: the certificate of METHOD.md §6b takes rule-dependent outputs without feedthrough"
                    ));
                }
            }
        }
    }
    Ok(())
}

/// The closed-loop certificate (METHOD.md §6) of an observer and gains designed on raw
/// matrices (`pipeline::synth`), for the FTC law: the plant is the model's, checked as a model
/// file is, and the parts are checked against it.
///
/// # Errors
/// [`Error::Input`] when the model lacks `B`, `C`, `B_d` or `D_f` or the parts do not fit it;
/// synthesis errors of the certificate.
pub fn certify_matrices(
    m: &crate::matrices::model_file::ModelFile,
    origin: &str,
    observer: &ObserverDesign,
    k: &[DMatrix<f64>],
    margin: f64,
) -> Result<Certificate, Error> {
    let need = |what: &str| Error::Input(format!("{origin}: the certificate needs {what}"));
    let plant = Plant::new(
        m.a.clone(),
        m.b.clone().ok_or_else(|| need("B"))?,
        m.c.clone().ok_or_else(|| need("C"))?,
        m.bd.clone().ok_or_else(|| need("Bd"))?,
        m.df.clone().ok_or_else(|| need("Df"))?,
        None,
    )?;
    check_parts(&plant, observer, k, margin).map_err(|w| Error::Input(format!("{origin}: {w}")))?;
    Ok(certify(
        &closed_loop(&plant, observer, k, false),
        Law::Ftc,
        None,
        margin,
    )?)
}
