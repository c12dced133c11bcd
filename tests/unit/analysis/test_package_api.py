"""The package's public names (``from cascadesweep.analysis import ...``), imported on first use."""

from __future__ import annotations

import importlib

import pytest
from process_helpers import run_python

import cascadesweep.analysis as analysis


def test_every_public_name_is_its_modules_object():
    assert sorted(analysis._LAZY) == sorted(analysis.__all__)
    for name, module in analysis._LAZY.items():
        assert getattr(analysis, name) is getattr(importlib.import_module(module), name), name
    assert set(analysis.__all__) <= set(dir(analysis))


def test_an_unknown_name_is_an_attribute_error():
    with pytest.raises(AttributeError, match="no attribute 'fit_everything'"):
        analysis.fit_everything  # noqa: B018


@pytest.mark.integration  # a fresh interpreter (the thing tested): not the default tier
def test_a_dask_worker_reading_summaries_imports_no_fit():
    # what a sweep's worker imports to simulate and summarise a run: no SciPy interpolation, no
    # collapse or moment fits (each cost every worker process of every sweep ~0.4 CPU-s)
    code = (
        "import sys, cascadesweep.sweep.runner, cascadesweep.summary\n"
        "bad = [m for m in ('scipy.interpolate', 'cascadesweep.analysis.collapse',\n"
        "       'cascadesweep.analysis.moments', 'matplotlib', 'mlflow') if m in sys.modules]\n"
        "assert not bad, bad\n"
    )
    run_python(code)
