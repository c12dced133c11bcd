"""Provenance of imported runs: what produced them, and re-simulation that checks it bit for bit.

A digest proves that bytes did not change since someone computed it; whoever
made the export can compute it over any bytes. What a run key does prove is
the parameters: it is the hash of them (:func:`cascadesweep.sweep.plan.run_key`),
and a run is deterministic given them, so simulating the parameters again
must give the run's group byte for byte. :func:`run_params` finds a run's
parameters (the export's provenance record, checked against the key, or the
sweep file's plan), :func:`choose_sample` picks which runs to re-simulate
(the cheapest of each (variant, L, eta) group, and a fraction of the rest),
and :func:`resimulate_problems` re-simulates one and names what differs.
"""

from __future__ import annotations

import random
import tempfile
from collections.abc import Mapping, Sequence
from typing import Any

from pydantic import ValidationError

from cascadesweep.params import SimulationParams
from cascadesweep.storage.store import RunStore
from cascadesweep.sweep.config import SweepConfig
from cascadesweep.sweep.plan import make_spec, run_key
from cascadesweep.sweep.stored import store_run

__all__ = ["choose_sample", "provenance_record", "resimulate_problems", "run_params"]


def provenance_record(
    key: str, params: SimulationParams | None, marker: Mapping[str, Any]
) -> dict[str, Any]:
    """What an export records about how a run was produced (beside its digests)."""
    computed = dict(marker.get("provenance", {}))
    return {
        "run_key": key,
        "package_version": computed.get("package_version"),
        "schema_version": marker.get("summary", {}).get("schema_version"),
        "results_version": marker.get("summary", {}).get("results_version"),
        "params": None if params is None else params.model_dump(mode="json"),
        "computed_at": marker.get("written_at"),
    }


def run_params(
    key: str,
    record: Any,
    summary: Mapping[str, Any],
    cfg: SweepConfig | None,
) -> tuple[SimulationParams | None, str]:
    """A run's parameters and where they come from (``record``, ``sweep file`` or ``unknown``).

    Raises
    ------
    ValueError
        The provenance record is malformed, or its parameters hash to another key (a
        forged record); the message says which.
    """
    if record is not None:
        if not isinstance(record, dict) or record.get("run_key") != key:
            raise ValueError("its provenance record does not name its run key")
        if record.get("params") is not None:
            try:
                params = SimulationParams.model_validate(record["params"])
            except ValidationError as exc:
                raise ValueError(
                    f"its provenance record's parameters are invalid ({exc.error_count()} "
                    f"problems, first: {exc.errors()[0]['msg']})"
                ) from None
            if run_key(params) != key:
                raise ValueError(
                    f"its provenance record's parameters hash to run key {run_key(params)}, "
                    "not its own"
                )
            return params, "record"
    if cfg is not None:
        try:
            spec = make_spec(
                cfg,
                int(summary["L"]),
                float(summary["eta"]),
                int(summary["seed"]),
                str(summary["variant"]),
            )
        except (KeyError, TypeError, ValueError):
            return None, "unknown"
        if spec.key == key:
            return spec.params, "sweep file"
    return None, "unknown"


def choose_sample(
    summaries: Mapping[str, Mapping[str, Any]], fraction: float | None, seed: int = 0
) -> list[str]:
    """Runs to re-simulate: the cheapest of each (variant, L, eta) group, then a fraction.

    ``fraction`` (0 to 1) adds that share of the other runs, drawn with ``seed``.
    """
    groups: dict[tuple[str, int, float], list[str]] = {}
    for key, s in summaries.items():
        groups.setdefault((str(s["variant"]), int(s["L"]), float(s["eta"])), []).append(key)
    cost = {k: (float(s["particle_updates"]), k) for k, s in summaries.items()}
    chosen = {min(keys, key=cost.__getitem__) for keys in groups.values()}
    if fraction:
        rest = sorted(set(summaries) - chosen)
        n = min(len(rest), round(fraction * len(summaries)) - len(chosen))
        chosen |= set(random.Random(seed).sample(rest, max(n, 0)))
    return sorted(chosen, key=cost.__getitem__)


def resimulate_problems(
    key: str, params: SimulationParams, files: Mapping[str, bytes], marker: Mapping[str, Any]
) -> list[str]:
    """Simulate ``params`` again and compare the run's files with the result, bit for bit."""
    import hashlib

    from cascadesweep.model import simulate

    ds = simulate(params, run_key=key)
    with tempfile.TemporaryDirectory(prefix="cascadesweep-verify-") as tmp:
        fresh = store_run(RunStore(f"{tmp}/check.zarr"), key, ds)["files"]
    differ = sorted(
        rel
        for rel, data in files.items()
        if rel not in fresh or fresh[rel]["sha256"] != hashlib.sha256(data).hexdigest()
    )
    if differ:
        shown = ", ".join(differ[:6]) + (f" and {len(differ) - 6} more" if len(differ) > 6 else "")
        return [
            f"re-simulated from its parameters, it differs in {shown}: not the run its key names"
        ]
    return []


def sample_cost(summaries: Mapping[str, Mapping[str, Any]], keys: Sequence[str]) -> float:
    """Particle updates that re-simulating ``keys`` costs."""
    return sum(float(summaries[k]["particle_updates"]) for k in keys)
