"""The run summary's keys have one source, RunSummary: the sweep's CSV columns, the docs'
key table and the mapping view follow it; the DEM model is frozen once built."""

import re

import numpy as np
import pytest

from helpers import ROOT
from helpers.dem import engine
from vibrobowl import sweep
from vibrobowl.summary import RunSummary


def _summary(**over):
    values = {k: 0 for k in RunSummary.keys() if k != "output"}
    values.update(over)
    return RunSummary(**values)


def test_the_docs_key_table_is_the_summarys():
    text = (ROOT / "docs" / "run.md").read_text()
    table = re.search(r"<!-- summary-keys:begin -->\n(.*?)\n<!-- summary-keys:end -->", text, re.S)
    assert table is not None, "docs/run.md has no summary-keys table"
    assert table.group(1) == RunSummary.markdown_table()


def test_the_sweep_table_has_the_summarys_keys_in_order():
    assert sweep.SUMMARY_KEYS == RunSummary.keys()
    assert RunSummary.keys()[:2] == ("circulation_rate_rad_s", "circulation_speed_mm_s")
    assert RunSummary.keys()[-1] == "output"


def test_summary_as_mapping_and_json():
    s = _summary(circulation_rate_rad_s=-0.4, part_circulation_rate_rad_s=None)
    assert s["circulation_rate_rad_s"] == -0.4
    assert list(s.to_dict()) == list(RunSummary.keys())
    assert s.with_output("a.h5")["output"] == "a.h5" and s["output"] is None
    with pytest.raises(KeyError):
        s["no_such_key"]


def test_a_built_model_is_frozen():
    eng = engine(np.zeros((1, 3)))
    with pytest.raises(AttributeError, match="frozen"):
        eng.model.n = 2
    assert eng.model.n == 1
