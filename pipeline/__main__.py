"""python -m pipeline [sweep=adaptive|robust|parameters|sobol|smoke|reproduction]
[solver=...] [cluster=...] [key=value ...]"""

from __future__ import annotations

import dataclasses
import difflib
import os
import re
import sys

import hydra
from omegaconf import DictConfig

from .config import register

register()


@hydra.main(version_base="1.3", config_path="pkg://pipeline.conf", config_name="config")
def main(cfg: DictConfig) -> None:
    from .cli import main as run

    # The composed configuration becomes typed objects here, once: nothing of Hydra or
    # OmegaConf goes further (pipeline.config.load).
    code = run(cfg)
    if code:
        sys.exit(code)


# OmegaConf's names of the schema's types, as the rule a value breaks
_TYPES = {
    "Integer": "an integer",
    "Float": "a number",
    "Boolean": "true or false",
    "String": "text",
}
# What a mapping given a list is for, and what a list of names goes to
_MAPPINGS = {
    "sweep.cases": (
        " (the table of uncertainty cases, {name: {field: {law, cov}}}; to compute some of "
        "them, name them in sweep.select, as in sweep.select=[ki_ci,kh1_04])"
    ),
}
_QUOTE = "quote it for Hydra inside the shell's quotes, as in 'store=\"/data/my run.zarr\"'"


def _unknown_key(key: str, kind: type | None) -> str:
    if kind is dict:  # a mapping of the schema (sweep.box, sweep.fixed, ...): open to new keys
        parent, _, leaf = key.rpartition(".")
        return (
            f"`{key}` is a new key of the mapping `{parent}`: Hydra adds a key with a leading "
            f"+, one key an override, as in '+{key}=VALUE'"
        )
    names = [f.name for f in dataclasses.fields(kind)] if dataclasses.is_dataclass(kind) else []
    parent, _, leaf = key.rpartition(".")
    close = difflib.get_close_matches(leaf, names, n=1)
    hint = f"; did you mean `{parent + '.' if parent else ''}{close[0]}`?" if close else ""
    return (
        f"`{key}` is not a key of the configuration{hint} "
        "(`python -m pipeline --cfg job` prints every key)"
    )


def _value_error(exc: BaseException) -> str | None:
    """An OmegaConf error of one key: the key, the value and the rule."""
    from omegaconf.errors import ConfigAttributeError, ConfigKeyError, OmegaConfBaseException

    if not isinstance(exc, OmegaConfBaseException):
        return None
    key = getattr(exc, "full_key", None) or "?"
    if isinstance(exc, (ConfigKeyError, ConfigAttributeError)):
        return _unknown_key(key, getattr(exc, "object_type", None))
    text = str(getattr(exc, "msg", None) or exc).splitlines()[0]
    if text.startswith("Cannot merge DictConfig with ListConfig"):
        return f"`{key}` must be a mapping, not a list{_MAPPINGS.get(key, '')}"
    if m := re.match(r"Value '(.*)' of type '\w+' could not be converted to (\w+)", text):
        return f"`{key}` must be {_TYPES.get(m[2], m[2])}; got {m[1]!r}"
    if m := re.match(r"Value '(.*)' is not a valid bool", text):
        return f"`{key}` must be true or false; got {m[1]!r}"
    return f"`{key}`: {text}"


def _parse_error(exc) -> str:
    """An override Hydra's grammar cannot read: which, where, and how to quote it."""
    override = str(exc.override)
    if "=" not in override:
        i = sys.argv.index(override) if override in sys.argv else 0
        before = f" (a value with a space in it, such as {sys.argv[i - 1]!r}: {_QUOTE})"
        return f"the argument {override!r} is not KEY=VALUE{before if i > 1 else ''}"
    key, value = override.split("=", 1)
    bad = [p for p in key.lstrip("+~").split(".") if not re.fullmatch(r"[A-Za-z_$][\w$-]*|\d+", p)]
    if bad:  # Hydra's grammar: each name of a key starts with a letter, _ or $
        return (
            f"`{key.lstrip('+~')}`: Hydra cannot read the key: its name {bad[0]!r} must start "
            "with a letter or _ and hold only letters, digits, _ and - (a case's name too)"
        )
    lines = str(exc.message).splitlines()
    at = ""
    if len(lines) > 1 and (caret := lines[1].find("^")) >= 0:
        col = caret - (len(lines[0]) - len(override))
        if 0 <= col < len(override):
            at = f" at {override[col]!r}"
    return f"`{key.lstrip('+~')}`: Hydra cannot read the value {value!r} unquoted{at}; {_QUOTE}"


def _in_hydra_only(exc: BaseException) -> bool:
    """Whether ``exc`` was raised by Hydra itself, before any of the pipeline's code ran."""
    import traceback

    files = [f.filename.replace(os.sep, "/") for f in traceback.extract_tb(exc.__traceback__)]
    ours = [f for f in files if "/pipeline/" in f and not f.endswith("/pipeline/__main__.py")]
    return any("/hydra/" in f for f in files) and not ours


def error_line(exc: BaseException) -> str | None:
    """One line for an error of Hydra's parse or composition of the command line (the key,
    the value and the rule), or None if the exception is not one."""
    from hydra.errors import HydraException, MissingConfigException, OverrideParseException

    if isinstance(exc, OverrideParseException):
        return _parse_error(exc)
    ran_into = isinstance(exc, OSError) and not isinstance(exc, HydraException)
    if ran_into and exc.filename and _in_hydra_only(exc):  # its run directory, made first
        return (
            f"`hydra.run.dir`: Hydra cannot make its run directory {exc.filename!r} "
            f"({exc.strerror or exc}); give a directory you can write to, or leave it to its "
            "default (outputs/ in the working directory)"
        )
    if isinstance(exc, MissingConfigException) and exc.missing_cfg_file:
        group, _, name = str(exc.missing_cfg_file).rpartition("/")
        options = [o for o in exc.options or () if not o.endswith("_schema")]
        if group and options:
            return f"`{group}` must be one of {', '.join(options)}; got {name!r}"
    if isinstance(exc, HydraException):
        if (line := _value_error(exc.__cause__)) is not None:
            return line
        return str(exc).splitlines()[0]
    return _value_error(exc)


def entry() -> None:
    """``python -m pipeline``: Hydra's errors of the command line become one ``error:``
    line with exit status 2, as the schema's own rules do (``HYDRA_FULL_ERROR=1`` keeps
    Hydra's own report, with its traceback)."""
    if os.environ.get("HYDRA_FULL_ERROR") == "1":
        main()
        return
    os.environ["HYDRA_FULL_ERROR"] = "1"  # Hydra raises; the line is made here
    try:
        main()
    except Exception as exc:  # anything else is raised again
        line = error_line(exc)
        if line is None:
            raise
        print(f"error: {line}", file=sys.stderr)
        sys.exit(2)


if __name__ == "__main__":
    entry()
