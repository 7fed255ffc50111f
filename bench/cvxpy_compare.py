#!/usr/bin/env python3
"""Side-by-side: the LMIs of `tsftc design` posed in CVXPY and solved by Clarabel (Python).

Optional, not part of the tests (issue 11 item 3). Needs `pip install cvxpy clarabel numpy`.

    tsftc design vehicle-redundant --out /tmp/d        # or any case, see below
    python3 bench/cvxpy_compare.py /tmp/d/design.json [--repeats 5]

It reads the plant, the observer, the gains and tsftc's own timings from design.json and poses,
from the same numbers and with the same margins:

- the observer LMIs of METHOD.md §3c ("mismatch as perturbation") for the structure the design
  used: the output injection of §3b (P full, Y_j = P T K_j) or the paper's of §3a
  (P = diag(P11, P12), N1, N2), every plant vertex × observer rule, and the disk region
  (`--disk`, the case's); the augmented variant is not posed here;
- the controller LMIs of §5 in the unscaled Crusius–Trofino form (Q ⪰ I, C_r Q = M C_r, all
  pairs He(A_j Q + B_j F_k C_r) + 2αQ ≺ 0, minimise t ≥ ‖F_k‖), when the design used it;
- both certificates of §6 (FTC and no FTC): one P for every closed-loop vertex (i, j, k),
  [[He(P A) + I, P B], [*, −η² I]] ≺ 0, minimise η².

It prints CVXPY's time per problem (model building + canonicalisation + Clarabel) beside
Clarabel's own solve time and iterations, the optimum against tsftc's, and tsftc's times for the
same stages from design.json; the ratio of CVXPY's total to Clarabel's own time bounds what cutting
the modelling overhead alone can gain. The optima should agree
to the solvers' tolerances (the gains themselves need not: the optimal gains are not unique).
"""

import argparse
import json
import sys
import time

import numpy as np

try:
    import cvxpy as cp
except ImportError:  # pragma: no cover - optional tool
    sys.exit("needs cvxpy: pip install cvxpy clarabel numpy")


def mat(rows):
    return np.array(rows, dtype=float)


def sym(x):
    return (x + x.T) / 2


def neg_def(expr, margin):
    """expr ⪯ −margin I (expr symmetric by construction)."""
    n = expr.shape[0]
    return sym(expr) << -margin * np.eye(n)


def solve(prob):
    t0 = time.perf_counter()
    prob.solve(solver=cp.CLARABEL)
    return time.perf_counter() - t0


def closed_loop_vertices(plant, tm, t_ibar, ks, law):
    """METHOD.md §4, exactly as synth::certificate::closed_loop_vertices."""
    a_nom, b_nom = [mat(a) for a in plant["A"]], [mat(b) for b in plant["B"]]
    c, bd, df = mat(plant["C"]), mat(plant["Bd"]), mat(plant["Df"])
    n, s = a_nom[0].shape[0], df.shape[1]
    ne = n + s
    ell = np.zeros((s, ne))
    ell[:, n:] = np.eye(s)
    out = []
    for v in plant["vertices"]:
        va, vb = mat(v["A"]), mat(v["B"])
        for j in range(len(a_nom)):
            da, db = va - a_nom[j], vb - b_nom[j]
            for k in ks:
                kc, kdf = k @ c, k @ df
                if law == "ftc":
                    ee = tm[j] + t_ibar @ db @ kdf @ ell
                    xe = vb @ kdf @ ell
                else:
                    ee = tm[j]
                    xe = np.zeros((n, ne))
                a = np.block([[ee, t_ibar @ (da + db @ kc)], [xe, va + vb @ kc]])
                cols = [np.vstack([t_ibar @ bd, bd])]
                if law == "noftc":
                    cols.append(np.vstack([t_ibar @ db @ kdf, vb @ kdf]))
                out.append((a, np.hstack(cols)))
    return out


def certificate(vertices, margin):
    na, nb = vertices[0][0].shape[0], vertices[0][1].shape[1]
    p = cp.Variable((na, na), symmetric=True)
    g = cp.Variable()
    cons = [p >> margin * np.eye(na)]
    for a, b in vertices:
        top = p @ a + a.T @ p + np.eye(na)
        m = cp.bmat([[top, p @ b], [b.T @ p, -g * np.eye(nb)]])
        cons.append(neg_def(m, margin))
    prob = cp.Problem(cp.Minimize(g), cons)
    return prob, lambda: float(np.sqrt(max(g.value, 0.0)))


def controller(plant, d):
    ctl = d["controller"]
    a_nom, b_nom = [mat(a) for a in plant["A"]], [mat(b) for b in plant["B"]]
    c_r = mat(ctl["c_r"])
    alpha, margin = ctl["alpha"], ctl["margin"]
    n, m, q, r = a_nom[0].shape[0], b_nom[0].shape[1], c_r.shape[0], len(a_nom)
    Q = cp.Variable((n, n), symmetric=True)
    M = cp.Variable((q, q))
    F = [cp.Variable((m, q)) for _ in range(r)]
    t = cp.Variable()
    cons = [Q >> np.eye(n), c_r @ Q == M @ c_r]
    for j in range(r):
        for k in range(r):
            g = a_nom[j] @ Q + b_nom[j] @ F[k] @ c_r
            cons.append(neg_def(g + g.T + 2 * alpha * Q, margin))
    for k in range(r):
        cons.append(cp.bmat([[t * np.eye(q), F[k].T], [F[k], t * np.eye(m)]]) >> 0)
    prob = cp.Problem(cp.Minimize(t), cons)
    return prob, lambda: float(t.value)


def hinf_observer_problem(plant, obs, blocks, cons, margin, weight_gamma, weight_lambda):
    """The §3c perturbation-variant LMIs shared by both structures, from P T M_j, P T Ī and P:
    every plant vertex × observer rule, the disk region, minimise w_γ γ² + w_λ λ²."""
    ptm, pti, P = blocks
    a_nom, b_nom = [mat(a) for a in plant["A"]], [mat(b) for b in plant["B"]]
    bd = mat(plant["Bd"])
    n, mm, nd, ne = a_nom[0].shape[0], b_nom[0].shape[1], bd.shape[1], ptm[0].shape[0]
    g2, l2 = cp.Variable(), cp.Variable()
    for v in plant["vertices"]:
        va, vb = mat(v["A"]), mat(v["B"])
        for j in range(len(a_nom)):
            da, db = va - a_nom[j], vb - b_nom[j]
            top = ptm[j] + ptm[j].T + np.eye(ne)
            off = cp.hstack([pti @ da, pti @ db, pti @ bd])
            low = cp.bmat(
                [
                    [-l2 * np.eye(n), np.zeros((n, mm)), np.zeros((n, nd))],
                    [np.zeros((mm, n)), -l2 * np.eye(mm), np.zeros((mm, nd))],
                    [np.zeros((nd, n)), np.zeros((nd, mm)), -g2 * np.eye(nd)],
                ]
            )
            cons.append(neg_def(cp.bmat([[top, off], [off.T, low]]), margin))
    disk = obs.get("disk")
    if disk:
        centre, radius = -disk[0], disk[1]
        for j in range(len(a_nom)):
            m = cp.bmat([[-radius * P, centre * P + ptm[j]], [(centre * P + ptm[j]).T, -radius * P]])
            cons.append(neg_def(m, margin))
    prob = cp.Problem(cp.Minimize(weight_gamma * g2 + weight_lambda * l2), cons)
    return prob, lambda: (float(np.sqrt(g2.value)), float(np.sqrt(l2.value)))


def observer(plant, obs, opts_margin=1e-7, weight_gamma=1.0, weight_lambda=1e-3):
    """§3c perturbation variant with the §3b output-injection structure (T, C̄ fixed)."""
    a_nom = [mat(a) for a in plant["A"]]
    c, df = mat(plant["C"]), mat(plant["Df"])
    n, s = a_nom[0].shape[0], df.shape[1]
    ne = n + s
    T = mat(obs["T"])
    ibar = np.vstack([np.eye(n), np.zeros((s, n))])
    cbar = np.hstack([c, df])
    P = cp.Variable((ne, ne), symmetric=True)
    Y = [cp.Variable((ne, c.shape[0])) for _ in a_nom]
    cons = [P >> opts_margin * np.eye(ne)]
    ptm = []
    for j, a in enumerate(a_nom):
        at = np.zeros((ne, ne))
        at[:n, :n] = a
        ptm.append(P @ T @ at - Y[j] @ cbar)
    pti = P @ T @ ibar
    return hinf_observer_problem(plant, obs, (ptm, pti, P), cons, opts_margin, weight_gamma, weight_lambda)


def paper_observer(plant, obs, opts_margin=1e-7, weight_gamma=1.0, weight_lambda=1e-3):
    """§3c perturbation variant with the §3a paper structure (P = diag(P11, P12), N1, N2; s = p)."""
    a_nom = [mat(a) for a in plant["A"]]
    c = mat(plant["C"])
    n, p = a_nom[0].shape[0], c.shape[0]
    P11 = cp.Variable((n, n), symmetric=True)
    P12 = cp.Variable((p, p), symmetric=True)
    N1, N2 = cp.Variable((n, p)), cp.Variable((p, p))
    cons = [P11 >> opts_margin * np.eye(n), P12 >> opts_margin * np.eye(p)]
    # P E⁻¹ S_j = [[P11 A_j + N1 C, N1], [−P12 C A_j − N2 C, −N2]], P T Ī = [P11; −P12 C]
    ptm = [cp.bmat([[P11 @ a + N1 @ c, N1], [-P12 @ (c @ a) - N2 @ c, -N2]]) for a in a_nom]
    pti = cp.vstack([P11, -P12 @ c])
    P = cp.bmat([[P11, np.zeros((n, p))], [np.zeros((p, n)), P12]])
    return hinf_observer_problem(plant, obs, (ptm, pti, P), cons, opts_margin, weight_gamma, weight_lambda)


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("design", help="design.json written by `tsftc design`")
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--disk", default="-10,9.8", help="the case's [observer] disk (centre,radius)")
    args = ap.parse_args()
    d = json.load(open(args.design))
    plant, obs = d["plant"], d["observer"]
    tm = [mat(obs["T"]) @ mat(m) for m in obs["M"]]
    t_ibar = mat(obs["T"]) @ mat(obs["Ibar"])
    ks = [mat(k) for k in d["controller"]["K"]]
    margin = d["certificate_margin"]
    obs = dict(obs, disk=[float(x) for x in args.disk.split(",")] if args.disk else None)
    problems = []
    perturbation = obs.get("variant") == "perturbation"  # the augmented variant is not posed
    if obs["structure"] == "injection" and perturbation:
        problems.append(("observer", lambda: observer(plant, obs), (obs["gamma"], obs["lambda"])))
    elif obs["structure"] == "paper" and perturbation:
        problems.append(("observer (paper)", lambda: paper_observer(plant, obs), (obs["gamma"], obs["lambda"])))
    if not d["controller"].get("scaled") and d.get("performance") is None:
        problems.append(("controller", lambda: controller(plant, d), d["controller"]["gain_bound"]))
    for law, key in [("ftc", "ftc"), ("noftc", "no_ftc")]:
        verts = closed_loop_vertices(plant, tm, t_ibar, ks, law)
        problems.append(
            (f"certificate {law}", (lambda v=verts: certificate(v, margin)), d["certificate"][key]["eta"])
        )
    total = 0.0
    solver_total = 0.0
    print(f"case {d['case']}: CVXPY {cp.__version__} + Clarabel, median of {args.repeats}")
    for name, build, ours in problems:
        times, solver_times = [], []
        for _ in range(args.repeats):
            t0 = time.perf_counter()
            prob, value = build()
            solve(prob)
            times.append(time.perf_counter() - t0)
            solver_times.append(prob.solver_stats.solve_time or 0.0)
        med = sorted(times)[len(times) // 2]
        solver_med = sorted(solver_times)[len(solver_times) // 2]
        total += med
        solver_total += solver_med
        print(f"  {name:18s} {med * 1e3:8.1f} ms  (Clarabel itself {solver_med * 1e3:.1f} ms, "
              f"{prob.solver_stats.num_iters} iterations)  status {prob.status:10s} optimum {value()}  (tsftc: {ours})")
    t = d["timings"]
    # tsftc solves the observer beside the controller and the two certificates side by side
    # (wall times in design.json); CVXPY's problems run one after another. Both are printed:
    # the wall time, and the sum of its solves' times (each LMI report's build + solve seconds,
    # which leave out the certificate's H∞ bound and re-check; the paper observer's two
    # back-offs run at once and both count)
    with_observer = any(n.startswith("observer") for n, _, _ in problems)
    with_controller = any(n == "controller" for n, _, _ in problems)
    wall = t["certificate_s"] + max(
        t["observer_s"] * with_observer, t["controller_s"] * with_controller
    )

    def cost(lmi):
        return lmi["build_seconds"] + lmi["solve_seconds"]

    serial = sum(cost(d["certificate"][k]["lmi"]) for k in ("ftc", "no_ftc"))
    serial += cost(obs["lmi"]) * with_observer + cost(d["controller"]["lmi"]) * with_controller
    print(f"  total CVXPY {total * 1e3:.1f} ms, of which Clarabel's own solves {solver_total * 1e3:.1f} ms; "
          f"tsftc for the same stages {wall * 1e3:.1f} ms wall (design.json timings, one run) → "
          f"{total / max(wall, 1e-12):.1f}×; the sum of its solves' times "
          f"{serial * 1e3:.1f} ms → {total / max(serial, 1e-12):.1f}×")
    # what the same solver costs, without any modelling layer: a bound on what any tool built on
    # Clarabel can gain on these problems by cutting overhead alone
    print(f"  CVXPY total / Clarabel's own time = {total / max(solver_total, 1e-12):.1f}× "
          "(the most a zero-overhead tool solving the same LMIs with the same iterations can gain)")


if __name__ == "__main__":
    main()
