"""Output paths checked before a campaign runs: a bad one fails in a line, not after the last trial."""

from __future__ import annotations

from pathlib import Path

from forceskills.errors import ConfigError
from forceskills.output_paths import check_writable

#: the names a campaign's report may have: JSON, or JSON gzipped (written and read back as such)
REPORT_SUFFIXES = (".json", ".json.gz")


def is_gzipped_name(path: str | Path) -> bool:
    """A report named ``*.gz`` is gzipped, in whatever case the suffix is written."""
    return Path(path).suffix.lower() == ".gz"


def check_report_path(path: str | Path, option: str = "--report", given_as: str | None = None) -> None:
    """``path`` can take a campaign's report: :func:`~forceskills.output_paths.check_writable` passes,
    and the name ends in ``.json`` or ``.json.gz`` (as ``run --report`` and ``bench --report`` want
    ``.json``).
    ``given_as`` names the option the name came from when ``option`` defaulted to it (``--resume``)."""
    check_writable(option, path)
    name = str(path)
    if not name.lower().endswith(REPORT_SUFFIXES):
        source = f" (the {given_as} file; give --report FILE.json to continue it there)" if given_as else ""
        raise ConfigError(f"{option}: the campaign's report is JSON: expected FILE.json or FILE.json.gz, "
                          f"got '{name}'{source}")
