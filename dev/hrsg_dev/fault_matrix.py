"""Fault injection on the realtime node graph, and the fault matrix of docs/reliability.md.

``python -m hrsg_dev.fault_matrix --out docs/reliability.md [--rate 10]
[--duration 400] [--paths-only]`` runs, on the ``short_test`` scenario (abrupt valve fault
phi 0 -> 0.5 at 100 s) in realtime mode:

* a baseline (no fault injected);
* one run with ``--respawn all`` in which the PINN, then the observer, then the controller are
  SIGKILLed mid-run (:func:`run_with_kills`);
* one run per measurement fault of the plant's TEST HOOKS (10 % dropped; NaN and +N C spikes
  in x1; frozen x1);

and writes the matrix: what happened, recovery time (kill -> next command of the respawned
node / of the loop), invalid commands (NaN, < 0, > u_max, read from the recorded bag) and the
worst outlet-temperature excursion max |x1 - x1_ref| after warm-up (true x1, /hrsg/truth).
tests/ros/test_fault_injection.py uses the same functions. The path and option cases
(:data:`PATH_CASES`: an ``--out`` below a file, an unwritable ``--record`` directory, ...) run
``hrsg run`` as a user does and record its exit status, first error line and time to refuse;
``--paths-only`` prints only that table. The concurrent-graph case
(:mod:`hrsg_dev.concurrent_graphs`: two runs on one ``ROS_DOMAIN_ID``, the
refusals) closes the document; ``--concurrent-only`` prints only that table.
"""
from __future__ import annotations

import argparse
import math
import os
import re
import signal
import sys
import tempfile
import threading
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from hrsg_bringup.orchestrator import GraphRunConfig, GraphRunResult, run_graph
from hrsg_controller.safety import is_safe_action_mode
from hrsg_core import names

SCENARIO = "short_test"
STARTED = re.compile(r"hrsg run: (?:started|respawned) (\S+) \(pid (\d+)\)")
CONNECTED = "hrsg run: graph connected"
KILL_ORDER: tuple[str, ...] = (names.NODE_PINN, names.NODE_OBSERVER, names.NODE_CONTROLLER)


@dataclass
class FaultRun:
    """One realtime run with faults, and what came of it."""

    name: str
    result: GraphRunResult | None = None
    error: str = ""
    #: node, sample (scheduled), at_sample (estimated at the kill), t (monotonic), wall
    kills: list[dict[str, Any]] = field(default_factory=list)
    lines: list[str] = field(default_factory=list)
    commands: list[float] = field(default_factory=list)          # every u_kg_s in the bag
    #: wall s, k, u, mode
    command_log: list[tuple[float, int, float, str]] = field(default_factory=list)
    respawn_diags: int = 0                                       # respawn records in the bag
    #: (wall s, line) of the orchestrator's "NODE back:" lines, as they came
    stamped: list[tuple[float, str]] = field(default_factory=list)


class _CommandWatch:
    """The command modes as they arrive on /hrsg/valve_command of ``domain_id`` (an rclpy node
    of the tool's own, named outside ``hrsg_*``): (wall s, mode) in :attr:`log`."""

    def __init__(self, domain_id: int) -> None:
        import rclpy
        from rclpy.context import Context
        from rclpy.signals import SignalHandlerOptions

        from hrsg_msgs.msg import ValveCommand
        from hrsg_ros import qos
        from hrsg_ros.entry import make_executor

        self._rclpy = rclpy
        self.context = Context()
        rclpy.init(context=self.context, domain_id=domain_id,
                   signal_handler_options=SignalHandlerOptions.NO)
        self.node = rclpy.create_node("fault_matrix_watch", context=self.context)
        self.log: list[tuple[float, str]] = []

        def on_command(msg: Any) -> None:
            self.log.append((time.time(), str(msg.mode)))

        self.node.create_subscription(ValveCommand, names.TOPIC_COMMAND, on_command,
                                      qos.evaluation_qos(1000))
        self.executor = make_executor(self.context)
        self.executor.add_node(self.node)

    def spin(self, timeout_s: float) -> None:
        self.executor.spin_once(timeout_sec=timeout_s)

    def restored(self, kill_wall: float, back_wall: float) -> bool:
        """A command in the last normal mode before ``kill_wall`` arrived at or after
        ``back_wall`` (True when no normal mode was seen before the kill)."""
        before = [m for t, m in self.log if t < kill_wall and not is_safe_action_mode(m)]
        if not before:
            return True
        return any(t >= back_wall and m == before[-1] for t, m in self.log)

    def close(self) -> None:
        self.executor.shutdown(timeout_sec=1.0)
        self.node.destroy_node()
        self._rclpy.try_shutdown(context=self.context)


def u_max_kg_s() -> float:
    from hrsg_plant_sim.model import load_model_config

    return load_model_config().valve.u_max_kg_s


def invalid_commands(commands: Sequence[float], u_max: float) -> list[float]:
    return [u for u in commands if not math.isfinite(u) or u < 0.0 or u > u_max]


def excursion_c(res: GraphRunResult) -> float:
    """max |x1 - x1_ref| after warm-up (true outlet temperature), degC."""
    tr = res.trace
    t, x1, ref = tr["t_s"], tr["x1_c"], tr["x1_ref_c"]
    ok = (t >= res.scenario.warmup_s) & np.isfinite(x1) & np.isfinite(ref)
    return float(np.max(np.abs(x1[ok] - ref[ok]))) if ok.any() else math.nan


def _read_bag(run: FaultRun, bag: Path) -> None:
    from hrsg_bags.reader import read_bag_mcap
    from hrsg_bringup.orchestrator import DIAG_RESPAWN

    msgs = read_bag_mcap(bag, [names.TOPIC_COMMAND, names.TOPIC_DIAGNOSTICS])
    cmds = msgs.get(names.TOPIC_COMMAND, [])
    run.commands = [float(m.fields["u_kg_s"]) for m in cmds]
    run.command_log = [(m.log_time_ns * 1e-9, int(m.fields["sample_index"]),
                        float(m.fields["u_kg_s"]),
                        str(m.fields["mode"])) for m in cmds]
    run.respawn_diags = sum(1 for m in msgs.get(names.TOPIC_DIAGNOSTICS, [])
                            for st in m.fields.get("status", []) if st.get("name") == DIAG_RESPAWN)


def run_faults(name: str, *, rate: float = 10.0, duration_s: int = 400, domain_id: int,
               hooks: dict[str, Any] | None = None, kills: Sequence[tuple[str, int]] = (),
               respawn: Sequence[str] = (), extra_sets: Sequence[str] = (),
               timeout_s: float = 150.0, echo: bool = False,
               diagnosis: bool = False) -> FaultRun:
    """A realtime run of ``short_test`` with plant TEST HOOKS ``hooks`` ({name: value} under
    ``test_hooks.``) and SIGKILLs ``kills`` ((node, sample) in order; the sample is estimated
    from the wall time since the plant started: t * rate / dt_s), with the valve diagnosis
    node when ``diagnosis`` (``hrsg run --diagnosis``). Records a bag. A kill waits for its
    sample, for the previous victim to be back (its first output after the respawn) and for
    the loop to be restored (a command in the last normal mode before the previous kill,
    :class:`_CommandWatch`): each kill's outage is its own."""
    run = FaultRun(name)
    pids: dict[str, int] = {}
    connected: list[float] = []
    lock = threading.Lock()

    def on_line(line: str) -> None:
        with lock:
            run.lines.append(line)
            if line.startswith("hrsg run: ") and " back: " in line:
                run.stamped.append((time.time(), line))
        m = STARTED.search(line)
        if m:
            pids[m.group(1)] = int(m.group(2))
        if line.startswith(CONNECTED):
            connected.append(time.monotonic())
        if echo:
            print(line, file=sys.stderr, flush=True)

    sets = [f"duration_s={duration_s}", *extra_sets]
    sets += [f"{names.NODE_PLANT}.test_hooks.{k}={v}" for k, v in (hooks or {}).items()]
    if names.NODE_PINN in respawn:  # checkpoint often, so a respawned PINN has one to resume
        sets.append(f"{names.NODE_PINN}.safety.checkpoint_interval_samples=20")
    with tempfile.TemporaryDirectory(prefix="hrsg-faults-") as tmp:
        bag = Path(tmp) / "bag"
        cfg = GraphRunConfig(scenario=SCENARIO, controller="smc", mode=names.REALTIME, rate=rate,
                             overrides=tuple(sets), record_dir=bag, timeout_s=timeout_s,
                             domain_id=domain_id, respawn=tuple(respawn), respawn_delay_s=0.5,
                             max_respawns=3, diagnosis=diagnosis)
        box: dict[str, Any] = {}

        def target() -> None:
            try:
                box["res"] = run_graph(cfg, echo=on_line)
            except Exception as exc:  # reported in the matrix / the test
                box["err"] = f"{type(exc).__name__}: {exc}"

        th = threading.Thread(target=target, name=f"run-{name}")
        th.start()
        dt_s = 1.0
        previous: str | None = None
        watch: _CommandWatch | None = None
        try:
            for node, sample in kills:
                # the next kill waits for the sample, for the previous victim to be back (its
                # first output after the respawn) and for the loop to be restored
                while th.is_alive():
                    if watch is None and connected:
                        watch = _CommandWatch(domain_id)
                    with lock:
                        back_at = next((t for t, line in run.stamped if previous is not None
                                        and line.startswith(f"hrsg run: {previous} back:")),
                                       None)
                    ready = previous is None or not run.kills or (
                        back_at is not None and watch is not None
                        and watch.restored(run.kills[-1]["wall"], back_at))
                    if ready and connected and \
                            (time.monotonic() - connected[0]) * rate / dt_s >= sample:
                        break
                    if watch is not None:
                        watch.spin(0.02)
                    else:
                        time.sleep(0.02)
                previous = node
                if not th.is_alive():
                    break
                pid = pids.get(node)
                if pid is None:
                    continue
                t_kill = time.monotonic()
                wall_kill = time.time()
                try:
                    os.kill(pid, signal.SIGKILL)
                except ProcessLookupError:
                    continue
                run.kills.append({"node": node, "sample": sample, "pid": pid, "t": t_kill,
                                  "wall": wall_kill, "at_sample": round(
                                      (t_kill - connected[0]) * rate / dt_s)})
        finally:
            if watch is not None:
                watch.close()
        th.join()
        run.result = box.get("res")
        run.error = box.get("err", "")
        if run.result is not None and bag.exists():
            _read_bag(run, bag)
    if run.result is not None:
        for kill, rec in zip(run.kills, run.result.respawns):
            # the orchestrator's times count from when it saw the exit; add the detection delay
            d = rec["t_exit"] - kill["t"]
            for key in ("node_output_s", "command_s"):
                kill[key] = rec[key] + d if rec[key] is not None else None
            kill["detect_s"] = d
        for kill in run.kills:
            _outage(run, kill)
    return run


def _outage(run: FaultRun, kill: dict[str, Any]) -> None:
    """From the bag: longest gap between commands from the kill until the respawned node's
    first output (+ 1 s), the commands sent meanwhile and their modes, and the first command
    in the pre-kill mode after the node came back ("loop restored"). The pre-kill mode is the
    last normal one (the inner controller's, not a safe action)."""
    log = sorted(run.command_log)
    t0 = kill["wall"]
    back = kill.get("node_output_s")
    t1 = t0 + (back if back is not None else 30.0)
    before = [c for c in log if c[0] < t0 and not is_safe_action_mode(c[3])]
    mode0 = before[-1][3] if before else ""
    times = [t0] + [c[0] for c in log if t0 <= c[0] <= t1 + 1.0]
    kill["max_command_gap_s"] = (max(b - a for a, b in zip(times, times[1:]))
                                 if len(times) > 1 else None)
    during = [c for c in log if t0 <= c[0] < t1]
    kill["commands_during"] = len(during)
    kill["modes_during"] = sorted({c[3] for c in during})
    restored = next((c for c in log if c[0] >= t1 and c[3] == mode0), None)
    kill["restored_s"] = restored[0] - t0 if restored is not None else None
    kill["mode_before"] = mode0


# --- the matrix -------------------------------------------------------------------------------

HOOK_CASES: tuple[tuple[str, dict[str, Any]], ...] = (
    ("drop 10 % of measurements", {"drop_fraction": 0.1, "seed": 7}),
    ("NaN x1 at 150, 151, 250; +30 C spikes at 160, 200, 260",
     {"nan_x1_samples": "150,151,250", "spike_x1_samples": "160,200,260", "spike_x1_c": 30.0}),
    ("x1 frozen from sample 150", {"freeze_x1_from": 150}),
)
#: Hook cases run again with ``--diagnosis`` (its sensor_fault_x1 verdict reaches the
#: controller's safety layer long before the validator's 120-sample rule).
DIAGNOSIS_CASES: tuple[tuple[str, dict[str, Any]], ...] = (
    ("x1 frozen from sample 150, with --diagnosis", {"freeze_x1_from": 150}),
)


def kill_schedule(duration_s: int) -> list[tuple[str, int]]:
    """PINN, observer, controller killed at 80, 180, 280 of 400 samples (scaled), each not
    before the previous one is back."""
    return [(node, int(duration_s * f)) for node, f in zip(KILL_ORDER, (0.2, 0.45, 0.7))]


def _fmt(x: float | None, unit: str = "", nd: int = 2) -> str:
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "-"
    return f"{x:.{nd}f}{unit}"


def _modes(run: FaultRun) -> str:
    counts: dict[str, int] = {}
    for c in run.command_log:
        counts[c[3]] = counts.get(c[3], 0) + 1
    return ", ".join(f"{m} {n}" for m, n in sorted(counts.items(), key=lambda kv: -kv[1]))


def matrix_rows(base: FaultRun, runs: Sequence[FaultRun], u_max: float) -> list[dict[str, Any]]:
    ex0 = excursion_c(base.result) if base.result else math.nan
    rows = []
    for run in [base, *runs]:
        res = run.result
        excursion = excursion_c(res) if res else math.nan
        common: dict[str, Any] = {
            "run": "completed" if res is not None else f"FAILED: {run.error.splitlines()[0]}",
            "invalid": len(invalid_commands(run.commands, u_max)),
            "received": res.received.get(names.TOPIC_COMMAND, 0) if res else 0,
            "late": res.plant_stats.get("late_ticks", "?") if res else "?",
            "excursion": excursion,
        }
        common["vs_base"] = excursion - ex0
        if run.kills:
            for k in run.kills:
                what = (f"respawned after {k.get('detect_s', 0):.2f} s + 0.5 s delay; meanwhile "
                        f"{k.get('commands_during', 0)} commands "
                        f"({', '.join(k.get('modes_during', [])) or 'none'})")
                rows.append(dict(common, fault=f"SIGKILL {k['node']} at sample ~{k['sample']}",
                                 what=what, recovery=k.get("node_output_s"),
                                 restored=k.get("restored_s"), gap=k.get("max_command_gap_s")))
        else:
            rows.append(dict(common, fault="no fault (baseline)" if run is base else run.name,
                             what=f"command modes: {_modes(run)}", recovery=None, restored=None,
                             gap=None))
    return rows


def format_rows(rows: Sequence[dict[str, Any]], n: int) -> str:
    head = ("| fault | run | what happened | kill -> respawned node's next output | "
            "kill -> first command in the pre-kill mode | longest command gap | invalid commands | "
            f"commands received (of {n}) | late ticks | max abs(x1 - x1_ref) after warm-up, C | "
            "vs baseline, C |\n" + "|---" * 11 + "|\n")
    return head + "".join(
        f"| {r['fault']} | {r['run']} | {r['what']} | {_fmt(r['recovery'], ' s')} | "
        f"{_fmt(r['restored'], ' s')} | {_fmt(r['gap'], ' s')} | {r['invalid']} | "
        f"{r['received']} | {r['late']} | {_fmt(r['excursion'])} | {_fmt(r['vs_base'])} |\n"
        for r in rows)


def build_matrix(rate: float, duration_s: int, domain_id: int, echo: bool = False) -> str:
    u_max = u_max_kg_s()
    base = run_faults("baseline", rate=rate, duration_s=duration_s, domain_id=domain_id, echo=echo)
    runs = [run_faults("kill", rate=rate, duration_s=duration_s, domain_id=domain_id,
                       kills=kill_schedule(duration_s), respawn=KILL_ORDER, echo=echo)]
    for name, hooks in HOOK_CASES:
        runs.append(run_faults(name, rate=rate, duration_s=duration_s, domain_id=domain_id,
                               hooks=hooks, echo=echo))
    for name, hooks in DIAGNOSIS_CASES:
        runs.append(run_faults(name, rate=rate, duration_s=duration_s, domain_id=domain_id,
                               hooks=hooks, echo=echo, diagnosis=True))
    table = format_rows(matrix_rows(base, runs, u_max), duration_s)
    return (table + f"\nThe kill run's bag holds {runs[0].respawn_diags} `hrsg_orchestrator: "
            "respawn` records on /diagnostics.\n")


#: Path and option cases: (name, hrsg run arguments with {tmp} for a scratch dir, extra
#: environment). The scratch dir holds ``afile`` (a file) and ``full/`` (a non-empty dir).
PATH_CASES: tuple[tuple[str, tuple[str, ...], dict[str, str]], ...] = (
    ("--out parent is a file", ("--out", "{tmp}/afile/sub"), {}),
    ("--record parent is a file", ("--record", "{tmp}/afile/bag"), {}),
    ("--record dir not writable (/sys)", ("--record", "/sys/hrsg_bag"), {}),
    ("--out not empty (no --force)", ("--out", "{tmp}/full"), {}),
    ('--out ""', ("--out", ""), {}),
    ("ROS_DOMAIN_ID=abc", (), {"ROS_DOMAIN_ID": "abc"}),
    ("ROS_DOMAIN_ID=300", (), {"ROS_DOMAIN_ID": "300"}),
    ("--timeout 0", ("--timeout", "0"), {}),
    ("--connect-timeout 0", ("--connect-timeout", "0"), {}),
)

PATH_HEADER = """
## Output paths, environment and options (checked before anything starts)

`hrsg run --scenario short_test ...` as a user runs it (`python -m hrsg_bringup.cli`); the same
checks serve `hrsg sim`, `hrsg replay`, `hrsg replay-csv` and `hrsg report`
(`hrsg_core.rundir.check_outputs`, `hrsg_harness.preflight.check_graph_options`). *Started* =
node processes started before the refusal.

"""


def run_path_cases() -> list[dict[str, Any]]:
    """Run every :data:`PATH_CASES` case; one dict per case (exit status, error, time)."""
    import subprocess

    rows: list[dict[str, Any]] = []
    with tempfile.TemporaryDirectory(prefix="hrsg-paths-") as tmp:
        (Path(tmp) / "afile").write_text("x")
        (Path(tmp) / "full").mkdir()
        (Path(tmp) / "full" / "metrics.json").write_text("{}")
        for name, args, env in PATH_CASES:
            argv = [sys.executable, "-m", "hrsg_bringup.cli", "run", "--scenario", SCENARIO,
                    *(a.format(tmp=tmp) for a in args)]
            t0 = time.monotonic()
            r = subprocess.run(argv, env=dict(os.environ, **env), capture_output=True,
                               text=True, timeout=120, cwd=tmp)
            lines = r.stderr.strip().splitlines() or [""]
            errors = [ln for ln in lines if "error:" in ln]
            rows.append({"case": name, "status": r.returncode,
                         "error": (errors[0] if errors else lines[-1]).replace(tmp, "TMP"),
                         "started": len(STARTED.findall(r.stderr)),
                         "wall_s": time.monotonic() - t0})
    return rows


def format_path_rows(rows: Sequence[dict[str, Any]]) -> str:
    head = "| case | exit status | message | started | time to refuse |\n" + "|---" * 5 + "|\n"
    return head + "".join(
        f"| {r['case']} | {r['status']} | `{r['error']}` | {r['started']} | "
        f"{_fmt(r['wall_s'], ' s')} |\n" for r in rows)


HEADER = """# Reliability: respawn, fault injection, the fault matrix

Produced by `python -m hrsg_dev.fault_matrix --out docs/reliability.md` (numbers of the
last run below; tests/ros/test_fault_injection.py checks the same cases with bounds).

## Respawn (`hrsg run --mode realtime [--respawn NODE,...|all | --no-respawn]`)

* Realtime mode only, on by default for every respawnable node (`--no-respawn` turns it
  off, `--respawn` names the nodes, `--respawn-delay S`, `--max-respawns N`);
  `hrsg_observer`, `hrsg_pinn`, `hrsg_controller` may be respawned
  (the plant is the simulated process and the clock, its state cannot be rebuilt; the recorder
  holds the open bag). Validated before anything starts (`hrsg_harness.preflight.check_respawn`,
  exit 2): unknown node, lockstep mode, delay outside [0, 60] s, max outside [1, 100].
* When a listed node's process exits, `hrsg run` prints its last lines and
  `hrsg run: respawning hrsg_pinn (1/3) after exit -9`, starts the same command again after
  `--respawn-delay` (default 1 s; the supervision loop keeps spinning) with
  `HRSG_RESPAWN_COUNT=n` in its environment (0 on the first start) for the node's own
  diagnostics, prints `respawned hrsg_pinn (pid N)`, and publishes a DiagnosticStatus
  `hrsg_orchestrator: respawn` (node, count, exit status, new pid, last command index) on
  /diagnostics, which the recorder stores in the bag. `GraphRunResult.respawns` keeps each
  respawn with its recovery times. One exit more than `--max-respawns` fails the run as before.
* PINN: with `hrsg_pinn` in `--respawn`, `hrsg run` sets the PINN's `safety.checkpoint_path`
  to `<temporary run dir>/pinn_checkpoint.pt` (unless set): the guard checkpoints every
  `safety.checkpoint_interval_samples` good samples (and on a clean shutdown), and the
  respawned PINN resumes from it at construction (`hrsg_pinn.node`, `resume_from`); its
  `phi_hat_prior` stays the fresh estimator's. A SIGKILL loses the samples since the last
  checkpoint (the fault matrix uses an interval of 20 samples). The temporary run dir (not
  `--out`, which is written atomically after the run) is removed at the end.
* Diagnosis (`--diagnosis`): the same with its `checkpoint_path`
  (`<temporary run dir>/diagnosis_checkpoint.pkl`, every `checkpoint_interval_samples`,
  default 60, and at cleanup; `hrsg_diagnosis.checkpoint`): the respawned node resumes its
  history, trend and forecast, skips the samples it had taken and restarts its windows at
  the gap. `hrsg gateway` sets both checkpoints (PINN and diagnosis) in its temporary
  directory when it respawns (its default).
* A respawned observer asks the PINN for `phi_hat_prior` again, then uses the newest fault
  estimate; the controller needs nothing from its past. Nodes pick up the newest latched
  samples (realtime inputs: KEEP_LAST(5), transient local) and never go back in time; the
  plant ignores commands older than the newest it has.

### Fast DDS shared memory: UDP loopback for respawn runs

A SIGKILLed Fast DDS participant leaves its shared-memory segments and port files in
`/dev/shm` (`fastrtps_*`, `sem.fastrtps_*`). Their names carry no pid, so "clean the segments
of dead pids" would mean re-implementing Fast DDS' own segment-lock liveness check (or
shipping `fastdds shm clean`, which the rclpy PyPI wheels do not provide) and racing the live
participants that share the port segments. We chose instead to run every child of a
`--respawn` run (and of `hrsg gateway`, whose respawn is on unless `--no-respawn`) with the UDP
loopback transport only (`FASTDDS_BUILTIN_TRANSPORTS=UDPv4`,
unless the user set it): a killed process leaves nothing behind but sockets, which the kernel
closes, so the restarted node starts from a clean state, and its peers drop the dead
participant's proxies through ordinary DDS liveliness. The orchestrator's own participant
keeps the default transports (it is never restarted). Cost: loopback UDP copies instead of
shared memory; at 10x the loop latency stays far below the 100 ms tick (the table's late
ticks). Runs without `--respawn` are unchanged.

### Lockstep

In lockstep a dying node still fails the run (`error: node hrsg_pinn was killed by signal
SIGKILL ...`, exit 1), and `--respawn` with `--mode lockstep` is refused. A rejoin is out of
scope: the plant waits for the command of sample k, and a respawned observer/PINN/controller
would have to be fed the samples it missed (and the PINN rebuilt to its exact state at k) to
keep the run deterministic and equal to the harness.

## Fault-injection test hooks (plant, `test_hooks.*`, off in config/graph.yaml)

`hrsg_ros.parameters.PLANT_TEST_HOOK_SPECS`, applied by `hrsg_ros.fault_hooks` to
the published /hrsg/measurement only (the plant, /hrsg/truth and /clock are untouched):
`drop_fraction` (seeded by `seed`), `delay_s`, `nan_x1_samples`, `spike_x1_samples` +
`spike_x1_c`, `freeze_x1_from`. Set with `--set hrsg_plant_sim.test_hooks.drop_fraction=0.1`.
Realtime mode (in lockstep a dropped sample stalls the loop).

## Fault matrix

"""


CONCURRENT_HEADER = """
## Two graphs on one ROS_DOMAIN_ID (`--share-domain`)

`python -m hrsg_dev.fault_matrix --concurrent-only`
(`hrsg_dev.concurrent_graphs`, checked by tests/ros/test_concurrent_graphs.py).
A run with the plain names refuses a user-given domain held by another hrsg run or with an
hrsg node live on it (exit 2, nothing started); `--share-domain` runs in its own namespace
(docs/graph.md, Isolation). *Wall time* includes the CLI's start (imports, preflight).

"""


def concurrent_table() -> str:
    """The concurrent-graph case, run now, as markdown."""
    from hrsg_dev.concurrent_graphs import format_case, run_concurrent_case

    with tempfile.TemporaryDirectory(prefix="hrsg-concurrent-") as tmp:
        return CONCURRENT_HEADER + format_case(run_concurrent_case(Path(tmp)))


def main(argv: Sequence[str] | None = None) -> int:
    from hrsg_ros.isolation import claim_domain

    p = argparse.ArgumentParser(prog="python -m hrsg_dev.fault_matrix")
    p.add_argument("--out", type=Path, required=True)
    p.add_argument("--rate", type=float, default=10.0)
    p.add_argument("--duration", type=int, default=400, help="samples per run (>= 300)")
    p.add_argument("--echo", action="store_true", help="print every line of the runs")
    p.add_argument("--paths-only", action="store_true",
                   help="print only the path and option cases (writes nothing)")
    p.add_argument("--concurrent-only", action="store_true",
                   help="print only the concurrent-graph case (writes nothing)")
    a = p.parse_args(argv)
    if a.paths_only:
        print(PATH_HEADER + format_path_rows(run_path_cases()))
        return 0
    if a.concurrent_only:
        print(concurrent_table())
        return 0
    with claim_domain(None) as dom:
        t0 = time.monotonic()
        table = build_matrix(a.rate, a.duration, dom.domain_id, echo=a.echo)
    text = (HEADER + f"Scenario `{SCENARIO}` (phi 0 -> 0.5 at 100 s), controller smc, "
            f"{a.duration} samples of 1 s, realtime at rate {a.rate:g} (one sample per "
            f"{1e3 / a.rate:.0f} ms), respawn delay 0.5 s; u_max {u_max_kg_s():g} kg/s; "
            f"{os.cpu_count()} CPUs; matrix produced in {time.monotonic() - t0:.0f} s. "
            "Times are wall-clock seconds from the SIGKILL (sent by the "
            "matrix; each kill waits until the previous victim is back, i.e. has published "
            "again, and the loop is restored, so no two outages overlap): *next output* = the "
            "respawned node's first message on its output topic (its Python + torch + rclpy "
            "start on 2 shared CPUs, DDS discovery, checkpoint resume); *first command in the "
            "pre-kill mode* = the loop back in normal operation (the pre-kill mode is the last "
            "inner-controller mode before the kill, not a safe action); *longest command "
            "gap* = the "
            "longest time without any valve command meanwhile (the controller's stale-input "
            "safe action keeps commanding while the observer or PINN is away; the plant holds "
            "the last command). Invalid = NaN, < 0 or > u_max among the commands in the "
            "recorded bag. The excursion (true x1, after the 50 s warm-up) is per run, so the "
            "three kill rows share it. The frozen sensor is rejected only after "
            "`validation.frozen_samples` = 120 bit-identical samples (config/safety.yaml); "
            "with `--diagnosis` the diagnosis's sensor_fault_x1 verdict (about 26 samples "
            "after the freeze) puts the controller's safety layer in its safe action "
            "(`measurement-x1-diagnosed`: hold, then the fixed opening).\n\n"
            + table + PATH_HEADER + format_path_rows(run_path_cases()) + concurrent_table())
    a.out.write_text(text + kept_inputs_section(a.out))
    print(text)
    return 0


#: Heading of the hand-maintained section of docs/reliability.md (the table of bad inputs
#: and their tests), which a regeneration keeps as it is.
INPUTS_HEADING = "## Bad inputs of the newer commands"


def kept_inputs_section(path: Path) -> str:
    """The :data:`INPUTS_HEADING` section of the existing ``path`` (to its end), or ''."""
    try:
        old = path.read_text(encoding="utf-8")
    except OSError:
        return ""
    at = old.find(INPUTS_HEADING)
    return "" if at < 0 else "\n" + old[at:]


if __name__ == "__main__":
    raise SystemExit(main())
