"""gcs._proj: a frame's pipelines without pyproj's ``__init__``, the same bits as pyproj's Transformer."""

from __future__ import annotations

import pickle
import subprocess
import sys
import threading
from pathlib import Path

import numpy as np
import pytest
from pyproj import Transformer

from gcs import _proj
from gcs.geo import LocalFrame, frame_pipelines
from tests.test_startup import _run

ROOT = Path(__file__).resolve().parents[1]
PAPER = ROOT / "examples" / "paper_site.geojson"
#: what pyproj/__init__ drags in and a plan does not need
HEAVY = ("pyproj.network", "pyproj.sync", "pyproj._show_versions", "pyproj.transformer", "pyproj.database",
         "pyproj.crs.crs", "urllib.request", "http.client", "importlib.metadata", "email")


def _heavy() -> tuple[str, ...]:
    """HEAVY, less what numba itself imports (importlib.metadata, email) when no C compiler builds the
    native kernels and numba's run instead."""
    from gcs.trajectory import _native
    return HEAVY if _native.library() is not None else tuple(m for m in HEAVY if m not in ("importlib.metadata",
                                                                                          "email"))


def test_a_default_plan_imports_none_of_pyprojs_network_sync_or_metadata(tmp_path):
    out = _run("import sys\n"
               "from gcs.cli import main\n"
               f"rc = main(['plan', '--area', {str(PAPER)!r}, '--out', {str(tmp_path / 'plan')!r}, '--quiet'])\n"
               "import gcs.geo\n"
               f"print(rc, type(gcs.geo.LocalFrame(0.0, 0.0)._fwd).__name__, "
               f"sorted(m for m in {_heavy()!r} if m in sys.modules))\n")
    assert out == "0 Pipeline []"
    assert (tmp_path / "plan" / "manifest.json").is_file()


@pytest.mark.parametrize("lat0, lon0", [(35.53, 139.70), (-33.9, 151.2), (0.0, 179.99), (78.2, -15.6)])
def test_frame_coordinates_are_those_of_pyprojs_transformer_bit_for_bit(lat0, lon0):
    frame = LocalFrame(lat0, lon0)
    assert isinstance(frame._fwd, _proj.Pipeline)
    fwd, inv = (Transformer.from_pipeline(p) for p in frame_pipelines(lat0, lon0))
    rng = np.random.default_rng(3)
    lon = lon0 + rng.normal(0.0, 0.3, 500)
    lat = np.clip(lat0 + rng.normal(0.0, 0.3, 500), -90.0, 90.0)
    for ours, theirs, (x, y) in ((frame._fwd, fwd, (lon, lat)), (frame._inv, inv, (lon * 1e3, lat * 1e3))):
        for args in ((x, y), (x[:1], y[:1]), (float(x[0]), float(y[0])), (x[:3].tolist(), y[:3].tolist()),
                     (tuple(x[:2]), tuple(y[:2])), (x.reshape(20, 25), y.reshape(20, 25)), (x[::-3], y[::-3])):
            a, b = ours.transform(*args), theirs.transform(*args)
            assert type(a) is type(b) and [type(v) for v in a] == [type(v) for v in b]
            assert all(np.asarray(u).tobytes() == np.asarray(v).tobytes() for u, v in zip(a, b))


def test_a_pipeline_pickles_and_works_in_another_thread():
    frame = LocalFrame(35.53, 139.70)
    lon, lat = np.array([139.71, 139.69]), np.array([35.52, 35.54])
    here = frame.to_local(lon, lat)
    copy = pickle.loads(pickle.dumps(frame._fwd))
    assert np.array_equal(copy.transform(lon, lat), here)
    there = []
    t = threading.Thread(target=lambda: there.append(frame.to_local(lon, lat)))
    t.start()
    t.join()
    assert np.array_equal(there[0], here)


def test_bad_pipelines_raise_pyprojs_error():
    from pyproj.exceptions import ProjError

    with pytest.raises(ProjError):
        _proj.from_pipeline("+proj=pipeline +step +proj=nonsense")


def test_pyproj_imported_after_the_light_route_is_the_whole_package():
    out = _run("import sys\n"
               "from gcs.geo import LocalFrame\n"
               "f = LocalFrame(35.53, 139.70)\n"
               "e = f.to_local(139.71, 35.52)\n"
               f"assert not [m for m in {HEAVY!r} if m in sys.modules]\n"
               "import pyproj, pyproj.crs.datum\n"
               "assert 'pyproj.network' in sys.modules and pyproj.__version__\n"
               "assert pyproj.CRS('EPSG:4326').name == 'WGS 84' and pyproj.crs.datum.CustomDatum\n"
               "assert pyproj.datadir.get_data_dir() and pyproj._transformer is sys.modules['pyproj._transformer']\n"
               "g = pyproj.Geod(ellps='WGS84').inv(139.70, 35.53, 139.71, 35.52)[2]\n"
               "assert abs(g - float(sum(v * v for v in e)) ** 0.5) < 1e-6\n"
               "t = pyproj.Transformer.from_crs('EPSG:4326', 'EPSG:3857', always_xy=True)\n"
               "assert LocalFrame(1.0, 2.0).to_local(2.0, 1.0) == (0.0, 0.0)\n"
               "print(round(t.transform(0.0, 0.0)[0], 6))\n")
    assert out == "0.0"
    # the other ways in: from-import, and a submodule first
    assert _run("from gcs.geo import LocalFrame; LocalFrame(1.0, 2.0)\n"
                "from pyproj import CRS, Geod; print(CRS.from_epsg(4326).to_epsg(), Geod(ellps='WGS84').a)") \
        == "4326 6378137.0"
    assert _run("from gcs.geo import LocalFrame; LocalFrame(1.0, 2.0)\n"
                "import pyproj.crs as c; import pyproj; print(c.CRS('EPSG:3857').to_epsg(), pyproj.proj.Proj)") \
        == "3857 <class 'pyproj.proj.Proj'>"


def test_without_the_light_route_it_is_pyprojs_transformer(monkeypatch):
    monkeypatch.setattr(_proj, "_cache", [None])
    frame = LocalFrame(35.53, 139.70)
    assert isinstance(frame._fwd, Transformer)
    monkeypatch.undo()
    lon, lat = np.array([139.71, 139.69]), np.array([35.52, 35.54])
    assert np.array_equal(frame.to_local(lon, lat), LocalFrame(35.53, 139.70).to_local(lon, lat))


def test_a_foreign_layout_falls_back(monkeypatch):
    monkeypatch.setattr(_proj, "submodule", lambda *a, **k: None)
    assert _proj._light() is None


def test_lazy_stand_ins_run_their_init_parent_first_and_retry_after_a_failure(tmp_path):
    pkg = tmp_path / "lzpkg"
    (pkg / "sub").mkdir(parents=True)
    (pkg / "__init__.py").write_text("import os\nORDER = []\nif os.environ.get('LZ_FAIL'):\n"
                                     "    raise ImportError('no')\nORDER.append('pkg')\nfrom lzpkg.sub import X\n")
    (pkg / "sub" / "__init__.py").write_text("import lzpkg\nlzpkg.ORDER.append('sub')\nfrom lzpkg.sub.leaf import V\n"
                                             "from lzpkg.extra import W\nX = V + W\n")
    (pkg / "sub" / "leaf.py").write_text("V = 1\n")
    (pkg / "extra.py").write_text("W = 2\n")
    code = ("import os, sys\n"
            "from gcs._scipy_parts import submodule\n"
            "leaf = submodule('lzpkg.sub.leaf', ('lzpkg', 'lzpkg.sub'), lazy=True)\n"
            "assert leaf.V == 1 and 'lzpkg.extra' not in sys.modules\n"
            "os.environ['LZ_FAIL'] = '1'\n"
            "try:\n    import lzpkg.sub as s\nexcept ImportError:\n    pass\nelse:\n    raise AssertionError\n"
            "del os.environ['LZ_FAIL']\n"
            "import lzpkg.sub as s, lzpkg\n"
            "print(lzpkg.ORDER, s.X, lzpkg.sub is s, s.leaf is leaf, lzpkg.X)\n")
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, timeout=60,
                       env={**__import__("os").environ, "PYTHONPATH": f"{tmp_path}:{ROOT}"})
    assert p.returncode == 0, p.stderr
    assert p.stdout.strip() == "['pkg', 'sub'] 3 True True 3"
