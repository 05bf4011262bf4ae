"""Reading the project's text formats with errors that name the file and the fault."""

from __future__ import annotations

import json
from os import PathLike
from pathlib import Path
from typing import Any

from langnav.errors import DataError


def read_json(path: str | PathLike[str], what: str, expect: type = list) -> Any:
    """Parse a JSON file that must hold a ``expect`` (list or dict); ``what`` names it in errors."""
    file = str(path)
    try:
        data = json.loads(Path(path).read_text())
    except OSError as err:
        raise DataError(f"cannot read {what} ({err.strerror})", file=file) from None
    except (json.JSONDecodeError, UnicodeDecodeError) as err:
        where = f"line {err.lineno}, column {err.colno}: {err.msg}" if isinstance(err, json.JSONDecodeError) else str(err)
        raise DataError(f"not valid JSON ({where})", file=file) from None
    except RecursionError:
        raise DataError("not valid JSON (nested too deeply)", file=file) from None
    if not isinstance(data, expect):
        raise DataError(f"expected a JSON {'list' if expect is list else 'object'} ({what})", file=file)
    return data
