"""LAZ point clouds decompressed in a child process.

lazrs, the LAZ codec laspy uses, is Rust: a damaged chunk table makes it ask for tens of GB
and abort the whole process on the failed allocation, which no ``except`` can catch
(fuzzing found this). So the points are decoded by a child ``python -m designrl.sim.laz``
under a memory limit, reading the file through the descriptor the parent checked, and come
back as a plain ``.npy`` (read with ``allow_pickle=False``). A child that fails or dies is
one line of refusal, not a dead command.
"""

from __future__ import annotations

import os
import resource
import signal
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import BinaryIO, Final

import numpy as np

from designrl.errors import UsageError

# 20 million points decode in about 1.2 GB; the limit refuses a file that claims far more.
CHILD_MEMORY_BYTES: Final = 4 << 30
CHILD_TIMEOUT_S: Final = 600
ERROR_PREFIX: Final = "designrl-laz: "


def read_laz_points(handle: BinaryIO, path: Path) -> np.ndarray:
    """The (N, 3) float64 coordinates of the LAZ file open as ``handle``."""
    fd = handle.fileno()
    # The child shares the descriptor's offset; a buffered seek may not move it.
    os.lseek(fd, 0, os.SEEK_SET)
    with tempfile.TemporaryDirectory(prefix="designrl-laz-") as folder:
        out = Path(folder) / "xyz.npy"
        try:
            child = subprocess.run(
                # -P: the child's path does not start with the working directory.
                [sys.executable, "-P", "-m", "designrl.sim.laz", str(fd), str(out)],
                pass_fds=(fd,),
                capture_output=True,
                text=True,
                timeout=CHILD_TIMEOUT_S,
                check=False,
            )
        except subprocess.TimeoutExpired:
            raise UsageError(
                f"terrain file {path}: the LAZ decoder did not finish in {CHILD_TIMEOUT_S} s"
            ) from None
        if child.returncode != 0:
            said = [line for line in child.stderr.splitlines() if line.startswith(ERROR_PREFIX)]
            if said:
                why = said[-1][len(ERROR_PREFIX) :]
            elif child.returncode < 0:
                why = f"the decoder died of {_signal_name(-child.returncode)}"
            else:
                why = f"the decoder failed (exit code {child.returncode})"
            raise UsageError(f"terrain file {path}: not a readable LAZ point cloud ({why})")
        return np.asarray(np.load(out, allow_pickle=False), dtype=np.float64)


def _signal_name(number: int) -> str:
    try:
        return signal.Signals(number).name
    except ValueError:  # a real-time signal has no name
        return f"signal {number}"


def _decode(fd: int, out: Path) -> None:
    import laspy

    with (
        os.fdopen(fd, "rb", closefd=False) as handle,
        laspy.open(handle, closefd=False, laz_backend=laspy.LazBackend.Lazrs) as reader,
    ):
        points = reader.read()
    np.save(out, np.column_stack([np.asarray(points[c], dtype=np.float64) for c in "xyz"]))


if __name__ == "__main__":
    # Limited before the codec loads: an allocation over it fails (and aborts) here only.
    resource.setrlimit(resource.RLIMIT_AS, (CHILD_MEMORY_BYTES, CHILD_MEMORY_BYTES))
    try:
        _decode(int(sys.argv[1]), Path(sys.argv[2]))
    except BaseException as error:  # lazrs panics are BaseException: told in one line too
        first = str(error).strip().splitlines()[0] if str(error).strip() else ""
        print(f"{ERROR_PREFIX}{type(error).__name__}: {first}", file=sys.stderr)
        sys.exit(3)
