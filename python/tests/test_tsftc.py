"""The Python bindings: their own behaviour, and cross-checks against independent computations
(closed forms, numpy eigenvalues, scipy when installed, the command line's own files)."""

import json
import os
import pathlib
import shutil
import subprocess
import threading
import time

import numpy as np
import pytest

import tsftc

REPO = pathlib.Path(__file__).resolve().parents[2]

# The paper case's fitted T–S vertices (tsftc fit, rounded) with its two gyros.
PAPER_A = [
    np.array([[-11.5110, -1.0161], [-3.2176, -8.9947]]),
    np.array([[-0.6237, -0.9963], [0.7350, -0.4828]]),
]
PAPER_B = [np.array([[5.6540], [73.5020]]), np.array([[0.2700], [3.5097]])]
TWO_GYROS = np.array([[0.0, 1.0], [0.0, 1.0]])
PAPER_BD = np.array([[0.0], [1.0 / 3.0]])


def tanaka_wang(a, b):
    """Tanaka & Wang's two-rule relaxed-stability example, parameterised."""
    A = [np.array([[2.0, -10.0], [1.0, 0.0]]), np.array([[a, -10.0], [1.0, 0.0]])]
    B = [np.array([[1.0], [0.0]]), np.array([[b], [0.0]])]
    return A, B


def cli_binary():
    """The command line built from this checkout (CI builds it in release), or None."""
    env = os.environ.get("TSFTC_BIN")
    if env:
        return env
    for profile in ("release", "debug"):
        p = REPO / "target" / profile / "tsftc"
        if p.exists():
            return str(p)
    return shutil.which("tsftc")


# ---- analyze -----------------------------------------------------------------------------


def test_first_order_l2_gain_is_the_closed_form():
    # ẋ = −a x + d, z = x: ‖G‖∞ = 1/a
    a = 2.5
    r = tsftc.analyze(np.array([[-a]]), Bd=np.array([[1.0]]))
    assert r["l2_status"] == "verified"
    assert r["quadratically_stable"] is True
    assert abs(r["l2_gain"] - 1.0 / a) <= 1e-9
    assert abs(r["decay_rate"] - a) <= 1e-3 * a
    assert r["rules"] == 1 and r["n"] == 1


def test_analyze_keys_are_the_cli_contract():
    r = tsftc.analyze(PAPER_A, B=PAPER_B, C=TWO_GYROS, Bd=PAPER_BD)
    for key in [
        "rules",
        "n",
        "inputs",
        "outputs",
        "vertex_eigenvalues",
        "vertices_hurwitz",
        "quadratically_stable",
        "decay_rate",
        "l2_gain",
        "l2_status",
        "lmi",
        "l2_lmi",
    ]:
        assert key in r, key
    assert r["rules"] == 2 and r["inputs"] == 1 and r["outputs"] == 2
    # eigenvalues against numpy's
    for ev, A in zip(r["vertex_eigenvalues"], PAPER_A):
        ours = np.sort_complex(np.array([complex(re, im) for re, im in ev]))
        ref = np.sort_complex(np.linalg.eigvals(A))
        assert np.allclose(ours, ref, atol=1e-10)


def test_unstable_model_has_no_gain_and_says_why():
    r = tsftc.analyze(np.array([[0.7, 0.0], [0.0, -1.0]]), Bd=np.array([[1.0], [0.0]]))
    assert r["l2_gain"] is None
    assert r["l2_status"] == "not-quadratically-stable"


def random_stable(rng, n):
    g = rng.uniform(-1, 1, (n, n))
    return g - np.eye(n) * (max(np.linalg.eigvals(g).real) + rng.uniform(0.05, 1.0))


def sweep_peak(A, Bd, Cz, w):
    """max over w of σ_max(Cz (jωI − A)⁻¹ Bd), by dense linear solves in numpy."""
    n = A.shape[0]
    return max(
        np.linalg.svd(Cz @ np.linalg.solve(1j * wk * np.eye(n) - A, Bd), compute_uv=False)[0]
        for wk in w
    )


def test_hinf_against_a_dense_numpy_sweep():
    rng = np.random.default_rng(7)
    w = np.concatenate([[0.0], np.logspace(-3, 3, 6001)])
    for _ in range(10):
        n = int(rng.integers(2, 6))
        A, Bd, Cz = random_stable(rng, n), rng.uniform(-1, 1, (n, 1)), rng.uniform(-1, 1, (2, n))
        r = tsftc.analyze(A, Bd=Bd, Cz=Cz)
        assert r["l2_status"] == "verified"
        peak = sweep_peak(A, Bd, Cz, w)
        # the grid can only miss the peak from below
        assert r["l2_gain"] >= peak * (1 - 1e-9)
        assert r["l2_gain"] <= peak * (1 + 1e-2)


def test_hinf_against_scipy_frequency_response():
    signal = pytest.importorskip("scipy.signal")
    rng = np.random.default_rng(11)
    w = np.logspace(-3, 3, 20001)
    for _ in range(10):
        n = int(rng.integers(2, 6))
        A, Bd, Cz = random_stable(rng, n), rng.uniform(-1, 1, (n, 1)), rng.uniform(-1, 1, (2, n))
        r = tsftc.analyze(A, Bd=Bd, Cz=Cz)
        # one SISO response per output; σ_max of a column is its Euclidean norm
        H = [signal.freqresp(signal.StateSpace(A, Bd, Cz[i : i + 1], [[0.0]]), w)[1] for i in range(2)]
        peak = np.max(np.sqrt(np.abs(H[0]) ** 2 + np.abs(H[1]) ** 2))
        assert r["l2_gain"] >= peak * (1 - 1e-9)
        assert r["l2_gain"] <= peak * (1 + 1e-3)


# ---- synthesis ---------------------------------------------------------------------------


def test_controller_gains_stabilise_every_closed_loop_pair():
    A, B = tanaka_wang(2.5, 25.0)
    C = np.eye(2)
    d = tsftc.synth_controller(A, B, C, decay=0.0)
    assert d["feasible"] is True
    K = [np.array(k) for k in d["K"]]
    for Aj, Bj in zip(A, B):
        for Kk in K:
            assert max(np.linalg.eigvals(Aj + Bj @ Kk @ C).real) < 0.0
    assert d["lmi"]["verified"] is True


def test_tuan_accepts_whatever_all_pairs_accepts():
    C = np.eye(2)
    for a in (-5.0, 0.0, 5.0):
        for b in (-5.0, 5.0, 25.0):
            A, B = tanaka_wang(a, b)
            try:
                tsftc.synth_controller(A, B, C, relaxation="all-pairs", decay=0.0)
            except tsftc.DesignError:
                continue
            tsftc.synth_controller(A, B, C, relaxation="tuan", decay=0.0)


def test_paper_observer_controller_and_certificate_from_numpy():
    obs = tsftc.synth_observer(PAPER_A, PAPER_B, TWO_GYROS, PAPER_BD, np.eye(2))
    assert obs["feasible"] is True
    assert obs["gamma"] > 0 and obs["lambda"] > 0
    ctl = tsftc.synth_controller(PAPER_A, PAPER_B, TWO_GYROS, decay=0.5)
    cert = tsftc.certify(
        A=PAPER_A, B=PAPER_B, C=TWO_GYROS, Bd=PAPER_BD, Df=np.eye(2), observer=obs, controller=ctl
    )
    assert cert["verified"] is True and 0 < cert["eta"] < 10
    # a destabilising gain is refused by the certificate
    bad = {"K": [[[5.0, 5.0]], [[5.0, 5.0]]]}
    with pytest.raises(tsftc.DesignError):
        tsftc.certify(A=PAPER_A, B=PAPER_B, C=TWO_GYROS, Bd=PAPER_BD, Df=np.eye(2), observer=obs, controller=bad)
    # the §3a identity: the error dynamics contain eig(A_j)
    for ev, A in zip(obs["error_eigenvalues"], PAPER_A):
        ours = [complex(re, im) for re, im in ev]
        for lam in np.linalg.eigvals(A):
            assert min(abs(lam - z) for z in ours) < 1e-6


def test_defaults_are_the_librarys():
    assert tsftc.DEFAULTS["observer"]["structure"] == "paper"
    assert tsftc.DEFAULTS["controller"]["decay"] == 0.5


# ---- errors ------------------------------------------------------------------------------


def test_bad_input_is_a_value_error_naming_the_argument():
    with pytest.raises(ValueError, match="A"):
        tsftc.analyze(np.array([[np.nan]]))
    with pytest.raises(ValueError, match="Bd"):
        tsftc.analyze(np.eye(2) * -1.0, Bd=np.ones((3, 1)))
    with pytest.raises(ValueError, match="relaxation"):
        tsftc.synth_controller(*tanaka_wang(2.5, 25.0), np.eye(2), relaxation="nope")
    with pytest.raises(ValueError, match="no-such-case"):
        tsftc.design("no-such-case")


def test_infeasible_design_is_a_design_error():
    # B = 0 cannot stabilise an unstable A
    A = [np.array([[1.0, 0.0], [0.0, 1.0]])]
    B = [np.zeros((2, 1))]
    with pytest.raises(tsftc.DesignError):
        tsftc.synth_controller(A, B, np.eye(2), decay=0.0)


# ---- the pipeline ------------------------------------------------------------------------


@pytest.fixture(scope="module")
def paper_design():
    return tsftc.design("vehicle-paper")


def test_certify_a_design_and_an_edited_gain(paper_design):
    cert = tsftc.certify(paper_design)
    assert cert["verified"] is True
    assert abs(cert["eta"] - paper_design["certificate"]["ftc"]["eta"]) < 1e-6
    edited = json.loads(json.dumps(paper_design))
    for k in edited["controller"]["K"]:
        k[0] = [5.0, 5.0]  # positive yaw-rate feedback destabilises
    with pytest.raises(tsftc.DesignError, match="NOT verified"):
        tsftc.certify(edited)


def test_simulate_returns_metrics_and_named_traces(paper_design):
    metrics, traces = tsftc.simulate("vehicle-paper", design=paper_design)
    assert set(traces) == {"ftc_faults", "ftc_faultfree", "noftc_faults", "noftc_faultfree", "open_loop"}
    t = traces["ftc_faults"]
    assert t.data.shape == (20001, len(t.columns))
    assert np.all(np.diff(t["t (s)"]) > 0)
    # the metric is the trace's own maximum (an independent reduction here)
    u_col = "u1 (rad)"
    assert abs(metrics["simulations"]["ftc_faults"]["u"]["max"] - np.max(np.abs(t[u_col]))) < 1e-12


def test_a_design_for_another_plant_is_refused_unless_that_is_the_point(paper_design):
    with pytest.raises(ValueError, match="fault channels"):
        tsftc.simulate("vehicle-redundant", design=paper_design)


def test_run_case_matches_the_command_lines_summary(tmp_path):
    exe = cli_binary()
    if exe is None:
        pytest.skip("no tsftc binary built in this checkout (cargo build --release -p tsftc)")
    out = tmp_path / "cli"
    subprocess.run([exe, "run", "vehicle-paper", "--out", str(out)], check=True, capture_output=True)
    cli = json.loads((out / "summary.json").read_text())
    py = tsftc.run_case("vehicle-paper")
    assert abs(py["certificate"]["eta"] - cli["certificate"]["eta"]) <= 1e-12
    assert abs(py["observer"]["gamma"] - cli["observer"]["gamma"]) <= 1e-12
    compared = 0
    for run, metrics in cli["simulations"].items():
        for name, m in metrics.items():
            if not (isinstance(m, dict) and "rms" in m):
                continue  # premise statistics, evaluations, seconds
            for stat in ("rms", "max"):
                assert abs(py["simulations"][run][name][stat] - m[stat]) <= 1e-12, (run, name, stat)
                compared += 1
    assert compared >= 40


def test_run_case_never_writes_over_a_users_directory(tmp_path):
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "thesis.tex").write_text("mine")
    with pytest.raises(ValueError, match="did not write"):
        tsftc.run_case("vehicle-paper", out=str(mine))
    assert (mine / "thesis.tex").read_text() == "mine"


def test_campaign_does_not_depend_on_the_thread_count():
    one = tsftc.campaign("vehicle-redundant", runs=12, seed=3, threads=1)
    two = tsftc.campaign("vehicle-redundant", runs=12, seed=3, threads=2)
    assert one["campaign"]["records"] == two["campaign"]["records"]
    assert len(one["campaign"]["records"]) == 12


def test_the_gil_is_released_during_a_design():
    ticks = 0
    done = threading.Event()

    def design():
        tsftc.design("vehicle-redundant")
        done.set()

    worker = threading.Thread(target=design)
    worker.start()
    start = time.perf_counter()
    while not done.is_set():
        ticks += 1
    worker.join()
    # Python kept running on this thread while the design ran in Rust
    assert time.perf_counter() - start > 0.01
    assert ticks > 1000


# ---- a T–S model of one's own ([ts] cases) ----------------------------------------------


def test_a_ts_case_is_designed_as_its_own_model_not_as_the_default_car(tmp_path):
    d = tsftc.design("pendulum-ts")
    assert d["case"] == "pendulum-ts"
    assert d["certificate"]["verified"] is True
    # the design's plant is the case's two-rule pendulum (two states, one input), not the car
    assert len(d["plant"]["A"]) == 2 and len(d["plant"]["A"][0]) == 2
    exe = cli_binary()
    if exe is None:
        pytest.skip("no tsftc binary built in this checkout (cargo build --release -p tsftc)")
    out = tmp_path / "cli"
    subprocess.run([exe, "design", "pendulum-ts", "--out", str(out)], check=True, capture_output=True)
    cli = json.loads((out / "design.json").read_text())
    assert cli["controller"]["K"] == d["controller"]["K"]
    assert cli["plant"] == d["plant"]


def test_a_ts_case_simulates_and_runs_its_campaign_from_python(tmp_path):
    metrics, traces = tsftc.simulate("pendulum-sector")
    assert "ftc_faults" in traces
    t = traces["ftc_faults"]
    assert np.all(np.diff(t["t (s)"]) > 0)
    assert metrics["case"] == "pendulum-sector"
    c = tsftc.campaign("pendulum-sector", runs=5, seed=2, threads=1)
    records = c["campaign"]["records"]
    assert [r["index"] for r in records] == list(range(5))
    # the same summary as the vehicle's campaign: a pass rate per loop, from the records
    for loop in ["ftc_faults", "ftc_faultfree", "noftc_faults", "open_loop"]:
        passed = sum(r["loops"][loop]["pass"] for r in records) / len(records)
        assert c["summary"]["pass_rate"][loop] == passed
    exe = cli_binary()
    if exe is None:
        pytest.skip("no tsftc binary built in this checkout (cargo build --release -p tsftc)")
    out = tmp_path / "cli"
    subprocess.run([exe, "campaign", "pendulum-sector", "--runs", "5", "--seed", "2", "--out", str(out)],
                   check=True, capture_output=True)
    cli = json.loads((out / "campaign.json").read_text())
    assert cli["records"] == records


def test_run_case_of_a_ts_case_writes_its_report(tmp_path):
    out = tmp_path / "tank"
    s = tsftc.run_case("three-tank", out=str(out))
    assert s["case"] == "three-tank" and s["certificate"]["verified"] is True
    assert (out / "report.html").exists() and (out / "design.json").exists()
