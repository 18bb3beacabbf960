"""The paper's two analysis figures, as scenarios ``sfsmc compare`` runs.

* ``switching_functions`` (Figure 1): f(x) and h(x) of eqs 30-32 with their bounds k_f |x|
  and k_h of eq 33, plus the least bounds (the ``tight`` constants of
  :func:`sfsmc.control.switching.switching_constants`).
* ``sliding_phase`` (Figure 2, Remark 2): the error on each controller's sliding surface (S = 0)
  from the same e(0), i.e. the reduced dynamics each surface imposes:

  - SFSMC (eq 36): ``e_dot = -C1 f(e) - C2 sig^beta(e)``;
  - NFSMC (eq 63): ``e_dot = -(a1 |e|^(m1/n1 - p1/q1) + c1) sig^(p1/q1)(e)``;
  - FFSMC (eq 65): ``e_dot = -k1 sig^a1(e) - ((2 a2 - 1)/(k2 a2))^(a2/(2 a2 - 1))
    sig^(a1 a2/(2 a2 - 1))(e)``.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

import numpy as np
from scipy import integrate

from ..control.switching import f, h, sig, switching_constants
from ..exceptions import ScenarioError
from .rundir import staged_directory
from .scenario import Scenario
from .serialize import jsonable

ANALYSES = ("switching_functions", "sliding_phase")

_SURFACES: dict[str, dict[str, float]] = {
    "sfsmc": {"delta": 0.3, "beta": 1.1, "c1": 1.0, "c2": 1.0},
    "nfsmc": {"a1": 1.0, "c1": 1.0, "m1": 5.0, "n1": 2.0, "p1": 2.0, "q1": 3.0},
    "ffsmc": {"k1": 1.0, "k2": 1.0, "a1": 1.1, "a2": 1.5},
}


def sliding_dynamics(kind: str, gains: Mapping[str, float]) -> Callable[[float], float]:
    """The reduced dynamics e_dot = phi(e) on ``kind``'s sliding surface (module docstring)."""
    if kind not in _SURFACES:
        raise ScenarioError(
            f"sliding_phase: unknown surface '{kind}' (accepted: {', '.join(_SURFACES)})"
        )
    unknown = sorted(set(gains) - set(_SURFACES[kind]))
    if unknown:
        raise ScenarioError(
            f"sliding_phase: {kind}: unknown gain '{unknown[0]}' (accepted: "
            f"{', '.join(_SURFACES[kind])})"
        )
    g = {**_SURFACES[kind], **gains}
    if kind == "sfsmc":
        c = switching_constants(g["delta"])
        return lambda e: float(-g["c1"] * f(e, c) - g["c2"] * sig(e, g["beta"]))
    if kind == "nfsmc":
        excess, power = g["m1"] / g["n1"] - g["p1"] / g["q1"], g["p1"] / g["q1"]
        return lambda e: float(-(g["a1"] * abs(e) ** excess + g["c1"]) * sig(e, power))
    p = g["a2"] / (2 * g["a2"] - 1)
    scale = ((2 * g["a2"] - 1) / (g["k2"] * g["a2"])) ** p
    return lambda e: float(-g["k1"] * sig(e, g["a1"]) - scale * sig(e, g["a1"] * p))


def run_analysis(scenario: Scenario, out: Path) -> tuple[str, dict[str, Any]]:
    """Run an analysis scenario, write its figure and summary.json into ``out`` (atomically)."""
    if scenario.analysis not in ANALYSES:
        raise ScenarioError(
            f"{scenario.path}: unknown analysis '{scenario.analysis}' (accepted: "
            f"{', '.join(ANALYSES)})"
        )
    with staged_directory(out) as staging:
        if scenario.analysis == "switching_functions":
            table, summary = _switching_functions(scenario, staging)
        else:
            table, summary = _sliding_phase(scenario, staging)
        (staging / "summary.json").write_text(json.dumps(jsonable(summary), indent=2))
        (staging / "table.txt").write_text(table + "\n")
    return table, summary


def _figure(columns: int):
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    figure = Figure(figsize=(4.2 * columns, 3.8), dpi=110, layout="constrained")
    FigureCanvasAgg(figure)
    return figure


def _switching_functions(scenario: Scenario, out: Path) -> tuple[str, dict[str, Any]]:
    delta = scenario.gains.delta
    paper = switching_constants(delta, scenario.gains.alpha, scenario.gains.r)
    tight = switching_constants(delta, scenario.gains.alpha, scenario.gains.r, bounds="tight")
    x = np.linspace(-1.0, 1.0, 4001)
    figure = _figure(2)
    left, right = figure.subplots(1, 2)
    left.plot(x, f(x, paper), label="f(x)")
    left.plot(x, paper.k_f * np.abs(x), "--", label="k_f |x| (eq 33)")
    left.plot(x, -paper.k_f * np.abs(x), "--", color="C1")
    right.plot(x, h(x, paper), label="h(x)")
    right.axhline(paper.k_h, ls="--", color="C1", label="k_h (eq 33)")
    for ax, title in ((left, "(a) f(x) and its bounds"), (right, "(b) h(x) and its bound")):
        ax.axvline(delta, color="0.6", lw=0.8)
        ax.axvline(-delta, color="0.6", lw=0.8)
        ax.set(title=title, xlabel="x")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    figure.suptitle(f"Figure 1: delta = {delta:g}, alpha = {paper.alpha:g}, r = {paper.r:g}")
    figure.savefig(out / "figure1.png")
    rows = [
        ("K_a (eq 31)", paper.K_a, None),
        ("K_b (eq 31)", paper.K_b, None),
        ("k_f (eq 33)", paper.k_f, tight.k_f),
        ("k_h (eq 33)", paper.k_h, tight.k_h),
    ]
    lines = [f"{scenario.name}: delta = {delta:g}", f"{'constant':14s} {'eq':>10s} {'least':>10s}"]
    lines += [
        f"{name:14s} {value:10.5f} {'' if best is None else f'{best:10.5f}'}"
        for name, value, best in rows
    ]
    return "\n".join(lines), {
        "name": scenario.name,
        "delta": delta,
        "alpha": paper.alpha,
        "r": paper.r,
        "K_a": paper.K_a,
        "K_b": paper.K_b,
        "k_f": paper.k_f,
        "k_h": paper.k_h,
        "k_f_least": tight.k_f,
        "k_h_least": tight.k_h,
        "figure": "figure1.png",
    }


def _sliding_phase(scenario: Scenario, out: Path) -> tuple[str, dict[str, Any]]:
    e0 = float(scenario.initial_state.get("q", [0.5])[0])
    duration = float(scenario.simulation.get("duration", 5.0))
    t = np.linspace(0.0, duration, 2001)
    curves, rows = {}, []
    for table in scenario.controllers:
        kind, label = table.get("kind"), str(table.get("label", table.get("kind")))
        phi = sliding_dynamics(kind, table.get("gains", {}))
        solution = integrate.solve_ivp(
            lambda _, y, p=phi: [p(y[0])],
            (0.0, duration),
            [e0],
            t_eval=t,
            rtol=1e-10,
            atol=1e-13,
            method="LSODA",
        )
        e = solution.y[0]
        curves[label] = e
        below = np.flatnonzero(np.abs(e) <= 1e-3)
        rows.append(
            {
                "label": label,
                "kind": kind,
                "time_to_1e-3": float(t[below[0]]) if below.size else math.inf,
                "e_at_1s": float(np.interp(1.0, t, e)),
                "e_at_2s": float(np.interp(2.0, t, e)),
            }
        )
    figure = _figure(1.6)
    ax = figure.subplots()
    for label, e in curves.items():
        ax.plot(t, e, label=label)
    ax.set(title=f"Figure 2: sliding phase from e(0) = {e0:g}", xlabel="time [s]", ylabel="e [rad]")
    ax.grid(alpha=0.3)
    ax.legend()
    figure.savefig(out / "figure2.png")
    lines = [
        f"{scenario.name}: e(0) = {e0:g}",
        f"{'surface':10s} {'t(|e| <= 1e-3)':>15s} {'e(1 s)':>11s} {'e(2 s)':>11s}",
    ]
    lines += [
        f"{r['label']:10s} {r['time_to_1e-3']:13.3f} s {r['e_at_1s']:11.3e} {r['e_at_2s']:11.3e}"
        for r in rows
    ]
    return "\n".join(lines), {
        "name": scenario.name,
        "e0": e0,
        "surfaces": rows,
        "figure": "figure2.png",
    }
