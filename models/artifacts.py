"""What every shipped model artifact shares: a manifest beside its weights, and a sha256 check on load.

An artifact folder holds one weights file and ``manifest.json`` (package versions, training, the weights'
sha256, evaluation figures). Loading refuses weights whose digest differs from the manifest, so a truncated or
swapped file never drives a study or a sweep.
"""

from __future__ import annotations

import hashlib
import io
import json
import zipfile
from importlib import metadata
from pathlib import Path

import numpy as np

MANIFEST_FILE = "manifest.json"


class ArtifactError(RuntimeError):
    """The shipped artifact is missing, corrupt or does not match its manifest."""


def sha256_of(path: Path) -> str:
    """Hex sha256 of a file."""
    return hashlib.sha256(path.read_bytes()).hexdigest()


def write_npz(path: Path, arrays: dict[str, np.ndarray]) -> None:
    """Write ``arrays`` as an ``.npz`` that ``np.load`` reads, the same bytes for the same arrays.

    ``np.savez`` stamps each member with the current time, so exporting the same weights twice changed the
    file's sha256; fixed member times, sorted names and stored (uncompressed) members make the artifact
    reproducible byte for byte.
    """
    with zipfile.ZipFile(path, "w", compression=zipfile.ZIP_STORED) as archive:
        for name in sorted(arrays):
            buffer = io.BytesIO()
            np.lib.format.write_array(buffer, np.asarray(arrays[name]), allow_pickle=False)
            member = zipfile.ZipInfo(f"{name}.npy", date_time=(1980, 1, 1, 0, 0, 0))
            member.external_attr = 0o644 << 16
            archive.writestr(member, buffer.getvalue())


def package_versions(names: tuple[str, ...]) -> dict[str, str]:
    """Installed versions of the packages an artifact depends on."""
    versions = {}
    for name in names:
        try:
            versions[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            versions[name] = "not installed"
    return versions


def read_manifest(directory: Path, missing_hint: str) -> dict:
    """The manifest of an artifact folder; ``missing_hint`` says what it is and how to make it."""
    path = directory / MANIFEST_FILE
    if not path.exists():
        raise ArtifactError(f"no {missing_hint} at {directory} (missing {MANIFEST_FILE})")
    return json.loads(path.read_text())


def verified_weights(directory: Path, manifest: dict) -> Path:
    """The weights file the manifest names, after checking it exists and has the manifest's sha256."""
    weights_path = directory / manifest["weights"]
    if not weights_path.exists():
        raise ArtifactError(f"missing weights file {weights_path}")
    digest = sha256_of(weights_path)
    if digest != manifest["sha256"]:
        raise ArtifactError(f"{weights_path} has sha256 {digest}, the manifest says {manifest['sha256']}")
    return weights_path
