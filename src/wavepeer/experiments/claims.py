"""The paper's three claims, judged by rules written here and stated in the report.

Each rule takes sweep rows (dicts of scalar metrics) and returns a `Claim` with its
verdict and the per-delay evidence. The claims are hypotheses to test, not to assume:
the report says what the physics gives.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

REPRODUCED = "reproduced"
PARTLY = "partly reproduced"
NOT = "not reproduced"
UNTESTED = "not tested"

Row = Mapping[str, Any]


@dataclass
class Claim:
    """A verdict, the rule behind it and the numbers it was read from."""

    key: str
    title: str
    verdict: str
    rule: str
    evidence: list[dict[str, Any]] = field(default_factory=list)
    summary: str = ""

    def as_dict(self) -> dict[str, Any]:
        return {"key": self.key, "title": self.title, "verdict": self.verdict, "rule": self.rule,
                "summary": self.summary, "evidence": self.evidence}


def _by_delay(rows: Iterable[Row], scheme: str, scenario: str = "cooperative") -> dict[float, Row]:
    return {float(r["delay_ms"]): r for r in rows if r["scheme"] == scheme and r["scenario"] == scenario}


def _count_rule(wins: Sequence[bool]) -> str:
    if not wins:
        return UNTESTED
    if all(wins):
        return REPRODUCED
    return PARTLY if any(wins) else NOT


def _num(v: Any) -> float:
    return float("nan") if v is None else float(v)


def claim_coherency(rows: Sequence[Row]) -> Claim:
    """(1) proposed more coherent than reference: RMS coherency lower at every delay > 0."""
    prop, ref = _by_delay(rows, "proposed"), _by_delay(rows, "reference")
    delays = sorted(d for d in prop if d in ref and d > 0)
    ev, wins = [], []
    for d in delays:
        p, r = _num(prop[d]["coherency_rms_m"]), _num(ref[d]["coherency_rms_m"])
        win = p < r
        wins.append(win)
        ev.append({"delay_ms": d, "proposed_m": p, "reference_m": r, "proposed_better": win})
    verdict = _count_rule(wins)
    better = [e["delay_ms"] for e in ev if e["proposed_better"]]
    return Claim("coherency", "The proposed scheme keeps the copies more coherent than the reference", verdict,
                 "reproduced if the proposed scheme's RMS coherency is below the reference's at every tested "
                 "delay > 0, partly if at some, not if at none",
                 ev, f"proposed better at {len(better)} of {len(delays)} delays > 0"
                     + (f": {_ms_list(better)}" if 0 < len(better) <= 40 else ""))


def claim_mass(rows: Sequence[Row]) -> Claim:
    """(2) proposed renders the cube mass more faithfully: |rendered - m_O| smaller."""
    prop, ref = _by_delay(rows, "proposed"), _by_delay(rows, "reference")
    delays = sorted(d for d in prop if d in ref and d > 0)
    ev, wins = [], []
    for d in delays:
        ideal = _num(prop[d]["ideal_cube_mass_kg"])
        p, r = _num(prop[d]["rendered_cube_mass_kg"]), _num(ref[d]["rendered_cube_mass_kg"])
        win = abs(p - ideal) < abs(r - ideal)
        wins.append(win)
        ev.append({"delay_ms": d, "ideal_kg": ideal, "proposed_kg": p, "reference_kg": r, "proposed_better": win})
    better = [e["delay_ms"] for e in ev if e["proposed_better"]]
    return Claim("mass", "The proposed scheme renders the cube mass more faithfully under delay",
                 _count_rule(wins),
                 "|rendered cube mass - m_O| per delay: reproduced if the proposed scheme's error is smaller at "
                 "every tested delay > 0, partly if at some, not if at none",
                 ev, f"proposed closer to m_O at {len(better)} of {len(delays)} delays > 0"
                     + (f": {_ms_list(better)}" if 0 < len(better) <= 40 else ""))


def claim_contact(rows: Sequence[Row]) -> Claim:
    """(3) user-to-user contact: continuous at every delay; bouncing counts as partly."""
    runs = _by_delay(rows, "proposed", "contact")
    ev = []
    kinds = []
    for d in sorted(runs):
        r = runs[d]
        if r.get("continuous_contact"):
            kind = "continuous"
        elif r.get("contact_rendered"):
            kind = "bouncing"
        else:
            kind = "none"
        kinds.append(kind)
        ev.append({"delay_ms": d, "contact": kind, "episodes_site1": r.get("site1_contact_episodes"),
                   "episodes_site2": r.get("site2_contact_episodes"),
                   "fraction_site1": r.get("site1_contact_fraction"),
                   "fraction_site2": r.get("site2_contact_fraction"),
                   "max_force_site1_n": r.get("site1_max_contact_force_n"),
                   "max_force_site2_n": r.get("site2_max_contact_force_n")})
    if not kinds:
        verdict = UNTESTED
    elif all(k == "continuous" for k in kinds):
        verdict = REPRODUCED
    elif any(k != "none" for k in kinds):
        verdict = PARTLY
    else:
        verdict = NOT
    counts = {k: kinds.count(k) for k in ("continuous", "bouncing", "none")}
    return Claim("contact", "The proposed scheme renders direct user-to-user contact", verdict,
                 "Experiment II at the sweep's delays: reproduced if contact is continuous (penetration > 0 at "
                 "both sites at every step from T_d + 0.1 s) at every delay; partly if contact is rendered "
                 "(max force > 0 at both sites) but bounces at some; not if no contact is rendered",
                 ev, f"continuous at {counts['continuous']}, bouncing at {counts['bouncing']}, "
                     f"none at {counts['none']} of {len(kinds)} delays")


def unstable_delays(rows: Iterable[Row]) -> dict[str, list[float]]:
    """Every delay (ms) at which each (scenario, scheme) went unstable."""
    out: dict[str, list[float]] = {}
    for r in rows:
        key = r["scheme"] if r["scenario"] == "cooperative" else f"{r['scheme']} (contact)"
        out.setdefault(key, [])
        if r.get("unstable"):
            out[key].append(float(r["delay_ms"]))
    return {k: sorted(v) for k, v in out.items()}


def workspace(rows: Iterable[Row]) -> list[dict[str, Any]]:
    """Cube travel and when the device would leave a 10 cm workspace, per cooperative run."""
    return [{"scheme": r["scheme"], "delay_ms": float(r["delay_ms"]), "cube_travel_m": r.get("cube_travel_m"),
             "workspace_exit_s": r.get("workspace_exit_s")}
            for r in rows if r["scenario"] == "cooperative"]


def _ms_list(values: Iterable[float]) -> str:
    vals = list(values)
    if not vals:
        return "none"
    return ", ".join(f"{v:g}" for v in vals) + " ms"


def _g(v: Any, fmt: str = ".4g") -> str:
    return "n/a" if v is None else format(float(v), fmt)


def judge(rows: Sequence[Row]) -> list[Claim]:
    """All three claims on one group of rows (one reconstruction, one parameter point)."""
    return [claim_coherency(rows), claim_mass(rows), claim_contact(rows)]


def render_markdown(groups: Mapping[str, Sequence[Row]], comparison: Sequence[Mapping[str, Any]] = ()) -> str:
    """DIR/claims.md: per group the verdicts with their rules and numbers, then stability."""
    lines = ["# Claims report", "",
             "The paper's claims are hypotheses; each verdict below is computed by the rule stated with it "
             "(`wavepeer.experiments.claims`) from the sweep in results.json.", ""]
    for label, rows in groups.items():
        lines += [f"## {label}", ""]
        for c in judge(rows):
            lines += [f"### Claim ({c.key}): {c.title}: **{c.verdict}**", "", f"Rule: {c.rule}.", "",
                      f"Result: {c.summary}.", ""]
            if c.key == "coherency" and c.evidence:
                lines += ["| delay (ms) | proposed RMS (m) | reference RMS (m) | proposed better |",
                          "|---:|---:|---:|:---:|"]
                lines += [f"| {e['delay_ms']:g} | {_g(e['proposed_m'])} | {_g(e['reference_m'])} | "
                          f"{'yes' if e['proposed_better'] else 'no'} |" for e in _thin(c.evidence)]
            elif c.key == "mass" and c.evidence:
                lines += ["| delay (ms) | ideal (kg) | proposed (kg) | reference (kg) | proposed closer |",
                          "|---:|---:|---:|---:|:---:|"]
                lines += [f"| {e['delay_ms']:g} | {_g(e['ideal_kg'])} | {_g(e['proposed_kg'])} | "
                          f"{_g(e['reference_kg'])} | {'yes' if e['proposed_better'] else 'no'} |"
                          for e in _thin(c.evidence)]
            elif c.key == "contact" and c.evidence:
                lines += ["| delay (ms) | contact | episodes site 1 / 2 | in contact site 1 / 2 | "
                          "max force site 1 / 2 (N) |", "|---:|:---|---:|---:|---:|"]
                lines += [f"| {e['delay_ms']:g} | {e['contact']} | {e['episodes_site1']} / {e['episodes_site2']} | "
                          f"{_g(e['fraction_site1'], '.0%')} / {_g(e['fraction_site2'], '.0%')} | "
                          f"{_g(e['max_force_site1_n'], '.3g')} / {_g(e['max_force_site2_n'], '.3g')} |"
                          for e in _thin(c.evidence)]
            lines.append("")
        lines += ["### Device workspace (10 cm) and cube travel", ""]
        ws = workspace(rows)
        for scheme in ("proposed", "reference"):
            mine = [w for w in ws if w["scheme"] == scheme]
            if not mine:
                continue
            exits = [w for w in mine if w["workspace_exit_s"] is not None]
            lines.append(f"- {scheme}: the device would leave a 10 cm workspace in {len(exits)} of {len(mine)} "
                         "runs" + (f" (earliest at {min(w['workspace_exit_s'] for w in exits):.3g} s, at "
                                   f"{min(exits, key=lambda w: w['workspace_exit_s'])['delay_ms']:g} ms); "
                                   if exits else "; ")
                         + "cube travel " + ", ".join(f"{_g(w['cube_travel_m'], '.3g')} m at {w['delay_ms']:g} ms"
                                                      for w in _thin(mine, 8)))
        lines += ["", "### Unstable delays", ""]
        for key, ds in unstable_delays(rows).items():
            lines.append(f"- {key}: {len(ds)} unstable: {_ms_list(ds)}")
        lines.append("")
    if comparison:
        lines += ["## passive against hold (delays stable under both)", "",
                  "| scheme | stable delays | apparent mass rel. diff median / max | coherency RMS rel. diff "
                  "median / max |", "|:---|---:|---:|---:|"]
        for cmp in comparison:
            lines.append(f"| {cmp['scheme']}{cmp.get('label', '')} | {cmp['n']} | "
                         f"{_g(cmp['mass_median'], '.2%')} / {_g(cmp['mass_max'], '.2%')} | "
                         f"{_g(cmp['coh_median'], '.2%')} / {_g(cmp['coh_max'], '.2%')} |")
        lines.append("")
    return "\n".join(lines)


def _thin(items: Sequence[dict[str, Any]], limit: int = 60) -> list[dict[str, Any]]:
    """At most `limit` rows for the tables (every k-th, always the last); results.json has all."""
    if len(items) <= limit:
        return list(items)
    step = -(-len(items) // limit)
    out = list(items[::step])
    if out[-1] is not items[-1]:
        out.append(items[-1])
    return out
