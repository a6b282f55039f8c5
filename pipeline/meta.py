"""A cube's root attributes read as typed values, the one reader of them.

The root attributes hold the recorded configuration (``config``), what decided the values
(``result_config``), the adaptive study's ``events`` and ``optimum`` as JSON text, beside
plain values (``format``, ``config_hash``, ``code_version``, ...).  ``CubeMeta`` parses
the JSON once and names what is read from it: the kind, the solver settings, the code
version, the hash.  It reads a mapping (``store.root_attrs(url)``, which checks the seal,
or an xarray Dataset's ``attrs``), so that the store and the modules that read cubes with
xarray alone share it.  No other module parses a cube's attributes
(``tests/test_architecture.py``).
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from dataclasses import dataclass
from functools import cached_property
from typing import Any


@dataclass(frozen=True)
class CubeMeta:
    attrs: Mapping[str, Any]  # the root attributes as stored

    @classmethod
    def of(cls, where: Any) -> CubeMeta:
        """The metadata of a mapping of attributes or of anything with ``attrs`` (a
        Dataset, a zarr group)."""
        return cls(dict(getattr(where, "attrs", where)))

    def _json(self, name: str, default: str | None = None) -> Any:
        text = self.attrs.get(name, default)
        if text is None:
            raise KeyError(name)
        return json.loads(text)

    @cached_property
    def config(self) -> dict[str, Any]:
        """The configuration as given (``config``), as plain data."""
        return self._json("config")

    @cached_property
    def result_config(self) -> dict[str, Any]:
        """Every value that decided the cube's values (``result_config``), as plain data."""
        return self._json("result_config")

    @property
    def kind(self) -> str:
        return self.result_config["sweep"]["kind"]

    @property
    def solver(self) -> dict[str, Any]:
        """The solver settings the cube was computed with."""
        return self.result_config["solver"]

    @property
    def code(self) -> str:
        """The code version that computed it, as its result configuration records it."""
        return self.result_config.get("code", "?")

    @property
    def config_hash(self) -> str:
        """The SHA-256 of the result configuration, as the cube records it (the store's
        readers check that it is the digest of ``result_config``)."""
        return str(self.attrs["config_hash"])

    @cached_property
    def events(self) -> dict[str, Any]:
        """The adaptive study's events per case (none for another cube)."""
        return self._json("events", "{}")

    @cached_property
    def optimum(self) -> dict[str, dict[str, Any]]:
        """A study's answer per case, as plain data (the adaptive study's
        ``records.Answer.from_dict`` types each); empty for a cube without one."""
        return self._json("optimum", "{}")

    def designs(self) -> dict[str, tuple[float, float]]:
        """The design (k_h1/m_h, g) each case's recorded answer names, a case without one
        left out: what one study hands another (a Sobol study's designs); ``ValueError``
        for an answer that is not one."""
        try:
            return {
                case: (float(a["stiffness_ratio"]), float(a["gap"]))
                for case, a in self.optimum.items()
                if a["J"] is not None
            }
        except (KeyError, TypeError, ValueError) as exc:
            raise ValueError(f"an answer without its design: {exc!r}") from None

    @property
    def cases(self) -> tuple[str, ...]:
        """The uncertainty cases the cube computes, in order (none for a study without
        cases, the sensitivity sweep)."""
        return tuple(self.result_config["sweep"].get("case_order", ()))

    @property
    def bound(self) -> tuple[float, str, float] | None:
        """The bound on the electric power its study decided against, as (c_elec,
        constraint, risk) (``analysis.Bound``'s fields); None for a study without one."""
        sweep = self.config.get("sweep", {})
        if "c_elec" not in sweep:
            return None
        return (
            float(sweep["c_elec"]),
            str(sweep.get("constraint", "mean")),
            float(sweep.get("risk", 0.05)),
        )

    @property
    def answers(self) -> bool:
        """Whether the cube records its study's answers (``optimum``)."""
        return "optimum" in self.attrs
