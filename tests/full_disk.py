"""A full disk for tests: a private tmpfs (a mount namespace of our own), where one can be made."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

FULL = "/mnt"  # inside the private mount namespace only


def on_a_full_disk(code: str, size: str = "64k", fill: bool = True) -> dict:
    """Run ``code`` in a child process in which FULL is a tmpfs of ``size`` holding
    ``old.csv`` and (``fill``) filled to the last byte by ``filler``; the child may call
    ``fill()`` to fill it again, and sets ``result`` (a dict), returned with the child's
    stderr and what FULL holds afterwards. The tests' helper modules are importable."""
    if shutil.which("unshare") is None:
        pytest.skip("no unshare: cannot make a private tmpfs")
    script = textwrap.dedent(f'''
        import json, os, sys
        sys.argv[1:] = []
        sys.path.insert(0, {str(Path(__file__).parent)!r})
        with open("/mnt/old.csv", "w") as f:
            f.write("old\\n")

        def fill():
            fd = os.open("/mnt/filler", os.O_WRONLY | os.O_CREAT | os.O_APPEND)
            try:
                while True:
                    os.write(fd, b"x" * 4096)
            except OSError:
                pass
            os.close(fd)

        if {fill!r}:
            fill()
        result = {{}}
    ''') + textwrap.dedent(code) + textwrap.dedent('''
        result["listing"] = sorted(os.listdir("/mnt"))
        result["old"] = open("/mnt/old.csv").read()
        print("RESULT " + json.dumps(result))
    ''')
    done = subprocess.run(["unshare", "-rm", "sh", "-c",
                           f"mount -t tmpfs -o size={size} tmpfs {FULL} && exec \"$0\" -c \"$1\"",
                           sys.executable, script], capture_output=True, text=True, timeout=300)
    if "RESULT " not in done.stdout and ("mount" in done.stderr or "unshare" in done.stderr):
        pytest.skip(f"cannot mount a private tmpfs here: {done.stderr.strip()[:200]}")
    assert done.returncode == 0, done.stderr[-2000:]  # no crash
    line = next(line for line in done.stdout.splitlines() if line.startswith("RESULT "))
    return {**json.loads(line[len("RESULT "):]), "stderr": done.stderr}
