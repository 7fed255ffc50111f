//! The laws that run on the observer bank in the sampled loop (METHOD.md §10a): every hypothesis'
//! observer runs all the time; FTC reads the decided hypothesis' estimate, `u = Σ_k μ̂_k K_k C_c
//! x̂_h` (a switch only changes which estimate is read: bumpless); no FTC reads the raw sensors
//! the controller was designed for, `u = Σ_k μ̂_k K_k y_c`; u = 0 applies nothing. The bank runs
//! under every law, so the trace shows what it decides in each. Allocation-free per sample.

use super::ObserverBank;
use crate::sampled::SampledLaw;
use crate::SimError;
use nalgebra::DMatrix;
use tsmodel::{PremiseMap, RuleBase};

/// Which law a [`BankController`] applies.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum BankLaw {
    /// FTC: the controller reads its outputs from the decided hypothesis' estimate.
    Ftc,
    /// No FTC: the controller reads its sensors as they are.
    NoFtc,
    /// u = 0.
    OpenLoop,
}

/// The residual statistics after the warm-up that a fault-free calibration run collects
/// (METHOD.md §10a): per hypothesis the largest filtered residual ρ_k and spread σ_k, and, when
/// asked for, every (e, ρ_k) pair with the sum of the excitation e.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ResidualStatistics {
    /// max ρ_k after the warm-up.
    pub peaks: Vec<f64>,
    /// max σ_k after the warm-up.
    pub spread_peaks: Vec<f64>,
    /// Per hypothesis the (e, ρ_k) samples after the warm-up (empty unless collected).
    pub points: Vec<Vec<(f64, f64)>>,
    /// Σ e over those samples.
    pub excitation_sum: f64,
    /// Their number.
    pub samples: usize,
}

/// A law on the bank: the controller gains, what the controller reads, and the bank itself.
pub struct BankController<'a, M: PremiseMap> {
    bank: ObserverBank,
    premise: &'a M,
    rules: &'a RuleBase,
    law: BankLaw,
    gains: &'a [DMatrix<f64>],
    read: &'a DMatrix<f64>,
    rows: &'a [usize],
    sensors: Vec<Vec<usize>>,
    common_gain: bool,
    n: usize,
    warmup: f64,
    collect_points: bool,
    estimate: Vec<f64>,
    yc: Vec<f64>,
    mu: Vec<f64>,
    stats: ResidualStatistics,
}

impl<'a, M: PremiseMap> BankController<'a, M> {
    /// A law on `bank`. `gains` K_k (m × q, one per rule or one common), `read` C_c (q × n: the
    /// controller's outputs from the state estimate), `rows` the q sensors of y those outputs are
    /// (no FTC reads them raw), `sensors[h]` hypothesis h's sensors (its fault estimates, in that
    /// order, follow the state in its estimate). With `collect_points` the (e, ρ_k) samples after
    /// the warm-up are kept ([`ResidualStatistics::points`]).
    ///
    /// # Errors
    /// [`SimError::Design`] for sizes that do not fit.
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        bank: ObserverBank,
        premise: &'a M,
        rules: &'a RuleBase,
        law: BankLaw,
        gains: &'a [DMatrix<f64>],
        read: &'a DMatrix<f64>,
        rows: &'a [usize],
        sensors: Vec<Vec<usize>>,
        collect_points: bool,
    ) -> Result<Self, SimError> {
        let n = read.ncols();
        let q = read.nrows();
        let m = gains.first().map_or(0, DMatrix::nrows);
        let k = bank.len();
        if gains.is_empty()
            || gains.iter().any(|g| g.shape() != (m, q))
            || (gains.len() != 1 && gains.len() != rules.rules())
            || rows.len() != q
            || sensors.len() != k
        {
            return Err(SimError::Design(format!(
                "bank law: {} gains (each m × {q}, one or one per rule of {}), {} rows read, {} hypotheses for a bank of {k}",
                gains.len(),
                rules.rules(),
                rows.len(),
                sensors.len()
            )));
        }
        let common_gain = gains.windows(2).all(|w| (&w[0] - &w[1]).amax() == 0.0);
        Ok(Self {
            warmup: bank.params().warmup,
            stats: ResidualStatistics {
                peaks: vec![0.0; k],
                spread_peaks: vec![0.0; k],
                points: vec![Vec::new(); if collect_points { k } else { 0 }],
                ..Default::default()
            },
            bank,
            premise,
            rules,
            law,
            gains,
            read,
            rows,
            sensors,
            common_gain,
            n,
            collect_points,
            estimate: vec![0.0; n],
            yc: vec![0.0; q],
            mu: vec![0.0; rules.rules()],
        })
    }

    /// The bank.
    pub fn bank(&self) -> &ObserverBank {
        &self.bank
    }

    /// The residual statistics collected so far.
    pub fn statistics(&self) -> &ResidualStatistics {
        &self.stats
    }
}

impl<M: PremiseMap> SampledLaw for BankController<'_, M> {
    /// `rho_k` (filtered residual), `tau_k` (its threshold), `excitation (rad/s)`, `decision`
    /// (0-based hypothesis), `detected`, `sigma_k` (spread), `alarm_k`.
    fn extra_columns(&self) -> Vec<String> {
        let k = self.bank.len();
        let mut c: Vec<String> = (1..=k).map(|j| format!("rho{j}")).collect();
        c.extend((1..=k).map(|j| format!("tau{j}")));
        c.push("excitation (rad/s)".into());
        c.push("decision".into());
        c.push("detected".into());
        c.extend((1..=k).map(|j| format!("sigma{j}")));
        c.extend((1..=k).map(|j| format!("alarm{j}")));
        c
    }

    fn output(&mut self, _t: f64, y: &[f64], known: &[f64], u: &mut [f64]) -> Result<(), SimError> {
        self.bank.observe(y)?;
        let est = self.bank.estimate_of(self.bank.decision());
        self.estimate.copy_from_slice(&est[..self.n]);
        match self.law {
            BankLaw::OpenLoop => {
                u.iter_mut().for_each(|v| *v = 0.0);
                return Ok(());
            }
            BankLaw::Ftc => {
                for (i, yc) in self.yc.iter_mut().enumerate() {
                    *yc = (0..self.n).map(|j| self.read[(i, j)] * est[j]).sum();
                }
            }
            BankLaw::NoFtc => {
                for (yc, &row) in self.yc.iter_mut().zip(self.rows) {
                    *yc = y[row];
                }
            }
        }
        let gain_times = |k: &DMatrix<f64>, i: usize, yc: &[f64]| -> f64 {
            (0..yc.len()).map(|j| k[(i, j)] * yc[j]).sum()
        };
        if self.common_gain {
            for (i, ui) in u.iter_mut().enumerate() {
                *ui = gain_times(&self.gains[0], i, &self.yc);
            }
        } else {
            // the law's weights from the estimate and the known input (u is being decided)
            crate::run::weights_of(
                self.premise,
                self.rules,
                (&self.estimate, known),
                None,
                &mut self.mu,
            )
            .map_err(|e| SimError::Runtime(format!("bank law weights: {e}")))?;
            for (i, ui) in u.iter_mut().enumerate() {
                *ui = (self.mu.iter().zip(self.gains))
                    .map(|(w, k)| w * gain_times(k, i, &self.yc))
                    .sum();
            }
        }
        Ok(())
    }

    fn state_estimate(&self) -> &[f64] {
        &self.estimate
    }

    /// One channel per sensor: the decided hypothesis' estimate of the fault on each of its
    /// sensors, 0 on the others.
    fn fault_estimate(&self, out: &mut [f64]) {
        out.iter_mut().for_each(|v| *v = 0.0);
        let h = self.bank.decision();
        let est = self.bank.estimate_of(h);
        for (i, &sensor) in self.sensors[h].iter().enumerate() {
            if let (Some(slot), Some(&v)) = (out.get_mut(sensor), est.get(self.n + i)) {
                *slot = v;
            }
        }
    }

    fn record(&self, row: &mut Vec<f64>) {
        let b = &self.bank;
        let k = b.len();
        row.extend((0..k).map(|j| b.residual(j)));
        row.extend((0..k).map(|j| b.threshold(j)));
        row.push(b.excitation());
        row.push(b.decision() as f64);
        row.push(if b.detected() { 1.0 } else { 0.0 });
        row.extend((0..k).map(|j| b.spread(j)));
        row.extend((0..k).map(|j| if b.alarm(j) { 1.0 } else { 0.0 }));
    }

    fn advance(&mut self, t: f64, y: &[f64], u_tot: &[f64], h: f64) -> Result<(), SimError> {
        self.bank.step(self.premise, y, u_tot, h)?;
        if t >= self.warmup {
            let b = &self.bank;
            for k in 0..b.len() {
                self.stats.peaks[k] = self.stats.peaks[k].max(b.residual(k));
                self.stats.spread_peaks[k] = self.stats.spread_peaks[k].max(b.spread(k));
            }
            if self.collect_points {
                let e = b.excitation();
                for (k, pts) in self.stats.points.iter_mut().enumerate() {
                    pts.push((e, b.residual(k)));
                }
                self.stats.excitation_sum += e;
                self.stats.samples += 1;
            }
        }
        Ok(())
    }
}
