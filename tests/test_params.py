"""Tests of the parameter files and their loader (singletrack.models.params).

The expected values below are typed in from the dissertation tables (Zhang
2014, Tables 2.1, 3.1, 4.1, 4.2, 5.1, 6.1 and the Sec. 2.6.1 text), in the
unit printed there; they are the outside truth the files are checked against.
"""

from __future__ import annotations

import copy
import dataclasses
import json
import math
import pickle
import tomllib
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from singletrack.errors import ConfigError
from singletrack.models.params import (
    BeamSpringParams,
    BikebotParams,
    CoupledTireParams,
    MotorcycleParams,
    PSECRParams,
    RiderBicycleParams,
    RiderSensingParams,
    load_params,
    motorcycle_params,
)
from singletrack.models.params import loader as P

DEG = math.pi / 180.0
# Conversion of a table value to SI is a product of two doubles; 1e-12 relative
# leaves room for that rounding and nothing else.
REL = 1e-12

CLASSES = {
    "motorcycle": MotorcycleParams,
    "coupled_tire": CoupledTireParams,
    "bikebot": BikebotParams,
    "psecr": PSECRParams,
    "beam_spring": BeamSpringParams,
    "rider_sensing": RiderSensingParams,
    "rider_bicycle": RiderBicycleParams,
}

# Printed values, SI factor applied here by hand (deg -> rad, mm/cm -> m, ...).
PRINTED = {
    "motorcycle": {  # Table 2.1 (stiffness columns swapped, see test_swap_*)
        "m": 274.2, "l_b": 0.81, "l": 1.37, "l_t": 0.15, "h_b": 0.62, "xi": 26.1 * DEG,
        "R_t": 0.3, "lambda_sm": 0.1, "lambda_gm": 6 * DEG, "mu_m_printed": 3,
        "k_lambda": 41504, "k_gamma": 23968, "k_phi": 1227, "F_z_nominal": 1600,
    },
    "coupled_tire": {  # Sec. 2.6.1, text of Fig. 2.12
        "k_0x": 30000, "k_0y": 24000, "a_1": -5 / 3, "a_2": -2, "a_3": 10,
        "lambda_sm0": 0.15, "lambda_max": 0.5, "alpha_x": 0.8, "lambda_gm0": 0.11,
        "x_max": 1, "alpha_y": 0.9,
    },
    "bikebot": {  # Table 3.1
        "m": 51, "I_x": 2.5, "I_wx": 0.028, "I_wz": 0.036, "h_b": 0.64, "l_b": 0.27,
        "l": 1.1, "l_t": 0.06, "xi": 20 * DEG, "R_t": 0.33,
    },
    "psecr": {  # Table 4.1
        "E": 11.7e6, "R_o": 0.128, "h": 3.5e-3, "A_s": 0.16e-4,
        "K_1": 0.56, "K_2": 0.54, "K_3": 0.53, "K_4": 0.53,
    },
    "beam_spring": {  # Table 4.2
        "E": 11.7e6, "G": 3.9e6, "nu": 0.49, "mu": 0.7, "theta_0": 45 * DEG,
        "R_o": 0.128, "c": 0.2e-2, "h": 0.35e-2, "N": 591,
    },
    "rider_sensing": {  # Table 5.1 (+ Delta_T = 20 ms of Sec. 5.6)
        "alpha": 10 * DEG, "gamma": 20 * DEG, "g": 9.8, "l_s": 0.26, "h_s": 0.38,
        "l_b": 0.45, "h_b": 0.66, "p_x": 0.37, "p_z": 0.71, "L_1": 0.13, "L_x": 0.2,
        "L_y": 0.12, "L_m": 0.043, "Delta_T": 0.020,
    },
    "rider_bicycle": {  # Table 6.1
        "m": 13.13, "m_h": 65, "h_b": 0.38, "h_h": 0.47, "l": 0.97, "l_t": 0.05,
        "l_b": 0.41, "c": 0.34, "xi": 0.33,
    },
}

FAST = settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])


@pytest.fixture(scope="module")
def defaults():
    return {k: load_params(k) for k in CLASSES}


def _write_toml(path: Path, data: dict) -> Path:
    """Minimal TOML writer for the two-level layout of the parameter files."""

    def lit(v):
        if isinstance(v, str):
            return json.dumps(v)  # JSON string escapes are valid TOML basic strings
        return repr(v)

    lines = []
    for section in ("meta", "values"):
        if section not in data:
            continue
        if section == "meta":
            lines.append("[meta]")
            lines += [f"{k} = {lit(v)}" for k, v in data["meta"].items()]
        else:
            for key, entry in data["values"].items():
                lines.append(f"[values.{key}]")
                lines += [f"{k} = {lit(v)}" for k, v in entry.items()]
    path.write_text("\n".join(lines) + "\n")
    return path


def _raw(key: str) -> dict:
    with (P.PARAMS_DIR / P._REGISTRY[key].filename).open("rb") as fh:
        return tomllib.load(fh)


# -- loading -------------------------------------------------------------------
@pytest.mark.parametrize("key", list(CLASSES))
def test_every_file_loads_into_its_class(key, defaults):
    p = defaults[key]
    assert type(p) is CLASSES[key]
    assert set(p.as_dict()) == set(CLASSES[key].keys())
    assert all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in p.as_dict().values())


def test_every_packaged_toml_is_registered_and_loads_by_path():
    files = sorted(P.PARAMS_DIR.glob("*.toml"))
    assert len(files) == len(CLASSES)
    for f in files:
        p = load_params(f)
        q = load_params(str(f))
        assert p == q
        assert p == load_params(next(k for k, c in CLASSES.items() if c is type(p)))


@pytest.mark.parametrize("key", list(PRINTED))
def test_values_equal_printed_tables(key, defaults):
    p = defaults[key]
    for name, expected in PRINTED[key].items():
        assert getattr(p, name) == pytest.approx(expected, rel=REL, abs=0.0), name


def test_unit_conversion_caster_and_angles(defaults):
    m = defaults["motorcycle"]
    assert m.xi == pytest.approx(0.45553, abs=5e-6)  # 26.1 deg
    assert m.unit("xi") == "rad"
    assert m.info("xi").printed_value == 26.1 and m.info("xi").printed_unit == "deg"
    assert m.lambda_gm == pytest.approx(math.radians(6.0), rel=REL)
    # Table 6.1 prints the caster in rad: no conversion.
    assert defaults["rider_bicycle"].info("xi").printed_unit == "rad"
    assert defaults["rider_bicycle"].xi == 0.33
    assert defaults["beam_spring"].N == 591 and isinstance(defaults["beam_spring"].N, int)


def test_h_is_consistent_between_tables_4_1_and_4_2(defaults):
    # 3.5 mm in Table 4.1 and 0.35 cm in Table 4.2.
    assert defaults["psecr"].h == defaults["beam_spring"].h == pytest.approx(3.5e-3, rel=REL)
    assert defaults["psecr"].info("h").printed_unit == "mm"
    assert defaults["beam_spring"].info("h").printed_unit == "cm"


def test_table_4_2_moduli_are_isotropic(defaults):
    # Outside check of the printed E, G, nu: G = E / (2 (1 + nu)) to 1 % (printed to 2 digits).
    b = defaults["beam_spring"]
    assert b.G == pytest.approx(b.E / (2 * (1 + b.nu)), rel=0.01)


# -- the k_gamma / k_phi swap and other documented choices -----------------------
def test_swap_is_documented_and_physical(defaults):
    m = defaults["motorcycle"]
    for key in ("k_gamma", "k_phi"):
        assert "swap" in m.note(key).lower()
        assert "printed in the" in m.source(key)
    assert m.unit("k_gamma") == m.unit("k_phi") == "N/rad"
    # Cornering ~15 F_z/rad, camber ~0.8-1.0 F_z/rad for motorcycle tyres.
    assert 10 < m.k_gamma / m.F_z_nominal < 20
    assert 0.5 < m.k_phi / m.F_z_nominal < 1.2
    # Corroborated by the cornering stiffness of Sec. 2.6.1.
    assert m.k_gamma == pytest.approx(defaults["coupled_tire"].k_0y, rel=0.01)


def test_documented_choices_have_notes(defaults):
    m = defaults["motorcycle"]
    assert "tan" in m.note("lambda_gm") and "unused" in m.note("mu_m_printed").lower()
    assert "alpha_x" in defaults["coupled_tire"].note("alpha_y")
    for key in CLASSES:
        p = defaults[key]
        for k in p.keys():
            if "assumed" in p.source(k):
                assert p.note(k).lower().startswith("assumed"), (key, k)
    assumed = {k for k in m.keys() if m.source(k) == "assumed"}
    assert assumed == {
        "g", "I_xx", "I_yy", "I_zz", "I_xz", "J_s", "C_d",
        "lambda_max", "alpha_x", "gamma_ratio_max", "alpha_y",
    }
    assert m.source("F_z_nominal") == "Sec. 2.5.3 text"


def test_derived_motorcycle_quantities(defaults):
    m = defaults["motorcycle"]
    assert m.lambda_gm_ratio == pytest.approx(math.tan(math.radians(6.0)), rel=REL)
    assert m.lambda_gm_ratio == pytest.approx(0.10510, abs=5e-6)
    assert m.front_static_load == pytest.approx(274.2 * 9.81 * 0.81 / 1.37, rel=REL)
    assert m.front_static_load + m.rear_static_load == pytest.approx(m.m * m.g, rel=REL)
    # The stated nominal load of the stiffnesses is the front static load, to 1 %.
    assert m.front_static_load == pytest.approx(m.F_z_nominal, rel=0.01)
    # Radii of gyration of the assumed inertias (0.30, 0.50, 0.47 m), to 0.01 m.
    for key, k in (("I_xx", 0.30), ("I_yy", 0.50), ("I_zz", 0.47)):
        assert math.sqrt(getattr(m, key) / m.m) == pytest.approx(k, abs=0.01)


def test_unit_source_and_as_dict_api(defaults):
    m = defaults["motorcycle"]
    assert m.unit("m") == "kg" and m.source("m") == "Table 2.1"
    assert MotorcycleParams.unit("C_d") == "kg/m"
    assert m.as_dict()["m"] == 274.2
    assert m.accepted_range("xi") == "(0, 90) deg"
    assert {r["key"] for r in m.describe()} == set(m.keys())
    with pytest.raises(ConfigError, match="unknown parameter 'nope'"):
        m.unit("nope")
    # Provenance is kept beside the fields, never as one: fields are numbers only.
    assert [f.name for f in dataclasses.fields(m)] == list(m.keys())
    assert "_info" not in m.keys() and all(f.type in ("float", "int") for f in dataclasses.fields(m))


# -- frozen, overrides --------------------------------------------------------------
def test_instances_pickle_and_copy_with_provenance(defaults):
    for p in defaults.values():
        for q in (pickle.loads(pickle.dumps(p)), copy.deepcopy(p)):
            assert q == p and hash(q) == hash(p)
            assert q.source(q.keys()[0]) == p.source(p.keys()[0]) != "unknown"


def test_dataclasses_are_frozen(defaults):
    for p in defaults.values():
        with pytest.raises(dataclasses.FrozenInstanceError):
            setattr(p, p.keys()[0], 1.0)


def test_overrides_apply_and_are_validated():
    p = motorcycle_params(m=300.0, xi=math.radians(30.0))
    assert p.m == 300.0 and p.xi == pytest.approx(math.radians(30.0))
    assert p.source("m") == "override" and p.source("l") == "Table 2.1"
    q = load_params("motorcycle", {"C_d": 0.0})
    assert q.C_d == 0.0
    r = p.with_overrides(l=1.5)
    assert r.l == 1.5 and r.m == 300.0 and r.source("l") == "override"
    with pytest.raises(ConfigError, match=r"table_2_1_motorcycle\.toml.*'m' = -3\.0 kg.*\(0, inf\)"):
        motorcycle_params(m=-3.0)
    with pytest.raises(ConfigError, match="unknown parameter.*'mass'.*accepted keys: m, l_b"):
        motorcycle_params(mass=300.0)
    with pytest.raises(ConfigError, match="unknown parameter.*'zeta'"):
        load_params("bikebot", {"zeta": 1.0})
    with pytest.raises(ConfigError, match="'xi'"):
        p.with_overrides(xi=2.0)


def test_replace_validates_and_drops_provenance(defaults):
    m = defaults["motorcycle"]
    with pytest.raises(ConfigError, match=r"Table 2\.1: parameter 'm' = -1\.0 kg is outside the accepted range \(0, inf\)"):
        dataclasses.replace(m, m=-1.0)
    q = dataclasses.replace(m, m=280.0)
    assert q.m == 280.0 and q.source("m") == "unknown" and q.info("m") is None


# -- hypothesis: bad values ---------------------------------------------------------
def _fields_with_unit(unit):
    return [(k, c, f.name) for k, c in CLASSES.items() for f in dataclasses.fields(c) if f.metadata["unit"] == unit]


MASS_FIELDS = _fields_with_unit("kg")
ALL_FIELDS = [(k, c, f.name) for k, c in CLASSES.items() for f in dataclasses.fields(c)]
CASTER_FIELDS = [(k, c, "xi") for k, c in CLASSES.items() if "xi" in c.keys()]
STIFFNESS_FIELDS = [
    ("motorcycle", MotorcycleParams, n) for n in ("k_lambda", "k_gamma", "k_phi")
] + [("coupled_tire", CoupledTireParams, n) for n in ("k_0x", "k_0y")]
ALPHA_FIELDS = [
    (k, CLASSES[k], n) for k in ("motorcycle", "coupled_tire") for n in ("alpha_x", "alpha_y")
]


def _assert_message(exc, key, value, range_text):
    msg = str(exc.value)
    assert repr(key) in msg
    assert repr(value) in msg
    assert range_text in msg


@FAST
@given(case=st.sampled_from(MASS_FIELDS), value=st.floats(max_value=0.0, allow_nan=False))
def test_nonpositive_masses_raise(defaults, case, value):
    key, cls, name = case
    with pytest.raises(ConfigError) as exc:
        dataclasses.replace(defaults[key], **{name: value})
    _assert_message(exc, name, float(value), "(0, inf)")


@FAST
@given(
    case=st.sampled_from(CASTER_FIELDS),
    deg=st.one_of(st.floats(max_value=0.0, allow_nan=False), st.floats(min_value=90.0, allow_nan=False)),
)
def test_caster_outside_0_90_deg_raises(defaults, case, deg):
    key, cls, name = case
    value = deg * DEG
    with pytest.raises(ConfigError) as exc:
        dataclasses.replace(defaults[key], **{name: value})
    _assert_message(exc, name, value, "(0, 90) deg")


@FAST
@given(value=st.floats(max_value=0.0, allow_nan=False))
def test_nonpositive_friction_raises(defaults, value):
    with pytest.raises(ConfigError) as exc:
        load_params("beam_spring", {"mu": value})
    _assert_message(exc, "mu", value, "(0, inf)")
    assert "table_4_2_beam_spring.toml" in str(exc.value)


@FAST
@given(case=st.sampled_from(STIFFNESS_FIELDS), value=st.floats(max_value=0.0, allow_nan=False))
def test_nonpositive_stiffness_raises(defaults, case, value):
    key, cls, name = case
    with pytest.raises(ConfigError) as exc:
        dataclasses.replace(defaults[key], **{name: value})
    _assert_message(exc, name, value, "(0, inf)")


@FAST
@given(
    case=st.sampled_from(ALPHA_FIELDS),
    value=st.one_of(st.floats(max_value=-1e-9, allow_nan=False), st.floats(min_value=1.0 + 1e-9, allow_nan=False)),
)
def test_alpha_outside_unit_interval_raises(defaults, case, value):
    key, cls, name = case
    with pytest.raises(ConfigError) as exc:
        dataclasses.replace(defaults[key], **{name: value})
    _assert_message(exc, name, value, "[0, 1]")


@FAST
@given(case=st.sampled_from(ALL_FIELDS), value=st.sampled_from([math.nan, math.inf, -math.inf]))
def test_nonfinite_values_raise(defaults, case, value):
    key, cls, name = case
    with pytest.raises(ConfigError) as exc:
        dataclasses.replace(defaults[key], **{name: value})
    msg = str(exc.value)
    assert repr(name) in msg and repr(value) in msg
    assert cls.accepted_range(name) in msg


@FAST
@given(case=st.sampled_from(ALL_FIELDS), value=st.sampled_from(["1.0", None, True, [1.0], 1j]))
def test_nonnumeric_values_raise(defaults, case, value):
    key, cls, name = case
    with pytest.raises(ConfigError) as exc:
        dataclasses.replace(defaults[key], **{name: value})
    assert repr(name) in str(exc.value) and "not a real number" in str(exc.value)


@FAST
@given(ratio=st.floats(min_value=1.0, max_value=10.0))
def test_slip_peak_must_lie_below_slip_max(defaults, ratio):
    m = defaults["motorcycle"]
    with pytest.raises(ConfigError, match="lambda_sm < lambda_max"):
        dataclasses.replace(m, lambda_sm=m.lambda_max * ratio)
    c = defaults["coupled_tire"]
    with pytest.raises(ConfigError, match="lambda_gm0 < x_max"):
        dataclasses.replace(c, lambda_gm0=c.x_max * ratio)
    with pytest.raises(ConfigError, match="lambda_sm0 < lambda_max"):
        dataclasses.replace(c, lambda_sm0=c.lambda_max * ratio)
    # The lateral peak of Table 2.1 is an angle; its ratio tan(lambda_gm) is compared.
    with pytest.raises(ConfigError, match=r"tan\(lambda_gm\) < gamma_ratio_max"):
        dataclasses.replace(m, gamma_ratio_max=m.lambda_gm_ratio / ratio)


def test_geometric_and_inertia_relations(defaults):
    with pytest.raises(ConfigError, match="l_b < l"):
        dataclasses.replace(defaults["motorcycle"], l_b=1.5)
    with pytest.raises(ConfigError, match="2 h < R_o"):
        dataclasses.replace(defaults["beam_spring"], h=0.07)
    with pytest.raises(ConfigError, match="triangle"):
        dataclasses.replace(defaults["motorcycle"], I_zz=200.0)
    with pytest.raises(ConfigError, match="positive definite"):
        dataclasses.replace(defaults["motorcycle"], I_xz=40.0)
    ok = dataclasses.replace(defaults["motorcycle"], I_xz=3.0)  # a realistic product
    assert ok.I_xz == 3.0
    with pytest.raises(ConfigError, match=r"'N' = 2\.5 is not an integer"):
        dataclasses.replace(defaults["beam_spring"], N=2.5)
    with pytest.raises(ConfigError, match=r"'nu' = 0\.5 is outside the accepted range \(-1, 0\.5\)"):
        dataclasses.replace(defaults["beam_spring"], nu=0.5)


# -- malformed files ------------------------------------------------------------------
def test_unknown_key_in_file_raises(tmp_path):
    data = _raw("motorcycle")
    data["values"]["lambda_zz"] = {"value": 1.0, "unit": "1", "source": "Table 2.1"}
    path = _write_toml(tmp_path / "m.toml", data)
    with pytest.raises(ConfigError) as exc:
        load_params(path)
    msg = str(exc.value)
    assert "'lambda_zz'" in msg and "accepted keys:" in msg and "lambda_sm" in msg and "m.toml" in msg


def test_missing_key_in_file_raises(tmp_path):
    data = _raw("bikebot")
    del data["values"]["I_wz"]
    path = _write_toml(tmp_path / "b.toml", data)
    with pytest.raises(ConfigError, match="missing parameter.*'I_wz'"):
        load_params(path)


@pytest.mark.parametrize("field_", ["value", "unit", "source"])
def test_value_table_without_required_field_raises(tmp_path, field_):
    data = _raw("psecr")
    del data["values"]["K_2"][field_]
    path = _write_toml(tmp_path / "p.toml", data)
    with pytest.raises(ConfigError, match=rf"\[values\.K_2\] is missing its '{field_}'"):
        load_params(path)


@pytest.mark.parametrize(
    ("key", "entry", "pattern"),
    [
        ("xi", {"value": 26.1, "unit": "kg", "source": "Table 2.1"}, "unit = 'kg' does not convert to 'rad'; accepted units: deg, rad"),
        ("m", {"value": "heavy", "unit": "kg", "source": "Table 2.1"}, "'m' value = 'heavy' is not a number"),
        ("m", {"value": -274.2, "unit": "kg", "source": "Table 2.1"}, r"'m' = -274\.2 kg is outside the accepted range \(0, inf\)"),
        ("xi", {"value": 95.0, "unit": "deg", "source": "Table 2.1"}, r"'xi' = 1\.65\d* rad \(95 deg\) is outside the accepted range \(0, 90\) deg"),
        ("J_s", {"value": 0.5, "unit": "kg m^2", "source": "assumed"}, "assumed.*no note"),
        ("m", {"value": 274.2, "unit": "kg", "source": "Table 2.1", "sorce": "x"}, "unknown field.*'sorce'"),
        ("m", 274.2, r"\[values\.m\] must be a table"),
    ],
)
def test_malformed_value_entries_raise(tmp_path, key, entry, pattern):
    data = _raw("motorcycle")
    data["values"][key] = entry
    path = tmp_path / "m.toml"
    if isinstance(entry, dict):
        _write_toml(path, data)
    else:  # a bare value instead of a table
        del data["values"][key]
        _write_toml(path, data)
        path.write_text(path.read_text().replace("[values.l_b]", f"[values]\n{key} = {entry!r}\n\n[values.l_b]", 1))
    with pytest.raises(ConfigError, match=pattern):
        load_params(path)


def test_meta_and_file_errors(tmp_path):
    data = _raw("motorcycle")
    data["meta"]["table"] = "Table 9.9"
    with pytest.raises(ConfigError, match="'Table 9.9' is not a known parameter table"):
        load_params(_write_toml(tmp_path / "a.toml", data))
    del data["meta"]
    with pytest.raises(ConfigError, match=r"missing \[meta\] table"):
        load_params(_write_toml(tmp_path / "b.toml", data))
    bad = tmp_path / "c.toml"
    bad.write_text("[meta\ntable = ")
    with pytest.raises(ConfigError, match="not valid TOML"):
        load_params(bad)
    with pytest.raises(ConfigError, match="does not exist"):
        load_params(tmp_path / "absent.toml")
    with pytest.raises(ConfigError, match="accepted names: motorcycle, coupled_tire"):
        load_params("scooter")


def test_custom_file_with_changed_value_loads(tmp_path):
    data = _raw("rider_bicycle")
    data["values"]["m_h"]["value"] = 80.0
    data["values"]["m_h"]["source"] = "measured"
    p = load_params(_write_toml(tmp_path / "r.toml", data))
    assert type(p) is RiderBicycleParams and p.m_h == 80.0 and p.source("m_h") == "measured"
