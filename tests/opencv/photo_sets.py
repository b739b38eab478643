"""The photo sets every fixture reads: the shared data folder (`--data`), then the repository's
own `tests/data/` (sets found in public repositories that are not in the shared data; CI reaches
package registries only, so they travel with the tests).

A `tests/data` set whose folder name is already taken by a `--data` set is named
`tests-data-<name>`, so every name is unique. Rust tests find a set's folder through the
fixture's `"dir"` field, never by joining the name to `OVERCAM_DATA`.
"""

import json
import pathlib

REPO_DATA = pathlib.Path(__file__).resolve().parents[2] / "tests/data"


def photo_sets(data: pathlib.Path, kind: str | None = None, camera_model: str | None = None):
    """(name, folder, set.json) of every set of `data` and `tests/data`, sorted within each root,
    filtered by `kind` and `camera_model` (a missing `camera_model` means "standard")."""
    roots = [data]
    if REPO_DATA.is_dir() and REPO_DATA.resolve() != data.resolve():
        roots.append(REPO_DATA)
    found, names = [], set()
    for root in roots:
        for d in sorted(p for p in root.iterdir() if (p / "set.json").is_file()):
            meta = json.loads((d / "set.json").read_text())
            if kind is not None and meta.get("kind") != kind:
                continue
            if camera_model is not None and meta.get("camera_model", "standard") != camera_model:
                continue
            name = d.name
            while name in names:
                name = f"tests-data-{name}"
            names.add(name)
            found.append((name, d, meta))
    return found
