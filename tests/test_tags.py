"""Scenario tags (``tags = ["ci", "paper"]``) and ``hylos-sim check --tag``: the key checked in one
line, each file's own, selecting through ``resolve`` / ``prepare`` (the Python API), ``testing.scenarios``
and the command line."""

import json

import pytest

from hylos_sim import testing
from hylos_sim.errors import ConfigError, HylosError
from hylos_sim.gating.check import prepare, resolve
from hylos_sim.scenario import SCENARIO_DIR, load_scenario

SHIPPED = sorted(SCENARIO_DIR.glob("*.toml"))


def _tiny(folder, name, tags=None, base="flat_line"):
    """A scenario of ``base`` that runs 0.3 s, with ``tags`` (None: no tags line)."""
    line = "" if tags is None else f"tags = {json.dumps(tags)}\n"
    path = folder / f"{name}.toml"
    path.write_text(f'base = "{base}"\n{line}[run]\nduration = 0.3\n[bounds]\nsettle_time = 0.0\n')
    return path


@pytest.mark.parametrize("value, why", [
    ('"ci"', "must be an array of short names"),
    ("[1]", "1 is not a tag"),
    ('["CI"]', "'CI' is not a tag"),
    ('["two words"]', "'two words' is not a tag"),
    ('["-x"]', "'-x' is not a tag"),
    ('["' + "x" * 33 + '"]', "is not a tag"),
    ('["ci", "ci"]', "names 'ci' twice"),
])
def test_a_bad_tags_value_is_one_line_naming_the_file_and_the_key(tmp_path, value, why):
    path = tmp_path / "bad.toml"
    path.write_text(f'base = "flat_line"\ntags = {value}\n')
    with pytest.raises(ConfigError) as err:
        load_scenario(path)
    assert err.value.source == str(path) and err.value.key == "tags" and why in err.value.message
    assert str(err.value).startswith(f"{path}: tags: ") and "\n" not in str(err.value)
    with pytest.raises(ConfigError, match=r"bad\.toml: tags: "):  # selecting by tag reads the same check
        resolve([str(path)], ["ci"])


def test_a_bad_tags_value_through_the_cli_is_exit_2_in_one_line(cli, tmp_path):
    (tmp_path / "bad.toml").write_text('base = "flat_line"\ntags = "ci"\n')
    code, _, err = cli("check", tmp_path / "bad.toml", "--tag", "ci", "--no-rrd")
    assert code == 2 and err.strip().splitlines() == [f"hylos-sim: error: {tmp_path / 'bad.toml'}: tags: "
                                                      "must be an array of short names, e.g. [\"ci\", \"paper\"] (got 'ci')"]


def test_tags_are_each_files_own_and_not_part_of_the_run(tmp_path):
    base = _tiny(tmp_path, "base", ["ci", "flat"])
    child = tmp_path / "child.toml"
    child.write_text('base = "base.toml"\n')
    assert load_scenario(base).tags == ["ci", "flat"]
    assert load_scenario(child).tags == []  # a variant of a quick scenario need not be quick
    sc = load_scenario(base)
    assert sc.to_dict()["tags"] == ["ci", "flat"] and "tags" not in sc.as_run()  # a baseline or replay does not differ by it


def test_every_shipped_scenario_is_tagged_and_ci_is_a_quick_subset():
    tags = {p.stem: load_scenario(p).tags for p in SHIPPED}
    assert all(tags.values()), [k for k, v in tags.items() if not v]
    ci = sorted(k for k, v in tags.items() if "ci" in v)
    paper = sorted(k for k, v in tags.items() if "paper" in v)
    assert ci == ["flat_line", "paper_slopes_fast", "uphill"] and paper == ["paper_irregular", "paper_slopes"]
    seconds = {p.stem: load_scenario(p).run.duration for p in SHIPPED}
    assert sum(seconds[k] for k in ci) < 0.25 * sum(seconds.values())  # simulated time: a quarter of the full check


def test_resolve_selects_by_tag_any_of_them():
    assert [label for label, _ in resolve([], ["paper"])] == ["paper_irregular", "paper_slopes"]
    assert [label for label, _ in resolve([], ["paper", "ci"])] == [
        "flat_line", "paper_irregular", "paper_slopes", "paper_slopes_fast", "uphill"]
    assert [label for label, _ in resolve(["flat_line", "omni_flat", "uphill"], ["flat"])] == ["flat_line", "omni_flat"]
    assert resolve([], None) == resolve([]) and len(resolve([])) == len(SHIPPED)  # no tag: every one
    assert [c.name for c in prepare([], 1, {}, tags=["ci"])] == ["flat_line", "paper_slopes_fast", "uphill"]
    assert [p.id for p in testing.scenarios(tags=["paper"])] == ["paper_irregular", "paper_slopes"]


def test_a_tag_no_scenario_carries_is_an_error_naming_it(tmp_path):
    with pytest.raises(HylosError, match=r"^--tag nosuch: no shipped scenario carries it \(their tags: ci, flat, "):
        resolve([], ["nosuch"])
    with pytest.raises(HylosError, match=r"^--tag paper: no named scenario carries it \(their tags: ci, flat\)$"):
        resolve(["flat_line"], ["ci", "paper"])  # each tag asked for must select something: a typo is not a pass
    _tiny(tmp_path, "a")
    with pytest.raises(HylosError, match=r"their tags: none\)$"):
        resolve([str(tmp_path)], ["ci"])


def test_check_tag_runs_only_the_tagged_scenarios_of_a_folder(cli, tmp_path):
    for name, tags in (("a", ["quick"]), ("b", ["quick", "slow"]), ("c", ["slow"]), ("d", None)):
        _tiny(tmp_path, name, tags)
    code, out, err = cli("check", tmp_path, "--tag", "quick", "--seeds", "1", "--no-rrd", "--quiet", "--json", tmp_path / "q.json")
    assert code in (0, 1), err
    assert sorted(json.loads((tmp_path / "q.json").read_text())["scenarios"]) == ["a", "b"]
    code, out, err = cli("check", tmp_path, "--tag", "slow", "--tag", "quick", "--seeds", "1", "--no-rrd", "--quiet",
                         "--json", tmp_path / "s.json")
    assert sorted(json.loads((tmp_path / "s.json").read_text())["scenarios"]) == ["a", "b", "c"]
    code, out, err = cli("check", tmp_path, "--tag", "quik", "--seeds", "1", "--no-rrd")
    assert code == 2 and err.strip().splitlines() == [
        "hylos-sim: error: --tag quik: no named scenario carries it (their tags: quick, slow)"]
    assert not (tmp_path / "check-results").exists()
