"""One line, never a traceback (--debug shows it), for failures at run time."""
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


# --- one line, never a traceback (--debug shows it) ---------------------------------------
def test_an_unexpected_failure_is_one_line_and_debug_shows_the_traceback(tmp_path, capsys,
                                                                         monkeypatch):
    import taichi_shear.runs.compute as run_module

    def boom(*a, **k):
        raise RuntimeError("Virtual memory allocation failed\nmore detail")
    monkeypatch.setattr(run_module, "run_case", boom)
    path = tiny(tmp_path)
    assert main(["run", str(path), "--out", str(tmp_path / "a"), "--quiet"]) == 1
    line = one_line(capsys.readouterr().err)
    assert "RuntimeError: Virtual memory allocation failed" in line and "--debug" in line
    assert main(["--debug", "run", str(path), "--out", str(tmp_path / "b"), "--quiet"]) == 1
    assert "Traceback" in capsys.readouterr().err


def test_an_unwritable_run_directory_is_one_line(tmp_path, capsys):
    blocker = tmp_path / "file"
    blocker.write_text("x")
    assert main(["run", str(tiny(tmp_path)), "--out", str(blocker), "--quiet"]) == 2
    assert "is not a directory" in one_line(capsys.readouterr().err)
    assert main(["run", str(tiny(tmp_path)), "--out", str(blocker / "sub"), "--quiet"]) == 2
    assert "cannot create the run directory" in one_line(capsys.readouterr().err)


