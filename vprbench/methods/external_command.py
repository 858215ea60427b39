"""external-command: a user command (your network) writes the descriptors of each traverse."""

from __future__ import annotations

import shlex
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

from vprbench.algorithms.descriptors import check_rows, load_array
from vprbench.api import (
    ExternalMethod,
    MatchResult,
    Option,
    Preprocess,
    Traverse,
    UserError,
    metric_option,
    register_method,
    shared_options,
    traverse_cache_key,
)
from vprbench.api.command import (
    entry_folder,
    fill,
    frame_paths,
    image_list,
    load_entry,
    parse_template,
    run_command,
    save_entry,
    write_image_list,
)


@register_method
class ExternalCommand(ExternalMethod):
    """Run a user command once per traverse to write its descriptors, then match them.

    ``command`` is a template such as ``python mynet.py {images} {out}``: ``{images}`` is a UTF-8
    text file with one absolute image path per line (in traverse order), ``{out}`` the ``.npy``
    file the command must write (one row per image). These two are the only placeholders, used
    bare (no ``{out:...}`` or ``{out!r}``); literal braces are ``{{ }}``. A path that a line-based
    reader could not read back (a newline or other control character in it, surrounding spaces,
    non-UTF-8 bytes) is listed as a symbolic link with a safe name. The command is split like a
    shell line but run without a shell (wrap it in ``bash -c '...'`` for pipes). Traverses
    rendered in memory (e.g. ``synthetic``) are first written out as PNGs.

    Each run may take ``timeout`` seconds (default 3600); then, or when vprbench is interrupted
    (Ctrl-C, SIGTERM, SIGHUP), the command's whole process group is stopped (SIGTERM, then
    SIGKILL 5 s later), as is anything it leaves running when it exits. Its output goes to files,
    so a background child holding it open does not keep vprbench waiting.

    Outputs are cached under ``$VPRBENCH_CACHE/external-command/``, keyed by the command and the
    image list (paths, sizes, modification times). The command's wall time is the extract stage
    (sub-stage ``extract/command``); a cached result re-reports the time of the run that made it,
    so repeats and later runs show the same extraction cost without rerunning the network.
    ``cache=false`` runs the command every time. Matching is as in ``external-descriptors``.
    """

    name = "external-command"
    about = (
        'a command run once per traverse that writes descriptors (`--set command="python net.py {images} '
        '{out}"`; only `{images}` and `{out}`, bare), stopped with its whole process group after '
        "`timeout` seconds (default 3600), timed as extraction and cached"
    )
    list_order = 160
    summary = "a user command writes descriptors per traverse (cached, timed as extraction)"
    options = {
        "command": Option("", "program and arguments; placeholders {images} (list file) and {out} (.npy)"),
        "timeout": Option(
            3600.0, "seconds one run of the command may take before it is stopped", low=0.001, high=10**7
        ),
        "cache": Option(True, "reuse the descriptors of an earlier run of the same command and images"),
        **metric_option(),
        **shared_options(),
    }

    def check_config(self) -> None:
        super().check_config()
        if self.config["command"]:  # required, but only when it runs: `vprbench info` builds a bare instance
            parse_template(self.config["command"])

    def setup(self) -> None:
        super().setup()
        if not self.config["command"]:
            raise UserError(
                'external-command needs --set command="python mynet.py {images} {out}" '
                "(a program that writes one descriptor row per image to {out})"
            )

    def extract(self, images, traverse: Traverse, role: str) -> np.ndarray:
        command = self.config["command"]
        key = traverse_cache_key(traverse, Preprocess()) if self.config["cache"] else None
        folder = entry_folder(command, key) if key else None
        what = f"{role} traverse {traverse.name!r}"
        where = f"output of command {command!r} for the {what}"
        cached = load_entry(folder, len(traverse)) if folder is not None else None
        if cached is not None:
            array, seconds = cached
            self.timer.credit("command", seconds)
            return check_rows(array, len(traverse), what, where)
        with tempfile.TemporaryDirectory(prefix="vprbench-cmd-") as tmp:
            work = Path(tmp)
            write_image_list(image_list(frame_paths(traverse, work), work / "links"), work / "images.txt")
            out = work / "descriptors.npy"
            argv = fill(parse_template(command), {"images": str(work / "images.txt"), "out": str(out)})
            with self.timer("command"):
                start = time.perf_counter()
                done = run_command(argv, self.opts.timeout, work)
                seconds = time.perf_counter() - start
            if done.returncode != 0:
                raise UserError(
                    f"external-command: {argv[0]!r} exited with status {done.returncode} on "
                    f"the {role} traverse: {done.last_line}"
                )
            if not out.is_file():
                raise UserError(
                    f"external-command: the command finished but wrote no {{out}} file "
                    f"({out.name}); it must save one row per image with numpy.save"
                )
            array = check_rows(load_array(str(out), "{out}"), len(traverse), what, where)
        if folder is not None:
            save_entry(
                folder,
                array,
                {"command": command, "seconds": seconds, "n": len(traverse), "traverse": traverse.name},
            )
        return array

    def match(self, reference_features, query_features) -> MatchResult:
        return self.match_descriptors(reference_features, query_features)

    @classmethod
    def conformance_config(cls, workdir: Path, pair: Any) -> dict[str, Any]:
        script = workdir / "thumbs.py"
        script.write_text(THUMBS_SCRIPT)
        return {"command": f"{shlex.quote(sys.executable)} {shlex.quote(str(script))} {{images}} {{out}}"}


#: a tiny outside "network" for tests and the README: 32x16 grey thumbnails, mean-removed
THUMBS_SCRIPT = """\
import sys
import cv2
import numpy as np

paths = open(sys.argv[1], encoding="utf-8").read().split("\\n")
rows = []
for path in filter(None, paths):
    image = cv2.imread(path, cv2.IMREAD_GRAYSCALE)
    thumb = cv2.resize(image, (32, 16), interpolation=cv2.INTER_AREA).astype(np.float32)
    rows.append((thumb - thumb.mean()).ravel())
np.save(sys.argv[2], np.stack(rows))
"""
