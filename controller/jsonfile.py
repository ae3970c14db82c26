"""Reading a user's JSON file with an error that names the file and what is wrong, never a traceback."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from controller.errors import UsageError


def read_json_file(path: str | Path, what: str) -> Any:
    """The parsed JSON of ``path``; UsageError naming the file when it is missing or not ``what``."""
    file = Path(path)
    try:
        return json.loads(file.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise UsageError(f"{file}: file not found") from None
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise UsageError(f"{file}: not a readable JSON {what}: {exc}") from None


def write_json_file(path: str | Path, obj: Any) -> None:
    """Write ``obj`` as one line of JSON, making the folder if needed."""
    target = Path(path)
    target.parent.mkdir(parents=True, exist_ok=True)
    target.write_text(json.dumps(obj) + "\n", encoding="utf-8")
