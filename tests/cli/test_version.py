"""`taichi-shear --version` prints the installed distribution's version and exits 0."""
from importlib.metadata import version

import pytest

from taichi_shear.cli import main


def test_version_is_the_installed_distributions(capsys):
    with pytest.raises(SystemExit) as done:
        main(["--version"])
    assert done.value.code == 0
    assert capsys.readouterr().out.strip() == f"taichi-shear {version('taichi_shear')}"


def test_the_package_and_the_distribution_agree_on_the_version():
    import taichi_shear

    assert taichi_shear.__version__ == version("taichi_shear")
