"""Hostile setup files: every field, every type, NaN/inf/huge/negative, nesting, aliases, broken text.

Each example ends in a ``UserError`` of one line naming the file, or a valid ``Setup``; a valid
setup then passes or fails ``check_simulation`` cleanly, and one it passes integrates within its
step budget (the claim that no accepted setup can hang the simulated rig).
"""

import copy
import math
from pathlib import Path

import numpy as np
import yaml
from fuzzing import examples, one_line_error, time_bound
from hypothesis import event, given
from hypothesis import strategies as st

from fpse_lab.errors import UserError
from fpse_lab.setupfile import MAX_STEPS_PER_SIMULATED_S, check_simulation, parse_setup

CONFIG2 = Path(__file__).parents[2] / "configs" / "config2.yaml"
TEXT = CONFIG2.read_text()
BASE = parse_setup(TEXT).model_dump(mode="json")  # every field, defaults included
SOURCE = "fuzz.yaml"


def paths(data, prefix=()):
    """Every key path of the setup (lists: the first, second and last item)."""
    yield prefix
    if isinstance(data, dict):
        for key, value in data.items():
            yield from paths(value, prefix + (key,))
    elif isinstance(data, list) and data:
        for i in sorted({0, min(1, len(data) - 1), len(data) - 1}):
            yield from paths(data[i], prefix + (i,))


DELETE, RENAME = object(), object()
EXTREMES = [0, -0.0, -1, 1, 1e308, -1e308, 5e-324, math.inf, -math.inf, math.nan, 2**64, -2**63, 1e-12, 1e12]
values = st.one_of(
    st.sampled_from(EXTREMES),
    st.floats(allow_nan=True, allow_infinity=True),
    st.integers(min_value=-2**80, max_value=2**80),
    st.booleans(), st.none(),
    st.text(max_size=30),
    st.text(alphabet="x/\\.\x00é", min_size=0, max_size=400),
    st.lists(st.floats(allow_nan=True), max_size=6),
    st.dictionaries(st.text(max_size=6), st.integers(), max_size=3),
    st.just(DELETE), st.just(RENAME),
)


def get(data, path):
    for key in path:
        data = data[key]
    return data


PATHS = [p for p in paths(BASE) if p]
NUMERIC = [p for p in PATHS if isinstance(get(BASE, p), (int, float)) and not isinstance(get(BASE, p), bool)]


def apply(data, path, value) -> None:
    parent = get(data, path[:-1])
    key = path[-1]
    if value is DELETE:
        del parent[key]
    elif value is RENAME:
        if isinstance(parent, dict):
            parent[f"{key}x"] = parent.pop(key)
    else:
        parent[key] = value


def note(text: str) -> None:
    """Count outcomes in hypothesis's statistics (``--hypothesis-show-statistics``)."""
    try:
        event(text)
    except Exception:  # noqa: BLE001 - outside @given there are no statistics
        pass


def outcome(text: str):
    """parse + check_simulation: the Setup (passed), the UserError, never anything else."""
    with time_bound():
        try:
            setup = parse_setup(text, SOURCE)
        except UserError as exc:
            one_line_error(str(exc), SOURCE)
            note("refused by the schema")
            return exc
        try:
            check_simulation(setup, text, SOURCE)
        except UserError as exc:
            one_line_error(str(exc), SOURCE)
            note("refused by check_simulation")
            return exc
        note("accepted")
        return setup


@examples(40)
@given(st.lists(st.tuples(st.sampled_from(PATHS), values), min_size=1, max_size=4))
def test_any_value_in_any_field(changes):
    data = copy.deepcopy(BASE)
    for path, value in changes:
        try:
            apply(data, path, value)
        except (KeyError, IndexError, TypeError):
            pass  # an earlier change removed or replaced the parent
    outcome(yaml.safe_dump(data, allow_unicode=True))


scales = st.sampled_from([1e-6, 1e-3, 0.01, 0.1, 0.5, 2.0, 10.0, 100.0, 1e3, 1e6, -1.0])
plain = st.sampled_from([-1e4, -1e3, -50.0, 0.0, 1e-4, 0.01, 1.0, 50.0, 1e3, 1e4])


@examples(40)
@given(st.lists(st.tuples(st.sampled_from(NUMERIC), st.one_of(scales.map(lambda f: ("x", f)), plain.map(lambda v: ("=", v)))),
                min_size=1, max_size=3))
def test_plausible_numbers_stay_clean(changes):
    """Plausible-looking values (a number scaled, or set): many are accepted, and must then be simulable."""
    data = copy.deepcopy(BASE)
    for path, (how, x) in changes:
        value = get(data, path)
        new = value * x if how == "x" else x
        apply(data, path, float(new) if isinstance(value, float) else int(new))
    outcome(yaml.safe_dump(data))


nested = st.recursive(st.one_of(st.integers(), st.floats(), st.text(max_size=3)),
                      lambda children: st.one_of(st.lists(children, max_size=3),
                                                 st.dictionaries(st.text(max_size=3), children, max_size=3)),
                      max_leaves=30)


@examples(10)
@given(st.sampled_from(PATHS), st.one_of(st.integers(1, 100), st.just(10_000)), st.sampled_from(["[", "{a: "]), nested)
def test_deep_nesting_and_odd_structures(path, depth, opener, structure):
    closer = "]" if opener == "[" else "}"
    data = copy.deepcopy(BASE)
    apply(data, path, "@@HERE@@")
    text = yaml.safe_dump(data).replace("'@@HERE@@'", opener * depth + "1" + closer * depth)
    outcome(text)
    data = copy.deepcopy(BASE)
    apply(data, path, structure)
    outcome(yaml.safe_dump(data))


@examples(25)
@given(st.integers(1, 12), st.integers(1, 12), st.booleans())
def test_alias_bombs(levels, width, recursive):
    lines = ["a0: &a0 [lol]"] + [f"a{i}: &a{i} [{', '.join([f'*a{i - 1}'] * width)}]" for i in range(1, levels + 1)]
    if recursive:
        lines.append("r: &r [*r]")
    assert isinstance(outcome("\n".join(lines) + "\n" + TEXT), UserError)  # unknown keys, if nothing else


def test_anchors_and_aliases_as_a_user_writes_them():
    magnet = "magnet: {flux_density_t: 1.32, radius_m: 0.0254, thickness_m: 0.003175, convention: thesis}"
    assert TEXT.count(magnet) == 2
    shared = TEXT.replace(magnet, magnet.replace("magnet: ", "magnet: &m "), 1).replace(magnet, "magnet: *m", 1)
    setup = outcome(shared)
    assert setup.engine.piston.magnet == setup.engine.displacer.magnet


@examples(40)
@given(st.lists(st.tuples(st.integers(0, len(TEXT) - 1), st.integers(0, 8),
                          st.text(alphabet=" \t\n:-[]{}&*!|>'\"#%@`,?0123456789.eE+", max_size=6)),
                min_size=1, max_size=5))
def test_broken_text(edits):
    text = TEXT
    for at, cut, insert in edits:
        at = min(at, len(text))
        text = text[:at] + insert + text[at + cut:]
    outcome(text)


engine_numbers = [p for p in NUMERIC if p[0] == "engine"]


@examples(6)
@given(st.lists(st.tuples(st.sampled_from(engine_numbers), st.sampled_from([0.3, 0.5, 2.0, 3.0, 10.0])),
                min_size=1, max_size=3))
def test_an_accepted_setup_integrates_within_its_step_budget(changes):
    """The simulated engine of a setup check_simulation accepts takes at most ~the budget's steps."""
    from fpse_lab.model import engine, integrate

    data = copy.deepcopy(BASE)
    for path, factor in changes:
        apply(data, path, get(data, path) * factor)
    setup = outcome(yaml.safe_dump(data))
    if isinstance(setup, UserError):
        return
    p = engine.engine_params(setup.engine, hot_temperature_k=setup.tec.setpoint_c + 273.15)
    amplitude = max(abs(pl.amplitude_m) for pl in setup.sim.plucks)
    with time_bound():
        try:
            sol = integrate.dop853(engine.make_inline_rhs(p), np.linspace(0, 0.2, 201), [0, 0, amplitude, 0],
                                   engine.RTOL, engine.ATOL)
        except RuntimeError:
            return  # the integrator gave up cleanly (the run would end 'failed'), it did not hang
    steps_per_s = (len(sol.steps) - 1) / 0.2
    assert steps_per_s <= 2 * MAX_STEPS_PER_SIMULATED_S, (changes, steps_per_s)
