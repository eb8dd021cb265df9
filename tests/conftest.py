"""Suite-wide: recordings made by any test (a fuzzed POST /api/recording, a demo process) go
to a temporary directory, never into the repository's working tree; and no server a test
starts takes the fixed Foxglove port (the Foxglove tests ask for it, on a free port)."""

from __future__ import annotations

import atexit
import os
import shutil
import tempfile

if "P3DX_RECORD_DIR" not in os.environ:
    _directory = tempfile.mkdtemp(prefix="p3dx-test-recordings-")
    os.environ["P3DX_RECORD_DIR"] = _directory
    atexit.register(shutil.rmtree, _directory, ignore_errors=True)

os.environ.setdefault("P3DX_FOXGLOVE", "false")
