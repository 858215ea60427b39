"""Methods from outside: descriptors or a score matrix another tool wrote, or a command that writes them.

These wrappers let NetVLAD, CosPlace, LoST-X or your own network be scored by the same evaluator and
timing harness as the built-in methods. Descriptor files hold one row per image in traverse order
(``.npy``, ``.npz`` with one array or ``FILE.npz:KEY``, or ``.csv``/``.txt``); they are loaded
without pickle, so a file can never run code.
"""

from __future__ import annotations

import hashlib
import json
import os
import shlex
import string
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

from vprbench.errors import UserError
from vprbench.algorithms.patchnorm import patch_normalise
from vprbench.cache import cache_dir, traverse_cache_key
from vprbench.images import Preprocess, load_traverse
from vprbench.method import MatchResult, Method
from vprbench.registry import register_method
from vprbench.algorithms.seqsearch import (SEQSLAM_DEFAULTS, seqslam_match, seqslam_min_length, seqslam_options,
                                seqslam_unmatched)
from vprbench.traverse import Traverse

METRICS = ("cosine", "l2", "l1")
BACKENDS = ("none", "seqslam")
#: SeqSLAM back-end options (``vprbench.algorithms.seqsearch``), with OpenSeqSLAM's defaults
SEQ_OPTIONS = dict(SEQSLAM_DEFAULTS)
SIZE_OPTIONS = {"params": 0, "layers": 0, "neurons": 0}
PLACEHOLDERS = ("images", "out", "n", "role")


# ---- shared helpers ---------------------------------------------------------------------------

def load_array(spec: str, option: str) -> np.ndarray:
    """A numeric array from ``.npy``, ``.npz`` (one array, or ``FILE.npz:KEY``), ``.csv`` or ``.txt``."""
    if not spec:
        raise UserError(f"option {option!r} is required: give --set {option}=FILE (.npy, .npz or .csv)")
    path, key = spec, None
    if ".npz:" in spec:
        path, key = spec.rsplit(":", 1)
    if not Path(path).is_file():
        raise UserError(f"{option}: file {path!r} does not exist; give the path of a .npy/.npz/.csv file")
    try:
        if Path(path).suffix.lower() in (".csv", ".txt"):
            return np.loadtxt(path, delimiter="," if path.lower().endswith(".csv") else None,
                              ndmin=2, dtype=np.float64)
        data = np.load(path, allow_pickle=False)
        if isinstance(data, np.lib.npyio.NpzFile):
            with data:
                names = list(data.files)
                if key is None:
                    key = names[0] if len(names) == 1 else ("descriptors" if "descriptors" in names else None)
                if key not in names:
                    raise UserError(f"{option}: {path!r} holds arrays {names}; name one as {path}:KEY "
                                    "or save a single array")
                data = data[key]
        return np.asarray(data)
    except ValueError as exc:
        raise UserError(f"{option}: could not read {path!r} as a numeric array ({exc}); "
                        "save it with numpy.save from a float array") from None
    except OSError as exc:
        raise UserError(f"{option}: {path!r} is not a .npy/.npz/.csv file ({exc})") from None


def check_rows(array: np.ndarray, n: int, what: str, where: str) -> np.ndarray:
    """Float32 (n, D): the right row count and finite values, else a one-line user error."""
    if not np.issubdtype(array.dtype, np.number) or np.issubdtype(array.dtype, np.complexfloating):
        raise UserError(f"{where} holds {array.dtype} values; expected real numbers, one row per image")
    if array.ndim != 2:
        raise UserError(f"{where} has shape {array.shape}; expected ({n}, D): one row per image of the {what}")
    if array.shape[0] != n:
        raise UserError(f"{where} has {array.shape[0]} rows but the {what} has {n} images; "
                        "write one row per image, in traverse order")
    bad = np.flatnonzero(~np.isfinite(array).all(axis=1))
    if bad.size:
        rows = ", ".join(map(str, bad[:5])) + (", ..." if bad.size > 5 else "")
        raise UserError(f"{where}: {bad.size} row(s) hold NaN or inf (rows {rows}); "
                        "fix the descriptors of those images")
    return np.ascontiguousarray(array, dtype=np.float32)


def descriptor_similarity(query: np.ndarray, reference: np.ndarray, metric: str = "cosine") -> np.ndarray:
    """S (n_query, n_ref), higher = more similar: cosine similarity, minus the Euclidean distance
    (``l2``), or minus the mean absolute difference per dimension (``l1``, the ``sad`` kernel).

    Cosine and L2 are computed in float64 so that a descriptor compared with itself is never beaten
    by rounding; a zero descriptor has cosine similarity 0 with everything.
    """
    if metric == "l1":
        from vprbench.algorithms.sad import sad_matrix

        return -sad_matrix(query, reference).astype(np.float64)
    q = np.asarray(query, dtype=np.float64)
    r = np.asarray(reference, dtype=np.float64)
    if metric == "cosine":
        qn = q / np.maximum(np.linalg.norm(q, axis=1, keepdims=True), 1e-12)
        rn = r / np.maximum(np.linalg.norm(r, axis=1, keepdims=True), 1e-12)
        return qn @ rn.T
    sq = (q * q).sum(1)[:, None] + (r * r).sum(1)[None, :] - 2.0 * (q @ r.T)
    return -np.sqrt(np.maximum(sq, 0.0))


class _External(Method):
    """Shared options: a similarity ``metric``, an optional SeqSLAM ``backend``, the model size."""

    in_default_compare = False
    base_config: dict[str, Any] = {"backend": "none", **SEQ_OPTIONS, **SIZE_OPTIONS}

    def check_config(self) -> None:
        c = self.config
        if "metric" in c and c["metric"] not in METRICS:
            raise UserError(f"{self.name}: metric must be one of {', '.join(METRICS)}, got {c['metric']!r}")
        if c["backend"] not in BACKENDS:
            raise UserError(f"{self.name}: backend must be one of {', '.join(BACKENDS)}, got {c['backend']!r}")
        for key in SIZE_OPTIONS:
            if c[key] < 0:
                raise UserError(f"{self.name}: {key} must be >= 0, got {c[key]}")
        self.sequential = c["backend"] == "seqslam"  # per instance: the back end filters over queries
        seqslam_options(**self.seq_options())

    def preprocess(self) -> Preprocess | None:
        return None

    def seq_options(self) -> dict[str, Any]:
        return {k: self.config[k] for k in SEQ_OPTIONS}

    def min_length(self) -> int:
        if self.config["backend"] == "seqslam":
            return int(seqslam_min_length(**self.seq_options()))
        return 1

    def max_unmatched(self, n_query: int) -> int:
        if self.config["backend"] == "seqslam":
            return int(seqslam_unmatched(n_query, **self.seq_options()))
        return 0

    def model_size(self, n_ref: int) -> dict[str, int]:
        return {k: int(self.config[k]) for k in SIZE_OPTIONS}

    def finish(self, scores: np.ndarray) -> MatchResult:
        """Nearest neighbour on S, or SeqSLAM on the difference -S (lower = more similar)."""
        if self.config["backend"] == "seqslam":
            difference = np.asarray(-scores, dtype=np.float32)
            return seqslam_match(difference, timer=self.timer, **self.seq_options())
        return MatchResult.from_scores(scores)  # best and confidence from the float64 scores


# ---- external-descriptors ---------------------------------------------------------------------

@register_method
class ExternalDescriptors(_External):
    """Descriptors another tool wrote: one row per image, in traverse order, for both traverses.

    ``ref_descriptors`` / ``query_descriptors`` name the files. S is the cosine similarity
    (``metric=cosine``, default), minus the Euclidean distance (``metric=l2``) or minus the mean
    absolute difference per dimension (``metric=l1``, the kernel of ``sad``); the best match
    is the row maximum and its confidence the score. With ``backend=seqslam`` the difference
    matrix (-S: 1 - cosine up to a constant, or the distance) goes through OpenSeqSLAM's contrast
    enhancement and sequence search instead (``vprbench.algorithms.seqsearch``; options ``ds``, ``vmin``,
    ``vmax``, ``vstep``, ``R``, ``Rwindow``, ... with its defaults), leaving the first and last
    ds/2 queries unmatched. ``params``, ``layers``
    and ``neurons`` only fill the model-size columns of reports. The extract stage times reading
    the files; to time your network too, use ``external-command``.
    """

    name = "external-descriptors"
    summary = "descriptors from .npy/.npz files another tool wrote; cosine or L2, optional SeqSLAM"
    default_config = {"ref_descriptors": "", "query_descriptors": "", "metric": "cosine",
                      **_External.base_config}

    def extract(self, images, traverse: Traverse, role: str) -> np.ndarray:
        key = "ref_descriptors" if role == "reference" else "query_descriptors"
        array = load_array(self.config[key], key)
        return check_rows(array, len(traverse), f"{role} traverse {traverse.name!r}",
                          f"{key} {self.config[key]!r}")

    def match(self, reference_features, query_features) -> MatchResult:
        if reference_features.shape[1] != query_features.shape[1]:
            raise UserError(
                f"descriptor dimensions differ: reference {reference_features.shape[1]}, query "
                f"{query_features.shape[1]}; write both traverses with the same network and settings")
        with self.timer("difference"):
            scores = descriptor_similarity(query_features, reference_features, self.config["metric"])
        return self.finish(scores)

    @classmethod
    def conformance_config(cls, workdir: Path, pair: Any) -> dict[str, Any]:
        ref, query = simple_descriptors(pair.reference), simple_descriptors(pair.query)
        np.save(workdir / "ref.npy", ref)
        np.save(workdir / "query.npy", query)
        return {"ref_descriptors": str(workdir / "ref.npy"), "query_descriptors": str(workdir / "query.npy")}


def simple_descriptors(traverse: Traverse) -> np.ndarray:
    """A stand-in outside front end: patch-normalised 32x16 thumbnails, flattened (float32)."""
    images = load_traverse(traverse, Preprocess(width=32, height=16), use_cache=False)
    return patch_normalise(images, 8).reshape(len(images), -1).astype(np.float32)


# ---- external-similarity ----------------------------------------------------------------------

@register_method
class ExternalSimilarity(_External):
    """A precomputed score matrix, n_query x n_ref (``similarity=FILE``; ``.npy``/``.npz``/``.csv``).

    Higher is more similar unless ``higher_is_better=false`` (distances), which negates it. A
    reference-by-query matrix (VPR_Tutorial's layout) is refused unless ``transpose=true``. The
    best match is the row maximum; ``backend=seqslam`` runs the sequence search on -S instead.
    """

    name = "external-similarity"
    summary = "a precomputed n_query x n_ref score matrix from a file"
    default_config = {"similarity": "", "higher_is_better": True, "transpose": False,
                      **_External.base_config}

    def check_config(self) -> None:
        super().check_config()
        self._n_ref: int | None = None

    def extract(self, images, traverse: Traverse, role: str) -> Any:
        if role == "reference":
            self._n_ref = len(traverse)
            return self._n_ref
        spec, n_ref, n_query = self.config["similarity"], self._n_ref, len(traverse)
        matrix = load_array(spec, "similarity")
        if self.config["transpose"]:
            matrix = matrix.T
        elif (matrix.ndim == 2 and matrix.shape == (n_ref, n_query) and n_ref != n_query):
            raise UserError(f"similarity {spec!r} is {n_ref} x {n_query} (reference x query); expected "
                            f"{n_query} x {n_ref} (query x reference): pass --set transpose=true")
        if matrix.ndim == 2 and matrix.shape[0] == n_query and matrix.shape[1] != n_ref:
            raise UserError(f"similarity {spec!r} has {matrix.shape[1]} columns but the reference has "
                            f"{n_ref} images; expected shape {n_query} x {n_ref}")
        matrix = check_rows(matrix, n_query, f"query traverse {traverse.name!r}", f"similarity {spec!r}")
        return matrix if self.config["higher_is_better"] else -matrix

    def match(self, reference_features, query_features) -> MatchResult:
        return self.finish(np.asarray(query_features, dtype=np.float64))

    @classmethod
    def conformance_config(cls, workdir: Path, pair: Any) -> dict[str, Any]:
        ref, query = simple_descriptors(pair.reference), simple_descriptors(pair.query)
        np.save(workdir / "similarity.npy", descriptor_similarity(query, ref).astype(np.float32))
        return {"similarity": str(workdir / "similarity.npy")}


# ---- external-command -------------------------------------------------------------------------

@register_method
class ExternalCommand(_External):
    """Run a user command once per traverse to write its descriptors, then match them.

    ``command`` is a template such as ``python mynet.py {images} {out}``: ``{images}`` is a text
    file with one image path per line (in traverse order), ``{out}`` the ``.npy`` file the command
    must write (one row per image), ``{n}`` the image count and ``{role}`` ``reference`` or
    ``query``. It is split like a shell line but run without a shell (wrap it in ``bash -c '...'``
    for pipes). Traverses rendered in memory (e.g. ``synthetic``) are first written out as PNGs.

    Outputs are cached under ``$VPRBENCH_CACHE/external-command/``, keyed by the command and the
    image list (paths, sizes, modification times). The command's wall time is the extract stage
    (sub-stage ``extract/command``); a cached result re-reports the time of the run that made it,
    so repeats and later runs show the same extraction cost without rerunning the network.
    ``cache=false`` runs the command every time. Matching is as in ``external-descriptors``.
    """

    name = "external-command"
    summary = "a user command writes descriptors per traverse (cached, timed as extraction)"
    default_config = {"command": "", "metric": "cosine", "cache": True, **_External.base_config}

    def check_config(self) -> None:
        super().check_config()
        command = self.config["command"]
        self._tokens: list[str] = []
        if not command:
            return  # required, but only when it runs: `vprbench info` builds a bare instance
        try:
            tokens = shlex.split(command)
            fields = {f for t in tokens for _, f, _, _ in string.Formatter().parse(t) if f is not None}
        except ValueError as exc:
            raise UserError(f"external-command: cannot parse command {command!r} ({exc}); "
                            "check its quotes and braces (write literal braces as {{ }})") from None
        unknown = sorted(fields - set(PLACEHOLDERS))
        if unknown:
            raise UserError(f"external-command: unknown placeholder {{{unknown[0]}}} in the command; "
                            f"valid: {', '.join('{' + p + '}' for p in PLACEHOLDERS)}")
        if "out" not in fields:
            raise UserError("external-command: the command must contain {out}, the .npy file it writes")
        self._tokens = tokens

    def preprocess(self) -> None:
        if not self._tokens:  # checked before anything runs
            raise UserError('external-command needs --set command="python mynet.py {images} {out}" '
                            "(a program that writes one descriptor row per image to {out})")
        return None

    def extract(self, images, traverse: Traverse, role: str) -> np.ndarray:
        self.preprocess()  # the command is required
        key = traverse_cache_key(traverse, Preprocess()) if (self.config["cache"]) else None
        digest = hashlib.sha1(f"{self.config['command']}\0{key}".encode()).hexdigest() if key else None
        folder = cache_dir() / "external-command" / digest if digest else None
        where = f"output of command {self.config['command']!r} for the {role} traverse {traverse.name!r}"
        if folder is not None and (folder / "meta.json").is_file():
            try:
                meta = json.loads((folder / "meta.json").read_text())
                array = np.load(folder / "descriptors.npy", allow_pickle=False)
                if array.shape[0] == len(traverse):
                    self.timer.credit("command", float(meta["seconds"]))
                    return check_rows(array, len(traverse), f"{role} traverse {traverse.name!r}", where)
            except (OSError, ValueError, KeyError):
                pass  # a damaged cache entry is rebuilt
        with tempfile.TemporaryDirectory(prefix="vprbench-cmd-") as tmp:
            work = Path(tmp)
            paths = frame_paths(traverse, work)
            (work / "images.txt").write_text("".join(f"{p}\n" for p in paths))
            out = work / "descriptors.npy"
            values = {"images": str(work / "images.txt"), "out": str(out), "n": str(len(traverse)),
                      "role": role}
            argv = [t.format(**values) for t in self._tokens]
            with self.timer("command"):
                start = time.perf_counter()
                proc = run_command(argv)
                seconds = time.perf_counter() - start
            if proc.returncode != 0:
                tail = (proc.stderr or proc.stdout or "").strip().splitlines()[-1:] or ["(no output)"]
                raise UserError(f"external-command: {argv[0]!r} exited with status {proc.returncode} on "
                                f"the {role} traverse: {tail[0][:300]}")
            if not out.is_file():
                raise UserError(f"external-command: the command finished but wrote no {{out}} file "
                                f"({out.name}); it must save one row per image with numpy.save")
            array = check_rows(load_array(str(out), "{out}"), len(traverse),
                               f"{role} traverse {traverse.name!r}", where)
        if folder is not None:
            save_entry(folder, array, {"command": self.config["command"], "seconds": seconds,
                                       "n": len(traverse), "traverse": traverse.name})
        return array

    match = ExternalDescriptors.match

    @classmethod
    def conformance_config(cls, workdir: Path, pair: Any) -> dict[str, Any]:
        script = workdir / "thumbs.py"
        script.write_text(THUMBS_SCRIPT)
        return {"command": f"{shlex.quote(sys.executable)} {shlex.quote(str(script))} {{images}} {{out}}"}


#: a tiny outside "network" for tests and the README: 32x16 grey thumbnails, mean-removed
THUMBS_SCRIPT = '''\
import sys
import cv2
import numpy as np

paths = open(sys.argv[1]).read().split("\\n")
rows = []
for path in filter(None, paths):
    image = cv2.imread(path, cv2.IMREAD_GRAYSCALE)
    thumb = cv2.resize(image, (32, 16), interpolation=cv2.INTER_AREA).astype(np.float32)
    rows.append((thumb - thumb.mean()).ravel())
np.save(sys.argv[2], np.stack(rows))
'''


def run_command(argv: list[str]) -> subprocess.CompletedProcess:
    """Run ``argv`` without a shell, capturing its output; a missing program is a user error."""
    try:
        return subprocess.run(argv, capture_output=True, text=True, stdin=subprocess.DEVNULL)
    except FileNotFoundError:
        raise UserError(f"external-command: program {argv[0]!r} not found; give a full path or "
                        "check the command") from None
    except PermissionError:
        raise UserError(f"external-command: {argv[0]!r} is not executable") from None


def frame_paths(traverse: Traverse, work: Path) -> list[str]:
    """Absolute image paths of the traverse; in-memory frames are written to ``work`` as PNGs."""
    if traverse.is_files:
        return [os.path.abspath(f) for f in traverse.frames]
    import cv2

    folder = work / "frames"
    folder.mkdir()
    paths = []
    for i in range(len(traverse)):
        path = folder / f"{i:06d}.png"
        cv2.imwrite(str(path), traverse.load(i))
        paths.append(str(path))
    return paths


def save_entry(folder: Path, array: np.ndarray, meta: dict[str, Any]) -> None:
    """Write a cache entry: descriptors first, meta.json last (its presence marks it complete)."""
    try:
        folder.mkdir(parents=True, exist_ok=True)
        for name, writer in (("descriptors.npy", lambda fh: np.save(fh, array)),
                             ("meta.json", lambda fh: fh.write(json.dumps(meta).encode()))):
            fd, tmp = tempfile.mkstemp(dir=folder, suffix=".tmp")
            with os.fdopen(fd, "wb") as fh:
                writer(fh)
            os.replace(tmp, folder / name)
    except OSError:
        pass  # the cache is an optimisation
