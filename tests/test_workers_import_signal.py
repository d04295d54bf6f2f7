"""A stop signal inside an import is delivered again later (rrmon.workers._stop): raised
there, CPython's module-lock bookkeeping can swallow it and leave a run hanging."""

from __future__ import annotations

import importlib
import sys
from pathlib import Path

from rrmon import workers


def test_code_run_by_an_import_is_seen_as_importing(tmp_path: Path, monkeypatch) -> None:
    (tmp_path / "probe_import_mod.py").write_text(
        "import sys\nfrom rrmon import workers\nINSIDE = workers._importing(sys._getframe())\n"
    )
    monkeypatch.syspath_prepend(str(tmp_path))
    module = importlib.import_module("probe_import_mod")
    assert module.INSIDE is True
    assert workers._importing(sys._getframe()) is False
    sys.modules.pop("probe_import_mod", None)
