"""What the result scripts share: the paper's Table I and the table cell format."""

from __future__ import annotations

EXPONENTS = ("tau_s", "D", "tau_t", "z")

#: Table I of the paper: (eta, rule) -> exponent -> (value, error).
PAPER: dict[tuple[float, str], dict[str, tuple[float, float]]] = {
    (0.2, "c2.5"): {"tau_s": (1.73, .05), "D": (2.01, .02), "tau_t": (4.03, .05), "z": (.39, .05)},
    (0.2, "c2.8"): {"tau_s": (0.99, .05), "D": (2.06, .02), "tau_t": (0.26, .04), "z": (.50, .05)},
    (0.3, "c2.5"): {"tau_s": (1.69, .05), "D": (2.01, .02), "tau_t": (3.49, .05), "z": (.42, .05)},
    (0.3, "c2.8"): {"tau_s": (1.04, .05), "D": (2.03, .02), "tau_t": (0.57, .05), "z": (.52, .05)},
}  # fmt: skip


def pm(row: dict, name: str) -> str:
    """``value ± stat ± sys`` of exponent ``name`` in a table row, ``-`` when missing."""
    v = row.get(name)
    if v is None or v != v:
        return "-"
    err, sys_ = (row.get(name + s, float("nan")) for s in ("_err", "_sys"))
    return f"{v:.2f} ± {err:.2f} ± {sys_:.2f}"


def paper_text(eta: float, rule: str, name: str) -> str:
    """The paper's value as it prints it, e.g. ``0.39(5)``."""
    value, err = PAPER[(eta, rule)][name]
    return f"{value:.2f}({round(err * 100)})"
