"""The fixed-rate loop (pure: a fake clock, no pygame) and the manifest."""

import json

import pytest

from collector.pacing import PacingConfig, run_fixed_rate
from collector.dataset.manifest import Manifest, ManifestError, RouteEntry, check_compatible
from collector.dataset.routefile import SCHEMA_VERSION


class FakeClock:
    def __init__(self):
        self.t = 0.0
        self.sleeps = []

    def __call__(self):
        return self.t

    def sleep(self, s):
        assert s > 0
        self.sleeps.append(s)
        self.t += s


def test_paced_loop_sleeps_to_each_deadline():
    clk = FakeClock()

    def tick(k):
        clk.t += 0.01  # 10 ms of work in a 33 ms period
        return k < 29

    st = run_fixed_rate(tick, PacingConfig(30.0, True), clock=clk, sleep=clk.sleep)
    assert st.ticks == 30 and st.overruns == 0
    assert clk.t == pytest.approx(29 / 30 + 0.01)  # last tick does not sleep
    assert all(s == pytest.approx(1 / 30 - 0.01) for s in clk.sleeps)


def test_late_ticks_are_counted_and_never_skipped():
    clk = FakeClock()
    work = {5: 0.1}  # tick 5 takes 100 ms: 3 periods

    def tick(k):
        clk.t += work.get(k, 0.001)
        return k < 19

    st = run_fixed_rate(tick, PacingConfig(30.0, True), clock=clk, sleep=clk.sleep)
    assert st.ticks == 20  # every tick ran
    assert st.overruns >= 1 and st.max_lag_s == pytest.approx(0.1 + 5 / 30 - 6 / 30 + 0.005,
                                                              abs=0.01)
    # it caught up: the loop ends on schedule again
    assert clk.t == pytest.approx(19 / 30 + 0.001, abs=1e-6)


def test_unpaced_loop_never_sleeps():
    clk = FakeClock()
    st = run_fixed_rate(lambda k: k < 99, PacingConfig(30.0, False), clock=clk, sleep=clk.sleep)
    assert st.ticks == 100 and clk.sleeps == [] and st.overruns == 0


def test_loop_reports_even_when_the_tick_raises():
    clk = FakeClock()

    def tick(k):
        if k == 3:
            raise RuntimeError("boom")
        return True

    with pytest.raises(RuntimeError):
        run_fixed_rate(tick, PacingConfig(30.0, False), clock=clk, sleep=clk.sleep)


def test_manifest_round_trip_and_atomic_save(tmp_path):
    m = Manifest("tiny")
    m.routes["a"] = RouteEntry("complete", "train", 10, 1, "auto")
    m.routes["b"] = RouteEntry("drive_only", "val", 12, 0, "auto")
    p = m.save(tmp_path)
    doc = json.loads(p.read_text())
    assert doc["preset"] == "tiny" and doc["schema_version"] == SCHEMA_VERSION
    assert doc["routes"]["a"]["status"] == "complete"
    assert doc["totals"] == {"complete": {"train": 1}, "drive_only": {"val": 1}, "failed": {}}
    assert [q.name for q in tmp_path.iterdir()] == ["manifest.json"]  # no temp file left
    check_compatible(tmp_path, "tiny")
    with pytest.raises(ManifestError, match="preset 'tiny', not 'gen2b'"):
        check_compatible(tmp_path, "gen2b")
    doc["schema_version"] = SCHEMA_VERSION + 1
    p.write_text(json.dumps(doc))
    with pytest.raises(ManifestError, match="schema version"):
        check_compatible(tmp_path, "tiny")
    p.write_text("{not json")
    with pytest.raises(ManifestError, match="not a readable dataset manifest"):
        check_compatible(tmp_path, "tiny")
    with pytest.raises(ValueError):
        RouteEntry("half-done", "train", 1)
