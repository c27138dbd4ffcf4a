"""Keeps the embedded ArcadeDB tied to the process that started it.

``python -m app.embedded.graph_sitter PARENT_PID java ...`` runs the server and stops it when
the parent is gone -- also after a SIGKILL of the parent, when no at-exit handler runs (a
killed API or worker must not leave a JVM holding the data directory). SIGTERM to the sitter
stops both.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time


def main(argv: list[str]) -> int:
    parent, cmd = int(argv[0]), argv[1:]
    child = subprocess.Popen(cmd, stdin=subprocess.DEVNULL)

    def stop(*_) -> None:
        if child.poll() is None:
            child.terminate()
            try:
                child.wait(15)
            except subprocess.TimeoutExpired:
                child.kill()
        sys.exit(0)

    signal.signal(signal.SIGTERM, stop)
    signal.signal(signal.SIGINT, stop)
    while child.poll() is None:
        try:
            os.kill(parent, 0)
        except ProcessLookupError:
            stop()
        time.sleep(1.0)
    return child.returncode or 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
