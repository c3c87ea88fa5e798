"""Where the Sawyer and Rethink-gripper models come from.

robosuite's PyPI package ships both robots as MJCF with meshes. We only need those files, never
robosuite's Python code (importing it pulls in heavy dependencies and a second OpenCV), so the
package is located with :func:`importlib.util.find_spec` and the XML is loaded straight into
:class:`mujoco.MjSpec`.

Mesh decimation. The shipped visual meshes have 250k triangles; with software OpenGL the RGB
frame cost is dominated by that geometry, not by the pixels (128² costs about as much as 256²).
:func:`load_sawyer_spec` therefore re-meshes every visual mesh by vertex clustering on a
``cell_m`` grid (2 mm by default, about a pixel at the working distance; 0 keeps the original
meshes) and hands the result to MuJoCo as user vertices/faces. Every body of these models has an
explicit ``<inertial>``, so the visual meshes do not affect the dynamics; collision uses the
models' primitive geoms. Set ``SKILLADAPT_ROBOSUITE_ASSETS`` to a copy of robosuite's
``models/assets`` folder to use the assets without installing robosuite.
"""

from __future__ import annotations

import hashlib
import importlib.util
import os
from functools import lru_cache
from pathlib import Path

import mujoco
import numpy as np
from numpy.typing import NDArray

from skilladapt.errors import InvalidInputError

#: robosuite release whose assets the scene was built and measured against.
ROBOSUITE_VERSION = "1.5.2"

_ENV = "SKILLADAPT_ROBOSUITE_ASSETS"


def assets_dir() -> Path:
    """robosuite's ``models/assets`` folder (from ``$SKILLADAPT_ROBOSUITE_ASSETS`` or the installed package)."""
    override = os.environ.get(_ENV)
    if override:
        path = Path(override)
    else:
        spec = importlib.util.find_spec("robosuite")
        if spec is None or not spec.submodule_search_locations:
            raise InvalidInputError(
                "the simulation needs robosuite's robot assets: install them with "
                f"`pip install --no-deps robosuite=={ROBOSUITE_VERSION}` (only its MJCF/mesh files are used), "
                f"or point ${_ENV} at a copy of robosuite/models/assets"
            )
        path = Path(next(iter(spec.submodule_search_locations))) / "models" / "assets"
    if not (path / "robots" / "sawyer" / "robot.xml").is_file():
        raise InvalidInputError(
            f"no Sawyer model at {path}/robots/sawyer/robot.xml; expected robosuite's models/assets"
        )
    return path


def sawyer_xml() -> Path:
    return assets_dir() / "robots" / "sawyer" / "robot.xml"


def rethink_gripper_xml() -> Path:
    return assets_dir() / "grippers" / "rethink_gripper.xml"


def _read_obj(path: Path) -> tuple[NDArray[np.float64], NDArray[np.int64]]:
    verts: list[list[float]] = []
    faces: list[list[int]] = []
    for line in path.read_text(encoding="utf-8", errors="replace").splitlines():
        if line.startswith("v "):
            verts.append([float(x) for x in line.split()[1:4]])
        elif line.startswith("f "):
            idx = [int(tok.split("/")[0]) for tok in line.split()[1:]]
            idx = [i - 1 if i > 0 else len(verts) + i for i in idx]
            faces += [[idx[0], idx[k], idx[k + 1]] for k in range(1, len(idx) - 1)]
    return np.asarray(verts, float).reshape(-1, 3), np.asarray(faces, np.int64).reshape(-1, 3)


def _read_stl(path: Path) -> tuple[NDArray[np.float64], NDArray[np.int64]]:
    raw = path.read_bytes()
    n = int(np.frombuffer(raw[80:84], "<u4")[0]) if len(raw) >= 84 else -1
    if n >= 0 and len(raw) == 84 + 50 * n:
        rec = np.frombuffer(raw[84:], dtype=np.dtype([("n", "<f4", 3), ("v", "<f4", (3, 3)), ("a", "<u2")]))
        tri = rec["v"].astype(np.float64).reshape(-1, 3)
    else:  # ASCII STL
        tri = np.array(
            [
                [float(x) for x in ln.split()[1:4]]
                for ln in raw.decode(errors="replace").splitlines()
                if ln.strip().startswith("vertex")
            ]
        )
    return tri, np.arange(len(tri), dtype=np.int64).reshape(-1, 3)


def cluster_decimate(
    V: NDArray[np.float64], F: NDArray[np.int64], cell_m: float
) -> tuple[NDArray[np.float64], NDArray[np.int64]]:
    """Vertex-clustering simplification: merge the vertices in each ``cell_m`` cube (at their mean),
    drop degenerate and duplicate triangles, drop unused vertices."""
    key = np.floor(V / cell_m).astype(np.int64)
    _, inv = np.unique(key, axis=0, return_inverse=True)
    inv = inv.reshape(-1)
    counts = np.bincount(inv)
    newV = np.zeros((counts.size, 3))
    np.add.at(newV, inv, V)
    newV /= counts[:, None]
    F2 = inv[F]
    keep = (F2[:, 0] != F2[:, 1]) & (F2[:, 1] != F2[:, 2]) & (F2[:, 0] != F2[:, 2])
    F2 = F2[keep]
    _, first = np.unique(np.sort(F2, axis=1), axis=0, return_index=True)
    F2 = F2[np.sort(first)]
    used, F3 = np.unique(F2, return_inverse=True)
    return newV[used], F3.reshape(-1, 3)


def cache_dir() -> Path:
    """Where decimated meshes are cached (``$SKILLADAPT_CACHE_DIR`` or ``~/.cache/skilladapt``)."""
    root = os.environ.get("SKILLADAPT_CACHE_DIR") or os.path.join(os.path.expanduser("~"), ".cache", "skilladapt")
    return Path(root) / "meshes"


@lru_cache(maxsize=256)
def _decimated(path: str, cell_m: float) -> tuple[list[float], list[int]] | None:
    p = Path(path)
    st = p.stat()
    key = hashlib.sha1(f"{p.resolve()}|{st.st_size}|{st.st_mtime_ns}|{cell_m:.6g}|v1".encode()).hexdigest()[:20]
    cached = cache_dir() / f"{p.stem}_{key}.npz"
    if cached.is_file():
        try:
            with np.load(cached) as z:
                if z["V"].size == 0:
                    return None
                return z["V"].ravel().tolist(), z["F"].ravel().tolist()
        except (OSError, ValueError, KeyError):
            pass
    V, F = _read_stl(p) if p.suffix.lower() == ".stl" else _read_obj(p)
    V2, F2 = cluster_decimate(V, F, cell_m) if len(F) else (V, F)
    useful = 4 <= len(F2) <= 0.9 * len(F)  # tiny meshes, or nothing gained: keep the file
    try:
        cached.parent.mkdir(parents=True, exist_ok=True)
        tmp = cached.with_suffix(f".tmp{os.getpid()}.npz")
        np.savez(tmp, V=V2 if useful else np.zeros((0, 3)), F=F2 if useful else np.zeros((0, 3), np.int64))
        os.replace(tmp, cached)
    except OSError:
        pass  # read-only home: no disk cache, still correct
    return (V2.ravel().tolist(), F2.ravel().tolist()) if useful else None


def _load(path: Path, cell_m: float = 0.0) -> mujoco.MjSpec:
    spec = mujoco.MjSpec.from_file(str(path))
    # Make every asset path absolute so the spec can be attached into another spec whose
    # model directory differs (MjSpec.attach keeps the child's relative file names).
    base = path.parent / (spec.meshdir or "")
    for mesh in spec.meshes:
        if mesh.file and not os.path.isabs(mesh.file):
            mesh.file = str((base / mesh.file).resolve())
    for tex in spec.textures:
        if tex.file and not os.path.isabs(tex.file):
            tex.file = str((path.parent / (spec.texturedir or "") / tex.file).resolve())
    spec.meshdir = ""
    spec.texturedir = ""
    if cell_m > 0:
        visual_meshes = {
            g.meshname for g in spec.geoms if g.type == mujoco.mjtGeom.mjGEOM_MESH and not (g.contype or g.conaffinity)
        }
        for mesh in spec.meshes:
            if mesh.name not in visual_meshes or not mesh.file:
                continue
            dec = _decimated(mesh.file, float(cell_m))
            if dec is None:
                continue
            mesh.file = ""
            mesh.uservert = dec[0]
            mesh.userface = dec[1]
            mesh.inertia = mujoco.mjtMeshInertia.mjMESH_INERTIA_SHELL
    return spec


#: default vertex-clustering cell for the visual meshes (metres); see the module docstring
DEFAULT_MESH_CELL_M = 0.002


def load_sawyer_spec(cell_m: float = DEFAULT_MESH_CELL_M) -> mujoco.MjSpec:
    """A fresh, editable spec of robosuite's Sawyer arm (torque motors included, as shipped), visual
    meshes decimated on a ``cell_m`` grid (0: original meshes)."""
    return _load(sawyer_xml(), cell_m)


def load_rethink_gripper_spec(cell_m: float = DEFAULT_MESH_CELL_M) -> mujoco.MjSpec:
    """A fresh, editable spec of robosuite's Rethink electric gripper (meshes as :func:`load_sawyer_spec`)."""
    return _load(rethink_gripper_xml(), cell_m)
