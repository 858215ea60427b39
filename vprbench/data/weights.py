"""Released weights files of the learned baselines: where their authors publish them, and fetching them.

The catalog names every published file (NetVLAD's Pitts30k struct from hloc, every CosPlace and
EigenPlaces backbone/dimension pair, MixVPR's ResNet-50 4096 checkpoint). ``vprbench weights get``
downloads one over HTTPS into ``$VPRBENCH_CACHE/weights`` (or ``--to DIR``): into a ``.part`` file
beside the target, resumed with an HTTP Range request when the server allows it and restarted
cleanly when it does not, checked against the size the server announced (and the catalog's size
and SHA-256 where they are known), fsynced, then renamed into place. A failed or interrupted
download never leaves a file under the final name. Plain http:// is refused except for
127.0.0.1/localhost (local test servers).
"""

from __future__ import annotations

import http.client
import os
import urllib.error
import urllib.parse
import urllib.request
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

from vprbench.algorithms.weights_io import sha256_file
from vprbench.core.errors import UserError

COSPLACE_DIMS = {
    "VGG16": (64, 128, 256, 512),
    "ResNet18": (32, 64, 128, 256, 512),
    "ResNet50": (32, 64, 128, 256, 512, 1024, 2048),
    "ResNet101": (32, 64, 128, 256, 512, 1024, 2048),
    "ResNet152": (32, 64, 128, 256, 512, 1024, 2048),
}
EIGENPLACES_DIMS = {
    "VGG16": (512,),
    "ResNet18": (256, 512),
    "ResNet50": (128, 256, 512, 1024, 2048),
    "ResNet101": (128, 256, 512, 1024, 2048),
}
BACKBONE_NAMES = {"vgg16": "VGG16", "resnet18": "ResNet18", "resnet50": "ResNet50"}
BACKBONE_NAMES |= {"resnet101": "ResNet101", "resnet152": "ResNet152"}
MIXVPR_FILE = "resnet50_MixVPR_4096_channels(1024)_rows(4).ckpt"
MIXVPR_DRIVE_ID = "11rxwsx6aUn7CwRyGxvFOWpAmUxniwREN"
CHUNK = 1 << 16


@dataclass(frozen=True)
class WeightsFile:
    """One released file: its name, method, download URL, and size/SHA-256 when known (None: not
    published; the server's Content-Length is checked and the hash is printed instead)."""

    name: str
    method: str
    url: str
    size: int | None = None
    sha256: str | None = None


def cosplace_file(backbone: str, dim: int, method: str = "cosplace") -> str:
    """``<Backbone>_<dim>_<method>.pth``, the authors' release name."""
    return f"{BACKBONE_NAMES.get(backbone, backbone)}_{dim}_{method}.pth"


def catalog() -> dict[str, WeightsFile]:
    """Every known release file by name (the method names are aliases of their default files)."""
    files = [
        WeightsFile(
            "Pitts30K_struct.mat", "netvlad", "https://cvg-data.inf.ethz.ch/hloc/netvlad/Pitts30K_struct.mat"
        ),
        WeightsFile(
            MIXVPR_FILE, "mixvpr", f"https://drive.google.com/uc?export=download&id={MIXVPR_DRIVE_ID}"
        ),
    ]
    for method, table in (("cosplace", COSPLACE_DIMS), ("eigenplaces", EIGENPLACES_DIMS)):
        for backbone, dims in table.items():
            for dim in dims:
                name = cosplace_file(backbone, dim, method)
                url = f"https://github.com/gmberton/{'CosPlace' if method == 'cosplace' else 'EigenPlaces'}"
                files.append(WeightsFile(name, method, f"{url}/releases/download/v1.0/{name}"))
    return {f.name: f for f in files}


#: the file each method loads when its ``weights`` option is left empty
DEFAULT_FILES = {
    "netvlad": "Pitts30K_struct.mat",
    "cosplace": "ResNet50_2048_cosplace.pth",
    "eigenplaces": "ResNet50_2048_eigenplaces.pth",
    "mixvpr": MIXVPR_FILE,
}


def weights_dir() -> Path:
    """Where fetched weights live: ``$VPRBENCH_CACHE/weights``."""
    from vprbench.data.cache import cache_dir

    return cache_dir() / "weights"


def lookup(name: str, files: dict[str, WeightsFile] | None = None) -> WeightsFile:
    files = catalog() if files is None else files
    name = DEFAULT_FILES.get(name, name)
    if name not in files:
        raise UserError(
            f"no known weights file {name!r}; `vprbench weights list` shows them (e.g. "
            f"{', '.join(list(files)[:3])})"
        )
    return files[name]


def check_url(url: str) -> None:
    """https only, or http to 127.0.0.1/localhost (local test servers)."""
    parts = urllib.parse.urlsplit(url)
    if parts.scheme == "https" or (parts.scheme == "http" and parts.hostname in ("127.0.0.1", "localhost")):
        return
    raise UserError(f"refusing to download {url!r}: only https:// (http:// only for 127.0.0.1/localhost)")


def _open(url: str, offset: int, timeout: float):
    request = urllib.request.Request(url, headers={"User-Agent": "vprbench"})
    if offset:
        request.add_header("Range", f"bytes={offset}-")
    try:
        return urllib.request.urlopen(request, timeout=timeout)  # noqa: S310 (scheme checked)
    except urllib.error.HTTPError as exc:
        if exc.code == 416 and offset:  # the .part is already complete or longer than the file
            return None
        raise UserError(f"download of {url} failed: the server answered {exc.code} {exc.reason}") from None
    except (urllib.error.URLError, OSError) as exc:
        reason = getattr(exc, "reason", exc)
        raise UserError(f"download of {url} failed: {reason}; check the network and try again") from None


def fetch(
    entry: WeightsFile,
    folder: Path | None = None,
    progress: Callable[[int, int | None], None] | None = None,
    timeout: float = 60.0,
) -> Path:
    """Download ``entry`` into ``folder`` (default :func:`weights_dir`) and return its path; an
    existing file of the right size (and hash, when known) is kept as it is."""
    check_url(entry.url)
    folder = Path(folder) if folder else weights_dir()
    folder.mkdir(parents=True, exist_ok=True)
    target, part = folder / entry.name, folder / f".{entry.name}.part"
    if target.is_file() and (entry.size is None or target.stat().st_size == entry.size):
        if entry.sha256 is None or sha256_file(target) == entry.sha256:
            return target
    offset = part.stat().st_size if part.is_file() else 0
    response = _open(entry.url, offset, timeout)
    if response is None:  # 416: restart from scratch
        part.unlink()
        offset, response = 0, _open(entry.url, 0, timeout)
    with response:
        if offset and response.status != 206:
            offset = 0  # no resume support: restart cleanly
        if "text/html" in response.headers.get("Content-Type", ""):
            raise UserError(
                f"download of {entry.url} returned a web page, not {entry.name}; the host asks for a "
                f"browser: fetch the file by hand and pass it with --set weights=FILE"
            )
        length = response.headers.get("Content-Length")
        total = offset + int(length) if length is not None else entry.size
        done = offset
        try:
            with open(part, "ab" if offset else "wb") as fh:
                for block in iter(lambda: response.read(CHUNK), b""):
                    fh.write(block)
                    done += len(block)
                    if progress:
                        progress(done, total)
                fh.flush()
                os.fsync(fh.fileno())
        except (OSError, http.client.HTTPException) as exc:
            raise UserError(
                f"download of {entry.name} interrupted after {done} of {total or '?'} bytes "
                f"({type(exc).__name__}); run the same command again to resume"
            ) from None
    _verify(entry, part, total)
    os.replace(part, target)
    return target


def _verify(entry: WeightsFile, part: Path, total: int | None) -> None:
    """Size against the server and the catalog, SHA-256 against the catalog; a bad file is removed."""
    size = part.stat().st_size
    problem = ""
    if total is not None and size < total:
        raise UserError(
            f"download of {entry.name} interrupted after {size} of {total} bytes (the connection "
            "closed early); run the same command again to resume"
        )
    if total is not None and size != total:
        problem = f"it has {size} bytes, the server announced {total}"
    elif entry.size is not None and size != entry.size:
        problem = f"it has {size} bytes, the release has {entry.size}"
    elif entry.sha256 is not None and sha256_file(part) != entry.sha256:
        problem = f"its SHA-256 is not the release's {entry.sha256[:12]}..."
    if problem:
        part.unlink()
        raise UserError(f"downloaded {entry.name} is not the released file ({problem}); removed it, retry")
