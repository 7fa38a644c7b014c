"""PROJ pipelines for :class:`gcs.geo.LocalFrame`, loaded without running ``pyproj/__init__``.

A frame builds two written-out pipelines (``Transformer.from_pipeline``) and sends arrays
through them.  ``import pyproj`` costs about 0.03 s more than that needs (issue 10): its
``__init__`` imports pyproj.network and pyproj.sync (urllib.request, http.client, ssl, hashlib),
pyproj._show_versions (importlib.metadata, email), the CRS, database, list and proj modules.
:func:`from_pipeline` loads ``pyproj._transformer`` (the compiled class under ``Transformer``)
with stand-ins for the ``pyproj`` and ``pyproj.crs`` packages (:func:`gcs._scipy_parts.submodule`),
and :class:`Pipeline` calls it exactly as ``Transformer.transform`` does, so the coordinates are
the same bits (``tests/test_proj.py``).

The stand-ins stay in ``sys.modules`` as lazy packages: the first use of ``pyproj`` (``import
pyproj``, any attribute) runs its ``__init__`` in that module, a normal, complete pyproj.  The PROJ
context is pyproj's own (pyproj._context: data directory, log function, PROJ_NETWORK); the one
step of ``__init__`` left out is the CA bundle path for downloading grids (these pipelines use
none), set when pyproj is imported in full.  With another pyproj layout, or if loading fails,
:func:`from_pipeline` is ``pyproj.Transformer.from_pipeline`` itself.
"""

from __future__ import annotations

import threading

from ._scipy_parts import submodule

#: loaded under the stand-ins: the transformer, what it needs when it first makes a PROJ context
_PARTS = ("pyproj._transformer", ("pyproj.datadir", "pyproj.utils", "pyproj.enums", "pyproj._compat"))
_SKIP = ("pyproj", "pyproj.crs")
_cache: list = []
_lock = threading.Lock()


def _light():
    """(``_Transformer``, cstrencode, _copytobuffer, _convertback, FORWARD) from pyproj's modules, or None."""
    import sys

    name, also = _PARTS
    if submodule(name, _SKIP, lazy=True, also=also) is None:
        return None
    try:
        tr = sys.modules[name]._Transformer
        utils, enums = sys.modules["pyproj.utils"], sys.modules["pyproj.enums"]
        parts = (tr, sys.modules["pyproj._compat"].cstrencode, utils._copytobuffer, utils._convertback,
                 enums.TransformDirection.FORWARD)
    except (KeyError, AttributeError):
        return None
    return parts if all(hasattr(tr, n) for n in ("from_pipeline", "_transform", "_transform_point")) else None


def _parts():
    with _lock:
        if not _cache:
            _cache.append(_light())
    return _cache[0]


class Pipeline:
    """What gcs uses of ``pyproj.Transformer.from_pipeline(text)``: :meth:`transform` ``(xx, yy)``.

    One PROJ object per thread, as ``Transformer`` keeps (PROJ objects are not thread-safe)."""

    __slots__ = ("text", "_local", "_parts")

    def __init__(self, text: str, parts) -> None:
        self.text = text
        self._parts = parts
        self._local = threading.local()
        self._local.t = parts[0].from_pipeline(parts[1](text))

    def _transformer(self):
        t = getattr(self._local, "t", None)
        if t is None:
            t = self._local.t = self._parts[0].from_pipeline(self._parts[1](self.text))
        return t

    def transform(self, xx, yy):
        """``Transformer.transform(xx, yy)``: the same calls into PROJ, the same types back."""
        t = self._transformer()
        _, _, copytobuffer, convertback, forward = self._parts
        try:                                    # a point (int/float); raises TypeError for anything else
            return t._transform_point(inx=xx, iny=yy, inz=None, intime=None, direction=forward, radians=False,
                                      errcheck=False)
        except TypeError:
            pass
        inx, x_type = copytobuffer(xx)
        iny, y_type = copytobuffer(yy)
        t._transform(inx=inx, iny=iny, inz=None, intime=None, direction=forward, radians=False, errcheck=False)
        return convertback(x_type, inx), convertback(y_type, iny)

    def __reduce__(self):
        return from_pipeline, (self.text,)

    def __repr__(self) -> str:
        return f"Pipeline({self.text!r})"


def from_pipeline(text: str):
    """A transformer for the PROJ pipeline ``text``: a :class:`Pipeline`, or ``pyproj.Transformer``'s own."""
    parts = _parts()
    if parts is None:
        from pyproj import Transformer

        return Transformer.from_pipeline(text)
    return Pipeline(text, parts)
