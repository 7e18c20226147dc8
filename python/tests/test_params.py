"""Tests of vesph.params: layered YAML parameters, validation messages, generated reference."""
import math
from pathlib import Path

import pytest

from vesph.params import SCHEMA, SCHEME_KEYS, ParameterError, Params, load_params, markdown_reference

DOCS = Path(__file__).resolve().parents[2] / "docs" / "parameters.md"


def write(tmp_path, text, name="params.yml"):
    path = tmp_path / name
    path.write_text(text)
    return path


def error(**kwargs):
    with pytest.raises(ParameterError) as info:
        load_params(**kwargs)
    return str(info.value)


def test_defaults_cover_schema():
    p = load_params()
    assert isinstance(p, Params)
    assert p["hydro.gamma"] == pytest.approx(5 / 3)
    assert p["scheme.name"] == "disph"
    assert p["time.dt_max"] == math.inf
    assert p["problem.name"] is None
    flat = p.as_flat_dict()
    for sec, keys in SCHEMA.items():
        for key in keys:
            assert f"{sec}.{key}" in flat
    assert p.section("hydro")["kernel"] == "auto"


def test_unknown_key_reports_line_and_suggestion(tmp_path):
    path = write(tmp_path, "time:\n  end: 1.0\n\nhydro:\n  eta: 1.2\n\n  gama: 1.4\n")
    msg = error(path=path)
    assert f"{path}:7:" in msg
    assert "unknown key 'hydro.gama'" in msg
    assert "did you mean 'hydro.gamma'?" in msg


def test_wrong_type_reports_line(tmp_path):
    path = write(tmp_path, "time:\n  end: 1.0\nhydro:\n  gamma: abc\n")
    msg = error(path=path)
    assert f"{path}:4:" in msg
    assert "hydro.gamma must be a float, got str 'abc'" in msg


@pytest.mark.parametrize("value", ["1.0", "1", "0.5", "-2"])
def test_gamma_at_most_one_rejected(value):
    msg = error(text=f"hydro:\n  gamma: {value}\n")
    assert "<string>:2:" in msg
    assert "hydro.gamma must be > 1" in msg


def test_nan_rejected():
    msg = error(text="hydro:\n  gamma: .nan\n")
    assert "hydro.gamma" in msg and "nan" in msg
    assert "<string>:2:" in msg


def test_inf_only_where_allowed():
    assert load_params(text="time:\n  dt_max: .inf\n")["time.dt_max"] == math.inf
    assert "time.end" in error(text="time:\n  end: .inf\n")


def test_type_rules():
    assert load_params(text="hydro:\n  gamma: 2\n")["hydro.gamma"] == 2.0
    assert isinstance(load_params(text="hydro:\n  gamma: 2\n")["hydro.gamma"], float)
    assert load_params(text="hydro:\n  h_tolerance: 1e-7\n")["hydro.h_tolerance"] == 1e-7
    assert "must be a float, got bool" in error(text="hydro:\n  gamma: true\n")
    assert "must be an int" in error(text="time:\n  max_steps: 10.5\n")
    assert "must be an int, got bool" in error(text="time:\n  max_steps: true\n")
    assert load_params(text="time:\n  max_steps: 100.0\n")["time.max_steps"] == 100
    assert "output.plot must be a bool" in error(text="output:\n  plot: 1\n")
    assert "problem.dim must be one of 1, 2, 3" in error(text="problem:\n  dim: 4\n")
    assert "hydro.kernel must be one of" in error(text="hydro:\n  kernel: gaussian\n")
    assert "time.cfl must be in (0, 1]" in error(text="time:\n  cfl: 1.5\n")
    assert load_params(text="problem:\n  name: sod\n")["problem.name"] == "sod"


def test_malformed_yaml_reports_line(tmp_path):
    path = write(tmp_path, "time:\n  end: 1.0\nhydro:\n  gamma: [1.4\n  eta: 1.2\n")
    msg = error(path=path)
    assert "malformed YAML" in msg
    assert f"{path}:" in msg
    line = int(msg.split(f"{path}:")[1].split(":")[0])
    assert 4 <= line <= 6


def test_duplicate_key_rejected(tmp_path):
    path = write(tmp_path, "hydro:\n  gamma: 1.4\n  eta: 1.2\n  gamma: 1.5\n")
    msg = error(path=path)
    assert f"{path}:4:" in msg
    assert "duplicate key 'hydro.gamma'" in msg


def test_duplicate_section_rejected():
    msg = error(text="hydro:\n  gamma: 1.4\ntime:\n  end: 1\nhydro:\n  eta: 1.2\n")
    assert "<string>:5:" in msg and "duplicate section 'hydro'" in msg


def test_unknown_section_rejected():
    msg = error(text="time:\n  end: 1.0\nhydrp:\n  gamma: 1.4\n")
    assert "<string>:3:" in msg
    assert "unknown section 'hydrp'" in msg and "did you mean 'hydro'?" in msg


def test_top_level_and_section_must_be_mappings():
    assert "top level must be a mapping" in error(text="- hydro\n- time\n")
    msg = error(text="time:\n  end: 1\nhydro: 1.4\n")
    assert "<string>:3:" in msg and "section 'hydro' must be a mapping" in msg
    assert load_params(text="").as_flat_dict() == load_params().as_flat_dict()
    assert load_params(text="hydro:\n")["hydro.gamma"] == pytest.approx(5 / 3)


def test_scheme_specific_keys_accepted_for_their_scheme():
    p = load_params(text="scheme:\n  name: pa\n  alpha: 0.5\n  z_update: evolve\n")
    assert p["scheme.alpha"] == 0.5 and p["scheme.z_update"] == "evolve"
    assert p["scheme.relaxation"] == "log"
    assert "scheme.omega" not in p.as_flat_dict()
    v = load_params(text="scheme:\n  name: volume\n  omega: 1.5\n  tolerance: 1e-2\n")
    assert v["scheme.omega"] == 1.5 and v["scheme.tolerance"] == 1e-2
    assert v.section("scheme") == {"name": "volume", "solver": "sor", "omega": 1.5, "sweeps": 2,
                                   "max_sweeps": 1000, "tolerance": 1e-2, "h_mode": "adaptive",
                                   "volume_floor": 0.25}
    assert load_params().section("scheme") == {"name": "disph", "law": "notes"}
    assert load_params(text="scheme:\n  name: ssph\n").section("scheme") == {"name": "ssph"}


def test_scheme_specific_keys_rejected_for_another_scheme():
    msg = error(text="scheme:\n  name: pa\n  omega: 1.5\n")
    assert "<string>:3:" in msg and "scheme.omega" in msg and "volume" in msg and "'pa'" in msg
    msg = error(text="scheme:\n  alpha: 0.5\n")  # default scheme disph
    assert "scheme.alpha" in msg and "pa" in msg and "disph" in msg
    msg = error(text="scheme:\n  name: pa\n  alpha: 0.5\n", overrides=["scheme.name=volume"])
    assert "scheme.alpha" in msg and "belongs to scheme pa" in msg
    assert "scheme.alpha must be in (0, 1]" in error(text="scheme:\n  name: pa\n  alpha: 0\n")
    assert "did you mean 'scheme.omega'" in error(text="scheme:\n  name: volume\n  omgea: 1\n")


def test_layering_set_over_file_over_problem_over_schema(tmp_path):
    path = write(tmp_path, "hydro:\n  gamma: 1.5\n  eta: 1.3\ntime:\n  end: 0.3\n")
    defaults = {"hydro.gamma": 1.4, "time.end": 0.25, "output.snapshots": 20, "hydro.eta": 1.1}
    p = load_params(path=path, overrides=["hydro.gamma=1.6", "scheme.name=pa", "viscosity.balsara=off"],
                    problem_defaults=defaults)
    assert p["hydro.gamma"] == 1.6          # --set beats file
    assert p["time.end"] == 0.3             # file beats problem defaults
    assert p["hydro.eta"] == 1.3
    assert p["output.snapshots"] == 20      # problem defaults beat schema defaults
    assert p["time.cfl"] == 0.3             # schema default
    assert p["scheme.name"] == "pa" and p["scheme.alpha"] == 0.25
    assert p["viscosity.balsara"] == "off"
    assert load_params(problem_defaults=defaults)["hydro.gamma"] == 1.4


def test_problem_defaults_validated():
    assert "problem defaults" in error(problem_defaults={"hydro.gamma": 0.5})
    assert "hydro.gama" in error(problem_defaults={"hydro.gama": 1.4})
    assert "section.key" in error(problem_defaults={"gamma": 1.4})


def test_bad_set_syntax_names_argument():
    for arg in ["hydro.gamma", "gamma=1.4", "=1.4", "hydro.=1", "a.b.c=1"]:
        msg = error(overrides=[arg])
        assert arg in msg
    msg = error(overrides=["hydro.gama=1.4"])
    assert "hydro.gama=1.4" in msg and "did you mean 'hydro.gamma'?" in msg
    assert "hydro.gamma must be a float" in error(overrides=["hydro.gamma=abc"])
    assert load_params(overrides=["output.dir=123"])["output.dir"] == "123"


def test_balsara_accepts_booleans():
    assert load_params(text="viscosity:\n  balsara: true\n")["viscosity.balsara"] == "on"
    assert load_params(text="viscosity:\n  balsara: false\n")["viscosity.balsara"] == "off"
    assert load_params(text="viscosity:\n  balsara: 'on'\n")["viscosity.balsara"] == "on"
    assert load_params(text="viscosity:\n  balsara: auto\n")["viscosity.balsara"] == "auto"
    assert load_params(overrides=["viscosity.balsara=on"])["viscosity.balsara"] == "on"
    assert load_params(overrides=["viscosity.balsara=false"])["viscosity.balsara"] == "off"
    assert "viscosity.balsara must be one of" in error(text="viscosity:\n  balsara: maybe\n")


def test_dissipation_strengths_take_a_number_or_the_schemes_own():
    """viscosity.alpha and conduction.alpha: auto (the default) is the scheme's own value, from the
    engine's catalogue, and the family's under gravity; a number is kept; anything else is refused."""
    from vesph.params import scheme_value

    for name in ("viscosity.alpha", "conduction.alpha"):
        sec, key = name.split(".")
        k = SCHEMA[sec][key]
        assert k.default == "auto" and set(k.scheme_own) == set(SCHEME_KEYS)
        assert load_params()[name] == "auto"
        assert load_params(overrides=[f"{name}=auto"])[name] == "auto"
        assert load_params(text=f"{sec}:\n  {key}: 2\n")[name] == 2.0
        assert f"{name} must be a float or auto, got str 'strong'" in error(overrides=[f"{name}=strong"])
        assert f"{name} must be >= 0" in error(overrides=[f"{name}=-1"])
        for scheme, own in k.scheme_own.items():
            assert scheme_value(k, "auto", scheme) == own
            assert scheme_value(k, "auto", scheme, gravity=True) == k.gravity_own
            assert scheme_value(k, 0.5, scheme) == 0.5
    # ssph takes SWIFT minimal's alpha (formulations.md section 5)
    assert SCHEMA["viscosity"]["alpha"].scheme_own["ssph"] == 0.8


def test_to_yaml_round_trips():
    p = load_params(text="problem:\n  name: sod\nscheme:\n  name: pa\n  alpha: 0.5\n",
                    overrides=["viscosity.balsara=off", "hydro.gamma=1.4", "output.plot=false"])
    text = p.to_yaml()
    q = load_params(text=text)
    assert q.as_flat_dict() == p.as_flat_dict()
    assert q == p
    d = load_params()
    assert load_params(text=d.to_yaml()).as_flat_dict() == d.as_flat_dict()


def test_committed_reference_matches_schema():
    assert DOCS.read_text(encoding="utf-8") == markdown_reference()


def test_every_schema_key_in_reference():
    ref = markdown_reference()
    for sec, keys in SCHEMA.items():
        assert f"## `{sec}`" in ref
        for key in keys:
            assert f"`{sec}.{key}`" in ref
    for scheme, keys in SCHEME_KEYS.items():
        part = ref.split(f"### `scheme.name: {scheme}`")[1].split("###")[0]
        for key in keys:
            assert f"`scheme.{key}`" in part


def test_the_example_parameter_files_load():
    from pathlib import Path

    for f in sorted((Path(__file__).parents[2] / "examples").glob("*.yml")):
        p = load_params(path=f)
        assert p["problem.name"], f


def test_scheme_pages_hold_the_engine_settings_table():
    """docs/schemes/NAME.md lists the scheme's settings as the engine's table has them
    (regenerate with `python -m vesph.params --scheme-docs docs/schemes`)."""
    from vesph.params import scheme_settings_block

    for name, keys in SCHEME_KEYS.items():
        if keys:
            page = (DOCS.parent / "schemes" / f"{name}.md").read_text(encoding="utf-8")
            assert scheme_settings_block(name) in page, name


def test_engine_settings_are_the_schema_defaults_and_checked_by_the_engine():
    """The engine's settings table is the one source: params' defaults are its defaults, and the
    engine itself refuses unknown keys, wrong types and values outside the rules."""
    import numpy as np

    from vesph import _engine
    from vesph.errors import InputError

    for d in _engine.settings():
        if d["public"]:
            sec, key = d["name"].split(".")
            assert SCHEMA[sec][key].default == d["default"], d["name"]
    for s in _engine.schemes():
        assert {k["name"]: k["default"] for k in s["keys"]} == {k: v.default for k, v in SCHEME_KEYS[s["name"]].items()}
    x = np.linspace(0, 1, 20, endpoint=False)[:, None]

    def engine(settings):
        return _engine.Engine(1, x, np.zeros_like(x), np.ones(20), np.ones(20), [0.0], [1.0], [True],
                              settings=settings)

    for settings, message in [({"hydro.gama": 1.4}, "hydro.gama is not a setting of the engine"),
                              ({"hydro.gamma": "big"}, "hydro.gamma must be a number"),
                              ({"time.cfl": 2.0}, r"time.cfl must be in \(0, 1\], got 2"),
                              ({"scheme.alpha": 0.1}, "scheme.alpha is not a setting of scheme disph"),
                              ({"scheme.name": "volume", "scheme.solver": "gmres"},
                               "scheme.solver must be one of sor, cg, got 'gmres'"),
                              ({"viscosity.alpha": "on"}, "viscosity.alpha must be a number or auto, got 'on'"),
                              ({"conduction.alpha": -1.0}, "conduction.alpha must be >= 0, got -1")]:
        with pytest.raises(InputError, match=message):
            engine(settings)
    e = engine({"scheme.name": "pa", "scheme.alpha": 0.5, "hydro.gamma": 1.4})
    assert e.scheme == "pa" and e.kernel == "cubic"
    assert engine({"scheme.name": "volume"}).kernel == "wendland-c4"   # auto: the scheme's kernel
