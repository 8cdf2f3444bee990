"""Duplicate keys are refused with file and line, in the file and in a --set value."""
import json
import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from taichi_shear.cli import main
from taichi_shear.results import load_case
from conftest import interrupt_case

from helpers import RESUME, TINY, assert_same_results, one_line, snapshot, tiny, write  # noqa: F401

pytestmark = pytest.mark.usefixtures("taichi_cpu")


# --- duplicate keys ----------------------------------------------------------------------
@pytest.mark.parametrize("text, line, key", [
    ("name: a\nname: b\ncases: [{H_over_R: 0.5, g: 1, P: 1}]\n", 2, "name"),
    ("name: a\nsampling:\n  bands: 5\n  seed: 2\n  bands: 6\ncases: [{H_over_R: 0.5, g: 1, P: 1}]\n",
     5, "bands"),
    ("name: a\ncases: [{H_over_R: 0.5, g: 1, P: 1, g: 2}]\n", 2, "g"),
])
def test_duplicate_keys_are_refused_with_file_and_line(tmp_path, capsys, text, line, key):
    path = write(tmp_path, text)
    assert main(["validate", str(path)]) == 2
    err = one_line(capsys.readouterr().err)
    assert err.startswith(f"{path}:{line}: duplicate key {key!r}"), err


def test_duplicate_keys_in_a_set_value_are_refused(tmp_path, capsys):
    path = tiny(tmp_path)
    assert main(["validate", str(path), "--set", "sampling={bands: 5, bands: 6}"]) == 2
    assert "duplicate key 'bands'" in one_line(capsys.readouterr().err)


