"""The reports of ``hylos-sim check``: the summary table, JUnit XML, markdown for a CI page and
the JSON report (docs/gates.md), all from the judged :class:`.check.ScenarioCheck` objects."""

from __future__ import annotations

import math

from .check import ScenarioCheck
from .gates import PER_RUN

JSON_FORMAT = "hylos-sim check 1"
TABLE_HEAD = ["scenario", "bound", "statistic", "limit", "value", "result", "worst seed"]


def table_rows(checks: list[ScenarioCheck]) -> list[list[str]]:
    """The summary table: scenario, bound, statistic, limit, value, result, worst seed."""
    rows = []
    for c in checks:
        for g in c.gates:
            op = "<=" if g.kind == "max" else ">="
            value = g.worst_value if g.statistic == PER_RUN else g.value
            shown = f"{value:.4g}" if math.isfinite(value) else "no value"
            if g.statistic == "exceed":
                shown = f"{value:.0%} of seeds"
            rows.append([c.name, g.metric, g.statistic, f"{op} {g.limit:g}", shown, "pass" if g.passed else "FAIL",
                         str(g.worst_seed)])
        for k, why in c.stopped():
            rows.append([c.name, "run", "stopped", "", why.splitlines()[0][:60], "STOP", str(k)])
        if c.baseline and not c.baseline.get("missing"):
            worse = regressions(c)
            better = [m for m, r in c.baseline["metrics"].items() if r["change"] == "better"]
            rows.append([c.name, "baseline", "paired", "no regression", f"{len(worse)} worse, {len(better)} better",
                         "FAIL" if worse else "pass", ""])
    return rows


def format_table(rows: list[list[str]], stream=None) -> str:
    """The summary table (:func:`hylos_sim.term.table`): the worst seed (the last column)
    right-aligned, the rest left; plain text where ``stream`` is not a terminal."""
    from ..term import table

    return table([(h, "right" if i == len(TABLE_HEAD) - 1 else "left") for i, h in enumerate(TABLE_HEAD)], rows,
                 indent=0, stream=stream)


def regressions(c: ScenarioCheck) -> list[tuple[str, dict]]:
    if not c.baseline or c.baseline.get("missing"):
        return []
    return [(m, r) for m, r in c.baseline["metrics"].items() if r["change"] == "worse"]


def junit_xml(checks: list[ScenarioCheck], wall: float) -> bytes:
    """JUnit XML: a testcase per scenario and gate (a failure names the worst seed and the command
    that runs it again), one per scenario for its runs (a stopped run fails it) and, against a
    baseline, one per scenario for the regressions."""
    import xml.etree.ElementTree as ET

    suites = ET.Element("testsuites", name="hylos-sim check")
    for c in checks:
        cases = []
        for g in c.gates:
            case = ET.Element("testcase", classname=f"hylos-sim.{c.name}", name=g.name)
            if not g.passed:
                ET.SubElement(case, "failure", message=g.message(), type="GateFailed").text = (
                    f"{g.message()}\nreproduce: {c.reproduce(g.worst_seed)}" + recording_line(c, g.worst_seed))
            cases.append(case)
        runs = ET.Element("testcase", classname=f"hylos-sim.{c.name}", name=f"runs complete ({len(c.seeds)} seeds)")
        for k, why in c.stopped()[:1]:
            n = len(c.stopped())
            ET.SubElement(runs, "failure", message=f"{n} run(s) stopped; seed {k}: {why.splitlines()[0]}", type="RunStopped").text = (
                "\n".join(f"seed {s}: {w}" for s, w in c.stopped()) + f"\nreproduce: {c.reproduce(k)}" + recording_line(c, k))
        cases.append(runs)
        if c.baseline is not None and not c.baseline.get("missing"):
            case = ET.Element("testcase", classname=f"hylos-sim.{c.name}", name="no regression against the baseline")
            bad = regressions(c)
            if bad:
                text = "; ".join(f"{m} {r['median_difference']:+.4g} (p_holm {r['p_holm']:.2g})" for m, r in bad)
                ET.SubElement(case, "failure", message=f"worse than the baseline: {text}", type="Regression").text = text
            cases.append(case)
        suite = ET.SubElement(suites, "testsuite", name=f"hylos-sim.{c.name}", tests=str(len(cases)),
                              failures=str(sum(1 for x in cases if x.find("failure") is not None)), errors="0")
        suite.extend(cases)
    suites.set("tests", str(sum(int(s.get("tests")) for s in suites)))
    suites.set("failures", str(sum(int(s.get("failures")) for s in suites)))
    suites.set("time", f"{wall:.3f}")
    return ET.tostring(suites, encoding="utf-8", xml_declaration=True)


def recording_line(c: ScenarioCheck, seed: int) -> str:
    return f"\nrecording: {c.recordings[seed]}" if seed in c.recordings else ""


def markdown(checks: list[ScenarioCheck], status: str, seconds: float) -> str:
    rows = table_rows(checks)
    failing = [r for r in rows if r[5] != "pass"]
    out = [f"## hylos-sim check: {status}", "",
           f"{len(checks)} scenario(s), {sum(len(c.seeds) for c in checks)} run(s), {len(rows)} check(s), "
           f"{len(failing)} failing; {seconds:.0f} s.", "",
           "| " + " | ".join(TABLE_HEAD) + " |", "|" + "---|" * len(TABLE_HEAD)]
    out += ["| " + " | ".join(v.replace("|", "\\|") for v in r) + " |" for r in rows]
    fails = [(c, g) for c in checks for g in c.gates if not g.passed]
    if fails:
        out += ["", "### Reproduce", ""] + [f"- {c.name} {g.name}: `{c.reproduce(g.worst_seed)}`" for c, g in fails]
    return "\n".join(out) + "\n"


def json_report(checks: list[ScenarioCheck], status: str, code: int, seconds: float, versions: dict,
                baseline_versions: dict | None) -> dict:
    from ..sim.metrics import finite_or_none

    scen = {}
    for c in checks:
        entry = {"source": str(c.path), "seeds": c.seeds,
                 "runs": [{"seed": k, "metrics": r.metrics, "error": r.error, "failures": r.failures}
                          for k, r in zip(c.seeds, c.rows)],
                 "gates": [{"metric": g.metric, "statistic": g.statistic, "kind": g.kind, "limit": g.limit,
                            "value": g.value, "passed": g.passed, "worst_seed": g.worst_seed, "worst_value": g.worst_value,
                            "detail": g.detail, "reproduce": c.reproduce(g.worst_seed)} for g in c.gates],
                 "recordings": {str(k): v for k, v in c.recordings.items()},
                 "recording_errors": {str(k): v for k, v in c.record_errors.items()}}
        if c.baseline is not None:
            entry["baseline"] = c.baseline
        scen[c.name] = entry
    out = {"format": JSON_FORMAT, "status": status, "exit_code": code, "seconds": seconds, "versions": versions,
           "scenarios": scen}
    if baseline_versions is not None:
        out["baseline_versions"] = baseline_versions
    return finite_or_none(out)
