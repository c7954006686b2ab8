"""Units at the boundaries, and a strict reader for TOML tables that uses them.

Input files name the unit in every key (``altitude_ft``, ``turn_rate_dps``);
the reader converts to SI and radians, rejects keys it does not know, and
raises :class:`~fgsar.errors.FgsarError` with the file, the field and what was
expected.
"""

from __future__ import annotations

import math

from fgsar.errors import FgsarError

FT_M = 0.3048
G0_MPS2 = 9.80665  # standard gravity, for micro-g units

#: Unit suffixes accepted for each kind of quantity, with their SI factor.
UNITS = {
    "length": {"m": 1.0, "ft": FT_M, "km": 1000.0, "nmi": 1852.0},
    "angle": {"deg": math.pi / 180.0, "rad": 1.0, "urad": 1e-6, "arcsec": math.pi / 180.0 / 3600.0},
    "speed": {"mps": 1.0, "fps": FT_M, "kt": 1852.0 / 3600.0, "mph": 0.44704},
    "time": {"s": 1.0, "min": 60.0, "h": 3600.0},
    "rate": {"dps": math.pi / 180.0, "rps": 1.0, "dph": math.pi / 180.0 / 3600.0},
    "frequency": {"hz": 1.0},
    "accel": {"mps2": 1.0, "ug": 1e-6 * G0_MPS2, "mg": 1e-3 * G0_MPS2},
    "angle_rw": {"dprth": math.pi / 180.0 / 60.0, "rad_per_rts": 1.0},
    "velocity_rw": {"ug_per_rthz": 1e-6 * G0_MPS2, "mps_per_rts": 1.0, "mps_per_rth": 1.0 / 60.0},
    "ratio": {"ppm": 1e-6, "ppb": 1e-9},
    "per_time": {"per_s": 1.0, "per_h": 1.0 / 3600.0},
    "psd_m2ps": {"m2ps": 1.0},
    "psd_m2ps3": {"m2ps3": 1.0},
    "count": {"": 1.0},
    "fraction": {"": 1.0},
}


def _key(name, unit):
    return f"{name}_{unit}" if unit else name


class Table:
    """A TOML table read strictly: every key must be used or it is an error.

    Parameters
    ----------
    data : dict
        The parsed table.
    where : str
        ``file: section`` prefix for messages.
    """

    def __init__(self, data, where: str):
        if not isinstance(data, dict):
            raise FgsarError(f"{where}: expected a table, got {type(data).__name__}")
        self.data = data
        self.where = where
        self.used: set[str] = set()

    def _fail(self, field, what):
        raise FgsarError(f"{self.where}.{field}: {what}")

    def has(self, name: str, kind: str) -> bool:
        """Whether any ``name_<unit>`` key of this kind is present."""
        return any(_key(name, u) in self.data for u in UNITS[kind])

    def quantity(self, name, kind, default=None, minimum=None, maximum=None, positive=False):
        """Read ``name_<unit>`` and return it in SI units (radians for angles).

        ``default`` is in SI; with ``default=None`` the field is required.
        Bounds (SI) are inclusive except ``positive``, which requires > 0.
        """
        units = UNITS[kind]
        found = [(u, _key(name, u)) for u in units if _key(name, u) in self.data]
        if len(found) > 1:
            self._fail(name, f"given more than once ({', '.join(k for _, k in found)})")
        if not found:
            if kind != "count" and name in self.data:
                self._fail(
                    name,
                    "the unit is missing from the key name; write one of "
                    + ", ".join(f"{name}_{u}" for u in units),
                )
            if default is None:
                suffixes = ", ".join(_key(name, u) for u in units)
                self._fail(name, f"required field is missing (expected {suffixes})")
            return default
        unit, key = found[0]
        self.used.add(key)
        raw = self.data[key]
        if isinstance(raw, bool) or not isinstance(raw, (int, float)):
            self._fail(key, f"expected a number, got {raw!r}")
        if not math.isfinite(raw):
            self._fail(key, f"expected a finite number, got {raw!r}")
        value = float(raw) * units[unit]
        if positive and not value > 0.0:
            self._fail(key, f"expected a positive value, got {raw!r}")
        if minimum is not None and value < minimum:
            self._fail(key, f"expected at least {minimum / units[unit]:g} {unit}, got {raw!r}")
        if maximum is not None and value > maximum:
            self._fail(key, f"expected at most {maximum / units[unit]:g} {unit}, got {raw!r}")
        return value

    def string(self, name, default=None, choices=None):
        """Read a string field."""
        if name not in self.data:
            if default is None:
                self._fail(name, "required field is missing")
            return default
        self.used.add(name)
        raw = self.data[name]
        if not isinstance(raw, str):
            self._fail(name, f"expected a string, got {raw!r}")
        if choices is not None and raw not in choices:
            self._fail(name, f"expected one of {', '.join(choices)}, got {raw!r}")
        return raw

    def boolean(self, name, default):
        """Read a true/false field."""
        if name not in self.data:
            return default
        self.used.add(name)
        raw = self.data[name]
        if not isinstance(raw, bool):
            self._fail(name, f"expected true or false, got {raw!r}")
        return raw

    def table(self, name, required=True):
        """A sub-table, read strictly too (an empty one when optional and absent)."""
        if name not in self.data:
            if required:
                self._fail(name, "required table is missing")
            return Table({}, f"{self.where}.{name}")
        self.used.add(name)
        return Table(self.data[name], f"{self.where}.{name}")

    def array_of_tables(self, name):
        """A list of sub-tables (TOML ``[[name]]``)."""
        if name not in self.data:
            self._fail(name, "required list is missing")
        self.used.add(name)
        raw = self.data[name]
        if not isinstance(raw, list) or not raw:
            self._fail(name, "expected a non-empty list of tables")
        return [Table(item, f"{self.where}.{name}[{i}]") for i, item in enumerate(raw)]

    def raw(self, name, default=None):
        """A field returned as parsed (for lists checked by the caller)."""
        if name not in self.data:
            return default
        self.used.add(name)
        return self.data[name]

    def model(self, cls, spec):
        """Build the frozen dataclass ``cls`` from this table.

        ``spec`` lists ``(field, key_base, kind)``; absent keys keep the class
        default (whose source is documented on the class).
        """
        kwargs = {}
        for field, base, kind in spec:
            default = cls.__dataclass_fields__[field].default
            positive = base.endswith("tau") or "rate_hz" in field
            kwargs[field] = self.quantity(base, kind, default=default, minimum=0.0, positive=positive)
        return cls(**kwargs)

    def finish(self):
        """Reject keys that were never read (typos, unsupported options)."""
        unknown = sorted(set(self.data) - self.used)
        if unknown:
            self._fail(unknown[0], "unknown key" + (f" (also: {', '.join(unknown[1:])})" if unknown[1:] else ""))
