"""Fitting the twin's friction levels to the paper's Table 9 total currents (issue 13, item 3).

The paper's hardware drew, in experiment 3 (each joint 0 -> 90 deg at 60 deg/s), the total motor
currents of Table 9 (J1 1.67 ... J3 2.32 A). Those are mostly friction: J1, J3, J5 and J7 hold no
gravity load in that move, and the inertia current is a small part (sdfc_sim/README.md). So they
fix, joint by joint, the one free parameter of the twin that the rest of the calibration table
hardly moves: the **gear friction level** s_j, one factor on a joint's gear-side breakaway,
Coulomb and viscous friction (``gear_breakaway_nm``, ``gear_coulomb_nm``, ``gear_viscous_nms``;
their ratios, the load and temperature dependence, LuGre's bristles stay the base file's).

Procedure (:func:`fit`), re-run by ``sdfc twin fit --plant BASE --out DIR``:

1. the paper's system (``--compensator sdfc-paper``: eq. (12), the paper profile's firmware, its
   gains ``sdfc_gains_paper.yaml`` or ``--gains``) runs experiment 3 in-process on the base arm
   with every s_j = 1, seed 0;
2. the residual of each joint is r_j = I_twin,j / I_paper,j - 1;
3. each joint's next factor: the first step scales by the current ratio, s_j <- s_j I_paper / I_twin
   (all of the current taken as friction: a step that overshoots where gravity or inertia carry a
   share); after that a secant step on r_j(s_j) through the last two points (a proportional step
   when the secant is flat or has the wrong sign), clipped to [S_MIN, S_MAX];
4. repeat until every |r_j| <= TOLERANCE (the calibration table asks +-25 %; the fit aims at 5 %),
   a joint stops moving at a bound, or ``iterations`` runs were made. A joint that drew no
   current (it did not move: a latched fault) keeps its factor and is reported so.
5. a joint that reaches a bound still outside the tolerance keeps the base file's level (s_j = 1):
   the figure barely answers to this parameter there, and a level at the bound would add an
   effect without evidence for it (J2 on twin_v1: 2.5x friction brought its current from -57 %
   to -48 % of the paper's, and left the arm unable to lift itself from the horizontal within the
   3.6 A rating on arms of the family a little heavier or rougher). Reported as such.
6. with ``--rounds R`` > 1, tune the paper's system again on the fitted arm (section 4.2, as the
   paper's users would on their arm) and fit again from there with those gains, R rounds in all.

Every iterate is a plant file in ``DIR/iterations/`` (re-runnable alone), ``DIR/fit.json`` holds
the history, and the fitted arm is ``DIR/<name>.yaml``: the base file's overrides with the fitted
friction values over them, a header naming the base (sha256), the procedure and the factors.

Joints are fitted together in one experiment-3 run per iteration (they move one after the other
and the others hold home: their coupling through a joint's factor is a second-order effect the
next iteration absorbs). Within a round the gains stay fixed; across rounds they follow the arm
(the current an arm draws depends on how its controller follows the move). ROS-free.
"""
from __future__ import annotations

import hashlib
import json
import pathlib
import time

import yaml

from sdfc import experiments, report
from sdfc.description import JOINTS
from sdfc.errors import ConfigError
from sdfc.plant.family import _merged, _shown, load_base
from sdfc.plant.params import ROS_NODE_KEY

FIT_FIELDS = ("gear_breakaway_nm", "gear_coulomb_nm", "gear_viscous_nms")
"""The friction levels one factor s_j scales (gear side: the harmonic drive's no-load loss)."""
S_MIN, S_MAX = 0.5, 2.5
"""Bounds of s_j [-]: harmonic-drive no-load running torque differs unit to unit by tens of % and
by a few times with temperature and lubricant (catalogues: at -10 C a few times that at +25 C);
the base levels are first guesses from Table 9 (sdfc_sim/README.md), so a factor 0.5-2.5 keeps a
fitted level within what the catalogues allow a gear of that size."""
TOLERANCE = 0.05
"""|I_twin / I_paper - 1| at which a joint counts as fitted [-]."""


def _totals(plant_file, gains_path, seed: int) -> dict[str, float]:
    """Experiment 3's total current per joint [A] of the paper's system on the arm of ``plant_file``."""
    eff, _ = experiments.run("efficiency", compensator="sdfc-paper", seed=seed, plant_file=plant_file,
                             gains_path=gains_path)
    return {j: float(eff["joints"][j]["total_current_a"]) for j in JOINTS}


def _next_factor(hist: list[tuple[float, float]], target: float) -> float:
    """The next s_j from the (s, I_twin) points so far (step 3 of the module docstring), clipped.
    Once points on both sides of the paper's current are known, the step stays inside the tightest
    such bracket (false position, halving when the secant leaves it): a joint whose current jumps
    (stick-slip, a latched fault at one level) cannot throw the fit back and forth."""
    s, i = hist[-1]
    r = i / target - 1.0
    step = s / (1.0 + r)                           # proportional: I assumed to be s * const
    if len(hist) >= 2:
        s0, i0 = hist[-2]
        r0 = i0 / target - 1.0
        slope = (r - r0) / (s - s0) if s != s0 else 0.0
        if slope > 1e-6:                           # more friction, more current: the secant root
            step = s - r / slope
    below = [(a, b) for a, b in hist if b < target]
    above = [(a, b) for a, b in hist if b > target]
    if below and above:
        lo = max(below, key=lambda p: p[0])       # the largest factor still short of the target ...
        hi = min((p for p in above if p[0] > lo[0]), key=lambda p: p[0], default=None)   # ... and the next above
        if hi is not None:
            (sa, ia), (sb, ib) = lo, hi
            step = sa + (target - ia) * (sb - sa) / (ib - ia)
            if not sa < step < sb or min(step - sa, sb - step) < 0.05 * (sb - sa):
                step = 0.5 * (sa + sb)
    return min(S_MAX, max(S_MIN, step))


def member(base_over: dict, params, factors: dict[str, float]) -> dict:
    """The plant mapping of the base file with each joint's gear friction levels times s_j."""
    joints = {}
    for jp in params.joints:
        s = factors[jp.name]
        joints[jp.name] = {f: getattr(jp.friction, f) * s for f in FIT_FIELDS}
    return _merged(base_over, {"joints": joints})


def _write(path: pathlib.Path, plant: dict, head: list[str]) -> None:
    body = yaml.safe_dump({ROS_NODE_KEY: {"ros__parameters": {"plant": plant}}}, sort_keys=False,
                          default_flow_style=False)
    path.write_text("\n".join(f"# {h}" for h in head) + "\n" + body)


def _tune(plant_file: str, out_path: pathlib.Path, seed: int) -> pathlib.Path:
    """Section 4.2's tuning of the paper's system on the arm of ``plant_file`` into ``out_path``."""
    from sdfc import tuning

    profile = {comp: prof for prof, comp in tuning.PROFILES.items()}["sdfc-paper"]
    out_path.parent.mkdir(parents=True, exist_ok=True)
    tuning.main_tune(out_path=out_path, seed=seed, profile=profile, plant_file=plant_file)
    return out_path


def fit(base, out, gains_path=None, seed: int = 0, iterations: int = 5, name: str = "twin_fitted",
        rounds: int = 1, progress=print) -> dict:
    """Fit s_j on the arm of plant file ``base`` into ``out`` (a new or empty folder); returns the
    fit record also written to ``out/fit.json``. ``rounds`` > 1: after each round the paper's system
    is tuned again (section 4.2) on that round's fitted arm (``out/gains/round-R.yaml``) and the
    next round fits from its factors with those gains: the total current an arm draws depends on
    how well its controller follows (measured: J4 0.79 A with gains tuned on sim.yaml, 1.86 A with
    gains tuned on the fitted arm, the same arm), so fit and tuning are alternated to a fixed point."""
    for what, v in (("iterations", iterations), ("rounds", rounds)):
        if isinstance(v, bool) or not isinstance(v, int) or v < 1:
            raise ConfigError(f"{what}: must be an integer >= 1, got {v!r}")
    out = pathlib.Path(out)
    if out.exists() and any(out.iterdir()):
        raise ConfigError(f"{out}: exists and is not empty (the fit writes a new folder)")
    if base is None:
        raise ConfigError("a base plant file is required (e.g. sdfc_sim/config/plants/twin_v1.yaml)")
    base = pathlib.Path(base)
    params, base_over = load_base(base)          # validates the base file (ConfigError names it)
    paper = {j: float(v["total_a"]) for j, v in report.paper_figures()["paper_efficiency"].items()}
    (out / "iterations").mkdir(parents=True, exist_ok=True)
    sha = hashlib.sha256(base.read_bytes()).hexdigest()
    t0 = time.perf_counter()
    record = {"base": _shown(base), "base_sha256": sha, "seed": seed, "fields": list(FIT_FIELDS),
              "bounds": [S_MIN, S_MAX], "tolerance": TOLERANCE, "paper_total_current_a": paper, "rounds": []}
    factors = {j: 1.0 for j in JOINTS}
    fitted_path = out / f"{name}.yaml"
    gains = gains_path
    for rnd in range(rounds):
        if rnd > 0:
            progress(f"twin fit: round {rnd}: tuning the paper's system on {fitted_path}")
            gains = str(_tune(str(fitted_path), out / "gains" / f"round-{rnd}.yaml", seed))
        r = _fit_round(params, base_over, paper, factors, gains, seed, iterations, out, rnd, progress)
        factors = {j: r["result"][j]["factor"] for j in JOINTS}
        fitted = member(base_over, params, factors)
        params.with_overrides(fitted, source=str(fitted_path))
        best = r["result"]
        _write(fitted_path, fitted, [
            f"{name}: {_shown(base)} (sha256 {sha}) with its gear friction levels fitted to the paper's Table 9",
            "total currents by `sdfc twin fit` (src/sdfc/twin_fit.py: the procedure; fit.json: every iterate).",
            f"Fields scaled per joint by s_j: {', '.join(FIT_FIELDS)}; bounds [{S_MIN}, {S_MAX}]; the paper's system "
            f"(sdfc-paper, gains {_gains_shown(r['gains'], out)}), experiment 3, seed {seed}, round {rnd + 1} of "
            f"{rounds}.",
            *[_header_line(j, best[j], paper[j]) for j in JOINTS],
            f"Every other value, and its reason: {_shown(base)} (its header and comments).",
            "A plant file (--plant FILE), validated like sim.yaml."])
        progress(f"twin fit: checking {fitted_path}")
        check = _totals(str(fitted_path), gains, seed)   # each joint's best factor, together: measured again
        r["check"] = {"total_current_a": check, "residual": {j: check[j] / paper[j] - 1.0 for j in JOINTS}}
        record["rounds"].append(r)
    record.update({k: record["rounds"][-1][k] for k in ("gains", "iterations", "result", "check")})
    record["fitted_plant_file"] = str(fitted_path)
    record["wall_seconds"] = time.perf_counter() - t0
    (out / "fit.json").write_text(json.dumps(record, indent=1) + "\n")
    return record


def _fit_round(params, base_over, paper, factors, gains, seed, iterations, out, rnd, progress) -> dict:
    """One round of steps 1-4 from ``factors`` with fixed ``gains``: ``{gains, iterations, result}``."""
    factors = dict(factors)
    hist: dict[str, list[tuple[float, float]]] = {j: [] for j in JOINTS}
    r = {"gains": str(gains or "sdfc_gains_paper.yaml"), "iterations": []}
    for it in range(iterations):
        path = out / "iterations" / f"round-{rnd}-iter-{it}.yaml"
        plant = member(base_over, params, factors)
        params.with_overrides(plant, source=str(path))   # the plant's own validation
        _write(path, plant, [f"sdfc twin fit: round {rnd}, iteration {it}", "factors s_j: " +
                             ", ".join(f"{j} {factors[j]!r}" for j in JOINTS)])
        totals = _totals(str(path), gains, seed)
        resid = {j: totals[j] / paper[j] - 1.0 for j in JOINTS}
        r["iterations"].append({"factors": dict(factors), "total_current_a": totals, "residual": resid,
                                "plant_file": str(path)})
        progress(f"twin fit: round {rnd}, iteration {it}: " + ", ".join(
            f"{j} s {factors[j]:.3f} I {totals[j]:.3f} A ({100 * resid[j]:+.1f} %)" for j in JOINTS))
        for j in JOINTS:
            hist[j].append((factors[j], totals[j]))
        # a joint that drew no current did not move (a latched fault): no step can be computed from it
        done = {j: abs(resid[j]) <= TOLERANCE or totals[j] <= 0.0 or _stuck(hist[j], paper[j]) for j in JOINTS}
        if all(done.values()) or it == iterations - 1:
            break
        factors = {j: factors[j] if done[j] else _next_factor(hist[j], paper[j]) for j in JOINTS}
    best = {}
    for j in JOINTS:       # each joint's best iterate (the last is not always the closest)
        k = min(range(len(r["iterations"])), key=lambda n: abs(r["iterations"][n]["residual"][j]))
        it = r["iterations"][k]
        best[j] = {"factor": it["factors"][j], "total_current_a": it["total_current_a"][j],
                   "residual": it["residual"][j], "iteration": k,
                   "at_bound": it["factors"][j] in (S_MIN, S_MAX), "fitted": abs(it["residual"][j]) <= TOLERANCE,
                   "no_current": it["total_current_a"][j] <= 0.0, "kept_base": False}
        if best[j]["at_bound"] and not best[j]["fitted"]:     # step 5: no evidence for the bound's level
            best[j].update(factor=1.0, kept_base=True, bound_reached=it["factors"][j],
                           bound_residual=it["residual"][j], total_current_a=None, residual=None, iteration=None)
    r["result"] = best
    return r


def _header_line(j: str, b: dict, paper_a: float) -> str:
    if b["kept_base"]:
        return (f"  {j}: s 1 (the base level): not fitted, at the bound s {b['bound_reached']:g} the current was still "
                f"{100 * b['bound_residual']:+.1f} % off the paper's {paper_a:.2f} A")
    return (f"  {j}: s {b['factor']:.4f}, total current {b['total_current_a']:.3f} A against the paper's "
            f"{paper_a:.2f} A ({100 * b['residual']:+.1f} %)")


def _gains_shown(gains: str, out: pathlib.Path) -> str:
    """A gains path for the fitted arm's header: relative to the fit's folder when inside it (a
    re-tuning round's file), else as the user gave it."""
    try:
        return "<fit folder>/" + str(pathlib.Path(gains).resolve().relative_to(out.resolve()))
    except ValueError:
        return gains


def _stuck(hist: list[tuple[float, float]], target: float) -> bool:
    """True when the joint sits at a bound and the next step would push further out of it."""
    s, _ = hist[-1]
    return s in (S_MIN, S_MAX) and _next_factor(hist, target) == s


def markdown(record: dict) -> str:
    """The fit as a table: per joint s_j, the fitted current against the paper's, met or not."""
    lines = ["| joint | s_j | total current at its iterate [A] | fitted arm [A] | paper [A] | residual (fitted arm) | |",
             "| --- | --- | --- | --- | --- | --- | --- |"]
    for j in JOINTS:
        b, c = record["result"][j], record["check"]
        note = ("fitted" if b["fitted"] else "no current: the joint did not move (a latched fault)" if b["no_current"]
                else f"not fitted: {100 * b['bound_residual']:+.1f} % at the bound s {b['bound_reached']:g}, "
                     "kept at the base level" if b["kept_base"] else "not converged")
        at = "–" if b["total_current_a"] is None else f"{b['total_current_a']:.3f}"
        lines.append(f"| {j} | {b['factor']:.3f} | {at} | {c['total_current_a'][j]:.3f} | "
                     f"{record['paper_total_current_a'][j]:.2f} | {100 * c['residual'][j]:+.1f} % | {note} |")
    lines.append("")
    n = sum(len(r["iterations"]) for r in record["rounds"])
    lines.append(f"{len(record['rounds'])} round(s), {n} iteration(s), {record['wall_seconds']:.0f} s wall; base "
                 f"{record['base']}; the last round's gains {record['gains']}; fitted arm {record['fitted_plant_file']}")
    return "\n".join(lines) + "\n"

