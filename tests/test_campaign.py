"""The campaign engine (hylos_sim/campaign/) under sweep and check: the plan (longest first, the
tail split) on plans without physics, the typed run record and today's runs.jsonl rows, a worker
killed mid-check and mid-sweep on the local pool and on Dask (no seed lost), check on a Dask
cluster bit for bit the local pool's, and a sweep and a check through the Python API.

Nothing is timed: a run that is to be killed says so through a FIFO the test reads (its worker's
process id) and then blocks on another FIFO nobody writes, until the test kills its worker."""

import json
import os
import select
import subprocess
import sys
from pathlib import Path

import pytest

from hylos_sim.campaign import Run, RunRecord, run_id, schedule
from hylos_sim.campaign.batches import makespan
from hylos_sim.scenario import SCENARIO_DIR

FLAT = SCENARIO_DIR / "flat_line.toml"
SHORT = {"run.duration": 1.0, "bounds.settle_time": 0.0}


# --- the plan: longest first, the last batches split -----------------------------------------------

def fake_runs(durations: dict[str, tuple[float, int]]) -> list[Run]:
    """``count`` runs of ``duration`` a scenario (no physics: the plan only)."""
    return [Run(name, {"run.seed": k}, duration) for name, (duration, count) in durations.items() for k in range(count)]


CAMPAIGNS = [{"long.toml": (60.0, 7), "mid.toml": (20.0, 23), "short.toml": (5.0, 41), "tiny.toml": (1.0, 3)},
             {"one.toml": (10.0, 40)},  # one scenario: batches of 16, 16, 8 left one worker idle for 8 runs
             {"a.toml": (20.0, 20), "b.toml": (30.0, 10), "c.toml": (45.0, 2)}]


def naive(runs: list[Run], batch: int) -> list[float]:
    """What check did before the engine: batches of ``batch`` a scenario, then sorted longest first."""
    costs = []
    for name in dict.fromkeys(r.scenario for r in runs):
        mine = [r for r in runs if r.scenario == name]
        costs += [sum(r.duration for r in mine[i: i + batch]) for i in range(0, len(mine), batch)]
    return sorted(costs, reverse=True)


@pytest.mark.parametrize("campaign", range(len(CAMPAIGNS)))
@pytest.mark.parametrize("workers,batch", [(2, 16), (4, 8), (3, 16), (8, 4)])
def test_the_batches_go_longest_first_and_the_tail_is_split(workers, batch, campaign):
    runs = fake_runs(CAMPAIGNS[campaign])
    jobs = schedule(runs, workers, batch)
    assert sorted(i for j in jobs for i in j.runs) == list(range(len(runs)))  # every run once
    assert all(len({runs[i].scenario for i in j.runs}) == 1 and len(j.runs) <= batch for j in jobs)
    costs = [j.cost for j in jobs]
    assert costs == sorted(costs, reverse=True)  # LPT: longest first
    assert costs == [sum(runs[i].duration for i in j.runs) for j in jobs]
    first_idle, last = makespan(costs, workers)
    longest = max(r.duration for r in runs)
    total = sum(r.duration for r in runs)
    # the workers end within one run of each other, and no later than the work shared out plus one run
    assert last - first_idle <= longest and last <= total / workers + longest


@pytest.mark.parametrize("workers", [2, 3])
def test_without_the_split_a_worker_idles_at_the_tail(workers):
    """The bound above fails on the plan without the split (batches of 16 a scenario, longest first)."""
    runs = fake_runs(CAMPAIGNS[1])
    first_idle, last = makespan(naive(runs, 16), workers)
    assert last - first_idle > max(r.duration for r in runs)
    split_idle, split_last = makespan([j.cost for j in schedule(runs, workers, 16)], workers)
    assert split_last < last and split_last - split_idle <= 10.0


def test_the_last_batches_are_single_runs_and_big_ones_stay_full():
    runs = fake_runs({"a.toml": (10.0, 200)})
    jobs = schedule(runs, 2, 16)
    sizes = [len(j.runs) for j in jobs]
    assert sizes[0] == 16 and sizes[-2:] == [1, 1]
    assert sizes == sorted(sizes, reverse=True)
    assert len(jobs) < 200 / 4  # not every run alone: the lock-step batches stay


def test_runs_share_a_batch_only_with_their_scenario_recording_folder_and_terrain():
    runs = [Run("a.toml", {"terrain.seed": k % 2, "run.seed": k}, 1.0) for k in range(8)]
    runs += [Run("a.toml", {"run.seed": k}, 1.0, rrd_dir="r") for k in range(4)]
    for job in schedule(runs, 1, 16):
        mine = [runs[i] for i in job.runs]
        assert len({(r.scenario, r.rrd_dir, r.overrides.get("terrain.seed")) for r in mine}) == 1


# --- the typed record and today's runs.jsonl ----------------------------------------------------------

TODAYS_ROW = ('{"run_id": "%s", "overrides": {"run.seed": 3, "run.duration": 2.0}, "error": null, "failures": [], '
              '"metrics": {"pitch_error_max_deg": 0.125, "roll_error_max_deg": null}, "passed": true, "wall_s": 1.5, '
              '"batch": 4, "identity": "abc123def456", "some_future_key": [1, 2]}')


def test_a_row_in_todays_format_reads_back_as_a_record_and_writes_back_the_same():
    from hylos_sim.sweep import journal

    line = TODAYS_ROW % run_id({"run.seed": 3, "run.duration": 2.0})
    rec, why = journal.parse_row(line.encode())
    assert why == "" and isinstance(rec, RunRecord)
    assert rec.overrides == {"run.seed": 3, "run.duration": 2.0} and rec.metrics["pitch_error_max_deg"] == 0.125
    assert rec.passed and rec.batch == 4 and rec.identity == "abc123def456" and not rec.lost
    assert rec.extra == {"some_future_key": [1, 2]}  # a key this version does not know is kept
    assert rec.to_json() == json.loads(line)  # written back as it was read
    assert rec["metrics"] is rec.metrics and rec.get("lost") is False and "identity" in rec  # read as the dicts were


@pytest.mark.parametrize("change,why", [
    (lambda r: r.pop("metrics"), "no 'metrics'"),
    (lambda r: r.update(passed="yes"), "'passed' is not a bool"),
    (lambda r: r.update(error=3), "'error' is not a string"),
    (lambda r: r.update(run_id="000000000000"), "does not match"),
    (lambda r: r.update(wall_s=True), "'wall_s' is not a number"),
])
def test_a_row_that_is_not_a_run_says_why(change, why):
    row = json.loads(TODAYS_ROW % run_id({"run.seed": 3, "run.duration": 2.0}))
    change(row)
    with pytest.raises(ValueError, match=why):
        RunRecord.from_json(row)


def test_a_lost_record_round_trips_and_reads_as_lost():
    rec = RunRecord.failed({"run.seed": 1}, "the run was lost: KilledWorker")
    back = RunRecord.from_json(json.loads(json.dumps(rec.to_json())))
    assert back == rec and back.is_lost() and not back.passed
    old = {**rec.to_json(), "lost": False}  # a row from before the flag: lost by its error alone
    assert RunRecord.from_json(old).is_lost()


# --- the engine on a runner without physics --------------------------------------------------------

def fake_runner(scenario: str, points: list[dict], rrd_dir, nthread: int) -> list[RunRecord]:
    """A runner without physics (module-level: the pool pickles it by name): each attempt leaves
    a file in the folder ``scenario`` names; a point with ``die`` kills its worker process."""
    out = []
    for p in points:
        (Path(scenario) / f"attempt-{p['k']}-{os.getpid()}").touch()
        if p.get("die"):
            os._exit(1)
        rec = RunRecord.new(p)
        rec.passed, rec.metrics = True, {"k": p["k"]}
        out.append(rec)
    return out


def test_a_point_that_kills_its_worker_is_run_again_alone_once_then_lost_and_takes_none_with_it(tmp_path):
    from hylos_sim.campaign import execute
    from hylos_sim.campaign.engine import KILLED_AGAIN

    runs = [Run(str(tmp_path), {"k": k, "die": k == 3}, 1.0) for k in range(8)]
    seen = []
    records = execute(runs, fake_runner, workers=2, batch=4, on_record=lambda i, r: seen.append(i))
    assert sorted(seen) == list(range(8))  # each record given once, as it came back
    assert records[3].lost and records[3].error == KILLED_AGAIN and not records[3].passed
    assert all(r.passed and not r.lost and r.metrics == {"k": k} for k, r in enumerate(records) if k != 3)
    attempts = {k: len(list(tmp_path.glob(f"attempt-{k}-*"))) for k in range(8)}
    assert attempts[3] == 2  # in its batch, then alone: once
    assert all(1 <= n <= 2 for n in attempts.values())


# --- a worker killed mid-campaign: no seed lost ------------------------------------------------------

BLOCKER = '''
import dataclasses, os
from hylos_sim.control.paper import PaperController

class Blocker:
    """The paper's controller; the first run of all to reach its second tick tells the test its
    process id through the FIFO ``events`` and blocks on the FIFO ``hold`` until it is killed."""
    def __init__(self, context):
        self.dir = context.options["dir"]
        self.inner = PaperController(dataclasses.replace(context, options={}))
        self.k = 0

    def step(self, m):
        self.k += 1
        if self.k == 2:
            try:
                fd = os.open(os.path.join(self.dir, "marker"), os.O_CREAT | os.O_EXCL | os.O_WRONLY)
            except FileExistsError:
                pass
            else:
                os.close(fd)
                with open(os.path.join(self.dir, "events"), "w") as ev:
                    ev.write(f"{os.getpid()}\\n")
                open(os.path.join(self.dir, "hold")).read()
        return self.inner.step(m)
'''


class Killer:
    """The test's side: the FIFOs made, the first run's worker killed once it says it started."""

    def __init__(self, folder: Path):
        self.dir = folder
        (folder / "blocker_ctl.py").write_text(BLOCKER)
        os.mkfifo(folder / "events")
        os.mkfifo(folder / "hold")
        self.fd = os.open(folder / "events", os.O_RDONLY | os.O_NONBLOCK)  # before any writer: it does not block

    def sets(self) -> list[str]:
        return ['controller.class="blocker_ctl:Blocker"', f'controller.search_path="{self.dir}"',
                f'controller.options.dir="{self.dir}"']

    def kill_when_started(self, proc: subprocess.Popen | None = None) -> int:
        data = b""
        while not data.endswith(b"\n"):
            ready, _, _ = select.select([self.fd], [], [], 300)  # a guard against a hang only
            assert ready, "no run reached its second tick"
            chunk = os.read(self.fd, 64)
            assert chunk or proc is None or proc.poll() is None, "the campaign ended before its run blocked"
            data += chunk
        pid = int(data.decode())
        assert pid != os.getpid() and (proc is None or pid != proc.pid)  # a worker, not the campaign
        os.kill(pid, 9)
        return pid

    def close(self) -> None:
        os.close(self.fd)


def cli(*args, cwd: Path) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "hylos_sim", *map(str, args)], cwd=cwd, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)


@pytest.fixture(scope="module")
def cluster():
    from distributed import LocalCluster

    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1",
                      dashboard_address="127.0.0.1:0", silence_logs=40) as c:
        yield c


def _where(request, tmp_path):
    return ["--address", request.getfixturevalue("cluster").scheduler_address] if request.param == "dask" else ["--workers", "2"]


@pytest.fixture(params=["local", "dask"])
def where(request, tmp_path):
    return _where(request, tmp_path)


def test_a_worker_killed_mid_check_loses_no_seed(tmp_path, where):
    killer = Killer(tmp_path)
    sets = [a for s in killer.sets() + [f"{k}={v}" for k, v in SHORT.items()] for a in ("--set", s)]
    proc = cli("check", FLAT, "--seeds", "4", *sets, *where, "--no-rrd", "--quiet", "--json", "r.json", cwd=tmp_path)
    try:
        killer.kill_when_started(proc)
        out, err = proc.communicate(timeout=600)
    finally:
        if proc.poll() is None:
            proc.kill()
        killer.close()
    assert proc.returncode in (0, 1), err  # gates judged (1: a gate of the shortened run), no run stopped
    runs = json.loads((tmp_path / "r.json").read_text())["scenarios"]["flat_line"]["runs"]
    assert [r["seed"] for r in runs] == [0, 1, 2, 3]
    assert all(r["error"] is None and r["metrics"]["sim_time_s"] == pytest.approx(1.0) for r in runs), runs
    assert (tmp_path / "marker").exists()  # a run did block and its worker was killed


def test_a_worker_killed_mid_sweep_loses_no_run(tmp_path, where):
    killer = Killer(tmp_path)
    fixed = "".join(f"{s.split('=', 1)[0]!r} = {s.split('=', 1)[1]}\n".replace("'", '"') for s in killer.sets())
    fixed += "".join(f'"{k}" = {v}\n' for k, v in SHORT.items())
    (tmp_path / "s.toml").write_text(f'[sweep]\nname = "k"\nscenario = "{FLAT}"\n[vary]\n"run.seed" = [1, 2, 3, 4]\n'
                                     f"[fixed]\n{fixed}")
    proc = cli("sweep", "s.toml", "--out", "out", *where, "--quiet", cwd=tmp_path)
    try:
        killer.kill_when_started(proc)
        out, err = proc.communicate(timeout=600)
    finally:
        if proc.poll() is None:
            proc.kill()
        killer.close()
    assert proc.returncode == 0, err
    assert "lost" not in err, err
    rows = [json.loads(ln) for ln in (tmp_path / "out" / "runs.jsonl").read_text().splitlines()]
    assert sorted(r["overrides"]["run.seed"] for r in rows) == [1, 2, 3, 4]
    assert all(r["error"] is None and not r.get("lost") for r in rows), rows
    assert "4 of 4 runs kept their bounds" in out or "of 4 runs kept their bounds" in out


# --- check on a Dask cluster is the local pool's, bit for bit; the Python API -----------------------

def test_check_on_a_dask_cluster_gives_the_local_pools_verdicts_and_metrics_bit_for_bit(tmp_path, cluster):
    from hylos_sim.gating import CheckOptions, run_check
    from hylos_sim.run import run_batch

    sets = tuple(f"{k}={v}" for k, v in {"run.duration": 3.0}.items())
    local = run_check(CheckOptions(("flat_line",), seeds=3, sets=sets, record=False, workers=2), run_batch)
    dask = run_check(CheckOptions(("flat_line",), seeds=3, sets=sets, record=False, address=cluster.scheduler_address),
                     run_batch)
    (a,), (b,) = local.checks, dask.checks
    assert a.seeds == b.seeds == [0, 1, 2]
    assert json.dumps(a.metrics) == json.dumps(b.metrics)  # bit for bit, NaN as None
    assert len({json.dumps(m, sort_keys=True) for m in a.metrics}) == 3  # three different seeds, not one thrice
    assert [(g.name, g.passed, g.value, g.worst_seed) for g in a.gates] == [(g.name, g.passed, g.value, g.worst_seed) for g in b.gates]
    assert local.code == dask.code and local.status == dask.status


def test_a_python_caller_runs_a_sweep_and_a_check(tmp_path):
    from hylos_sim.gating import CheckOptions, run_check
    from hylos_sim.run import run_batch
    from hylos_sim.sweep import SweepOptions, run_sweep

    (tmp_path / "s.toml").write_text(f'[sweep]\nname = "api"\nscenario = "{FLAT}"\n[vary]\n"run.seed" = [1, 2]\n'
                                     '[fixed]\n"run.duration" = 1.0\n"bounds.settle_time" = 0.0\n')
    said = []
    result = run_sweep(SweepOptions(tmp_path / "s.toml", out=tmp_path / "out", workers=1), run_batch, said.append)
    assert [r.overrides["run.seed"] for r in result.rows] == [1, 2] and all(isinstance(r, RunRecord) for r in result.rows)
    assert result.written == [tmp_path / "out" / "results.parquet"] and result.written[0].is_file()
    assert "2 runs of flat_line" in said[0] and "of 2 runs kept their bounds" in result.summary
    again = run_sweep(SweepOptions(tmp_path / "s.toml", out=tmp_path / "out", workers=1), run_batch, said.append)
    assert again.already == 2 and [r.metrics for r in again.rows] == [r.metrics for r in result.rows]  # resumed, nothing rerun

    check = run_check(CheckOptions(("flat_line",), seeds=2, sets=("run.duration=1.0", "bounds.settle_time=0.0"),
                                   out=str(tmp_path / "rec"), json=str(tmp_path / "c.json")), run_batch)
    assert check.code in (0, 1) and [c.name for c in check.checks] == ["flat_line"]
    assert json.loads((tmp_path / "c.json").read_text())["status"] == check.status
    (c,) = check.checks
    assert c.recordings and all(Path(p).is_file() and Path(p).parent == tmp_path / "rec" for p in c.recordings.values())
    assert not [p for p in (tmp_path / "rec").iterdir() if p.name.startswith(".")]  # the engine's folders are gone


# --- outputs refused before any run ---------------------------------------------------------------------

def test_check_refuses_two_reports_into_one_file(tmp_path):
    from hylos_sim.cli import main

    code = main(["check", "flat_line", "--junit", str(tmp_path / "x"), "--json", str(tmp_path / "x"), "--no-rrd", "--quiet"])
    assert code == 2 and not (tmp_path / "x").exists()


def test_check_refuses_two_reports_into_one_file_in_one_line(tmp_path, capsys):
    from hylos_sim.cli import main

    main(["check", "flat_line", "--junit", str(tmp_path / "x"), "--markdown", str(tmp_path / "x"), "--quiet"])
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "--markdown" in err and "the same file as --junit" in err, err


def test_sweep_plot_without_matplotlib_is_refused_before_any_run(tmp_path):
    (tmp_path / "s.toml").write_text(f'[sweep]\nname = "p"\nscenario = "{FLAT}"\n[vary]\n"run.seed" = [1, 2]\n'
                                     '[fixed]\n"run.duration" = 1.0\n')
    code = ("import sys; sys.modules['matplotlib'] = None\n"
            "from hylos_sim.cli import main\n"
            "sys.exit(main(['sweep', 's.toml', '--plot', 'p.png', '--out', 'out', '--quiet']))")
    r = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, capture_output=True, text=True, timeout=300)
    assert r.returncode == 2, r.stderr
    assert "needs matplotlib" in r.stderr and "Traceback" not in r.stderr
    assert not (tmp_path / "out" / "runs.jsonl").exists()  # no run was made


def test_the_python_example_of_docs_extending_runs_as_written(tmp_path, monkeypatch, capsys):
    import re

    doc = (Path(__file__).resolve().parent.parent / "docs" / "extending.md").read_text()
    section = doc.split("\n## A sweep and a check from Python")[1]
    (block,) = re.findall(r"```python\n(.*?)```", section.split("\n## ")[0], re.S)
    monkeypatch.chdir(tmp_path)
    ns: dict = {"__name__": "extending_api_example"}
    exec(compile(block, "docs/extending.md:api", "exec"), ns)
    assert [r.overrides["run.seed"] for r in ns["sweep"].rows] == [1, 2]
    assert (tmp_path / "results" / "seeds" / "results.parquet").is_file()
    assert ns["check"].status in ("passed", "failed") and len(ns["check"].checks[0].seeds) == 2
    out = capsys.readouterr().out
    assert "2 runs of flat_line" in out and ns["check"].status in out


def test_ctrl_c_stops_a_check_with_a_run_in_flight(tmp_path):
    """SIGINT (as a terminal's Ctrl-C: to the whole group) while a run blocks in its worker: the
    check stops its workers and exits 130 with no traceback, rather than waiting for the run."""
    import signal

    from conftest import ctrl_c_works

    killer = Killer(tmp_path)
    sets = [a for s in killer.sets() + [f"{k}={v}" for k, v in SHORT.items()] for a in ("--set", s)]
    proc = subprocess.Popen([sys.executable, "-m", "hylos_sim", "check", str(FLAT), "--seeds", "2", *sets, "--no-rrd",
                             "--quiet"], cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            preexec_fn=ctrl_c_works, start_new_session=True)
    try:
        data = b""
        while not data.endswith(b"\n"):
            ready, _, _ = select.select([killer.fd], [], [], 300)
            assert ready, "no run reached its second tick"
            data += os.read(killer.fd, 64)
        os.killpg(proc.pid, signal.SIGINT)
        out, err = proc.communicate(timeout=120)  # a guard only: a check that waited for the run would never end
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
        killer.close()
    assert proc.returncode == 130 and "Traceback" not in err, err
    with pytest.raises(ProcessLookupError):
        os.kill(int(data), 0)  # the blocked run's worker is gone with it
