"""machine.available_memory's readings on the machines it meets, each given as the files it
reads (a kernel without /proc/meminfo, cgroup v2 without a limit, cgroup v1, a container over its
limit, nothing readable): the bytes it returns, or None."""
import io

import pytest

import taichi_shear.machine as mem

V2 = ("/sys/fs/cgroup/memory.max", "/sys/fs/cgroup/memory.current")
V1 = ("/sys/fs/cgroup/memory/memory.limit_in_bytes", "/sys/fs/cgroup/memory/memory.usage_in_bytes")


@pytest.fixture
def machine(monkeypatch):
    """Give available_memory these files (path -> text) and this sysconf (name -> int, or an
    exception to raise)."""
    def set_up(files, sysconf=None):
        def fake_open(path, *args, **kw):
            if path in files:
                return io.StringIO(files[path])
            raise FileNotFoundError(2, "No such file or directory", path)

        def fake_sysconf(name):
            value = (sysconf or {}).get(name, ValueError(name))
            if isinstance(value, Exception):
                raise value
            return value

        monkeypatch.setattr(mem, "open", fake_open, raising=False)
        monkeypatch.setattr(mem.os, "sysconf", fake_sysconf)
        return mem.available_memory()
    return set_up


def test_mem_available_alone(machine):
    assert machine({"/proc/meminfo": "MemTotal: 100 kB\nMemAvailable: 50 kB\n"}) == 50 * 1024


def test_without_proc_meminfo_the_free_pages_count(machine):
    pages = {"SC_AVPHYS_PAGES": 1000, "SC_PAGE_SIZE": 4096}
    assert machine({}, pages) == 4096 * 1000


def test_cgroup_v2_without_a_limit_is_no_limit_and_v1_lowers_it(machine):
    files = {"/proc/meminfo": "MemAvailable: 8000 kB\n", V2[0]: "max\n", V2[1]: "123\n"}
    assert machine(files) == 8000 * 1024
    files.update({V1[0]: "1000000\n", V1[1]: "400000\n"})
    assert machine(files) == 600000


def test_a_container_over_its_limit_has_nothing_left(machine):
    files = {"/proc/meminfo": "MemAvailable: 8000 kB\n", V2[0]: "3000\n", V2[1]: "5000\n"}
    assert machine(files) == 0


def test_unreadable_numbers_are_skipped(machine):
    files = {"/proc/meminfo": "MemAvailable: lots kB\n", V2[0]: "3000\n", V2[1]: "?\n"}
    assert machine(files, {"SC_AVPHYS_PAGES": 10, "SC_PAGE_SIZE": 100}) == 1000


def test_nothing_readable_is_none(machine):
    assert machine({}) is None
