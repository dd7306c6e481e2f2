"""User-facing errors.

Every mistake a user can make (a bad params file, an unknown family, a corrupt manifest) raises a subclass of
`CatalBenchError` whose message names where the problem is (file and field), what was found and what is
allowed. The command line turns these into one line on stderr and exit status 2; anything else is a bug and
keeps its traceback.
"""

from __future__ import annotations

from collections.abc import Iterable


class CatalBenchError(Exception):
    """Base class of errors caused by input, not by a bug."""


class ConfigError(CatalBenchError):
    """A value in a params file, a manifest or a command-line option is not allowed.

    Args:
        field: dotted path of the offending value (``profiles.smoke.splits.n_train``, ``tasks.csv:row 3:mass``).
        problem: what is wrong, in words (``must be a positive integer``).
        got: the value that was found; omitted from the message when ``None``.
        allowed: the allowed values, listed in the message when given.
        source: the file the value came from, when there is one.
    """

    def __init__(
        self,
        field: str,
        problem: str,
        *,
        got: object = None,
        allowed: Iterable[object] | None = None,
        source: str | None = None,
    ) -> None:
        self.field, self.problem, self.got, self.allowed, self.source = field, problem, got, allowed, source
        where = f"{source}: " if source else ""
        message = f"{where}{field}: {problem}"
        if got is not None:
            message += f" (got {got!r})"
        if allowed is not None:
            message += f"; allowed: {', '.join(str(a) for a in allowed)}"
        super().__init__(message)

    def relocated(self, field: str, source: str | None) -> ConfigError:
        """The same error reported at another field path and file (a nested config's own check)."""
        return ConfigError(field, self.problem, got=self.got, allowed=self.allowed, source=source)


class UsageError(CatalBenchError):
    """A command line that does not parse: an unknown command or option, a missing or malformed argument."""


class SplitError(CatalBenchError):
    """A task split cannot be built with the requested sizes (for example too few unseen combinations)."""


class DataIntegrityError(CatalBenchError):
    """A stored file is corrupt, truncated or disagrees with its manifest."""


class TrainingDivergedError(CatalBenchError):
    """A loss became NaN or infinite; the message names the run, the step and the loss (docs/architecture.md)."""
