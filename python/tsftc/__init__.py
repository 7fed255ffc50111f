"""tsftc from Python: robust fault-tolerant control of Takagi–Sugeno fuzzy systems.

A thin layer over the Rust pipeline (the same code as the ``tsftc`` command line): arrays go
in as numpy arrays, records come back as the dicts the command line writes as JSON (same keys,
same numbers), traces as numpy arrays with named columns.

Errors: ``ValueError`` for bad input (the message names the argument or the field),
``tsftc.DesignError`` for a stage that ran on good input and failed (infeasible or unverified
LMIs, a certificate that does not hold).

Example — the paper case's observer and controller from numpy arrays (the fitted T–S
vertices of ``tsftc fit``, two gyros, a fault on each), then the certificate::

    import numpy as np, tsftc
    A = [np.array([[-11.5110, -1.0161], [-3.2176, -8.9947]]),
         np.array([[-0.6237, -0.9963], [0.7350, -0.4828]])]
    B = [np.array([[5.6540], [73.5020]]), np.array([[0.2700], [3.5097]])]
    C, Bd, Df = np.array([[0.0, 1.0], [0.0, 1.0]]), np.array([[0.0], [1 / 3]]), np.eye(2)
    obs = tsftc.synth_observer(A, B, C, Bd, Df)           # γ ≈ 2.06
    ctl = tsftc.synth_controller(A, B, C, decay=0.5)       # K ≈ −0.0025 per gyro
    cert = tsftc.certify(A=A, B=B, C=C, Bd=Bd, Df=Df, observer=obs, controller=ctl)
    print(cert["verified"], cert["eta"])
"""

from __future__ import annotations

import json
import os
from typing import Any, Dict, Mapping, Optional, Sequence, Tuple, Union

import numpy as np

from . import _tsftc
from ._tsftc import DesignError

__all__ = [
    "DesignError",
    "analyze",
    "synth_observer",
    "synth_controller",
    "certify",
    "design",
    "run_case",
    "simulate",
    "campaign",
    "DEFAULTS",
    "__version__",
]

__version__: str = _tsftc.__version__

#: The library's default options (the paper case's settings), as the command line uses them.
DEFAULTS: Dict[str, Any] = json.loads(_tsftc.defaults())

ArrayLike = Union[np.ndarray, Sequence[Any]]
PathOrDict = Union[str, "os.PathLike[str]", Mapping[str, Any]]

_DEFAULT_DISK: Optional[Tuple[float, float]] = (
    None if DEFAULTS["observer"]["disk"] is None else tuple(DEFAULTS["observer"]["disk"])
)


def _matrix(name: str, value: Optional[ArrayLike]) -> Optional[np.ndarray]:
    """A 2-D float64 array, or None."""
    if value is None:
        return None
    try:
        m = np.array(value, dtype=np.float64)
    except (TypeError, ValueError) as e:
        raise ValueError(f"{name}: not a numeric matrix ({e})") from None
    if m.ndim == 1:
        m = m.reshape(-1, 1)
    if m.ndim != 2:
        raise ValueError(f"{name}: expected a 2-D matrix, got {m.ndim} dimensions")
    if not np.all(np.isfinite(m)):
        raise ValueError(f"{name}: holds a NaN or an infinite number")
    return np.ascontiguousarray(m)


def _vertices(name: str, value: Optional[ArrayLike]) -> Optional[np.ndarray]:
    """An r × rows × cols float64 stack from one matrix, a list of matrices or a 3-D array."""
    if value is None:
        return None
    if isinstance(value, np.ndarray) and value.ndim == 3:
        stack = value.astype(np.float64)
    elif isinstance(value, np.ndarray) and value.ndim == 2:
        stack = value.astype(np.float64)[None, :, :]
    else:
        items = list(value)
        if items and np.ndim(items[0]) == 0:
            # a single matrix given as nested lists
            stack = np.array(value, dtype=np.float64)[None, :, :]
        else:
            mats = [_matrix(f"{name}[{i}]", v) for i, v in enumerate(items)]
            if not mats:
                raise ValueError(f"{name}: needs at least one matrix")
            shapes = {m.shape for m in mats}
            if len(shapes) != 1:
                raise ValueError(f"{name}: every matrix must have the same shape, got {sorted(shapes)}")
            stack = np.stack(mats)
    if stack.ndim != 3:
        raise ValueError(f"{name}: expected matrices, got an array of {stack.ndim} dimensions")
    if not np.all(np.isfinite(stack)):
        raise ValueError(f"{name}: holds a NaN or an infinite number")
    return np.ascontiguousarray(stack)


def analyze(
    A: ArrayLike,
    B: Optional[ArrayLike] = None,
    C: Optional[ArrayLike] = None,
    Bd: Optional[ArrayLike] = None,
    Cz: Optional[ArrayLike] = None,
) -> Dict[str, Any]:
    """Vertex eigenvalues, common quadratic stability, decay rate and L2 gain of the vertices A_i.

    Returns the dict ``tsftc analyze --json`` prints (``l2_gain`` with ``l2_status``).
    """
    return json.loads(
        _tsftc.analyze(
            _vertices("A", A),
            _vertices("B", B),
            _matrix("C", C),
            _matrix("Bd", Bd),
            _matrix("Cz", Cz),
        )
    )


def synth_observer(
    A: ArrayLike,
    B: ArrayLike,
    C: ArrayLike,
    Bd: ArrayLike,
    Df: ArrayLike,
    structure: str = DEFAULTS["observer"]["structure"],
    variant: str = DEFAULTS["observer"]["variant"],
    disk: Optional[Tuple[float, float]] = _DEFAULT_DISK,
    weight_lambda: float = DEFAULTS["observer"]["weight_lambda"],
) -> Dict[str, Any]:
    """Descriptor observer of states and sensor faults (METHOD.md §3).

    ``structure``: ``"paper"`` (§3a, needs as many faults as sensors) or ``"injection"`` (§3b);
    ``disk``: ``(centre, radius)`` pole region, or None. Returns the dict of
    ``tsftc synth observer --json``; raises ``DesignError`` when infeasible.
    """
    if disk is not None:
        disk = (float(disk[0]), float(disk[1]))
    return json.loads(
        _tsftc.synth_observer(
            _vertices("A", A),
            _vertices("B", B),
            _matrix("C", C),
            _matrix("Bd", Bd),
            _matrix("Df", Df),
            structure,
            variant,
            disk,
            float(weight_lambda),
        )
    )


def synth_controller(
    A: ArrayLike,
    B: ArrayLike,
    C: ArrayLike,
    relaxation: str = DEFAULTS["controller"]["relaxation"],
    decay: float = DEFAULTS["controller"]["decay"],
    max_decay: bool = False,
) -> Dict[str, Any]:
    """Static output-feedback PDC gains on the estimated-premise loop (METHOD.md §5).

    ``relaxation``: ``"all-pairs"``, ``"tuan"``, ``"liu-zhang"`` or ``"polya:D"``. Every answer
    is re-checked in f64 and on the closed loop over a grid of the membership simplex. Returns
    the dict of ``tsftc synth controller --json``; raises ``DesignError`` when infeasible.
    """
    return json.loads(
        _tsftc.synth_controller(
            _vertices("A", A),
            _vertices("B", B),
            _matrix("C", C),
            relaxation,
            float(decay),
            bool(max_decay),
        )
    )


def _design_text(design: PathOrDict) -> str:
    if isinstance(design, Mapping):
        return json.dumps(design)
    with open(design, encoding="utf-8") as f:
        return f.read()


def certify(
    design: Optional[PathOrDict] = None,
    *,
    A: Optional[ArrayLike] = None,
    B: Optional[ArrayLike] = None,
    C: Optional[ArrayLike] = None,
    Bd: Optional[ArrayLike] = None,
    Df: Optional[ArrayLike] = None,
    observer: Optional[Mapping[str, Any]] = None,
    controller: Optional[Mapping[str, Any]] = None,
    margin: float = 1e-7,
) -> Dict[str, Any]:
    """The closed-loop FTC certificate (METHOD.md §6): a common P over every (plant vertex,
    observer rule, controller rule), the L2 bound η, every LMI re-checked in f64.

    Either of a stored design (a design.json path or its dict; the loop is rebuilt from its
    plant, observer and gains ``controller.K``), or of the results of :func:`synth_observer`
    and :func:`synth_controller` on the arrays ``A, B, C, Bd, Df``. Returns the dict of
    ``tsftc verify --json``; raises ``DesignError`` when it does not hold.
    """
    if design is not None:
        return json.loads(_tsftc.certify(_design_text(design)))
    if observer is None or controller is None or any(x is None for x in (A, B, C, Bd, Df)):
        raise ValueError("certify: give a design, or A, B, C, Bd, Df, observer and controller")
    obs = observer.get("design") if "design" in observer else observer
    if obs is None:
        raise ValueError("certify: observer holds no design (was it feasible?)")
    return json.loads(
        _tsftc.certify_matrices(
            _vertices("A", A),
            _vertices("B", B),
            _matrix("C", C),
            _matrix("Bd", Bd),
            _matrix("Df", Df),
            json.dumps(obs),
            _vertices("K", controller["K"]),
            float(margin),
        )
    )


def design(case: str = "vehicle-paper") -> Dict[str, Any]:
    """Fit, observer, controller and certificates of a case (an embedded name or a TOML path):
    the dict ``design.json`` holds. A ``[ts]`` case is designed on its own T–S model (no fit)."""
    return json.loads(_tsftc.design_case(str(case)))


def run_case(
    case: str = "vehicle-paper", out: Optional[str] = None, force: bool = False
) -> Dict[str, Any]:
    """The whole pipeline on a case, as ``tsftc run``: returns summary.json's dict.

    With ``out`` the report is written there too (only over a directory tsftc wrote, or an
    empty one, unless ``force``; never over a file).
    """
    return json.loads(_tsftc.run_case(str(case), None if out is None else str(out), bool(force)))


class Trace(dict):
    """One simulated run: ``trace["r (rad/s)"]`` is a column, ``trace.data`` the
    samples × columns array and ``trace.columns`` the names."""

    def __init__(self, columns: Sequence[str], data: np.ndarray):
        super().__init__((name, data[:, i]) for i, name in enumerate(columns))
        self.columns = list(columns)
        self.data = data


def simulate(
    case: str = "vehicle-paper",
    design: Optional[PathOrDict] = None,
    plant_differs: bool = False,
) -> Tuple[Dict[str, Any], Dict[str, Trace]]:
    """The five runs of ``tsftc simulate`` (FTC / no FTC, with / without faults, u = 0).

    Returns ``(metrics, traces)``: metrics.json's dict, and per run a :class:`Trace`.
    ``design``: a design.json path or dict to simulate instead of designing first; one made
    for another plant raises ``ValueError`` naming what differs, unless ``plant_differs``
    (a robustness study; ``metrics["design_for_another_plant"]`` then says what differs).
    """
    text = None if design is None else _design_text(design)
    metrics, traces = _tsftc.simulate(str(case), text, bool(plant_differs))
    return json.loads(metrics), {name: Trace(cols, data) for name, cols, data in traces}


def campaign(
    case: str = "vehicle-paper",
    runs: Optional[int] = None,
    seed: Optional[int] = None,
    threads: int = 0,
) -> Dict[str, Any]:
    """A Monte Carlo campaign as ``tsftc campaign``: ``{"summary": …, "campaign": …}`` with
    the summary.json and campaign.json dicts (``threads=0``: all cores), the same keys for every
    case (a ``[ts]`` case runs its ``[ts.campaign]``); a metric that is not finite (a diverged
    run's final ratio) is the string ``"inf"``, as in the files."""
    return json.loads(_tsftc.campaign(str(case), runs, seed, int(threads)))

