"""Named, numeric pass/fail checks and the report that collects them (used by every verifier)."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Check:
    """One check: its worst `value` against `tolerance`, for `frame` when it is per frame."""

    name: str
    passed: bool
    value: float
    tolerance: float
    detail: str = ""
    frame: str = ""
    information: bool = False    # a figure reported, not a pass/fail check (always passed)

    @classmethod
    def at_most(cls, name: str, value: float, tolerance: float, detail: str = "", frame: str = "") -> "Check":
        """Passes when value <= tolerance (a residual, a violation, a distance)."""
        return cls(name, bool(value <= tolerance), float(value), float(tolerance), detail, frame)


@dataclass(frozen=True)
class Report:
    checks: tuple[Check, ...]

    @property
    def passed(self) -> bool:
        return all(c.passed for c in self.checks)

    @property
    def failed(self) -> tuple[Check, ...]:
        return tuple(c for c in self.checks if not c.passed)

    def check(self, name: str, frame: str = "") -> Check:
        for c in self.checks:
            if c.name == name and c.frame == frame:
                return c
        raise KeyError((name, frame))

    def rows(self) -> list[tuple[str, str, str, str, str]]:
        return [(c.name, c.frame, _verdict(c), f"{c.value:.3g}", f"{c.tolerance:.3g}") for c in self.checks]

    def table(self) -> str:
        lines = [f"{'check':<28}{'frame':<7}{'worst':>12}{'tolerance':>12}  result"]
        for c in self.checks:
            verdict = f"{'FAIL' if not c.passed else _verdict(c)} {c.detail if not c.passed or c.information else ''}".rstrip()
            lines.append(f"{c.name:<28}{c.frame:<7}{c.value:>12.3g}{c.tolerance:>12.3g}  {verdict}")
        return "\n".join(lines)


def _verdict(check: Check) -> str:
    return "info" if check.information else ("ok" if check.passed else "FAIL")
