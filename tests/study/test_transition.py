"""The transition finder (transition.py): where it looks, how long it samples, what it reports.

Most tests drive the finder with a synthetic runner (a known open fraction per row, binomial
counts from a generator seeded by the row case's own seed), so they need no Taichi and know the
truth; one test runs the deterministic lattice model against the continuum threshold.
"""
import json
import math
import re

import numpy as np
import pytest

from taichi_shear import Case, open_threshold
from taichi_shear.cli import main
from taichi_shear.study.transition import (FinderSettings, RowCache, clopper_pearson,
                                     find_transition, find_transitions, row_case)

BASE = Case(H_over_R=0.5, lam=1.0, R_over_d=100, replicas=8, bands=500, burn_in=200)
ROW_C, WIDTH, ALPHA = 50, 5.0, 3.0          # the synthetic curve: plateau up to row 50


def p_true(row):
    return 1.0 if row <= ROW_C else math.exp(-((row - ROW_C) / WIDTH) ** ALPHA)


class Runner:
    """Counts from p_true, reproducible from the case's seed; records every call."""

    def __init__(self, p=p_true, fail_after=None):
        self.p, self.calls, self.fail_after = p, [], fail_after

    def __call__(self, case):
        if self.fail_after is not None and len(self.calls) >= self.fail_after:
            raise KeyboardInterrupt
        row = round(case.H_over_R * case.R_over_d)
        rng = np.random.default_rng(case.seed)
        k = rng.binomial(case.bands, self.p(row), size=case.replicas)
        self.calls.append((row, case.bands, case.seed))
        return {"k": k.tolist(), "n": [case.bands] * case.replicas, "nodes_settled": 7,
                "seconds": 0.0}


def test_clopper_pearson_bounds():
    lo, hi = clopper_pearson(0, 3689)
    assert lo == 0.0 and hi == pytest.approx(1e-3, rel=0.01)      # the "rule of three"
    lo, hi = clopper_pearson(50, 100)
    assert lo < 0.5 < hi and hi - lo == pytest.approx(0.2, abs=0.01)


def test_finder_brackets_fills_and_samples_the_tail():
    runner = Runner()
    t = find_transition(BASE, 1.0, runner=runner, start_row=30)
    rows = {r["row"]: r for r in t["rows"]}
    s = FinderSettings()
    frac = {n: r["fraction_open"] for n, r in rows.items()}
    # every row from the last plateau row to the first tail row is measured, one row apart
    plateau = [n for n in rows if frac[n] >= s.plateau]
    tail = [n for n in rows if clopper_pearson(rows[n]["n_open"], rows[n]["n_bands"])[1] < s.floor
            or frac[n] < s.floor]
    edge, first_tail = max(plateau), min(n for n in tail if n > max(plateau))
    assert all(n in rows for n in range(edge, first_tail + 1))
    # and the plateau below was not sampled row by row (bisection skipped it)
    assert len([n for n in rows if n < edge]) <= 6
    # the tail rule: each row has >= 20 open bands, or a bound below 1e-3, or is not a tail
    for r in t["rows"]:
        k, n = r["n_open"], r["n_bands"]
        assert (k >= s.min_open_bands or clopper_pearson(k, n)[1] < s.floor
                or k / n > 0.5 or n >= s.max_bands), r
    # rows with small fractions needed more than one pass, high ones did not
    assert any(r["passes"] > 1 for r in t["rows"])
    assert all(r["passes"] == 1 for r in t["rows"] if r["fraction_open"] > 0.05)
    # H* is where p_true = 1/2, inside the reported interval, within a fraction of a row
    h_true = (ROW_C + WIDTH * math.log(2) ** (1 / ALPHA)) / 100
    lo, hi = t["H_star"]["interval"]
    assert lo <= h_true <= hi and abs(t["H_star"]["value"] - h_true) < 0.3 / 100
    # the decay range brackets the 0.99 and 1e-3 heights
    h99 = (ROW_C + WIDTH * (-math.log(0.99)) ** (1 / ALPHA)) / 100
    h3 = (ROW_C + WIDTH * (-math.log(1e-3)) ** (1 / ALPHA)) / 100
    assert abs(t["decay"]["H_plateau"]["value"] - h99) < 1.0 / 100
    assert abs(t["decay"]["H_floor"]["value"] - h3) < 1.0 / 100
    # cheaper than the uniform one-row grid over the same rows
    assert t["cost"]["bands_computed"] < t["uniform_grid"]["bands_computed"]
    assert t["cost"]["cases"] == len(runner.calls)


def test_finder_is_reproducible_and_seeds_differ_per_row_and_pass():
    a, b = Runner(), Runner()
    ta = find_transition(BASE, 1.0, runner=a, start_row=45)
    tb = find_transition(BASE, 1.0, runner=b, start_row=45)
    assert ta == tb
    seeds = [s for _, _, s in a.calls]
    assert len(set(seeds)) == len(seeds)
    # another scenario seed, other counts
    tc = find_transition(BASE.with_(seed=2), 1.0, runner=Runner(), start_row=45)
    assert [r["n_open"] for r in tc["rows"]] != [r["n_open"] for r in ta["rows"]]


def test_a_killed_finder_resumes_from_its_cache(tmp_path):
    whole = find_transition(BASE, 1.0, runner=Runner(), start_row=45)
    cache = RowCache(tmp_path / "rows")
    first = Runner(fail_after=5)
    with pytest.raises(KeyboardInterrupt):
        find_transition(BASE, 1.0, runner=first, start_row=45, cache=cache)
    second = Runner()
    resumed = find_transition(BASE, 1.0, runner=second, start_row=45, cache=cache)
    assert resumed == whole
    # the five cases done before the kill were not computed again
    assert len(second.calls) == whole["cost"]["cases"] - 5
    # a changed setting is another case: nothing of the cache is reused for it
    third = Runner()
    other = find_transition(BASE.with_(width=0.2), 1.0, runner=third, start_row=45, cache=cache)
    assert len(third.calls) == other["cost"]["cases"]


def test_a_step_is_found_between_two_rows_without_sampling():
    step = Runner(p=lambda row: 1.0 if row < 40 else 0.0)
    base = BASE.with_(distribution="constant", replicas=2, bands=1, burn_in=0)
    t = find_transition(base, 1.0, runner=step, start_row=20)
    assert t["H_star"]["how"] == "between_rows"
    assert t["H_star"]["interval"] == [pytest.approx(0.39), pytest.approx(0.40)]
    assert all(r["passes"] == 1 for r in t["rows"])


def test_finder_settings_are_checked():
    with pytest.raises(ValueError, match="transitions.floor"):
        FinderSettings(floor=0.7)
    with pytest.raises(ValueError, match="transitions.min_open_bands"):
        FinderSettings(min_open_bands=0)


def test_row_case_models_only_the_counts():
    c = row_case(BASE, math.inf, 73, pass_=2, bands=900)
    assert c.H_over_R == pytest.approx(0.73) and math.isinf(c.lam)
    assert c.accumulate == () and c.bands == 900 and c.seed != BASE.seed


@pytest.mark.usefixtures("taichi_cpu")
def test_finder_locates_the_deterministic_threshold_within_one_row():
    """The fluctuation-free lattice band changes kind at the continuum threshold
    open_threshold(lam), to within one row (the lattice's resolution)."""
    Rd = 30
    for lam in (0.01, math.inf):
        base = Case(H_over_R=0.5, lam=lam, R_over_d=Rd, distribution="constant", replicas=2,
                    bands=1, burn_in=0)
        t = find_transition(base, lam)
        assert abs(t["H_star"]["value"] - open_threshold(lam)) <= 1.0 / Rd, (lam, t["H_star"])
        assert t["cost"]["cases"] <= 4      # it starts at the continuum guess


def test_threshold_command_refuses_bad_input(capsys, tmp_path):
    assert main(["threshold", "--lam", "-1"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--lam" in err[0]
    assert main(["threshold", "--lam", "1", "--set", "transitions.floor=0.8",
                 "--out", str(tmp_path / "x")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "transitions.floor" in err[0]
    assert not (tmp_path / "x").exists()


@pytest.mark.usefixtures("taichi_cpu")
def test_threshold_command_writes_and_never_overwrites(capsys, tmp_path):
    out = tmp_path / "thr"
    args = ["threshold", "--lam", "inf", "--set", "lattice.R_over_d=12",
            "--set", "sampling.bands=60", "--set", "sampling.replicas=4",
            "--set", "sampling.burn_in=20", "--set", "transitions.max_bands=2000",
            "--out", str(out), "--quiet", "--json"]
    assert main(args) == 0
    printed = json.loads(capsys.readouterr().out)
    on_disk = json.loads((out / "transitions.json").read_text())
    assert printed == on_disk and on_disk["lams"][0]["lam"] == "inf"
    assert on_disk["lams"][0]["H_star"] is not None
    # the same command again replays its cached rows: the same result
    assert main(args) == 0
    assert json.loads(capsys.readouterr().out) == on_disk
    # other settings into the same folder: refused, the file untouched
    assert main(args[:-4] + ["--set", "sampling.seed=9"] + args[-4:]) == 2
    assert "other settings" in capsys.readouterr().err
    assert json.loads((out / "transitions.json").read_text()) == on_disk


def test_find_transitions_totals():
    out = find_transitions(BASE, [1.0, 3.0], runner=Runner(), start_row=45)
    assert out["cost"]["cases"] == sum(t["cost"]["cases"] for t in out["lams"])
    assert [t["lam"] for t in out["lams"]] == [1.0, 3.0]
    json.dumps(out, allow_nan=False)


LAWS_TINY = """\
name: tiny_laws
lattice: {R_over_d: 12}
sampling: {replicas: 2, bands: 40, burn_in: 10, seed: 3}
grid: {H_over_R: [0.25, 0.5], lam: [inf]}
transitions: {max_bands: 400}
renders: []
"""


def _curve(summary):
    return [(t["lam"], t["H_star"], [(r["row"], r["n_open"], r["n_bands"]) for r in t["rows"]])
            for t in summary["transitions"]["lams"]]


@pytest.mark.usefixtures("taichi_cpu")
def test_a_run_refines_its_transitions_and_resumes_after_a_kill(tmp_path, monkeypatch, capsys):
    import taichi_shear.runs.compute as run_module

    path = tmp_path / "tiny.yaml"
    path.write_text(LAWS_TINY)
    assert main(["run", str(path), "--out", str(tmp_path / "a"), "--quiet"]) == 0
    whole = json.loads((tmp_path / "a" / "summary.json").read_text())
    assert len(whole["cases"]) == 2 and whole["transitions"]["lams"][0]["lam"] == "inf"
    # killed during the transitions: exit 130, the finished row cases are kept ...
    real, calls = run_module.row_counts, []

    def dying(case, threads):
        calls.append(case)
        if len(calls) == 3:
            raise KeyboardInterrupt
        return real(case, threads)

    monkeypatch.setattr(run_module, "row_counts", dying)
    assert main(["run", str(path), "--out", str(tmp_path / "b"), "--quiet"]) == 130
    assert len(list((tmp_path / "b" / ".partial" / "transitions").glob("*.json"))) == 2
    # ... and the rerun computes only the rest, and gets the same curve
    monkeypatch.undo()
    again = []
    monkeypatch.setattr(run_module, "row_counts",
                        lambda case, threads: again.append(case) or real(case, threads))
    assert main(["run", str(path), "--out", str(tmp_path / "b"), "--quiet"]) == 0
    resumed = json.loads((tmp_path / "b" / "summary.json").read_text())
    assert _curve(resumed) == _curve(whole)
    assert len(again) == whole["transitions"]["cost"]["cases"] - 2
    assert not (tmp_path / "b" / ".partial").exists()


def test_threshold_command_interrupted_says_how_to_resume(tmp_path, capsys, monkeypatch):
    import taichi_shear.runs.compute as compute

    def killed(case, **kw):
        raise KeyboardInterrupt

    monkeypatch.setattr(compute, "run_case", killed)      # the command's row cases run here
    out = tmp_path / "thr"
    assert main(["threshold", "--lam", "inf", "--set", "lattice.R_over_d=12", "--out", str(out),
                 "--quiet"]) == 130
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "run the same command again to resume" in err[0]
    assert not (out / "transitions.json").exists()


def test_finder_defaults_are_the_schemas_and_bad_settings_are_named():
    """One set of defaults: the finder's are the scenario's transitions section's."""
    import dataclasses
    import hashlib
    import json as _json

    from taichi_shear.model.case import Case as _Case
    from taichi_shear.runs.schema import SCHEMA
    from taichi_shear.study.transition import FinderSettings, row_key

    keys = SCHEMA["transitions"]["keys"]
    for f in dataclasses.fields(FinderSettings):
        if f.name in keys:
            assert f.default == keys[f.name]["default"], f.name
    for key, bad, allowed in (("plateau", 0.5, "in (0.5, 1)"), ("floor", 0.5, "in (0, 0.5)"),
                              ("min_open_bands", 0, "an integer >= 1"),
                              ("max_bands", 2.5, "an integer >= 1"),
                              ("confidence", 1.0, "in (0, 1)")):
        with pytest.raises(ValueError, match=rf"^transitions\.{key} must be {re.escape(allowed)} "
                                             rf"\(got {re.escape(repr(bad))}\)$"):
            FinderSettings(**{key: bad})
    # a row's cache key is the digest of its case's JSON with sorted keys (caches on disk
    # outlive the process that wrote them, so the key may not depend on dict order)
    case = _Case(H_over_R=0.5, lam=1.0, R_over_d=20, replicas=2, bands=10, burn_in=1)
    want = hashlib.sha256(_json.dumps(case.to_json(), sort_keys=True).encode()).hexdigest()[:24]
    assert row_key(case) == want


def _hi_steps(r0, top):
    """The rows the bracket visits going up from r0: r0, r0 + 1, r0 + 3, r0 + 7, ..."""
    out, hi, step = [r0], r0, 1
    while hi < top:
        hi, step = min(top, hi + step), 2 * step
        out.append(hi)
    return out


def test_the_bracket_stops_at_the_first_tail_row_it_meets():
    """Going up, the bracket doubles its step from the start row and stops at the first tail
    row; nothing above it is looked at (the rows up to H/R = 10 are all tail)."""
    s = FinderSettings()
    for start, p in ((30, p_true), (20, lambda row: 1.0 if row < 40 else 0.0)):
        t = find_transition(BASE, 1.0, runner=Runner(p=p), start_row=start)
        rows = {r["row"]: r for r in t["rows"]}
        tail = {n for n, r in rows.items() if r["fraction_open"] < s.floor}
        first = next(h for h in _hi_steps(start, 10 * BASE.R_over_d) if h in tail)
        assert max(rows) == first, (start, sorted(rows))
        # every row between the first tail row and the last plateau row, and no row between
        # two tail rows without a plateau/decay row between them
        assert all(n in tail for n in rows if n > min(tail))


def test_a_tail_row_with_open_bands_gets_the_bands_its_fraction_asks_for_in_one_pass():
    """The sizing rule of a tail row's next pass: at the fraction seen, the fewest bands that
    give min_open_bands open, or bound the fraction below floor, plus a 10 % margin (at most
    60 % over: the search steps by 25 %, and the count expected at the fraction seen is
    rounded), and never less than one pass of the base case's bands."""
    from scipy import stats

    s = FinderSettings()

    def fewest(p):
        m = np.arange(1, int(s.min_open_bands / p) + 2)
        kk = np.round(p * m)
        upper = np.where(kk >= m, 1.0, stats.beta.ppf(0.5 + s.confidence / 2, kk + 1,
                                                      np.maximum(m - kk, 1)))
        return int(m[(p * m >= s.min_open_bands) | (upper < s.floor)][0])

    for base, first_open in ((BASE.with_(bands=100), 1), (BASE.with_(bands=100), 2),
                             (BASE.with_(bands=100), 6), (BASE, 1), (BASE, 2)):
        seen = {}

        def scripted(case):
            # row 40 and below all open; above, `first_open` open bands in the first pass
            # and none after
            row = round(case.H_over_R * case.R_over_d)
            seen.setdefault(row, []).append(case.replicas * case.bands)
            n = len(seen[row])
            if row <= 40:
                k = [case.bands] * case.replicas
            else:
                k = [first_open if (n == 1 and i == 0) else 0 for i in range(case.replicas)]
            return {"k": k, "n": [case.bands] * case.replicas, "nodes_settled": 0,
                    "seconds": 0.0}

        t = find_transition(base, 1.0, runner=scripted, start_row=40)
        r41 = {r["row"]: r for r in t["rows"]}[41]
        first = base.replicas * base.bands
        assert r41["passes"] >= 2 and r41["n_open"] == first_open, r41
        assert seen[41][0] == first and r41["n_bands"] == sum(seen[41])
        two = seen[41][0] + seen[41][1]            # the bands after the second pass
        want = fewest(first_open / first)
        assert 1.1 * want <= two <= max(1.6 * want, 2 * first) + base.replicas, (
            first_open, first, two, want)


def test_a_tail_row_without_an_open_band_is_bounded_in_one_more_pass():
    """None open of n: the next pass brings the row to the count that bounds 0 of N below
    floor (N > ln(alpha/2) / ln(1 - floor), the "rule of three"), plus the 10 % margin, in one
    pass, whatever the confidence (and never less than one pass of the base case's bands)."""
    step = lambda row: 1.0 if row < 40 else 0.0                          # noqa: E731
    small = BASE.with_(replicas=4, bands=60, burn_in=20)
    for base, s in ((small, FinderSettings()), (small, FinderSettings(confidence=0.99)),
                    (BASE, FinderSettings(confidence=0.99))):
        t = find_transition(base, 1.0, s, runner=Runner(p=step), start_row=38)
        N = math.log((1 - s.confidence) / 2) / math.log1p(-s.floor)
        first = base.replicas * base.bands
        closed = [r for r in t["rows"] if r["n_open"] == 0]
        assert closed
        for r in closed:
            assert r["passes"] == 2, r
            assert clopper_pearson(0, r["n_bands"], s.confidence)[1] < s.floor
            assert r["n_bands"] <= max(1.1 * N, 2 * first) + base.replicas, (r, N)


def test_a_step_sampled_with_few_bands_has_an_honest_interval():
    """A stochastic model whose rows jump from all open to none open: H* is between the two
    rows, but with 4 bands a row an all-open row cannot exclude a fraction below 1/2 (its
    binomial lower bound is 0.025 ** (1/4) = 0.40), so the interval reaches down to the lowest
    row measured; above, the tail rows are bounded, so it ends at the first closed row."""
    step = Runner(p=lambda row: 1.0 if row < 40 else 0.0)
    base = BASE.with_(replicas=2, bands=2, burn_in=0)
    t = find_transition(base, 1.0, runner=step, start_row=20)
    assert t["H_star"]["how"] == "between_rows"
    assert t["H_star"]["value"] == pytest.approx(0.395)
    assert t["rows"][0]["binomial_interval"][0] == pytest.approx(0.025 ** 0.25)
    assert t["H_star"]["interval"] == [pytest.approx(t["rows"][0]["H_over_R"]),
                                       pytest.approx(0.40)]
    assert t["rows"][0]["H_over_R"] < 0.39


def test_the_report_names_its_levels_and_its_settings_are_what_the_rows_depend_on():
    """The decay section says which levels its two heights are of; the settings of a set of
    transitions hold the base case without what each row case replaces (H, lam, g, P,
    accumulate, target_stderr, table), so two bases that differ only there give the same
    settings (and the same rows)."""
    s = FinderSettings(plateau=0.98, floor=2e-3)
    t = find_transition(BASE, 1.0, s, runner=Runner(), start_row=45)
    assert t["decay"]["plateau"] == 0.98 and t["decay"]["floor"] == 2e-3
    assert set(t["decay"]) == {"H_plateau", "H_floor", "plateau", "floor"}
    a = find_transitions(BASE, [1.0], s, runner=Runner(), start_row=45)
    other = BASE.with_(H_over_R=0.7, lam=3.0, target_stderr={"W_H": 0.01})
    b = find_transitions(other, [1.0], s, runner=Runner(), start_row=45)
    assert a == b
    kept = set(a["settings"]["base_case"])
    assert kept == set(BASE.to_json()) - {"H_over_R", "g", "P", "lam", "accumulate",
                                          "target_stderr", "table"}
    assert a["settings"]["base_case"]["R_over_d"] == 100 and a["settings"]["floor"] == 2e-3


def test_the_row_cache_on_disk(tmp_path):
    """What the row cache keeps: one file per row case, named by its key, holding the case and
    its counts; a row kept from elsewhere (put_key, a worker's) is the same file as one kept
    here; unreadable files are computed again (get: None) and left out of `all`."""
    from taichi_shear.study.transition import MemoryRowCache, row_key

    counts = {"k": [3, 4], "n": [10, 10], "nodes_settled": 5, "seconds": 0.5}
    case = row_case(BASE, 1.0, 47)
    other = row_case(BASE, 1.0, 48)
    there_dir = tmp_path / "run" / ".partial" / "rows"      # its parents made as needed
    here, there = RowCache(tmp_path / "here"), RowCache(there_dir)
    assert here.get(case) is None and here.all() == {}          # no folder yet
    here.put(case, counts)
    there.put_key(row_key(case), case.to_json(), counts)
    (name,) = [p.name for p in (tmp_path / "here").iterdir()]
    assert name == f"{row_key(case)}.json"
    assert (there_dir / name).read_text() == (tmp_path / "here" / name).read_text()
    assert json.loads((tmp_path / "here" / name).read_text()) == {"case": case.to_json(),
                                                                "counts": counts}
    assert here.get(case) == counts and there.get(case) == counts and here.get(other) is None
    assert there.all() == {row_key(case): counts}
    # a damaged file, or one without counts: computed again, and not replayed on a worker
    there.put(other, counts)
    (there_dir / f"{row_key(other)}.json").write_text("{not json")
    (there_dir / "0123.json").write_text('{"case": {}}')
    assert there.get(other) is None and there.all() == {row_key(case): counts}
    # a worker's cache replays what it was given and collects what it computes
    mem = MemoryRowCache(there.all())
    assert mem.get(case) == counts and mem.get(other) is None
    mem.put(other, counts)
    assert mem.new == {row_key(other): (other.to_json(), counts)}


def test_row_counts_pool_replicas_and_their_jackknife_error():
    """A row's fraction pools every replica of every pass; its stderr is the replica
    jackknife: sqrt((B - 1) / B * sum (f_-i - mean f_-)^2) over the leave-one-out fractions."""
    from taichi_shear.study.transition import RowCounts

    rc = RowCounts(row=3, H_over_R=0.03, k=[1, 2, 6], n=[10, 10, 20])
    assert rc.n_open == 9 and rc.n_bands == 40 and rc.fraction == 9 / 40
    loo = np.array([8 / 30, 7 / 30, 3 / 20])
    assert rc.stderr() == pytest.approx(math.sqrt(2 / 3 * np.sum((loo - loo.mean()) ** 2)),
                                        rel=1e-12)
    assert RowCounts(row=3, H_over_R=0.03, k=[1], n=[10]).stderr() is None
