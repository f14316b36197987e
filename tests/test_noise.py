"""Noise injection in the expert's collection (issue 24, DART): the executed command is
perturbed, the recorded label is the expert's for the state reached, the same task spec
gives the same noisy route, and the route file says that noise was used."""

from __future__ import annotations

import h5py
import numpy as np
import pytest

from collector.cli import main
from collector.dataset.routefile import RouteFile
from collector.dataset.schemacheck import validate_route_file
from collector.pacing import PacingConfig
from collector.session import RouteEnd, RouteRules, RouteSession
from collector.status import Requests, StatusBoard
from controls.command import Command
from controls.drivers import DriverConfig, DriverError, ReplayDriver, make_driver
from controls.expert.driver import ExpertDriver
from controls.expert import Expert
from controls.noise import NoiseSpec, NoiseSpecError, NoisyDriver, perturb
from scenarios.sim.episode import EpisodeRules, EpisodeRunner
from scenarios.tasks.custom import load_custom_schedule
from scenarios.core.scene import generate_scene
from scenarios.core.vehicle import VehicleParams
from scenarios.sim.world import ParkingWorld
from collector_helpers import FAST_ARGS, write_schedule

ONE_ROUTE = """\
name = "tiny"
[[block]]
slots = ["2-4"]
seeds = [1]
train = ["near-left"]
"""


def test_spec_levels_pairs_and_bad_input():
    assert str(NoiseSpec.parse("medium")) == "steer=0.2,throttle=0.1,hold=5,p=1"
    s = NoiseSpec.parse(" steer=0.3, throttle=0 ,hold=2,p=0.5")
    assert (s.steer, s.throttle, s.hold, s.p) == (0.3, 0.0, 2, 0.5)
    assert NoiseSpec.parse(str(s)) == s
    for bad, msg in (("loud", "not one of"), ("steer=x", "not a number"), ("steer=2", "std"),
                     ("steer=0.1,hold=0", "hold"), ("steer=0.1,p=3", "probability"),
                     ("steer=0", "no noise"), ("steer=0.1,steer=0.2", "twice"), ("", "empty")):
        with pytest.raises(NoiseSpecError, match=msg):
            NoiseSpec.parse(bad)
    with pytest.raises(DriverError, match="--noise goes with --driver expert"):
        DriverConfig("keyboard", noise="low")
    assert isinstance(make_driver(DriverConfig("auto", noise="low")), NoisyDriver)


def test_perturb_leaves_brakes_and_splits_the_pedal():
    stop = Command(brake=1.0, reverse=True)
    assert perturb(stop, 0.5, 0.5) == (stop, stop)
    raw, cmd = perturb(Command(throttle=0.1, steer=0.2), 0.14, -0.3)
    assert raw.brake == pytest.approx(0.2) and raw.throttle == 0.0
    assert cmd == Command(throttle=0.0, brake=0.2, steer=0.3)  # on the paper's grid


def _noisy_session(tmp_path, name: str):
    spec = load_custom_schedule(write_schedule(tmp_path, ONE_ROUTE)).routes[0]
    scene = generate_scene(spec.seed, spec.target_slot, spec.weather)
    driver = NoisyDriver(ExpertDriver(label=True), NoiseSpec.parse("medium"))
    meta = {"route_id": spec.route_id, "preset": "tiny", "split": "train", "driver": "auto"}
    clean = []
    session = RouteSession(spec, scene, tmp_path / f"{name}.h5", driver,
                           rules=RouteRules(time_limit_s=60, max_attempts=1),
                           loop=PacingConfig(30.0, paced=False), board=StatusBoard(),
                           requests=Requests(), meta=meta,
                           on_frame=lambda f: clean.append(driver.expert_command.as_tuple()))
    return spec, scene, session, clean


def test_noisy_route_labels_are_the_experts_for_the_state_reached(tmp_path):
    spec, scene, session, clean = _noisy_session(tmp_path, "a")
    res = session.run()
    assert res.end is RouteEnd.PARKED  # the expert still parks under the noise
    assert validate_route_file(res.path) == []
    with RouteFile(res.path) as rf:
        f = rf.load_frames()
    cmd, label = f["command"], f["label"]
    assert not np.isnan(label).any()
    differs = np.abs(cmd - label).max(axis=1) > 1e-6
    assert differs.sum() >= 10  # the executed command is not the label
    # the label is the driving expert's own clean decision at that frame
    assert np.array_equal(label, np.array(clean, np.float32))
    # a fresh labelling expert, driven through the recorded commands, labels every
    # recorded state the same: the label is the expert's for the state reached
    fresh = Expert(scene, spec.target_slot, spec.start_pose, style=spec.style,
                   speed_limit_kmh=spec.speed_limit_kmh,
                   params=VehicleParams(speed_limit_kmh=spec.speed_limit_kmh))
    seen = []

    class Relabel:
        def on_control(self, runner, d):
            s = runner.world.state
            seen.append((s.x, s.y, *fresh.label(s).as_tuple()))

    with ParkingWorld(scene, fresh.params, renderer="tiny") as world:
        replay = ReplayDriver([tuple(c) for c in cmd])
        EpisodeRunner(world, spec, replay, EpisodeRules(time_limit_s=60,
                                                        failure_window=False),
                      hooks=[Relabel()]).run()
    seen = np.array(seen[:len(cmd)], np.float32)
    assert len(seen) == len(cmd)
    assert np.allclose(seen[:, :2], f["pose"][:, :2], atol=1e-4)  # the same states
    assert np.array_equal(seen[:, 2:], label)


def test_same_route_spec_same_noisy_route(tmp_path):
    a = _noisy_session(tmp_path, "a")[2].run()
    b = _noisy_session(tmp_path, "b")[2].run()
    with RouteFile(a.path) as ra, RouteFile(b.path) as rb:
        fa, fb = ra.load_frames(), rb.load_frames()
    assert np.array_equal(fa["command"], fb["command"])
    assert np.array_equal(fa["label"], fb["label"])


def test_cli_records_the_noise_spec(capsys, tmp_path):
    sched = write_schedule(tmp_path, ONE_ROUTE)
    assert main(["--schedule", str(sched), "--driver", "keyboard", "--noise", "low",
                 "--out", str(tmp_path / "o"), *FAST_ARGS]) == 2
    assert "--noise goes with --driver expert" in capsys.readouterr().err
    assert main(["--schedule", str(sched), "--driver", "auto", "--noise", "steer=9",
                 "--out", str(tmp_path / "o"), *FAST_ARGS]) == 2
    assert "std between 0 and 1" in capsys.readouterr().err
    rc = main(["--schedule", str(sched), "--driver", "auto", "--noise", "low",
               "--render-workers", "0", "--out", str(tmp_path / "o"), *FAST_ARGS])
    assert rc == 0, capsys.readouterr().err
    (path,) = (tmp_path / "o").rglob("*.h5")
    with h5py.File(path, "r") as h5:
        assert h5.attrs["noise"] == "steer=0.1,throttle=0.05,hold=5,p=1"
