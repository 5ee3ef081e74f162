"""The bad inputs of ``benchmarks/fault_injection.py``, as tests: each one gets a clear error and nothing is
trained or stored from it (the script itself writes the same table, with the messages, to its results)."""

import tempfile
from pathlib import Path

import pytest
from conftest import load_benchmark_script

fault_injection = load_benchmark_script("fault_injection")
with tempfile.TemporaryDirectory() as _folder:
    NAMES = [name for name, _ in fault_injection.bad_input_cases(Path(_folder))]

#: What the attempts record, and the value each must have: nothing trained, stored or written.
NOTHING_DONE = {
    "rows_added": 0,
    "rows_stored": 0,
    "bad_rows_stored": 0,
    "file_written": False,
    "weights_unchanged": True,
    "optimizer_unchanged": True,
    "trained_on_bad_rows": False,
}


@pytest.mark.parametrize("index", range(len(NAMES)), ids=NAMES)
def test_a_bad_input_gets_a_clear_error_and_changes_nothing(index, tmp_path):
    name, attempt = fault_injection.bad_input_cases(tmp_path)[index]
    record: dict = {}
    with pytest.raises(Exception) as raised:
        attempt(record)
    message = str(raised.value)
    assert len(message) > 40, f"{name}: {type(raised.value).__name__}({message!r}) does not say what to fix"
    # A run that met a bad step keeps the good rows before it; none of the bad ones.
    checked = [k for k in NOTHING_DONE if k in record and not (k == "rows_stored" and "bad_rows_stored" in record)]
    assert {k: record[k] for k in checked} == {k: NOTHING_DONE[k] for k in checked}
    if "updates_before" in record:  # a failed update leaves the update count where it was
        assert record["n_updates"] == record["updates_before"]
    elif "n_updates" in record and "rows_stored" not in record:  # pretrain() refused before any update
        assert record["n_updates"] == 0
