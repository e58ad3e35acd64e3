"""The files a robot model is made of: its SDFormat or URDF file and every file it pulls in
(included models, meshes), and one digest of their bytes.

A run's identity (``campaigns.plan.run_key``) holds this digest in place of the model file's
path, so editing the model, or any mesh or model it includes, makes a new run, and moving an
unchanged model elsewhere does not. References are found as Drake's parser finds them: an
SDFormat ``<uri>`` element (``<include>``, ``<mesh>``) or a URDF ``filename`` attribute
(``<mesh filename=...>``), each ``package://`` or ``model://`` URI resolved through the same
package map as :func:`ffsat_drake.plant.add_satellite` builds, a ``file://`` URI or a plain path
relative to the file that names it.
"""

from __future__ import annotations

import hashlib
import os
import xml.etree.ElementTree as ET
from pathlib import Path

from ffsat_drake.plant import PACKAGE_NAME, default_model_file, models_dir

#: Suffixes of the model files whose own references are followed (an included model).
_MODEL_SUFFIXES = (".sdf", ".urdf", ".xml")


def _packages(model_file: Path) -> dict[str, Path]:
    """Package name -> folder, as ``plant._load_model`` sets up its parser's package map: the
    project's own models, and a ``package.xml`` next to the model file."""
    packages = {PACKAGE_NAME: models_dir()}
    manifest = model_file.parent / "package.xml"
    if manifest.is_file():
        try:
            name = ET.parse(manifest).getroot().findtext("name")
        except (ET.ParseError, OSError):
            name = None
        if name:
            packages[name.strip()] = model_file.parent
    return packages


def _resolve(reference: str, referrer: Path, packages: dict[str, Path]) -> Path | None:
    """The file a reference in ``referrer`` names, or None if it names no local file (an
    unknown package, a remote URI)."""
    reference = reference.strip()
    for scheme in ("package://", "model://"):
        if reference.startswith(scheme):
            name, _, rest = reference[len(scheme) :].partition("/")
            folder = packages.get(name)
            return folder / rest if folder is not None else None
    if reference.startswith("file://"):
        return Path(reference[len("file://") :])
    if "://" in reference or not reference:
        return None
    return referrer.parent / reference


def _references(path: Path) -> list[str]:
    """The file references in one model file (none if it is not XML)."""
    try:
        root = ET.parse(path).getroot()
    except (ET.ParseError, OSError):
        return []
    found = [element.text for element in root.iter("uri") if element.text]
    found += [element.get("filename") for element in root.iter() if element.get("filename")]
    return found


def model_files(model_file: str | os.PathLike | None) -> list[Path]:
    """The model file (None or "": the paper's) followed by every local file it pulls in,
    transitively, each once, in the order found. A reference to a missing file is listed too
    (its digest says so): Drake's parser reports it when the model is loaded."""
    top = Path(model_file) if model_file else default_model_file()
    packages = _packages(top)
    found, todo = [top], [top]
    while todo:
        path = todo.pop(0)
        if path.suffix.lower() not in _MODEL_SUFFIXES:
            continue
        for reference in _references(path):
            target = _resolve(reference, path, packages)
            if target is not None and target not in found:
                found.append(target)
                todo.append(target)
    return found


def _signature(path: Path) -> tuple:
    try:
        stat = path.stat()
    except OSError:
        return (str(path), None)
    return (str(path), stat.st_ino, stat.st_size, stat.st_mtime_ns)


#: model file -> (the signatures of its files, their digest): a digest is recomputed only
#: when one of the files it covers has changed on disk (size, time or inode).
_cache: dict[str, tuple[tuple, str]] = {}


def model_digest(model_file: str | os.PathLike | None) -> str:
    """A SHA-256 digest of the bytes of :func:`model_files`, each with its position in the
    list (so renaming an unchanged tree keeps the digest, and moving bytes from one file to
    another changes it). Cached per model file while none of its files changes on disk."""
    key = str(model_file or "")
    cached = _cache.get(key)
    if cached is not None and all(_signature(Path(s[0])) == s for s in cached[0]):
        return cached[1]
    files = model_files(model_file)
    signatures = tuple(_signature(path) for path in files)
    digest = hashlib.sha256()
    for i, path in enumerate(files):
        try:
            data = path.read_bytes()
        except OSError:
            data = None
        digest.update(f"{i}:{'missing' if data is None else len(data)}:".encode())
        digest.update(data or b"")
    _cache[key] = (signatures, digest.hexdigest())
    return digest.hexdigest()


# The public names: docs/reference/api.md renders them (tests/test_docs.py).
__all__ = [
    "model_files",
    "model_digest",
]
