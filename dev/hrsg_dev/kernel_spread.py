"""How far other float kernels move the event bags' replay: the evidence for the cross-machine
tolerance (docs/CONTRACTS.md, "Cross-machine regression").

::

    python -m hrsg_dev.kernel_spread [--variants plain,Sandybridge,nudge:1] [--json]

Each variant replays every event bag in-process (all nodes) in a child process and compares it
with the recording (:func:`hrsg_replay.regression.compare_with_recording`):

* ``plain``: this machine as it is;
* a name such as ``Haswell``, ``Sandybridge``, ``Nehalem``, ``Prescott``: the child runs with
  ``OPENBLAS_CORETYPE`` set to it (numpy's OpenBLAS then uses that CPU's kernels). A study
  switch only: tests and CI never set it;
* ``nudge:N``: the PINN's gradient moved by -1/0/+1 ulp per element in the pattern of seed N
  (the perturbation tests/unit/test_regression_tolerance.py applies).

Prints, per variant and bag, the field nearest to its limit and its share of the tolerance.
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
from collections.abc import Callable, Sequence
from typing import Any

DEFAULT_VARIANTS = ("plain", "Haswell", "Sandybridge", "Nehalem", "Prescott", "nudge:1",
                    "nudge:2", "nudge:3")


def nudged(exact: Callable[..., tuple[float, Any]], seed: int) -> Callable[..., tuple[float, Any]]:
    """``exact`` (the PINN's ``loss_and_grad``) with every gradient element moved by -1, 0 or
    +1 ulp, in a fixed pseudo-random pattern per call seeded by ``seed`` and the call number."""
    import numpy as np

    calls = [0]

    def wrapped(*args: Any, **kw: Any) -> tuple[float, Any]:
        loss, grad = exact(*args, **kw)
        calls[0] += 1
        s = np.random.default_rng(seed * 1_000_003 + calls[0]).integers(-1, 2, size=grad.shape)
        return loss, np.where(s > 0, np.nextafter(grad, np.inf),
                              np.where(s < 0, np.nextafter(grad, -np.inf), grad))

    return wrapped


def _child(variant: str) -> dict[str, Any]:
    """Replay every event bag in this process; per bag the comparison's spread."""
    from hrsg_bringup.tools.make_bags import EVENT_BAGS, bags_dir
    from hrsg_replay.bag_source import BagSource
    from hrsg_replay.inprocess import replay_inprocess
    from hrsg_replay.plan import ReplayConfig
    from hrsg_replay.regression import compare_with_recording

    if variant.startswith("nudge:"):
        import hrsg_pinn.estimator as est

        est.loss_and_grad = nudged(est.loss_and_grad, int(variant.split(":", 1)[1]))
    out: dict[str, Any] = {}
    for name in EVENT_BAGS:
        cmp_ = compare_with_recording(replay_inprocess(BagSource(bags_dir() / name),
                                                       ReplayConfig()))
        fields = {f"{t} {f}": [sp.largest[f], sp.share[f]] for t, sp in cmp_.spread.items()
                  for f in sp.largest}
        out[name] = {"agrees": cmp_.agrees, "largest": cmp_.largest_text(), "fields": fields}
    return out


def run_variant(variant: str) -> dict[str, Any]:
    env = dict(os.environ)
    if variant not in ("plain",) and not variant.startswith("nudge:"):
        env["OPENBLAS_CORETYPE"] = variant
    proc = subprocess.run([sys.executable, "-m", "hrsg_dev.kernel_spread", "--child",
                           variant], env=env, capture_output=True, text=True, check=False)
    if proc.returncode != 0:
        return {"error": proc.stderr.strip().splitlines()[-1:] or ["failed"]}
    result: dict[str, Any] = json.loads(proc.stdout)
    return result


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m hrsg_dev.kernel_spread",
                                 description=__doc__.split("\n\n")[0])
    ap.add_argument("--variants", default=",".join(DEFAULT_VARIANTS))
    ap.add_argument("--json", action="store_true", help="print the whole result as JSON")
    ap.add_argument("--child", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.child:
        print(json.dumps(_child(args.child)))
        return 0
    results = {v: run_variant(v) for v in args.variants.split(",") if v}
    if args.json:
        print(json.dumps(results, indent=1))
    else:
        for v, res in results.items():
            if "error" in res:
                print(f"{v}: ERROR {res['error']}")
                continue
            for bag, r in res.items():
                print(f"{v:12s} {bag:32s} {'agrees' if r['agrees'] else 'DIFFERS'}: "
                      f"{r['largest']}")
    return 0 if all("error" not in r and all(b["agrees"] for b in r.values())
                    for r in results.values()) else 1


if __name__ == "__main__":
    sys.exit(main())
