"""fl.Lab on the simulated rig: the calls, the events they leave, and how every ending leaves the heater."""

import json
from datetime import datetime
from pathlib import Path

import h5py
import numpy as np
import pytest
from tec_faults import ignore_output_off  # tests/ is on sys.path (pytest's rootdir conftest)
import yaml

import fpse_lab as fl
from fpse_lab.acquire import session as session_module
from fpse_lab.setupfile import parse_setup

CONFIG2 = Path(__file__).parents[2] / "configs" / "config2.yaml"


def quiet(setup, **thermal):
    """config2 without its timed plucks (and with other thermal settings, if given)."""
    sim = setup.sim.model_copy(update={"plucks": [], "thermal": setup.sim.thermal.model_copy(update=thermal)})
    return setup.model_copy(update={"sim": sim})


def events(path):
    with h5py.File(path, "r") as f:
        return [(float(r["time_s"]), r["kind"].decode(), json.loads(r["detail"])) for r in f["events"][()]]


def test_the_issue_example_runs_and_records_each_call(tmp_path):
    setup = quiet(fl.load_setup(CONFIG2), initial_c=60.0)  # the hot end starts at 60 C, output off
    out = tmp_path / "lab.h5"
    with fl.Lab.open(setup, output=out, pace=False) as lab:
        assert lab.tec.set(60.0) == 60.0 and lab.time_s == 0.0  # no time passes outside calls that take it
        lab.tec.ramp(to_c=66.0, rate_c_per_min=30.0)
        t_ramped = lab.time_s
        waited = lab.tec.wait_stable(within_c=0.5, for_s=3.0, timeout_s=600.0)
        release = lab.pluck(amplitude_m=0.002)
        lab.record(seconds=2.0)
        lab.mark("note", text="moved the probe")
        hot = lab.temperature_c
    o = lab.outcome
    assert (o.status, o.reason, o.heater_off, o.file_finished) == ("complete", "", True, True)
    assert t_ramped == pytest.approx(12.0, abs=0.5)  # 6 C at 30 C/min, at the 0.5 s TEC poll
    ev = events(out)
    stable = [d for _, k, d in ev if k == "stable"][0]
    assert abs(stable["temperature_c"] - 66.0) <= 0.5 and stable["waited_s"] == waited >= 3.0
    assert abs(hot - 66.0) < 1.0  # the latest reading, a few seconds later
    kinds = [k for _, k, _ in ev]
    assert kinds == ["setpoint", "ramp", "setpoint", "stable", "pluck", "record", "note", "safe"]
    assert ev[6][2] == {"text": "moved the probe"} and ev[-1][2]["tec_output_off"] is True
    pluck_t = ev[4][0]
    assert pluck_t == pytest.approx(release) and ev[4][2]["amplitude_m"] == pytest.approx(0.002, rel=0.02)
    with h5py.File(out, "r") as f:
        n = f["channels/x_p"].shape[0]
        t = f["channels/time"][:]
        assert n == round(o.duration_s * 1000) == o.samples and np.allclose(np.diff(t), 1e-3)  # no gap, no overlap
        assert t[-1] == pytest.approx(pluck_t + 2.0)  # record(2.0): exactly 2 s from the sample after the release
        setpoints, tec_t = f["tec/setpoint_c"][:], f["tec/time"][:]
        ramp = (tec_t > 0) & (tec_t < t_ramped)
        assert np.all(np.diff(setpoints[ramp]) > 0) and setpoints[-1] == 66.0
        assert f["tec/output_on"][-1] == 0 and f["tec/output_on"][-2] == 1  # the final row shows the output off
        start, end = (datetime.fromisoformat(f.attrs[k]) for k in ("start_time", "end_time"))
        assert (end - start).total_seconds() == pytest.approx(o.duration_s, abs=1e-3)  # simulated time's own clock
        assert ev[-1][0] == pytest.approx(o.duration_s)
        meta = json.loads(f.attrs["metadata_json"])
        assert meta["clock"] == "simulated" and meta["seed"] == setup.sim.seed
        assert f["setup"][()].decode().startswith("# written by fpse-lab from")  # a changed setup is not the file


def test_setup_text_is_the_file_verbatim_or_a_yaml_that_parses_back(tmp_path):
    setup = fl.load_setup(CONFIG2)
    with fl.Lab.open(setup, output=tmp_path / "a.h5", pace=False) as lab:
        lab.record(0.1)
    with h5py.File(tmp_path / "a.h5", "r") as f:
        assert f["setup"][()].decode() == CONFIG2.read_text() and f.attrs["setup_path"] == str(CONFIG2)
    changed = quiet(setup)
    with fl.Lab.open(changed, output=tmp_path / "b.h5", pace=False) as lab:
        lab.record(0.1)
    with h5py.File(tmp_path / "b.h5", "r") as f:
        text = f["setup"][()].decode()
    assert parse_setup(text).model_dump() == changed.model_dump()
    assert yaml.safe_load(text)["sim"]["plucks"] == []


def test_a_fresh_seed_each_run_unless_one_is_given(tmp_path):
    text = CONFIG2.read_text().replace("  seed: 2\n", "  seed: null\n")
    setup = parse_setup(text)
    seeds, noise = [], []
    for i, seed in enumerate([None, None, 7, 7]):
        out = tmp_path / f"s{i}.h5"
        with fl.Lab.open(setup, output=out, pace=False, seed=seed) as lab:
            lab.record(0.2)
        with h5py.File(out, "r") as f:
            seeds.append(json.loads(f.attrs["metadata_json"])["seed"])
            noise.append(f["channels/probe_v"][:])
    assert seeds[0] != seeds[1] and seeds[2:] == [7, 7]
    assert not np.array_equal(noise[0], noise[1]) and np.array_equal(noise[2], noise[3])


@pytest.mark.parametrize("exc, status", [(KeyboardInterrupt, "aborted"), (ZeroDivisionError, "failed")])
def test_leaving_by_an_exception_records_why_and_turns_the_heater_off(tmp_path, exc, status):
    out = tmp_path / "x.h5"
    with pytest.raises(exc):
        with fl.Lab.open(quiet(fl.load_setup(CONFIG2)), output=out, pace=False) as lab:
            lab.tec.set(315.0)
            lab.record(0.3)
            raise exc("in the user's script")
    assert lab.outcome.status == status and lab.outcome.heater_off
    kinds = [k for _, k, _ in events(out)]
    assert kinds[-2:] == ["abort" if status == "aborted" else "error", "safe"]
    with h5py.File(out, "r") as f:
        assert f.attrs["status"] == status and f["tec/output_on"][-1] == 0
        if status == "failed":
            assert "ZeroDivisionError: in the user's script" in f.attrs["reason"]


def test_a_bad_call_is_refused_and_a_non_finite_duration_never_leaves_the_heater_on(tmp_path):
    out = tmp_path / "x.h5"
    with pytest.raises(ValueError, match="finite"):
        with fl.Lab.open(quiet(fl.load_setup(CONFIG2)), output=out, pace=False) as lab:
            lab.tec.set(315.0)
            with pytest.raises(ValueError, match="above the setup's max_c"):
                lab.tec.ramp(to_c=500.0, rate_c_per_min=10.0)
            with pytest.raises(ValueError, match="own"):
                lab.mark("safe")
            with pytest.raises(fl.NotStableError):
                lab.tec.wait_stable(within_c=0.001, for_s=5.0, timeout_s=1.0)
            lab.record(float("inf"))
    assert lab.outcome.status == "failed" and lab.outcome.heater_off and "finite" in lab.outcome.reason


class FaultyState:
    """A controller whose readings fail after ``after`` polls (what a fault reading does in the driver)."""

    def __init__(self, tec, after):
        self.tec, self.after = tec, after

    def __call__(self):
        self.after -= 1
        if self.after < 0:
            from drivers.errors import DriverError
            raise DriverError("TEC:COND? reports sensor_open")
        return type(self.tec).state(self.tec)


@pytest.fixture
def rigs(monkeypatch):
    """The rigs Lab builds, to tamper with their instruments."""
    built = []
    real = session_module.build_rig

    def build(setup, *args, **kwargs):
        rig = real(setup, *args, **kwargs)
        built.append(rig)
        return rig

    monkeypatch.setattr(session_module, "build_rig", build)
    return built


@pytest.mark.parametrize("pace", [False, True])
def test_a_tec_fault_fails_the_run_at_once_with_the_heater_off(tmp_path, rigs, monkeypatch, pace):
    out = tmp_path / "fault.h5"
    lab = fl.Lab.open(quiet(fl.load_setup(CONFIG2)), output=out, pace=pace)
    tec = rigs[0].tec
    with pytest.raises(fl.RunFailed, match="sensor_open"):
        with lab:
            lab.tec.set(315.0)
            monkeypatch.setattr(tec, "state", FaultyState(tec, after=1))
            lab.record(5.0)
    assert not rigs[0].sim_tec.output_enabled  # off at the instrument
    with pytest.raises(fl.RunFailed):
        lab.record(1.0)  # a failed run takes no more calls
    o = lab.outcome
    assert o.status == "failed" and "DriverError: TEC:COND? reports sensor_open" in o.reason and o.heater_off
    ev = events(out)
    assert [k for _, k, _ in ev][-2:] == ["error", "safe"] and "Traceback" in ev[-2][2]["traceback"]
    assert 0.5 <= o.duration_s <= 1.6  # it stopped at the fault, not after 5 s


def test_a_tec_that_ignores_output_off_never_ends_complete(tmp_path, rigs, monkeypatch):
    out = tmp_path / "stuck.h5"
    lab = fl.Lab.open(quiet(fl.load_setup(CONFIG2)), output=out, pace=False)
    ignore_output_off(rigs[0].sim_tec)
    monkeypatch.setattr("fpse_lab.acquire.safety.time.sleep", lambda s: None)
    with lab:
        lab.tec.set(315.0)
        lab.record(0.5)
    o = lab.outcome
    assert o.status == "failed" and not o.heater_off and "HEATER MAY STILL BE ON" in o.reason
    safe = [d for _, k, d in events(out) if k == "safe"][0]
    assert safe["tec_output_off"] is False and safe["attempts"] == 3 and len(safe["problems"]) == 3
    with h5py.File(out, "r") as f:
        assert f.attrs["status"] == "failed"


def test_real_time_acquisition_runs_in_the_background_without_gaps(tmp_path):
    out = tmp_path / "paced.h5"
    with fl.Lab.open(quiet(fl.load_setup(CONFIG2)), output=out, pace=True) as lab:
        lab.tec.set(315.0)
        lab.record(0.6)
        lab.mark("note", text="during acquisition")
    assert lab.outcome.status == "complete"
    with h5py.File(out, "r") as f:
        t = f["channels/time"][:]
        assert t.size >= 600 and np.allclose(np.diff(t), 1e-3)
        assert json.loads(f.attrs["metadata_json"])["clock"] == "real time"


def test_a_sweep_records_each_point_and_decays_that_die_out(tmp_path):
    setup = quiet(fl.load_setup(CONFIG2))
    out = tmp_path / "sweep.h5"
    with fl.Lab.open(setup, output=out, pace=False) as lab:
        points = lab.sweep([316.0, 318.0], plucks=2, settle_for_s=2.0)
    assert lab.outcome.status == "complete"
    assert [p.setpoint_c for p in points] == [316.0, 318.0] and all(len(p.decays) == 2 for p in points)
    ev = events(out)
    sweep_points = [(t, d) for t, k, d in ev if k == "sweep_point"]
    assert [d for _, d in sweep_points] == [{"index": 0, "setpoint_c": 316.0, "plucks": 2},
                                            {"index": 1, "setpoint_c": 318.0, "plucks": 2}]
    releases = [t for t, k, _ in ev if k == "pluck"]
    assert len(releases) == 4 and releases[0] > sweep_points[0][0] and releases[2] > sweep_points[1][0]
    with h5py.File(out, "r") as f:
        t_tec, temp = f["tec/time"][:], f["tec/temperature_c"][:]
        t, x_true = f["channels/time"][:], f["sim/x_p_true"][:]
    for (t_stable, d), end in zip(sweep_points, [p.decays for p in points]):
        before = (t_tec > t_stable - 2.0) & (t_tec <= t_stable)
        assert np.all(np.abs(temp[before] - d["setpoint_c"]) <= 0.5)  # stable for 2 s before the point
    for p in points:
        for d in p.decays:
            assert d.reason == "noise"
            i = np.searchsorted(t, d.end_s) - 1
            assert np.max(np.abs(x_true[i - 200:i])) < 3 * p.noise_rms_m  # the decay had died out in the noise
            assert np.max(np.abs(x_true[np.searchsorted(t, d.release_s) + 1:][:50])) > 1e-3  # and it was a real pluck


def test_profile_steps_from_yaml_are_lab_calls(tmp_path):
    text = CONFIG2.read_text().replace("    - {time_s: 1.0, amplitude_m: 0.002}\n    - {time_s: 11.0, amplitude_m: 0.002}\n",
                                       "    []\n").replace("  plucks:\n    []", "  plucks: []")
    text += ("\nprofile:\n  - {step: ramp, to_c: 318, rate_c_per_min: 30}\n  - {step: soak, within_c: 1.0, for_s: 2}\n"
             "  - {step: pluck, amplitude_m: 0.0015}\n  - {step: wait, seconds: 2}\n"
             "  - {step: sweep, temperatures_c: '319:320:2', plucks: 1, settle_for_s: 1}\n")
    setup = parse_setup(text)
    assert [s.step for s in setup.profile] == ["ramp", "soak", "pluck", "wait", "sweep"]
    assert setup.profile[4].temperatures_c == [319.0, 320.0] and setup.profile[4].rate_c_per_min == 30.0
    out = tmp_path / "p.h5"
    with fl.Lab.open(setup, output=out, pace=False) as lab:
        lab.tec.set(setup.tec.setpoint_c)
        assert lab.run_profile(setup.profile) == ""
    ev = events(out)
    steps = [d for _, k, d in ev if k == "step"]
    assert [d["step"] for d in steps] == ["ramp", "soak", "pluck", "wait", "sweep"] and steps[0]["to_c"] == 318.0
    assert [k for _, k, _ in ev].count("sweep_point") == 2 and [k for _, k, _ in ev].count("pluck") == 3
    step_t = [t for t, k, _ in ev if k == "step"]
    pluck_t = next(t for t, k, _ in ev if k == "pluck")
    with h5py.File(out, "r") as f:
        assert f["tec/setpoint_c"][-1] == 320.0
        temps, t_tec = f["tec/temperature_c"][:], f["tec/time"][:]
        x_true, t_x = f["sim/x_p_true"][:], f["channels/time"][:]
    held = (t_tec >= pluck_t - 2.3) & (t_tec < pluck_t - 0.3)  # the soak ended only after 2 s within 1 C
    assert pluck_t - step_t[1] >= 2.0 and np.all(np.abs(temps[held] - 318.0) <= 1.0)
    assert x_true[np.searchsorted(t_x, pluck_t)] == pytest.approx(0.0015, rel=0.03)  # released at about 1.5 mm
    assert step_t[4] == pytest.approx(pluck_t + 2.0, abs=0.01)  # the wait step recorded 2 s after it


def test_a_profile_stops_at_the_duration_with_the_step_it_was_in(tmp_path):
    setup = quiet(fl.load_setup(CONFIG2))
    steps = parse_setup(CONFIG2.read_text() + "\nprofile:\n  - {step: wait, seconds: 1}\n  - {step: wait, seconds: 5}\n").profile
    out = tmp_path / "d.h5"
    with fl.Lab.open(setup, output=out, pace=False) as lab:
        reason = lab.run_profile(steps, max_s=2.5)
    assert reason == "duration reached during profile step 2/2 wait"
    assert lab.outcome.status == "complete" and lab.outcome.duration_s == pytest.approx(2.5)


def test_bad_outputs_are_refused_before_anything_starts(tmp_path, rigs):
    setup = fl.load_setup(CONFIG2)
    (tmp_path / "old.h5").write_bytes(b"precious")
    for output, message in [(tmp_path / "r.txt", "must end in .h5"), (tmp_path / "old.h5", "already exists"),
                            (tmp_path / "nope" / "r.h5", "does not exist")]:
        with pytest.raises(fl.UserError, match=message):
            fl.Lab.open(setup, output=output, pace=False)
    lab_setup = setup.model_copy(update={"tec": setup.tec.model_copy(update={"backend": "visa"})})
    with pytest.raises(fl.UserError, match="simulated rig"):
        fl.Lab.open(lab_setup, output=tmp_path / "r.h5", pace=False)
    assert rigs == [] and sorted(p.name for p in tmp_path.iterdir()) == ["old.h5"]
    assert (tmp_path / "old.h5").read_bytes() == b"precious"


UNCLOSED = """
import sys
import fpse_lab as fl
lab = fl.Lab.open(fl.load_setup(sys.argv[1]), output=sys.argv[2], pace=False)
lab.tec.set(315.0)
lab.record(0.5)
# the script ends without closing the Lab
"""


def test_a_lab_left_open_is_ended_when_the_program_exits(tmp_path):
    import subprocess
    import sys

    out = tmp_path / "unclosed.h5"
    subprocess.run([sys.executable, "-c", UNCLOSED, str(CONFIG2), str(out)], check=True, timeout=60)
    with h5py.File(out, "r") as f:
        assert f.attrs["status"] == "aborted" and "without closing" in f.attrs["reason"]
        assert f["tec/output_on"][-1] == 0
