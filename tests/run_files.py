"""What the tests read of a run folder's checkpoint."""

import hashlib
from pathlib import Path


def checkpoint_digest(run: Path) -> str:
    """SHA-256 over every file of ``run``'s checkpoint folder (paths and bytes): equal when no save
    happened in between."""
    digest = hashlib.sha256()
    for path in sorted(p for p in (run / "checkpoint").rglob("*") if p.is_file()):
        digest.update(path.relative_to(run).as_posix().encode() + path.read_bytes())
    return digest.hexdigest()
