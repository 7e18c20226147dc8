"""Property tests: malformed input gives the documented error type and nothing else.

- any text handed to vesph.params.load_params either loads or raises ParameterError;
- any file handed to read_snapshot (and the run's initial-conditions loader) either
  loads or raises a ValueError that names the file.
"""

import h5py
import numpy as np
import pytest
import yaml

hypothesis = pytest.importorskip("hypothesis")
from hypothesis import HealthCheck, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

from vesph.params import SCHEMA, ParameterError, load_params  # noqa: E402
from vesph.snapshot import SnapshotError, read_snapshot, write_snapshot  # noqa: E402

# database=None: nothing is written into the work tree (no .hypothesis/ folder)
FAST = settings(max_examples=150, deadline=None, database=None,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])

# ---------------------------------------------------------------------------------------------- YAML

FRAGMENTS = [
    "problem:", "  name: sod", "  dim: 2", "hydro:", "  gamma: 1.4", "  gamma: [1", "time:", "  end: .inf",
    "  end: -1e5", "scheme:", "  name: pa", "  alpha: 0.3", "  alpha: 1e-400", "viscosity:", "  balsara: yes",
    ": x", "- a", "[", "]", "{", "}", "{a: 1}", "&a x", "*a", "*b", "<<: *a", "? complex", "!!python/object:os.system",
    "!!binary AAAA", "!!float abc", "!!int 1.5", "!!timestamp 2001-13-45", "%YAML 1.2", "%TAG ! tag:x,2000:", "---",
    "...", "\t", "  \t  key: 1", "|", ">-", "'unclosed", '"\\x"', "~", "null", "1: 2", "[1, 2]: 3", "{x: y}: 1",
    "\x00", "\ufeff", "\x85", "run:\n  threads: 99999999999999999999999999", "output:\n  snapshots: 1.5",
    "problem:\n  name:\n    - a", "initial_conditions:\n  file: 3", "hydro:\n  kernel: !!str", "time: 5",
]
FRAGMENTS = [f for f in FRAGMENTS if not yaml.reader.Reader.NON_PRINTABLE.search(f)]


def _check_params(text):
    try:
        load_params(text=text)
    except ParameterError:
        pass


# characters the YAML reader refuses outright (control characters and the like), tested separately
NON_PRINTABLE = yaml.reader.Reader.NON_PRINTABLE
printable_text = st.text(max_size=300).map(lambda s: NON_PRINTABLE.sub("", s))


@FAST
@given(printable_text)
def test_any_text_loads_or_raises_parameter_error(text):
    _check_params(text)


@pytest.mark.parametrize("text", ["\x1f", "problem:\n  name: \x07", "\x00"])
def test_control_characters_raise_parameter_error(text):
    with pytest.raises(ParameterError):
        load_params(text=text)


@FAST
@given(st.lists(st.sampled_from(FRAGMENTS), max_size=12))
def test_yaml_like_fragments_load_or_raise_parameter_error(lines):
    _check_params("\n".join(lines))


values = st.recursive(
    st.none() | st.booleans() | st.integers() | st.floats(allow_nan=True, allow_infinity=True)
    | st.text(max_size=8),
    lambda kids: st.lists(kids, max_size=3) | st.dictionaries(st.text(max_size=5), kids, max_size=3),
    max_leaves=6)
section_names = st.sampled_from(sorted(SCHEMA) + ["bogus"])
key_names = st.sampled_from(sorted({k for ks in SCHEMA.values() for k in ks}) + ["alpha", "solver", "x"])


@FAST
@given(st.dictionaries(section_names, st.dictionaries(key_names, values, max_size=4) | values, max_size=4))
def test_well_formed_yaml_of_any_values_loads_or_raises_parameter_error(doc):
    _check_params(yaml.safe_dump(doc, allow_unicode=True))


@FAST
@given(st.text(max_size=40).map(lambda s: NON_PRINTABLE.sub("", s)))
def test_any_set_override_loads_or_raises_parameter_error(arg):
    try:
        load_params(overrides=[arg])
    except ParameterError:
        pass


# ---------------------------------------------------------------------------------------------- HDF5


def _expect_clean(path):
    try:
        read_snapshot(path)
    except SnapshotError as e:
        assert str(path) in str(e)
    from vesph.run import problem_from_snapshot

    try:
        problem_from_snapshot(path, load_params(overrides=[f"initial_conditions.file={path}"]))
    except ValueError as e:
        assert str(path) in str(e), e


@FAST
@given(st.binary(max_size=2048), st.booleans())
def test_arbitrary_bytes_are_refused_with_a_value_error(tmp_path, data, signature):
    path = tmp_path / "junk.hdf5"
    path.write_bytes((b"\x89HDF\r\n\x1a\n" if signature else b"") + data)
    with pytest.raises(SnapshotError, match="junk.hdf5"):
        read_snapshot(path)
    _expect_clean(path)


@pytest.fixture
def good_snapshot(tmp_path):
    n = 20
    rng = np.random.default_rng(1)
    arrays = {"positions": rng.random((n, 2)), "velocities": np.zeros((n, 2)), "masses": np.full(n, 0.05),
              "internal_energies": np.ones(n), "smoothing_lengths": np.full(n, 0.3),
              "ids": np.arange(n, dtype=np.uint64)}
    return write_snapshot(tmp_path / "good.hdf5", arrays, time=0.0, dim=2, box_lo=[0, 0], box_hi=[1, 1],
                          periodic=[True, True], scheme="ssph", kernel="cubic", gamma=1.4)


@FAST
@given(data=st.data())
def test_truncated_snapshots_are_refused_with_a_value_error(good_snapshot, data, tmp_path):
    raw = good_snapshot.read_bytes()
    cut = data.draw(st.integers(0, len(raw) - 1))
    path = tmp_path / "cut.hdf5"
    path.write_bytes(raw[:cut])
    with pytest.raises(SnapshotError, match="cut.hdf5"):
        read_snapshot(path)


ATTRS = ["Dimension", "BoxSize", "Time", "BoxLow", "CoordinateOffset", "Periodic", "MassTable",
         "NumFilesPerSnapshot", "Flag_Entropy_ICs"]
DATASETS = ["Coordinates", "Velocities", "Masses", "InternalEnergies", "SmoothingLengths", "ParticleIDs",
            "InternalEnergy", "Densities"]
junk_values = st.one_of(
    st.integers(-5, 5), st.floats(allow_nan=True, allow_infinity=True),
    st.text(max_size=5).map(lambda s: s.replace("\x00", "")),     # HDF5 strings cannot hold NUL
    st.lists(st.floats(-3, 3), min_size=0, max_size=4).map(np.array),
    st.just(np.zeros((2, 2))), st.just(np.array([b"ab", b"c"])))
junk_data = st.one_of(
    st.integers(0, 30).map(lambda n: np.ones(n)), st.integers(0, 30).map(lambda n: np.ones((n, 3))),
    st.just(np.ones((20, 1))), st.just(np.ones((20, 3, 2))), st.just(np.array([b"x"] * 20)),
    st.just(np.full(20, np.nan)), st.just(np.ones(20, dtype=np.complex128)))


@FAST
@given(st.dictionaries(st.sampled_from(ATTRS), junk_values | st.none(), max_size=3),
       st.dictionaries(st.sampled_from(DATASETS), junk_data | st.none(), max_size=3),
       st.sampled_from([None, "Header", "PartType0"]))
def test_snapshots_with_damaged_contents_load_or_raise_a_value_error(good_snapshot, tmp_path, attrs, datasets,
                                                                     drop):
    path = tmp_path / "damaged.hdf5"
    path.write_bytes(good_snapshot.read_bytes())
    with h5py.File(path, "r+") as f:
        for k, v in attrs.items():
            if k in f["Header"].attrs:
                del f["Header"].attrs[k]
            if v is not None:
                f["Header"].attrs[k] = v
        for k, v in datasets.items():
            if k in f["PartType0"]:
                del f["PartType0"][k]
            if v is not None:
                f["PartType0"][k] = v
        if drop:
            del f[drop]
    _expect_clean(path)
