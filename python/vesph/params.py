"""Run parameters of vesph: schema, layered YAML loading, validation, Markdown reference.

Layers, later wins: schema defaults < problem defaults < YAML file < ``--set section.key=value``.
``python -m vesph.params`` prints the Markdown reference (docs/parameters.md).
"""
from __future__ import annotations

import difflib
import math
import numbers
import os
import re
import warnings
from collections import namedtuple
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Dict, Optional

import yaml

from . import _engine
from .errors import InputError

__all__ = ["ParameterError", "Params", "Key", "SCHEMA", "SCHEME_KEYS", "load_params", "for_target",
           "markdown_reference"]


class ParameterError(InputError):
    """Invalid parameters; the message names the dotted key and, for files, ``FILE:LINE``.

    An :class:`vesph.errors.InputError`, hence also a ``ValueError``."""


Check = namedtuple("Check", "desc ok")  # desc for errors and docs ("> 1", "in (0, 1]"); ok(value) -> bool


def _bound(lo, hi=math.inf, lo_closed=False, hi_closed=True):
    """Check lo < v (lo <= v if lo_closed) and v <= hi (v < hi unless hi_closed)."""
    desc = f"{'>=' if lo_closed else '>'} {lo}" if hi == math.inf else f"in ({lo}, {hi}{']' if hi_closed else ')'}"
    return Check(desc, lambda v: (v >= lo if lo_closed else v > lo) and (v <= hi if hi_closed else v < hi))


@dataclass(frozen=True)
class Key:
    """One parameter. ``type`` is "float", "int", "bool" or "str"."""
    type: str
    default: Any
    doc: str
    choices: Optional[tuple] = None
    check: Optional[Check] = None
    allow_inf: bool = False             # float keys: accept +-inf (NaN is never accepted)
    bool_as: Optional[tuple] = None     # str keys: (value for false, value for true) for YAML booleans
    variants: Optional[dict] = None     # scheme.name: {choice: {key: Key}} of choice-dependent keys
    scheme_own: Optional[dict] = None   # float keys that take "auto": {scheme: the value auto means}
    gravity_own: Optional[float] = None  # ... and what it means for every scheme under gravity


def _engine_key(d: dict) -> Key:
    """A Key from one entry of the engine's settings tables (vesph._engine.settings() and schemes())."""
    check = None
    if "range" in d:
        lo, lo_closed, hi, hi_closed = (int(v) if isinstance(v, float) and v.is_integer() else v
                                        for v in d["range"])
        check = _bound(lo, hi, lo_closed=lo_closed, hi_closed=hi_closed)
    return Key(d["type"], d["default"], d["doc"], choices=tuple(d["choices"]) if "choices" in d else None,
               check=check, allow_inf=d["allow_inf"], bool_as=tuple(d["bool_words"]) if d["bool_words"] else None,
               scheme_own=d.get("scheme_own"), gravity_own=d.get("gravity_own"))


def scheme_value(key: Key, value: Any, scheme: str, gravity: bool = False) -> Any:
    """`value` of `key`, with the word of a key that takes one for the scheme's own value (its
    default, ``auto``) replaced by what it means for `scheme` (the engine's catalogue)."""
    if key.scheme_own is None or value != key.default:
        return value
    return key.gravity_own if gravity else key.scheme_own[scheme]


#: the engine's schemes (name, summary, weight, default_kernel, keys), in its order
#: (crates/vesph-core/src/scheme/catalogue.rs)
SCHEMES: Dict[str, dict] = {s["name"]: s for s in _engine.schemes()}

#: each scheme's own keys (scheme.KEY), from the engine's tables
SCHEME_KEYS: Dict[str, Dict[str, Key]] = {
    name: {k["name"]: _engine_key(k) for k in s["keys"]} for name, s in SCHEMES.items()}


def scheme_info(name: str) -> dict:
    """The engine's description of scheme `name` (see SCHEMES)."""
    return SCHEMES[name]


SCHEMA: Dict[str, Dict[str, Key]] = {
    "problem": {
        "name": Key("str", None, "built-in problem generator, e.g. sod, strong-shock"),
        "dim": Key("int", 1, "number of spatial dimensions", choices=(1, 2, 3)),
        "resolution": Key("int", 0, "particles across the problem's reference length, e.g. the left half "
                          "of a shock tube; 0 = problem default", check=_bound(0, lo_closed=True)),
        "test": Key("int", 1, "which of Toro's (2009) five Riemann problems `riemann` runs (its states, "
                    "and its end time as the default of time.end); ignored by every other problem",
                    choices=(1, 2, 3, 4, 5)),
    },
    "initial_conditions": {
        "file": Key("str", None, "HDF5 file in the SWIFT/GADGET layout to start from instead of a problem"),
    },
    "time": {
        "end": Key("float", 0.2, "end time of the run", check=_bound(0)),
        "max_steps": Key("int", 10000000, "stop after this many steps", check=_bound(0)),
    },
    "output": {
        "dir": Key("str", "out", "output directory"),
        "snapshots": Key("int", 10, "number of snapshot intervals; snapshots at t=0 and every end/snapshots, "
                         "the last exactly at time.end", check=_bound(1, lo_closed=True)),
        "plot": Key("bool", True, "write OUT/PROBLEM.png of the final state: for a shock tube its profiles "
                    "against the exact solution (grey bands: outside the L1 window), for any other run the "
                    "density of the last snapshot as `vesph plot` draws it (a profile in 1-D, a map in 2-D, "
                    "slice and projection in 3-D); `vesph plot` and `vesph movie` draw any snapshot"),
        "distributed": Key("bool", False, "under MPI, every rank writes its own particles to "
                           "snapshot_NNNN.R.hdf5 and snapshot_NNNN.hdf5 is a master file of virtual datasets "
                           "over them (SWIFT's distributed snapshots), and likewise for checkpoints; false "
                           "gathers every particle to rank 0, which writes one file sorted by ID"),
        "checkpoint_every": Key("int", 0, "write a checkpoint every N steps into OUT/checkpoints; 0 = never",
                                check=_bound(0, lo_closed=True)),
        "checkpoint_minutes": Key("float", 0.0, "write a checkpoint every M minutes of wall-clock time; 0 = never",
                                  check=_bound(0, lo_closed=True)),
        "log_every": Key("int", 0, "print a line on stdout every N steps (step, t, dt, total energy and its "
                         "drift, smoothing-length and solver iterations, as in steps.csv), also with --quiet; "
                         "0 = no per-step printing",
                         check=_bound(0, lo_closed=True)),
    },
    # hydro, viscosity, run and scheme: the engine's settings table, added below
}

# the engine's own keys (crates/vesph-core/src/sim/config.rs), each written there once
for _d in _engine.settings():
    if _d["public"]:
        _section, _key = _d["name"].split(".")
        SCHEMA.setdefault(_section, {})[_key] = _engine_key(_d)
SCHEMA = {sec: SCHEMA[sec] for sec in ("problem", "initial_conditions", "time", "output", "hydro", "viscosity",
                                         "conduction", "gravity", "external", "run", "scheme")}
SCHEMA["scheme"]["name"] = Key("str", SCHEMA["scheme"]["name"].default, SCHEMA["scheme"]["name"].doc,
                               choices=tuple(SCHEME_KEYS), variants=SCHEME_KEYS)


#: keys that were removed: dotted -> (their old default, why). Files written before (parameters_used.yml,
#: checkpoints) still load when they hold the old default; any other value is an error saying why.
REMOVED: Dict[str, tuple] = {
    "run.seed": (0, "no problem generator draws random numbers, so the seed never changed a run; delete the key"),
}


class _Loader(yaml.SafeLoader):
    """SafeLoader that also reads 1e-6 and 1e7 as floats (YAML 1.1 wants a dot and a signed exponent)."""


_Loader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"^[-+]?(?:[0-9][0-9_]*(?:\.[0-9_]*)?|\.[0-9_]+)[eE][-+]?[0-9]+$"), list("-+0123456789."))


def _yaml_nodes(text: str, fname: str):
    """(root node, loader) of a single YAML document; malformed YAML becomes a ParameterError."""
    try:
        loader = _Loader(text)
        return loader.get_single_node(), loader
    except yaml.MarkedYAMLError as e:
        mark = e.problem_mark or e.context_mark
        line = f":{mark.line + 1}" if mark else ""
        what = ", ".join(str(x) for x in (e.context, e.problem) if x)
        raise ParameterError(f"{fname}{line}: malformed YAML: {what}") from None
    except yaml.YAMLError as e:
        raise ParameterError(f"{fname}: malformed YAML: {e}") from None


def _construct(loader, node, where: str, dotted: str):
    try:
        return loader.construct_object(node, deep=True)
    except yaml.YAMLError as e:
        raise ParameterError(f"{where}: {dotted}: {getattr(e, 'problem', None) or e}") from None


def _file_entries(text: str, fname: str):
    """Entries (dotted, value, key_where, value_where, raw) of a YAML parameter document."""
    root, loader = _yaml_nodes(text, fname)
    at = lambda n: f"{fname}:{n.start_mark.line + 1}"
    if root is None or (isinstance(root, yaml.ScalarNode) and root.tag.endswith(":null")):
        return []
    if not isinstance(root, yaml.MappingNode):
        raise ParameterError(f"{at(root)}: the top level must be a mapping of sections")
    out, seen = [], {}
    for knode, snode in root.value:
        sec = str(_construct(loader, knode, at(knode), "section name"))
        if sec in seen:
            raise ParameterError(f"{at(knode)}: duplicate section '{sec}' (first at line {seen[sec]})")
        seen[sec] = knode.start_mark.line + 1
        _section_schema(sec, at(knode))
        if isinstance(snode, yaml.ScalarNode) and snode.tag.endswith(":null"):
            continue
        if not isinstance(snode, yaml.MappingNode):
            raise ParameterError(f"{at(snode)}: section '{sec}' must be a mapping of keys")
        keys = {}
        for kn, vn in snode.value:
            key = str(_construct(loader, kn, at(kn), f"key in section '{sec}'"))
            dotted = f"{sec}.{key}"
            if key in keys:
                raise ParameterError(f"{at(kn)}: duplicate key '{dotted}' (first at line {keys[key]})")
            keys[key] = kn.start_mark.line + 1
            out.append((dotted, _construct(loader, vn, at(vn), dotted), at(kn), at(vn), None))
    return out


def _override_entry(arg: str):
    where = f"--set {arg}"
    name, eq, raw = arg.partition("=")
    sec, dot, key = name.strip().partition(".")
    if not eq or not dot or not sec or not key or "." in key:
        raise ParameterError(f"{where}: expected section.key=value, e.g. hydro.gamma=1.4")
    node, loader = _yaml_nodes(raw, where)
    value = None if node is None else _construct(loader, node, where, name.strip())
    return (name.strip(), value, where, where, raw.strip())


def _suggest(word, options) -> str:
    close = difflib.get_close_matches(str(word), list(options), n=1)
    return f" (did you mean '{close[0]}'?)" if close else ""


def _section_schema(sec, where):
    if sec not in SCHEMA:
        raise ParameterError(f"{where}: unknown section '{sec}'{_suggest(sec, SCHEMA)}")
    return SCHEMA[sec]


def _lookup(dotted: str, where: str, scheme: str) -> Key:
    sec, _, key = dotted.partition(".")
    keys = _section_schema(sec, where)
    if key in keys:
        return keys[key]
    if sec == "scheme":
        if key in SCHEME_KEYS[scheme]:
            return SCHEME_KEYS[scheme][key]
        owners = [s for s, ks in SCHEME_KEYS.items() if key in ks]
        if owners:
            raise ParameterError(f"{where}: key '{dotted}' belongs to scheme {' / '.join(owners)}, "
                                 f"not to the chosen scheme '{scheme}'")
        options = {"name", *(k for ks in SCHEME_KEYS.values() for k in ks)}
    else:
        options = keys
    close = difflib.get_close_matches(key, list(options), n=1)
    hint = f" (did you mean '{sec}.{close[0]}'?)" if close else ""
    raise ParameterError(f"{where}: unknown key '{dotted}'{hint}")


_TYPE_NAMES = {"float": "a float", "int": "an int", "bool": "a bool", "str": "a string"}


def _coerce(dotted: str, k: Key, v: Any, where: str, raw: Optional[str]) -> Any:
    def fail(what):
        raise ParameterError(f"{where}: {dotted} {what}")
    if k.type == "str" and raw is not None and not isinstance(v, (str, type(None))) \
            and not (isinstance(v, bool) and k.bool_as):
        v = raw                                   # --set output.dir=123 means the string "123"
    got = "null" if v is None else f"{type(v).__name__} {v!r}"
    bad = lambda: fail(f"must be {_TYPE_NAMES[k.type]}, got {got}")
    if v is None and k.default is None:
        return None
    if k.scheme_own is not None and v == k.default:      # the word: the scheme's own value
        return v
    if k.type == "float":
        if isinstance(v, bool) or not isinstance(v, numbers.Real):
            if k.scheme_own is not None:
                fail(f"must be a float or {k.default}, got {got}")
            bad()
        v = float(v)
        if math.isnan(v) or (math.isinf(v) and not k.allow_inf):
            fail(f"must be a finite float, got {v!r}")
    elif k.type == "int":
        if isinstance(v, float) and v.is_integer():
            v = int(v)
        if isinstance(v, bool) or not isinstance(v, numbers.Integral):
            bad()
        v = int(v)
    elif k.type == "bool":
        if not isinstance(v, bool):
            bad()
    elif k.type == "str":
        if isinstance(v, bool) and k.bool_as:
            v = k.bool_as[v]
        if not isinstance(v, str):
            bad()
    if k.choices is not None and v not in k.choices:
        fail(f"must be one of {', '.join(map(str, k.choices))}, got {v!r}")
    if k.check is not None and not k.check.ok(v):
        fail(f"must be {k.check.desc}, got {v!r}")
    return v


class Params:
    """Validated parameters. Look up with ``p["hydro.gamma"]``; no attribute access to keys."""

    def __init__(self, values: Dict[str, Any], origin: Optional[Dict[str, str]] = None):
        self._values = dict(values)
        #: the keys set explicitly (by a file, a text or an override, not by a default), each with
        #: where it was set ("FILE:LINE", "--set ..."); what a restart may not silently replace
        self.origin: Dict[str, str] = dict(origin or {})

    def __getitem__(self, dotted: str) -> Any:
        try:
            return self._values[dotted]
        except KeyError:
            raise KeyError(f"no parameter '{dotted}'{_suggest(dotted, self._values)}") from None

    def __contains__(self, dotted) -> bool:
        return dotted in self._values

    def __eq__(self, other) -> bool:
        return isinstance(other, Params) and other._values == self._values

    def get(self, dotted: str, default: Any = None) -> Any:
        return self._values.get(dotted, default)

    def section(self, name: str) -> Dict[str, Any]:
        """The keys of one section as a new dict, e.g. ``p.section("hydro")["gamma"]``."""
        prefix = name + "."
        out = {k[len(prefix):]: v for k, v in self._values.items() if k.startswith(prefix)}
        if not out:
            raise KeyError(f"no section '{name}'{_suggest(name, SCHEMA)}")
        return out

    def as_flat_dict(self) -> Dict[str, Any]:
        """Every used key (scheme keys of the chosen scheme only), dotted, in schema order."""
        return dict(self._values)

    def to_yaml(self) -> str:
        """A YAML document that ``load_params(text=...)`` reads back to the same values."""
        nested: Dict[str, Dict[str, Any]] = {}
        for dotted, v in self._values.items():
            sec, _, key = dotted.partition(".")
            nested.setdefault(sec, {})[key] = v
        return "# vesph parameters\n" + yaml.safe_dump(nested, sort_keys=False, default_flow_style=False)


def load_params(path=None, text=None, overrides=(), problem_defaults=None) -> Params:
    """Layer schema defaults < problem_defaults < YAML (``path`` or ``text``) < ``overrides``, validate."""
    if path is not None and text is not None:
        raise ValueError("give path or text, not both")
    entries = []
    for dotted, v in (problem_defaults or {}).items():
        sec, dot, key = str(dotted).partition(".")
        if not dot or not sec or not key:
            raise ParameterError(f"problem defaults: '{dotted}' is not of the form section.key")
        entries.append((str(dotted), v, "problem defaults", "problem defaults", None))
    if path is not None:
        try:
            text = Path(path).read_text(encoding="utf-8")
        except OSError as e:
            raise ParameterError(f"{path}: cannot read parameter file: {e.strerror or e}") from None
        except UnicodeDecodeError as e:
            raise ParameterError(f"{path}: not a YAML parameter file (byte {e.start} is not UTF-8 text)") from None
        entries += _file_entries(text, str(path))
    elif text is not None:
        entries += _file_entries(text, "<string>")
    if isinstance(overrides, str):
        overrides = (overrides,)
    entries += [_override_entry(o) for o in overrides]
    kept = []
    for entry in entries:
        dotted, v, kwhere = entry[0], entry[1], entry[2]
        if dotted in REMOVED:
            old_default, why = REMOVED[dotted]
            if v == old_default and not isinstance(v, bool):
                continue
            raise ParameterError(f"{kwhere}: {dotted} was removed: {why}")
        kept.append(entry)
    entries = kept

    name_key = SCHEMA["scheme"]["name"]
    scheme = name_key.default
    for dotted, v, _, vwhere, raw in entries:          # the last scheme.name wins
        if dotted == "scheme.name":
            scheme = _coerce(dotted, name_key, v, vwhere, raw)
    values: Dict[str, Any] = {f"{s}.{k}": key.default for s, keys in SCHEMA.items() for k, key in keys.items()}
    values.update({f"scheme.{k}": key.default for k, key in SCHEME_KEYS[scheme].items()})
    origin = {}
    for dotted, v, kwhere, vwhere, raw in entries:
        values[dotted] = _coerce(dotted, _lookup(dotted, kwhere, scheme), v, vwhere, raw)
        if kwhere != "problem defaults":
            origin[dotted] = kwhere
    return Params(values, origin)


def for_target(path=None, problem=None, overrides=()) -> Params:
    """The parameters of a run: schema defaults < the problem's defaults < the YAML file at `path`
    < `overrides` (``section.key=value`` strings), validated.

    `problem` names a built-in problem: its defaults, with ``problem.name`` set to it. With `path`
    the problem is the one the file (or an override) names in ``problem.name``, whose defaults go
    below the file; a file that names none, or an unknown one, has none. With neither: the schema
    defaults and `overrides`."""
    from . import problems

    if path is not None and problem is not None:
        raise ValueError("give path or problem, not both")
    if problem is not None:
        first = load_params(overrides=overrides, problem_defaults=problems.defaults_of(problem))
        return _with_own_defaults(first, problem, dict(overrides=overrides), problems.defaults_of)
    if path is None:
        return load_params(overrides=overrides)
    name = load_params(path=path, overrides=overrides)["problem.name"]
    if not name or name not in problems.SPECS:
        return load_params(path=path, overrides=overrides, problem_defaults={})
    first = load_params(path=path, overrides=overrides, problem_defaults=problems.defaults_for(name))
    return _with_own_defaults(first, name, dict(path=path, overrides=overrides), problems.defaults_for)


def _with_own_defaults(first: Params, name: str, load: dict, defaults) -> Params:
    """`first` (loaded with problem `name`'s defaults), or loaded again (`load`: load_params' arguments)
    with the defaults that follow from the problem's own keys in it (riemann's problem.test gives
    time.end), where those differ."""
    plain, own = defaults(name), defaults(name, first)
    return first if own == plain else load_params(problem_defaults=own, **load)


def _fmt(v: Any) -> str:
    if v is None:
        return "null"
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float) and math.isinf(v):
        return ".inf" if v > 0 else "-.inf"
    if isinstance(v, float):
        return repr(v) if len(repr(v)) <= 10 else f"{v:.10g}"
    return str(v)


def _table(keys: Dict[str, Key], prefix: str) -> list:
    rows = ["| Key | Type | Default | Meaning |", "|---|---|---|---|"]
    for name, k in keys.items():
        meaning = k.doc + "."
        if k.choices is not None:
            meaning += " One of: " + ", ".join(f"`{c}`" for c in k.choices) + "."
        if k.check is not None:
            meaning += f" Must be {k.check.desc}."
        if k.allow_inf:
            meaning += " `.inf` allowed."
        if k.scheme_own is not None:
            meaning += (" `auto`: " + ", ".join(f"{name} {_fmt(v)}" for name, v in k.scheme_own.items())
                        + f"; with gravity {_fmt(k.gravity_own)}.")
        meaning = meaning.replace("|", "\\|")
        rows.append(f"| `{prefix}{name}` | {k.type} | `{_fmt(k.default)}` | {meaning} |")
    return rows


def available_cores() -> int:
    """The cores this process may run on (its CPU affinity, else os.cpu_count())."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):
        return max(1, os.cpu_count() or 1)


def capped_threads(requested: int, what: str = "run.threads") -> int:
    """`requested` worker threads (0 = all cores), capped at the available cores with a warning:
    more threads than cores only slow a run down (100000 would start 100000 threads)."""
    cores = available_cores()
    if requested > cores:
        warnings.warn(f"{what} = {requested} is more than the {cores} cores available to this process; "
                      f"using {cores}", stacklevel=3)
        return cores
    return requested


def scheme_spec_overrides(spec: str) -> list:
    """A scheme spec as `--set` overrides: 'pa:0.1' -> ['scheme.name=pa', 'scheme.alpha=0.1']."""
    name, _, alpha = spec.partition(":")
    sets = [f"scheme.name={name}"]
    if alpha:
        if name != "pa":
            raise ParameterError(f"scheme '{spec}': only pa takes a value after ':' (its alpha)")
        sets.append(f"scheme.alpha={alpha}")
    return sets


def markdown_reference() -> str:
    """The Markdown parameter reference (docs/parameters.md), generated from SCHEMA."""
    out = ["# vesph parameter reference", "",
           "<!-- Generated by `python -m vesph.params > docs/parameters.md`; do not edit by hand. -->", "",
           "A run is configured by a YAML file of sections and keys. Values are layered, later wins: "
           "schema defaults < problem defaults (set by the problem generator) < the YAML file < "
           "command-line `--set section.key=value` overrides (the value is read as a YAML scalar).",
           "Unknown sections or keys, duplicate keys, wrong types and out-of-range values are errors.", ""]
    for sec, keys in SCHEMA.items():
        out += [f"## `{sec}`", ""] + _table(keys, f"{sec}.") + [""]
        for name, k in keys.items():
            for choice, sub in (k.variants or {}).items():
                out += [f"### `{sec}.{name}: {choice}`", ""]
                out += (_table(sub, f"{sec}.") if sub else ["No further keys."]) + [""]
    if REMOVED:
        out += ["## Removed keys", "",
                "Files that still hold one with its old default load as before (older parameters_used.yml "
                "and checkpoints); any other value is an error.", ""]
        out += [f"- `{dotted}` (was `{_fmt(old)}`): {why}." for dotted, (old, why) in REMOVED.items()] + [""]
    return "\n".join(out)


_BEGIN = "<!-- scheme settings: generated by `python -m vesph.params --scheme-docs docs/schemes` from the " \
         "engine's table; do not edit by hand -->"
_END = "<!-- end of scheme settings -->"


def scheme_settings_block(name: str) -> str:
    """The generated table of scheme `name`'s own keys, between markers (for docs/schemes/NAME.md)."""
    return "\n".join([_BEGIN, ""] + _table(SCHEME_KEYS[name], "scheme.") + ["", _END])


def update_scheme_docs(directory) -> list:
    """Rewrites the settings block of docs/schemes/NAME.md for every scheme with keys; returns the
    files changed. A page without the markers is refused (add them where the table belongs)."""
    changed = []
    for name, keys in SCHEME_KEYS.items():
        if not keys:
            continue
        page = Path(directory) / f"{name}.md"
        text = page.read_text(encoding="utf-8")
        if _BEGIN not in text or _END not in text:
            raise ValueError(f"{page} has no generated settings block (the markers {_BEGIN!r} ... {_END!r})")
        a, b = text.index(_BEGIN), text.index(_END) + len(_END)
        new = text[:a] + scheme_settings_block(name) + text[b:]
        if new != text:
            page.write_text(new, encoding="utf-8")
            changed.append(page)
    return changed


if __name__ == "__main__":
    import sys

    if sys.argv[1:2] == ["--scheme-docs"] and len(sys.argv) == 3:
        for page in update_scheme_docs(sys.argv[2]):
            print(f"updated {page}")
    else:
        print(markdown_reference(), end="")
