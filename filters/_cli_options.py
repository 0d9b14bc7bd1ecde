"""The command line's option helpers: filter options derived from REGISTRY, the shared output options, quiet status.

Used by :mod:`filters.cli` to build its parser and read the parsed values back.
"""

import argparse
import sys

from ._declare import AUTO, GROUPS, REGISTRY, Bool, Enum, Percentage
from .commands import PREPARE


def _flag(name):
    return "--" + name.replace("_", "-")


def add_filter_options(parser, fdef, *, skip=(), prefix="", bare=None):
    """One CLI option per declared param, in one argparse group per parameter group; values are parsed
    by the declaration (one error format). An optional param takes ``auto`` (or is left out).
    ``bare`` maps a param name to the value its flag means when given without one (``--prepare``: on),
    and adds ``--no-NAME`` for ``off``."""
    bare = bare or {}
    for group, params in fdef.params_by_group():
        params = [p for p in params if p.name not in skip]
        if not params:
            continue
        arg_group = parser.add_argument_group(f"{prefix}{group} parameters", GROUPS[group])
        for p in params:
            text = p.help + (f" {AUTO}: {p.auto}." if p.optional else "")
            extra = f" [{p.constraint()}]" if p.constraint() else ""
            if isinstance(p, Bool):
                arg_group.add_argument(_flag(p.name), dest=p.name, action=argparse.BooleanOptionalAction,
                                       default=None, help=_escape(f"{text} (default: {p.to_text(p.default)})"))
                continue
            meta = {Enum: "{" + ",".join(getattr(p, "choices", ())) + "}", Percentage: "PERCENT"}.get(type(p))
            meta = (meta or p.type_name.upper()) + (f"|{AUTO}" if p.optional else "")
            kw = {"nargs": "?", "const": bare[p.name]} if p.name in bare else {}
            alone = f"; {_flag(p.name)} alone: {bare[p.name]}" if p.name in bare else ""
            arg_group.add_argument(_flag(p.name), dest=p.name, default=None, metavar=meta, **kw,
                                   help=_escape(f"{text} (default: {p.cli_default_text()}{alone}){extra}"))
            if p.name in bare:
                arg_group.add_argument("--no-" + _flag(p.name)[2:], dest=p.name, action="store_const", const="off",
                                       help=f"Same as {_flag(p.name)} off.")


def add_prepare_options(parser):
    """The options of "Regularity: Prepare Scan" (``--prepare [auto|on|off]``, ``--reconstruct``, ...)."""
    add_filter_options(parser, REGISTRY[PREPARE], prefix="--prepare: ", bare={"prepare": "on"})


def _escape(text):
    return text.replace("%", "%%")                    # argparse %-formats help strings


def filter_values(args, fdef, *, skip=()):
    values = {}
    for p in fdef.params:
        if p.name in skip:
            continue
        raw = getattr(args, p.name, None)
        if raw is None:
            continue
        values[p.name] = raw if isinstance(p, Bool) else p.parse_text(raw, fdef.name)
    return fdef.check_params(values)


def add_common_options(parser):
    parser.add_argument("--quiet", action="store_true", help="No progress bar.")
    parser.add_argument("--debug", action="store_true", help="Show the traceback on errors.")


def print_status(args, text):
    if not getattr(args, "quiet", False):
        print(text, file=sys.stderr)


ASCII_HELP = "Write an ASCII PLY."


ASCII_HELP_BINARY_DEFAULT = "Write an ASCII PLY (default binary)."


def add_output_options(parser, output, *, output_help=None, report=None, ascii_help=None, required=True, default=None):
    """The output options every writing command shares: ``-o/--output``, and ``--report`` and ``--ascii`` where asked.

    Parameters
    ----------
    parser : argparse.ArgumentParser
        The subcommand's parser.
    output : str
        Metavar of ``-o/--output``.
    output_help : str, default=None
        Its help text.
    report : (str, str), default=None
        Metavar and help of ``--report``; None declares no ``--report``.
    ascii_help : str, default=None
        Help of ``--ascii``; None declares no ``--ascii``.
    required, default
        Whether ``-o`` is required, and its default when it is not.
    """
    kwargs = {"required": True} if required else {"default": default}
    parser.add_argument("-o", "--output", metavar=output, help=output_help, **kwargs)
    if report is not None:
        parser.add_argument("--report", metavar=report[0], help=report[1])
    if ascii_help is not None:
        parser.add_argument("--ascii", action="store_true", help=ascii_help)
