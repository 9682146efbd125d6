"""Generate-once cache for the private MAVLink dialect (this module uses only the stdlib).

The Python module for ``stealth_onboard.xml`` is generated at first use into
``<cache root>/dialects/<key>/stealth_onboard.py``, where the cache root is
``$STEALTH_ONBOARD_CACHE`` or ``~/.cache/stealth-onboard`` and ``<key>`` is the sha256 of our
XML followed by the XMLs it includes (so a pymavlink upgrade that changes common.xml
regenerates). Generation happens in a temporary folder beside the final one, which is then
renamed into place: two processes generating at once both succeed and one result wins.

The generator itself (pymavlink's mavgen) is passed in by :mod:`stealth_onboard.link.dialect`.
"""

from __future__ import annotations

import hashlib
import importlib.util
import logging
import os
import shutil
import tempfile
from collections.abc import Callable, Sequence
from pathlib import Path
from types import ModuleType

from stealth_onboard.link.errors import DialectError

log = logging.getLogger(__name__)

#: Our dialect definition, shipped as package data.
DIALECT_XML = Path(__file__).with_name("stealth_onboard.xml")
#: Environment variable overriding the cache root.
CACHE_ENV = "STEALTH_ONBOARD_CACHE"

#: ``generate(xml_path, output_py)``: write the Python module for ``xml_path``.
Generator = Callable[[Path, Path], None]


def cache_root() -> Path:
    """``$STEALTH_ONBOARD_CACHE`` if set, else ``~/.cache/stealth-onboard``."""
    env = os.environ.get(CACHE_ENV)
    if env:
        return Path(env).expanduser()
    return Path.home() / ".cache" / "stealth-onboard"


def dialect_key(xml_path: Path, support_xmls: Sequence[Path]) -> str:
    """sha256 (hex) of ``xml_path`` followed by the support XMLs in name order."""
    h = hashlib.sha256(Path(xml_path).read_bytes())
    for p in sorted(support_xmls, key=lambda q: q.name):
        h.update(b"\0" + p.name.encode() + b"\0")
        h.update(p.read_bytes())
    return h.hexdigest()


def ensure_generated(
    generate: Generator,
    support_xmls: Sequence[Path],
    *,
    xml_path: Path = DIALECT_XML,
    root: Path | None = None,
) -> Path:
    """Return the path of the generated module, generating it first if it is not cached.

    ``support_xmls`` (common.xml, standard.xml, minimal.xml) are copied beside our XML so that
    its ``<include>`` resolves. Raises :class:`DialectError` if generation fails.
    """
    xml_path = Path(xml_path)
    key = dialect_key(xml_path, support_xmls)
    base = (root if root is not None else cache_root()) / "dialects"
    final = base / key
    module_py = final / (xml_path.stem + ".py")
    if module_py.is_file():
        return module_py

    base.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{key[:16]}.", suffix=".tmp", dir=base))
    try:
        shutil.copy2(xml_path, tmp / xml_path.name)
        for p in support_xmls:
            shutil.copy2(p, tmp / p.name)
        try:
            generate(tmp / xml_path.name, tmp / module_py.name)
        except Exception as exc:  # mavgen raises assorted exception types
            raise DialectError(f"generating dialect from {xml_path} failed: {exc}") from exc
        if not (tmp / module_py.name).is_file():
            raise DialectError(f"generating dialect from {xml_path} produced no module")
        try:
            os.rename(tmp, final)
            log.info("generated MAVLink dialect %s", final)
        except OSError:
            # Another process renamed its copy into place first: use theirs.
            if not module_py.is_file():
                raise
    finally:
        if tmp.exists():
            shutil.rmtree(tmp, ignore_errors=True)
    return module_py


_loaded: dict[Path, ModuleType] = {}


def load_module(module_py: Path) -> ModuleType:
    """Import a generated dialect module from its file (once per process and path)."""
    module_py = Path(module_py).resolve()
    if module_py in _loaded:
        return _loaded[module_py]
    name = f"_stealth_onboard_dialect_{module_py.parent.name[:16]}"
    spec = importlib.util.spec_from_file_location(name, module_py)
    if spec is None or spec.loader is None:
        raise DialectError(f"cannot load dialect module {module_py}")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    _loaded[module_py] = module
    return module
