"""The parts ``t6d bench`` offers, by the word that chooses each (``--scene``, ``--task``, ``--loop``),
and the one place that turns command-line options into a checked :class:`~benchmark.scenarios.base.Scenario`.

A new scene kind, task or loop is a module of this package with its type, and one entry here; its
options reach the command line through :func:`add_options` and its rules run when a scenario is
made (``docs/architecture.md`` walks through adding one).
"""

from __future__ import annotations

import argparse
from typing import Any

from benchmark.scenarios.base import Part, Scenario, ScenarioError
from benchmark.scenarios.clear import Clear
from benchmark.scenarios.insert import Insert
from benchmark.scenarios.loops import ClosedLoop, OpenLoop
from benchmark.scenarios.motion import Motion
from benchmark.scenarios.pick import Pick
from benchmark.scenarios.place import Place
from benchmark.scenarios.pile import Pile
from benchmark.scenarios.single import SingleObject

SCENE_KINDS: dict[str, type[Part]] = {t.name: t for t in (SingleObject, Pile)}
TASKS: dict[str, type[Part]] = {t.name: t for t in (Pick, Clear, Place, Insert)}
LOOPS: dict[str, type[Part]] = {t.name: t for t in (OpenLoop, ClosedLoop)}
# chooser (the option's word) -> the types it chooses among; the first is the default
CHOOSERS: dict[str, dict[str, type[Part]]] = {"scene": SCENE_KINDS, "task": TASKS, "loop": LOOPS}
ALWAYS = (Motion,)  # parts with one type: their options always apply


def add_options(parser: argparse.ArgumentParser) -> None:
    """The choosers (``--scene``, ``--task``, ``--loop``, with each type's summary in the help) and
    every type's own options. Options default to None: :func:`scenario_from_args` tells given from
    not given, and the type applies its own default."""
    seen: dict[str, Any] = {}
    for word, types in CHOOSERS.items():
        default = next(iter(types))
        parser.add_argument(f"--{word}", choices=tuple(types), default=default,
                            help="; ".join(f"{name}{' (default)' if name == default else ''}: {t.summary}"
                                           for name, t in types.items()))
    for t in [t for types in CHOOSERS.values() for t in types.values()] + list(ALWAYS):
        for option in t.options:
            if option.flag in seen:
                continue  # two types share an option (one flag, the first's help)
            seen[option.flag] = option
            parser.add_argument(option.flag, type=option.type, choices=option.choices, metavar=option.metavar,
                                default=None, help=option.help)


def scenario_from_args(args: argparse.Namespace) -> Scenario:
    """The checked scenario the options ask for (its scene a template without objects: the grid
    fills them); a ``ScenarioError`` in one line when an option belongs to a type not chosen, a
    value is refused by its type, or the chosen types do not go together."""
    chosen = {word: types[getattr(args, word)] for word, types in CHOOSERS.items()}
    parts = {word: _part(t, args) for word, t in {**chosen, "motion": Motion}.items()}
    _refuse_unchosen(args, chosen)
    return Scenario(parts["scene"], parts["task"], parts["loop"], parts["motion"])


def _part(t: type[Part], args: argparse.Namespace) -> Part:
    values = {o.field_name: getattr(args, o.dest) for o in t.options if getattr(args, o.dest, None) is not None}
    try:
        return t.from_options(values)
    except ValueError as e:
        raise ScenarioError(str(e)) from None


def _refuse_unchosen(args: argparse.Namespace, chosen: dict[str, type[Part]]) -> None:
    """One line for the options given that no chosen type has (``--max-attempts is for --task clear``)."""
    mine = {o.flag for t in chosen.values() for o in t.options}
    for word, types in CHOOSERS.items():
        for name, t in types.items():
            given = [o.flag for o in t.options if o.flag not in mine and getattr(args, o.dest, None) is not None]
            if given:
                owners = " or ".join(f"--{w} {n}" for w, ts in CHOOSERS.items() for n, u in ts.items()
                                     if any(o.flag in given for o in u.options))
                flags = given[0] if len(given) == 1 else f"{', '.join(given[:-1])} and {given[-1]}"
                raise ScenarioError(f"{flags} {'is' if len(given) == 1 else 'are'} for {owners}")


def part_from_dict(kind: str, d: dict[str, Any]) -> Part:
    """A part from its ``Part.to_dict`` (``{"name": ..., fields}``)."""
    types = CHOOSERS.get(kind, {Motion.name: Motion})
    fields = dict(d)
    name = fields.pop("name")
    if name not in types:
        raise ScenarioError(f"{kind} must be one of {tuple(types)}, found {name!r}")
    return types[name](**fields)


def default_scenario() -> Scenario:
    return Scenario(SingleObject(), Pick(), OpenLoop(), Motion())


__all__ = ["SCENE_KINDS", "TASKS", "LOOPS", "CHOOSERS", "add_options", "scenario_from_args", "part_from_dict",
           "default_scenario", "ScenarioError"]
