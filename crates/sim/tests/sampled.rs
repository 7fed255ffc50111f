//! The sampled loop against the exact zero-order-hold discretisation of a linear plant: with u
//! held over each sample, `x_{k+1} = e^{A h} x_k + (∫_0^h e^{A s} ds) B u_k` — computed here from
//! the matrix exponential of the augmented matrix [[A, B], [0, 0]] (Van Loan), not by the loop's
//! RK4. The plant is the classic sampled-data benchmark ẋ = [0 1; 0 −0.1] x + [0; 0.1] u,
//! u = −[3.75 11.5] x(t_k) (Zhang, Branicky & Phillips 2001; Fridman 2010).

use nalgebra::{DMatrix, DVector};
use sim::run::{Plant, Scenario, Stuck};
use sim::sampled::{simulate_sampled, LinearSensors, SampledLaw, SampledSetup};
use sim::signal::Signal;
use sim::trace::Signals;
use sim::SimError;
use tsmodel::{Membership, PremiseMap, RuleBase};

struct Linear {
    a: DMatrix<f64>,
    b: DMatrix<f64>,
}

impl Plant for Linear {
    fn n(&self) -> usize {
        2
    }
    fn derivative(&self, x: &[f64], u: &[f64], _d: &[f64], dx: &mut [f64]) {
        let v = &self.a * DVector::from_column_slice(x) + &self.b * u[0];
        dx.copy_from_slice(v.as_slice());
    }
}

/// u = −K y, y the full state: a static law reads its sample and holds nothing else.
struct StateFeedback {
    k: [f64; 2],
    last_y: Vec<f64>,
}

impl SampledLaw for StateFeedback {
    fn extra_columns(&self) -> Vec<String> {
        vec!["y1 read".into()]
    }
    fn output(
        &mut self,
        _t: f64,
        y: &[f64],
        _known: &[f64],
        u: &mut [f64],
    ) -> Result<(), SimError> {
        self.last_y = y.to_vec();
        u[0] = -(self.k[0] * y[0] + self.k[1] * y[1]);
        Ok(())
    }
    fn state_estimate(&self) -> &[f64] {
        &self.last_y
    }
    fn fault_estimate(&self, out: &mut [f64]) {
        out.iter_mut().for_each(|v| *v = 0.0);
    }
    fn record(&self, row: &mut Vec<f64>) {
        row.push(self.last_y[0]);
    }
    fn advance(&mut self, _t: f64, _y: &[f64], _u: &[f64], _h: f64) -> Result<(), SimError> {
        Ok(())
    }
}

struct Zero;
impl PremiseMap for Zero {
    fn premise(&self, _x: &[f64], _u: &[f64]) -> f64 {
        0.0
    }
}

fn benchmark() -> Linear {
    Linear {
        a: DMatrix::from_row_slice(2, 2, &[0.0, 1.0, 0.0, -0.1]),
        b: DMatrix::from_row_slice(2, 1, &[0.0, 0.1]),
    }
}

/// Φ = e^{A h}, Γ = ∫_0^h e^{A s} ds B from one exponential of [[A, B], [0, 0]] h.
fn zoh(p: &Linear, h: f64) -> (DMatrix<f64>, DMatrix<f64>) {
    let mut m = DMatrix::zeros(3, 3);
    m.view_mut((0, 0), (2, 2)).copy_from(&(&p.a * h));
    m.view_mut((0, 2), (2, 1)).copy_from(&(&p.b * h));
    let e = m.exp();
    (
        e.view((0, 0), (2, 2)).into_owned(),
        e.view((0, 2), (2, 1)).into_owned(),
    )
}

fn scenario(duration: f64, faults: Vec<Signal>, stuck: Vec<Stuck>) -> Scenario {
    Scenario {
        duration,
        step: 1e-3,
        x0: vec![1.0, 0.0],
        known_input: vec![Signal::Constant { value: 0.0 }],
        disturbance: vec![Signal::Constant { value: 0.0 }],
        faults,
        stuck,
    }
}

fn run(h: f64, sc: &Scenario, df: &DMatrix<f64>) -> sim::trace::Trace {
    let plant = benchmark();
    let c = DMatrix::identity(2, 2);
    // two sector rules of a premise that is always 0: their weights are ½ and ½ (only traced)
    let rules = RuleBase::new(vec![
        Membership::Sector {
            lo: -1.0,
            hi: 1.0,
            upper: false,
        },
        Membership::Sector {
            lo: -1.0,
            hi: 1.0,
            upper: true,
        },
    ])
    .unwrap();
    let s = df.ncols();
    let signals = Signals::new(&[("x1", ""), ("x2", "")], &vec![""; s], &[""], &[""]);
    let compiled = sc.compile(2, 1, 1, s).unwrap();
    let (trace, _) = simulate_sampled(SampledSetup {
        plant: &plant,
        sensors: &LinearSensors(&c),
        premise: &Zero,
        rules: &rules,
        df,
        law: StateFeedback {
            k: [3.75, 11.5],
            last_y: vec![0.0; 2],
        },
        scenario: &compiled,
        with_faults: true,
        sample: h,
        signals: &signals,
    })
    .unwrap();
    trace
}

#[test]
fn the_sampled_loop_is_the_exact_zero_order_hold_recursion() {
    let plant = benchmark();
    let k = DMatrix::from_row_slice(1, 2, &[3.75, 11.5]);
    for h in [0.05, 0.3, 1.0, 1.7] {
        let sc = scenario(20.0, vec![Signal::Constant { value: 0.0 }], Vec::new());
        let df = DMatrix::from_row_slice(2, 1, &[0.0, 1.0]);
        let trace = run(h, &sc, &df);
        let (phi, gamma) = zoh(&plant, h);
        let closed = &phi - &gamma * &k;
        let mut x = DVector::from_column_slice(&[1.0, 0.0]);
        let (x1, x2, u) = (trace.column("x1"), trace.column("x2"), trace.column("u1"));
        assert_eq!(x1.len(), (20.0 / h).round() as usize + 1);
        let mut worst = 0.0f64;
        for i in 0..x1.len() {
            worst = worst.max((x1[i] - x[0]).abs()).max((x2[i] - x[1]).abs());
            // u is the law's value at the sample (the trace's own state), then held
            assert!(
                (u[i] + 3.75 * x1[i] + 11.5 * x2[i]).abs() < 1e-12,
                "h {h} sample {i}"
            );
            x = &closed * x;
        }
        // RK4 at the scenario's 1 ms step: errors of order (1e-3)⁴ per unit time
        assert!(
            worst < 1e-9,
            "h = {h}: max deviation {worst:.3e} from the ZOH recursion"
        );
    }
}

#[test]
fn faults_enter_the_sensors_and_a_stuck_sensor_holds_its_reading() {
    // a bias of 0.2 on sensor 2 from t = 1 s; sensor 1 stuck on [2, 3)
    let fault = Signal::Step {
        at: 1.0,
        before: 0.0,
        after: 0.2,
    };
    let stuck = vec![Stuck {
        sensor: 1,
        from: 2.0,
        to: 3.0,
    }];
    let sc = scenario(4.0, vec![fault], stuck);
    let df = DMatrix::from_row_slice(2, 1, &[0.0, 1.0]);
    let trace = run(0.01, &sc, &df);
    let (t, x1, f1, read) = (
        trace.column("t (s)"),
        trace.column("x1"),
        trace.column("f1"),
        trace.column("y1 read"),
    );
    let held = read[t.iter().position(|&v| v >= 2.0 - 1e-9).unwrap()];
    for i in 0..t.len() {
        // the effective fault is what the sensors read beyond the truth, channel by channel
        let expect = if t[i] >= 1.0 { 0.2 } else { 0.0 };
        assert!(
            (f1[i] - expect).abs() < 1e-12,
            "t = {}: f1 = {}",
            t[i],
            f1[i]
        );
        if (2.0..3.0 - 1e-9).contains(&t[i]) {
            assert_eq!(read[i], held, "t = {}", t[i]);
        } else {
            assert_eq!(read[i], x1[i], "t = {}", t[i]);
        }
    }
    // the law saw the faulty second sensor: the trajectory differs from the fault-free one
    let clean = run(
        0.01,
        &scenario(4.0, vec![Signal::Constant { value: 0.0 }], Vec::new()),
        &df,
    );
    let last = x1.len() - 1;
    assert!((clean.column("x1")[last] - x1[last]).abs() > 1e-3);
}
